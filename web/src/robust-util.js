// Shared helpers of the Robustness view (robust.js and its modules): factors, colours, ticks, DOM.

export const FACTORS = [
  ['m2', 'link inertia m2'],
  ['m1', 'motor inertia m1'],
  ['k', 'spring stiffness k'],
  ['friction', 'friction levels'],
  ['load', 'disturbance load'],
  ['encoder', 'encoder resolution'],
  ['dob', 'DOb bandwidth g'],
];
export const KINDS = [
  ['uniform', 'uniform (lo, hi]'],
  ['normal', 'normal (mean, sd)'],
  ['lognormal', 'log-normal (median, sigma)'],
];
export const KIND_PARAMS = { uniform: ['lo', 'hi'], normal: ['mean', 'sd'], lognormal: ['median', 'sigma'] };
export const MAX_WORKERS = 32;
export const N_AXES = 3;
export const N_DISTS = 3;
// Most runs drawn as points of the ECDF (each a hover/click target); above, the curve only.
export const MAX_POINTS = 2000;
export const LAW_COLOUR = { prc: '#0072b2', dfc: '#d55e00' }; // Okabe-Ito blue and vermillion
// The ramp of `sea map --plot` (crates/cli/src/map.rs `colour`): dark blue -> yellow.
export const STOPS = [
  [68, 1, 84],
  [59, 82, 139],
  [33, 145, 140],
  [94, 201, 98],
  [253, 231, 37],
];
export const SVG = 'http://www.w3.org/2000/svg';
// The verdicts of sea_core::map::Verdict (the `verdict` column holds the index in MapJob.verdicts()).
export const VERDICT_WORDS = {
  stable: 'stable',
  oscillates: 'OSCILLATES (steady-state p2p over 5 % of the reference span)',
  large_error: 'LARGE ERROR (rms error over the reference span)',
  linear_unstable: 'LINEARISED LOOP UNSTABLE (bounded by friction or saturation)',
  diverged: 'DIVERGED',
};

export function colour(t) {
  const x = Math.min(Math.max(t, 0), 1) * (STOPS.length - 1);
  const i = Math.min(Math.floor(x), STOPS.length - 2);
  const f = x - i;
  const c = STOPS[i].map((a, k) => Math.round(a + (STOPS[i + 1][k] - a) * f));
  return `#${c.map((v) => v.toString(16).padStart(2, '0')).join('')}`;
}

/** A MapJob error in the form's words: `axes[0]` is "axis 1", `dists[1]` "factor 2", no repeated prefix. */
export function userWords(msg) {
  return String(msg)
    .replace(/axes\[(\d+)\]/g, (_, i) => `axis ${Number(i) + 1}`)
    .replace(/dists\[(\d+)\]/g, (_, i) => `factor ${Number(i) + 1}`)
    .replace(/^(monte carlo: )+/, 'Monte Carlo: ')
    .replace(/Monte Carlo: monte carlo(?: factors| samples)?:? ?/, 'Monte Carlo: ');
}
/**
 * Even ticks over [lo, hi]: a 1-2-5 step giving at most `max` ticks, all labelled in one format
 * (the step's decimals; exponents for very small or large values). `log`: lo and hi are log10 of
 * the values; over a decade or more the ticks are powers of ten, else even steps in the values.
 * Returns [{ v (in the axis's units: log10 if `log`), label }].
 */
