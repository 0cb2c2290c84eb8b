// The design view's response plots: Bode magnitude and phase stacked on one frequency axis, a
// time response (the step and the disturbance step of the designed loop), and the Nyquist plot of
// the loop broken at the plant input (L from design-margins.js, on the page's frequency grid) with
// the -1 point, the unit circle, the smallest margins and the Ms circles.
import { el, fmt, niceTicks } from './design-axes.js';

const LAWS = ['prc', 'dfc'];
const unwrapped = (ph) => {
  const out = [];
  let off = 0;
  ph.forEach((v, i) => {
    if (i) {
      const d = v + off - out[i - 1];
      if (d > 180) off -= 360;
      else if (d < -180) off += 360;
    }
    out.push(v + off);
  });
  return out;
};
function range(vals, minSpan) {
  const ys = vals.filter(Number.isFinite);
  let lo = Math.min(...ys);
  let hi = Math.max(...ys);
  if (!(hi - lo >= minSpan)) {
    const c = (lo + hi) / 2 || 0;
    lo = c - minSpan / 2;
    hi = c + minSpan / 2;
  }
  const pad = 0.06 * (hi - lo);
  return [lo - pad, hi + pad];
}
const pathOf = (A, xs, ys) =>
  xs.map((x, i) => `${i ? 'L' : 'M'}${A.X(x).toFixed(2)},${A.Y(ys[i]).toFixed(2)}`).join('');

/**
 * Bode of the selected response: magnitude (axes `M`, upper) and phase (axes `P`, lower, phase
 * unwrapped along the grid) in one SVG, sharing the log frequency axis; the dashed line is g.
 */
export function drawBode(M, P, data, response, g) {
  const svg = M.svg;
  svg.replaceChildren();
  if (!data) return;
  const w = data.frequencies_rad_s;
  const r = data.responses[response];
  const mag = Object.fromEntries(LAWS.map((l) => [l, r[l].magnitude.map((m) => 20 * Math.log10(Math.max(m, 1e-300)))]));
  const ph = Object.fromEntries(LAWS.map((l) => [l, unwrapped(r[l].phase_deg)]));
  const [m0, m1] = range([...mag.prc, ...mag.dfc], 2);
  const [p0, p1] = range([...ph.prc, ...ph.dfc], 10);
  M.set(w[0], w[w.length - 1], m0, m1, true);
  P.set(w[0], w[w.length - 1], p0, p1, true);
  const root = el('g', {}, svg);
  const dec = [];
  for (let v = 1; v <= w[w.length - 1]; v *= 10) dec.push(v);
  M.ticks(root, dec, niceTicks(M.y0, M.y1, 4), null);
  M.frame(root, '', `|H| (dB ${r.unit})`);
  P.ticks(root, dec, niceTicks(P.y0, P.y1, 4));
  P.frame(root, 'ω (rad/s), up to Nyquist π/Ts', 'phase (deg)');
  for (const law of ['dfc', 'prc']) {
    el('path', { d: pathOf(M, w, mag[law]), class: `d-curve d-${law}`, 'data-law': law }, root);
    el('path', { d: pathOf(P, w, ph[law]), class: `d-curve d-${law}`, 'data-phase-law': law }, root);
  }
  if (g >= w[0] && g <= w[w.length - 1]) {
    for (const A of [M, P])
      el('line', { x1: A.X(g), x2: A.X(g), y1: A.pad.t, y2: A.h - A.pad.b, class: 'd-gline' }, root);
  }
}

/**
 * A time response of PRC and DFC: `r = {t, prc, dfc, unit, ref?}` (`ref`: the reference, drawn
 * dashed), `clip = [lo, hi]` or null. Returns nothing; the paths carry `data-law`.
 */
export function drawTime(A, r, clip = null) {
  const svg = A.svg;
  svg.replaceChildren();
  if (!r) return;
  const all = [...(r.ref || []), ...r.prc, ...r.dfc].filter(Number.isFinite);
  let lo = Math.min(0, ...all);
  let hi = Math.max(0, ...all);
  if (clip) {
    lo = Math.max(lo, clip[0]);
    hi = Math.min(hi, clip[1]);
  }
  const pad = (hi - lo) * 0.08 || 1e-3;
  A.set(r.t[0], r.t[r.t.length - 1], lo - pad, hi + pad);
  const g = el('g', {}, svg);
  A.ticks(g, niceTicks(A.x0, A.x1), niceTicks(A.y0, A.y1));
  A.frame(g, 't (s)', r.unit);
  el('line', { x1: A.pad.l, x2: A.w - A.pad.r, y1: A.Y(0), y2: A.Y(0), class: 'd-axis' }, g);
  const path = (ys, cls, law) => {
    let d = '';
    // the series and the time axis can differ in length (force mode's reference): the shorter
    const n = Math.min(ys.length, r.t.length);
    const step = Math.max(1, Math.floor(n / 600));
    for (let k = 0; k < n; k += step) {
      const y = Math.max(A.y0, Math.min(A.y1, ys[k]));
      d += `${d ? 'L' : 'M'}${A.X(r.t[k]).toFixed(1)},${A.Y(y).toFixed(1)}`;
    }
    const p = el('path', { d, class: cls }, g);
    if (law) p.dataset.law = law;
  };
  if (r.ref) path(r.ref, 'd-ref');
  path(r.prc, 'd-prc-line', 'prc');
  path(r.dfc, 'd-dfc-line', 'dfc');
}