export function niceTicks(lo, hi, max = 5, log = false) {
  if (!(hi > lo)) {
    const v = log ? 10 ** lo : lo;
    return [{ v: lo, label: label1([v], v)[0] }];
  }
  if (log && hi - lo > 0.5) {
    const k0 = Math.ceil(lo - 1e-9),
      k1 = Math.floor(hi + 1e-9);
    if (k1 - k0 + 1 < 3) {
      // Under three decades' ticks: 1, 2, 5 of each decade, labelled with the smallest's decimals.
      const vs = [];
      for (let k = Math.floor(lo); k <= Math.ceil(hi); k++)
        for (const m of [1, 2, 5]) {
          const v = m * 10 ** k;
          const t = Math.log10(v);
          if (t >= lo - 1e-9 && t <= hi + 1e-9) vs.push(v);
        }
      if (vs.length >= 2 && vs.length <= max) {
        const labels = label1(vs, vs[0]);
        return vs.map((v, i) => ({ v: Math.log10(v), label: labels[i] }));
      }
    }
    const every = Math.max(1, Math.ceil((k1 - k0 + 1) / max));
    const ks = [];
    for (let k = k0; k <= k1; k += every) ks.push(k);
    const all = ks.every((k) => k >= -2 && k <= 3);
    return ks.map((k) => ({ v: k, label: all ? (10 ** k).toFixed(Math.max(0, -ks[0])) : `1e${k}` }));
  }
  const [a, b] = log ? [10 ** lo, 10 ** hi] : [lo, hi];
  const raw = (b - a) / Math.max(1, max - 1);
  const p = 10 ** Math.floor(Math.log10(raw));
  const step =
    [1, 2, 5, 10].map((m) => m * p).find((st) => Math.floor(b / st + 1e-9) - Math.ceil(a / st - 1e-9) + 1 <= max) ??
    10 * p;
  const vals = [];
  for (let i = Math.ceil(a / step - 1e-9); i <= Math.floor(b / step + 1e-9); i++) vals.push(i * step);
  const labels = label1(vals, step);
  return vals.map((v, i) => ({ v: log ? Math.log10(v) : v, label: labels[i] }));
}
/** Labels of `vals` in one format: fixed with the decimals of `step`, or exponents (same digits). */
export function label1(vals, step) {
  const big = Math.max(...vals.map(Math.abs));
  const dec = Math.max(0, -Math.floor(Math.log10(Math.abs(step) || 1) + 1e-9));
  if (big < 1e5 && dec <= 5) return vals.map((v) => (Math.abs(v) < step * 1e-6 ? 0 : v).toFixed(dec));
  const digits = Math.max(0, Math.floor(Math.log10(big)) - Math.floor(Math.log10(Math.abs(step) || 1)));
  return vals.map((v) => v.toExponential(Math.min(digits, 6)));
}
/** Whether an axis's values are evenly spaced (linspace: the page's and the CLI's grids). */
export const even = (vs) =>
  vs.length < 3 ||
  vs.every(
    (v, i) =>
      Math.abs(v - (vs[0] + ((vs[vs.length - 1] - vs[0]) * i) / (vs.length - 1))) <= 1e-9 * Math.max(1, Math.abs(v)),
  );

export const fmt = (v) =>
  !Number.isFinite(v)
    ? String(v)
    : v === 0
      ? '0'
      : Math.abs(v) >= 1e-2 && Math.abs(v) < 1e3
        ? v.toPrecision(4)
        : v.toExponential(3);
export const tick = (v) => String(Math.round(v * 1000) / 1000);

export function el(tag, attrs = {}, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs))
    if (k === 'text') e.textContent = v;
    else e.setAttribute(k, v);
  e.append(...kids);
  return e;
}
export function svg(tag, attrs = {}) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  return e;
}

/**
 * The index of the point nearest to (px, py) among points with `xs` non-decreasing and `ys`
 * non-increasing (an ECDF's staircase on screen), -1 if there are none. Binary searches give
 * `ka`, the first point right of (px, py), and `kc`, the first above it. Below min(ka, kc) both
 * gaps grow as the index falls, above max(ka, kc) both grow as it rises, so only the points at
 * those ends count there; in between one gap grows with the index and the other shrinks, so the
 * scan in from both ends stops once the unvisited points' smallest gaps add up to the best.
 */
export function stairNearest(xs, ys, px, py) {
  const n = xs.length;
  if (!n) return -1;
  const first = (pred) => {
    let a = 0,
      b = n;
    while (a < b) {
      const m = (a + b) >> 1;
      if (pred(m)) b = m;
      else a = m + 1;
    }
    return a;
  };
  const ka = first((k) => xs[k] >= px),
    kc = first((k) => ys[k] <= py);
  const gx = (k) => (xs[k] - px) ** 2,
    gy = (k) => (ys[k] - py) ** 2;
  let best = -1,
    bd = Infinity;
  const at = (k) => {
    const d = gx(k) + gy(k);
    if (d < bd) {
      bd = d;
      best = k;
    }
  };
  const lo = Math.min(ka, kc),
    hi = Math.max(ka, kc);
  if (lo > 0) at(lo - 1);
  if (hi < n) at(hi);
  // In lo..hi: `up` is the gap that grows with the index (x if ka < kc), `down` the other.
  const [up, down] = ka < kc ? [gx, gy] : [gy, gx];
  let i = lo,
    j = hi - 1;
  while (i <= j && up(i) + down(j) < bd) {
    at(i++);
    if (i <= j) at(j--);
  }
  return best;
}