/**
 * Nyquist plot of L (the loop broken at the plant input) for PRC and DFC over the page's grid
 * (positive frequencies solid, their mirror image thin), around the -1 point: the unit circle
 * (dashed; where L crosses it, the phase margin), the smallest gain and phase margins marked, and
 * per law the circle around -1 of radius 1/Ms (the curve's closest approach). `L = {prc, dfc}`
 * ([{re, im}]), `figures = {prc, dfc}` (margins()). `wide` shows a 4x larger region.
 */
export function drawNyquist(A, L, figures, wide = false) {
  const svg = A.svg;
  svg.replaceChildren();
  if (!L) return;
  const span = wide ? 16 : 4;
  const x0 = -1 - 0.4 * span;
  const x1 = x0 + span;
  const k = (A.h - A.pad.t - A.pad.b) / (A.w - A.pad.l - A.pad.r); // equal scales on both axes
  A.set(x0, x1, (-span * k) / 2, (span * k) / 2);
  const g = el('g', {}, svg);
  A.ticks(g, niceTicks(A.x0, A.x1, 4), niceTicks(A.y0, A.y1, 4));
  A.frame(g, 'Re L', 'Im L');
  const clip = el('clipPath', { id: 'd-nclip' }, g);
  el('rect', { x: A.pad.l, y: A.pad.t, width: A.w - A.pad.l - A.pad.r, height: A.h - A.pad.t - A.pad.b }, clip);
  const inner = el('g', { 'clip-path': 'url(#d-nclip)' }, g);
  el('line', { x1: A.X(A.x0), x2: A.X(A.x1), y1: A.Y(0), y2: A.Y(0), class: 'd-axis' }, inner);
  el('line', { x1: A.X(0), x2: A.X(0), y1: A.Y(A.y0), y2: A.Y(A.y1), class: 'd-axis' }, inner);
  const circle = (cx, cy, rad, cls, extra = {}) =>
    el(
      'ellipse',
      {
        cx: A.X(cx),
        cy: A.Y(cy),
        rx: Math.abs(A.X(rad) - A.X(0)),
        ry: Math.abs(A.Y(rad) - A.Y(0)),
        class: cls,
        ...extra,
      },
      inner,
    );
  circle(0, 0, 1, 'd-ncircle');
  const big = 1e5;
  const cl = (v) => Math.max(-big, Math.min(big, v));
  const pts = (law, sgn) =>
    L[law].map((z, i) => `${i ? 'L' : 'M'}${cl(A.X(z.re)).toFixed(2)},${cl(A.Y(sgn * z.im)).toFixed(2)}`).join('');
  for (const law of ['dfc', 'prc']) {
    const f = figures?.[law];
    if (f?.ms > 0) circle(-1, 0, 1 / f.ms, `d-mscircle d-${law}`, { 'data-ms-law': law });
    el('path', { d: pts(law, -1), class: `d-curve d-${law} d-mirror` }, inner);
    el('path', { d: pts(law, 1), class: `d-curve d-${law}`, 'data-law': law }, inner);
  }
  for (const law of LAWS) {
    const f = figures?.[law];
    if (!f) continue;
    if (f.phase_margin_deg != null) {
      const a = ((-180 + f.phase_margin_deg) * Math.PI) / 180;
      el(
        'circle',
        { cx: A.X(Math.cos(a)), cy: A.Y(Math.sin(a)), r: 4, class: `d-pm d-${law}`, 'data-pm-law': law },
        inner,
      );
    }
    if (f.gain_margin_db != null) {
      const re = -(10 ** (-f.gain_margin_db / 20));
      el('path', { d: `M${A.X(re)},${A.Y(0) - 6}V${A.Y(0) + 6}`, class: `d-gm d-${law}`, 'data-gm-law': law }, inner);
    }
  }
  const m = el('g', { class: 'd-minus1', 'data-point': '-1' }, inner);
  const x = A.X(-1);
  const y = A.Y(0);
  el('path', { d: `M${x - 6},${y}H${x + 6}M${x},${y - 6}V${y + 6}`, class: 'd-m1' }, m);
  el('text', { x: x - 4, y: y - 8, class: 'd-tick', 'text-anchor': 'end' }, m).textContent = '−1';
  const lines = LAWS.filter((l) => figures?.[l]).map((l) => {
    const f = figures[l];
    const pm = f.phase_margin_deg == null ? '–' : `${fmt(+f.phase_margin_deg.toPrecision(3))}°`;
    const gm = f.gain_margin_db == null ? '–' : `${fmt(+f.gain_margin_db.toPrecision(3))} dB`;
    return `${l.toUpperCase()}: PM ${pm}, GM ${gm}, Ms ${fmt(+f.ms.toPrecision(3))}`;
  });
  lines.forEach((t, i) => {
    el(
      'text',
      { x: A.w - A.pad.r - 4, y: A.pad.t + 14 + 13 * i, class: 'd-tick d-nlegend', 'text-anchor': 'end' },
      g,
    ).textContent = t;
  });
  const label = `Nyquist plot of the loop broken at the plant input, around −1: ${lines.join('; ')}`;
  svg.setAttribute('aria-label', label);
}
