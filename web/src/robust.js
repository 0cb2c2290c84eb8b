// Robustness view: a map of a tracking metric over truth-plant mismatch (one to three factors; a
// third axis is shown one slice at a time) or a Monte Carlo study (a distribution per factor, N
// draws, a seed), PRC and DFC side by side, computed in navigator.hardwareConcurrency web workers
// (robust-worker.js, one wasm instance each; cells handed out in chunks) with sea-core's
// map::grid_cell / map::monte_carlo_cell, so the numbers are `sea map`'s. The heat map fills in as
// cells arrive (log colour scale with a legend, diverged cells hatched, the stability boundary
// drawn as `sea map --plot` draws it); a Monte Carlo study shows the summary table `sea map` prints
// (same function, sea_experiment::map_file::summary_rows) and a histogram and ECDF of the metric per
// law. Hovering shows a cell, clicking runs it live in the lab with its PRC and DFC twins; the map
// exports as the sea-map/1 JSON of `sea map --out` (same bytes) and the CSV of `sea map --csv`; a
// map file (`sea map --out`, `sea map merge`, a shard, this view's export) opens and draws; the
// settings are in the page's link (`map=`).

import { keepLegible } from './legible.js';

const FACTORS = [
  ['m2', 'link inertia m2'], ['m1', 'motor inertia m1'], ['k', 'spring stiffness k'], ['friction', 'friction levels'],
  ['load', 'disturbance load'], ['encoder', 'encoder resolution'], ['dob', 'DOb bandwidth g'],
];
const KINDS = [['uniform', 'uniform (lo, hi]'], ['normal', 'normal (mean, sd)'], ['lognormal', 'log-normal (median, sigma)']];
const KIND_PARAMS = { uniform: ['lo', 'hi'], normal: ['mean', 'sd'], lognormal: ['median', 'sigma'] };
const MAX_WORKERS = 32;
const N_AXES = 3; const N_DISTS = 3;
// Most runs drawn as points of the ECDF (each a hover/click target); above, the curve only.
const MAX_POINTS = 2000;
const LAW_COLOUR = { prc: '#0072b2', dfc: '#d55e00' }; // Okabe-Ito blue and vermillion
// The ramp of `sea map --plot` (crates/cli/src/map.rs `colour`): dark blue -> yellow.
const STOPS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
const SVG = 'http://www.w3.org/2000/svg';

export function colour(t) {
  const x = Math.min(Math.max(t, 0), 1) * (STOPS.length - 1);
  const i = Math.min(Math.floor(x), STOPS.length - 2); const f = x - i;
  const c = STOPS[i].map((a, k) => Math.round(a + (STOPS[i + 1][k] - a) * f));
  return `#${c.map((v) => v.toString(16).padStart(2, '0')).join('')}`;
}

/** A MapJob error in the form's words: `axes[0]` is "axis 1", `dists[1]` "factor 2", no repeated prefix. */
export function userWords(msg) {
  return String(msg).replace(/axes\[(\d+)\]/g, (_, i) => `axis ${Number(i) + 1}`).replace(/dists\[(\d+)\]/g, (_, i) => `factor ${Number(i) + 1}`)
    .replace(/^(monte carlo: )+/, 'Monte Carlo: ').replace(/Monte Carlo: monte carlo(?: factors| samples)?:? ?/, 'Monte Carlo: ');
}
/**
 * Even ticks over [lo, hi]: a 1-2-5 step giving at most `max` ticks, all labelled in one format
 * (the step's decimals; exponents for very small or large values). `log`: lo and hi are log10 of
 * the values; over a decade or more the ticks are powers of ten, else even steps in the values.
 * Returns [{ v (in the axis's units: log10 if `log`), label }].
 */
export function niceTicks(lo, hi, max = 5, log = false) {
  if (!(hi > lo)) { const v = log ? 10 ** lo : lo; return [{ v: lo, label: label1([v], v)[0] }]; }
  if (log && hi - lo > 0.5) {
    const k0 = Math.ceil(lo - 1e-9), k1 = Math.floor(hi + 1e-9);
    if (k1 - k0 + 1 < 3) {
      // Under three decades' ticks: 1, 2, 5 of each decade, labelled with the smallest's decimals.
      const vs = [];
      for (let k = Math.floor(lo) ; k <= Math.ceil(hi); k++) for (const m of [1, 2, 5]) { const v = m * 10 ** k; const t = Math.log10(v); if (t >= lo - 1e-9 && t <= hi + 1e-9) vs.push(v); }
      if (vs.length >= 2 && vs.length <= max) {
        const labels = label1(vs, vs[0]);
        return vs.map((v, i) => ({ v: Math.log10(v), label: labels[i] }));
      }
    }
    const every = Math.max(1, Math.ceil((k1 - k0 + 1) / max));
    const ks = []; for (let k = k0; k <= k1; k += every) ks.push(k);
    const all = ks.every((k) => k >= -2 && k <= 3);
    return ks.map((k) => ({ v: k, label: all ? (10 ** k).toFixed(Math.max(0, -ks[0])) : `1e${k}` }));
  }
  const [a, b] = log ? [10 ** lo, 10 ** hi] : [lo, hi];
  const raw = (b - a) / Math.max(1, max - 1);
  const p = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * p).find((st) => Math.floor(b / st + 1e-9) - Math.ceil(a / st - 1e-9) + 1 <= max) ?? 10 * p;
  const vals = []; for (let i = Math.ceil(a / step - 1e-9); i <= Math.floor(b / step + 1e-9); i++) vals.push(i * step);
  const labels = label1(vals, step);
  return vals.map((v, i) => ({ v: log ? Math.log10(v) : v, label: labels[i] }));
}
/** Labels of `vals` in one format: fixed with the decimals of `step`, or exponents (same digits). */
function label1(vals, step) {
  const big = Math.max(...vals.map(Math.abs));
  const dec = Math.max(0, -Math.floor(Math.log10(Math.abs(step) || 1) + 1e-9));
  if (big < 1e5 && dec <= 5) return vals.map((v) => (Math.abs(v) < step * 1e-6 ? 0 : v).toFixed(dec));
  const digits = Math.max(0, Math.floor(Math.log10(big)) - Math.floor(Math.log10(Math.abs(step) || 1)));
  return vals.map((v) => v.toExponential(Math.min(digits, 6)));
}
/** Whether an axis's values are evenly spaced (linspace: the page's and the CLI's grids). */
const even = (vs) => vs.length < 3 || vs.every((v, i) => Math.abs(v - (vs[0] + (vs[vs.length - 1] - vs[0]) * i / (vs.length - 1))) <= 1e-9 * Math.max(1, Math.abs(v)));

const fmt = (v) => (!Number.isFinite(v) ? String(v) : v === 0 ? '0' : Math.abs(v) >= 1e-2 && Math.abs(v) < 1e3 ? v.toPrecision(4) : v.toExponential(3));
const tick = (v) => String(Math.round(v * 1000) / 1000);

function el(tag, attrs = {}, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) if (k === 'text') e.textContent = v; else e.setAttribute(k, v);
  e.append(...kids);
  return e;
}
function svg(tag, attrs = {}) {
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
  const n = xs.length; if (!n) return -1;
  const first = (pred) => { let a = 0, b = n; while (a < b) { const m = (a + b) >> 1; if (pred(m)) b = m; else a = m + 1; } return a; };
  const ka = first((k) => xs[k] >= px), kc = first((k) => ys[k] <= py);
  const gx = (k) => (xs[k] - px) ** 2, gy = (k) => (ys[k] - py) ** 2;
  let best = -1, bd = Infinity;
  const at = (k) => { const d = gx(k) + gy(k); if (d < bd) { bd = d; best = k; } };
  const lo = Math.min(ka, kc), hi = Math.max(ka, kc);
  if (lo > 0) at(lo - 1);
  if (hi < n) at(hi);
  // In lo..hi: `up` is the gap that grows with the index (x if ka < kc), `down` the other.
  const [up, down] = ka < kc ? [gx, gy] : [gy, gx];
  let i = lo, j = hi - 1;
  while (i <= j && up(i) + down(j) < bd) { at(i++); if (i <= j) at(j--); }
  return best;
}

export class RobustView {
  /**
   * @param root the section to fill
   * @param api {MapJob, scenarios(): string, scenario(name): string, labExperiment(): string,
   *   runCell(experimentJson, what), link(): string (the link's `map` value, '' if none),
   *   linkChanged() (the settings changed: rewrite the page's link)}
   */
  constructor(root, api) {
    this.root = root; this.api = api;
    this.job = null; this.workers = []; this.state = 'idle'; this.touched = false;
    // Most stable runs drawn as ECDF points (above, the curve only; every run stays reachable
    // through the hit area either way). A setting so a test can use a small threshold.
    this.maxPoints = MAX_POINTS;
    this.build();
    const link = api.link?.();
    if (link) this.restoreLink(link);
  }

  build() {
    const r = this.root;
    r.append(el('h2', {}, 'Robustness map ', el('span', { class: 'r-sub', text: 'tracking over model mismatch, PRC and DFC, in web workers (the numbers of sea map)' })));
    // What a `map=` link brought (or refused): at the top of the view, where the eye lands.
    r.append(el('p', { id: 'r-link', class: 'r-link', role: 'status', hidden: '' }));
    const form = el('div', { class: 'r-form', role: 'group', 'aria-label': 'Map settings' });
    const sel = (id, label, opts, value) => {
      const s = el('select', { id });
      for (const [v, t] of opts) s.append(el('option', { value: v, text: t }));
      if (value !== undefined) s.value = value;
      return el('label', { for: id }, `${label} `, s);
    };
    const num = (id, label, value, attrs = {}) => el('label', { for: id }, `${label} `, el('input', { id, value: String(value), inputmode: 'decimal', size: '5', autocomplete: 'off', ...attrs }));
    const names = JSON.parse(this.api.scenarios()).map((s) => [s.name, s.name]);
    form.append(sel('r-mode', 'Study', [['grid', 'grid map'], ['mc', 'Monte Carlo']], 'grid'));
    form.append(sel('r-scenario', 'Experiment', [...names, ['lab', 'current lab settings']], 'fig4'));
    const laws = (v, t) => el('label', {}, el('input', { type: 'checkbox', id: `r-law-${v}`, checked: '' }), ` ${t}`);
    form.append(el('span', { class: 'r-laws', role: 'group', 'aria-label': 'Laws' }, laws('prc', 'PRC'), laws('dfc', 'DFC')));
    form.append(sel('r-metric', 'Metric', [['rms_error', 'rms_error']], 'rms_error'));
    const cores = Math.min(Math.max(navigator.hardwareConcurrency || 1, 1), MAX_WORKERS);
    form.append(num('r-workers', 'Workers', cores, { inputmode: 'numeric', size: '3' }));
    form.append(el('span', { id: 'r-err-form', class: 'r-err', 'aria-live': 'polite' }));
    r.append(form);
    // Grid: up to three axes (`sea map --axis F=FROM:TO:N`).
    const grid = el('div', { class: 'r-form r-grid', id: 'r-grid', role: 'group', 'aria-label': 'Grid axes' });
    const axis = (i, f, from, to, n) => el('div', { class: 'r-axis' },
      sel(`r-f${i}`, `Axis ${i + 1}`, i ? [['', 'none'], ...FACTORS] : FACTORS, f),
      num(`r-from${i}`, 'from ×', from), num(`r-to${i}`, 'to ×', to), num(`r-n${i}`, 'points', n, { inputmode: 'numeric', size: '3' }),
      el('span', { id: `r-err-g${i}`, class: 'r-err', 'aria-live': 'polite' }));
    grid.append(axis(0, 'm2', 0.5, 2, 16), axis(1, 'k', 0.6, 1.4, 16), axis(2, '', 0.5, 1.5, 3));
    r.append(grid);
    // Monte Carlo (`sea map --monte-carlo N --seed S --dist F=KIND:A:B`).
    const mc = el('div', { class: 'r-form r-mc', id: 'r-mc', role: 'group', 'aria-label': 'Monte Carlo settings', hidden: '' });
    mc.append(num('r-mc-n', 'Draws N', 100, { inputmode: 'numeric', size: '4' }), num('r-mc-seed', 'Seed', 1, { inputmode: 'numeric', size: '6' }),
      el('span', { id: 'r-err-mc', class: 'r-err', 'aria-live': 'polite' }));
    const dist = (i, f, kind, a, b) => el('div', { class: 'r-axis' },
      sel(`r-df${i}`, `Factor ${i + 1}`, i ? [['', 'none'], ...FACTORS] : FACTORS, f),
      sel(`r-dk${i}`, 'distribution', KINDS, kind),
      num(`r-da${i}`, KIND_PARAMS[kind][0], a), num(`r-db${i}`, KIND_PARAMS[kind][1], b),
      el('span', { id: `r-err-d${i}`, class: 'r-err', 'aria-live': 'polite' }));
    mc.append(dist(0, 'm2', 'uniform', 0.8, 1.2), dist(1, 'k', 'normal', 1, 0.1), dist(2, '', 'lognormal', 1, 0.2));
    r.append(mc);
    const bar = el('div', { class: 'r-bar', role: 'toolbar', 'aria-label': 'Map commands' },
      el('button', { type: 'button', id: 'r-run', class: 'primary', text: 'Compute map' }),
      el('button', { type: 'button', id: 'r-cancel', text: 'Cancel', disabled: '' }),
      el('progress', { id: 'r-progress', max: '1', value: '0', 'aria-label': 'Map progress' }),
      el('span', { id: 'r-status', class: 'msg', role: 'status', text: 'not computed yet' }),
      el('button', { type: 'button', id: 'r-json', text: 'Map JSON', disabled: '', title: 'The sea map --out file (sea-map/1)' }),
      el('button', { type: 'button', id: 'r-csv', text: 'Map CSV', disabled: '', title: 'The sea map --csv file' }),
      el('label', { for: 'r-open', class: 'r-open' }, 'Open map file ', el('input', { type: 'file', id: 'r-open', accept: '.json,application/json' })));
    r.append(bar);
    r.append(el('p', { id: 'r-estimate', class: 'r-note', 'aria-live': 'polite' }));
    r.append(el('p', { id: 'r-note', class: 'r-note', 'aria-live': 'polite', hidden: '' }));
    r.append(el('div', { class: 'r-form', id: 'r-slicebar', hidden: '' },
      el('label', { for: 'r-slice', id: 'r-slice-label' }, 'Slice ', el('select', { id: 'r-slice' }))));
    this.svg = svg('svg', { id: 'r-map', viewBox: '0 0 600 300', role: 'img', tabindex: '0', 'aria-label': 'Heat map: no map computed yet', 'aria-describedby': 'r-cell' });
    r.append(el('figure', { class: 'r-fig' }, this.svg));
    keepLegible(this.svg); // labels at their CSS size on a phone (the map's viewBox is wider than the screen)
    r.append(el('p', { id: 'r-cell', class: 'r-cell', 'aria-live': 'polite', text: 'Hover a cell for its values; click it (or focus the map, move with the arrow keys, Enter) to run it in the lab with its PRC and DFC twins.' }));
    r.append(el('div', { id: 'r-summary', class: 'r-summary', role: 'region', 'aria-label': 'Summary per law', tabindex: '0' }));
    r.dataset.state = 'idle';
    const $ = (id) => r.querySelector(`#${id}`);
    this.$ = $;
    $('r-run').addEventListener('click', () => this.start());
    $('r-cancel').addEventListener('click', () => this.cancel());
    $('r-json').addEventListener('click', () => this.download('json'));
    $('r-csv').addEventListener('click', () => this.download('csv'));
    $('r-metric').addEventListener('change', () => { this.draw(); this.changed(); });
    $('r-slice').addEventListener('change', () => { this.iz = Number($('r-slice').value); this.layout(); this.draw(); this.changed(); });
    $('r-mode').addEventListener('change', () => { this.showMode(); this.changed(); });
    $('r-scenario').addEventListener('change', () => this.refreshMetrics());
    $('r-open').addEventListener('change', async (ev) => { const f = ev.target.files[0]; if (f) this.openText(await f.text(), f.name); ev.target.value = ''; });
    for (let i = 0; i < N_DISTS; i++) {
      $(`r-dk${i}`).addEventListener('change', () => {
        const [a, b] = KIND_PARAMS[$(`r-dk${i}`).value];
        $(`r-da${i}`).parentElement.firstChild.textContent = `${a} `; $(`r-db${i}`).parentElement.firstChild.textContent = `${b} `;
      });
    }
    // A study setting changed by hand: an opened file's note about the form no longer holds.
    form.addEventListener('change', (ev) => { if (ev.target.id !== 'r-metric') this.note(''); this.changed(); });
    grid.addEventListener('change', () => { this.note(''); this.enableRows(); this.changed(); });
    mc.addEventListener('change', () => { this.note(''); this.enableRows(); this.changed(); });
    // Each field is checked as it is typed: the reason sits next to it, Compute waits for a fix.
    for (const part of [form, grid, mc]) { part.addEventListener('input', () => this.check()); part.addEventListener('change', () => this.check()); }
    this.enableRows();
    // A cell or CDF point under the pointer; on the ECDF's hit area (any number of runs), the run
    // nearest the pointer.
    const target = (ev) => {
      const i = ev.target?.dataset?.index;
      if (i !== undefined) return Number(i);
      return ev.target?.id === 'r-hit' ? this.nearestRun(ev.clientX, ev.clientY) : -1;
    };
    this.svg.addEventListener('mousemove', (ev) => { const i = target(ev); if (i >= 0) { if (this.mc) this.mark(i); this.show(i); } });
    this.svg.addEventListener('click', (ev) => { const i = target(ev); if (i >= 0) { if (this.mc) this.mark(i); this.run(i); } });
    this.svg.addEventListener('keydown', (ev) => this.key(ev));
    // A sea-map file dropped anywhere on the page opens here (app.js's drop handler routes it).
    this.refreshMetrics();
    this.check();
  }

  /**
   * Checks every field of the shown study, in the user's words (`axis 2: from must be below
   * to`), next to its row; marks the fields `aria-invalid` and keeps Compute disabled until they
   * are fixed; then the time estimate. Returns the messages ([] if all is well).
   */
  check() {
    const $ = this.$; const mc = $('r-mode').value === 'mc';
    const rows = {}; const bad = new Set();
    const say = (row, id, text) => { (rows[row] ||= []).push(text); bad.add(id); };
    const num = (id) => { const t = $(id).value.trim(); return t === '' ? NaN : Number(t); };
    if (!['prc', 'dfc'].some((l) => $(`r-law-${l}`).checked)) say('r-err-form', 'r-law-prc', 'tick PRC, DFC or both');
    const nLaws = Math.max(1, ['prc', 'dfc'].filter((l) => $(`r-law-${l}`).checked).length);
    const seen = new Map();
    const factorOnce = (i, f, row, id, what) => {
      if (seen.has(f)) say(row, id, `${f} is already ${what} ${seen.get(f) + 1}`); else seen.set(f, i);
    };
    if (!mc) {
      let cells = nLaws;
      for (let i = 0; i < N_AXES; i++) {
        const f = $(`r-f${i}`).value; if (!f) continue;
        const row = `r-err-g${i}`;
        factorOnce(i, f, row, `r-f${i}`, 'axis');
        const from = num(`r-from${i}`), to = num(`r-to${i}`), n = num(`r-n${i}`);
        if (!(from > 0)) say(row, `r-from${i}`, 'from must be a scale above 0 (1 = the nominal plant)');
        if (!(to > 0)) say(row, `r-to${i}`, 'to must be a scale above 0');
        if (!Number.isInteger(n) || n < 1 || n > 1000) say(row, `r-n${i}`, 'points must be a whole number from 1 to 1000');
        else if (n > 1 && from > 0 && to > 0 && !(to > from)) say(row, `r-to${i}`, to === from ? 'from and to are equal: use 1 point' : 'from must be below to (swap them)');
        if (Number.isInteger(n) && n > 0) cells *= n;
      }
      if (cells > 1e6 && !bad.size) say('r-err-g0', 'r-n0', `${cells} cells: at most 1000000 (all laws together)`);
    } else {
      const n = num('r-mc-n'), seed = num('r-mc-seed');
      if (!Number.isInteger(n) || n < 1 || n * nLaws > 1e6) say('r-err-mc', 'r-mc-n', `draws N must be a whole number from 1 to ${1e6 / nLaws}`);
      if (!Number.isSafeInteger(seed) || seed < 0) say('r-err-mc', 'r-mc-seed', 'the seed must be a whole number, 0 or more');
      let any = false;
      for (let i = 0; i < N_DISTS; i++) {
        const f = $(`r-df${i}`).value; if (!f) continue;
        any = true;
        const row = `r-err-d${i}`; const kind = $(`r-dk${i}`).value; const [pa, pb] = KIND_PARAMS[kind];
        factorOnce(i, f, row, `r-df${i}`, 'factor');
        const a = num(`r-da${i}`), b = num(`r-db${i}`);
        if (!(a > 0)) say(row, `r-da${i}`, `${pa} must be a scale above 0`);
        if (!Number.isFinite(b)) say(row, `r-db${i}`, `${pb} must be a number`);
        else if (kind === 'uniform' && a > 0 && b < a) say(row, `r-db${i}`, 'hi must be at least lo (swap them)');
        else if (kind !== 'uniform' && b < 0) say(row, `r-db${i}`, `${pb} must be 0 or more`);
      }
      if (!any) say('r-err-d0', 'r-df0', 'choose at least one factor');
    }
    for (const e of this.root.querySelectorAll('.r-err')) {
      const list = e.parentElement.closest('[hidden]') ? [] : rows[e.id] || [];
      e.textContent = list.join('; '); e.hidden = !list.length;
    }
    for (const e of this.root.querySelectorAll('input, select')) if (bad.has(e.id)) e.setAttribute('aria-invalid', 'true'); else e.removeAttribute('aria-invalid');
    const msgs = Object.values(rows).flat();
    this.invalid = msgs.length > 0;
    if (this.state !== 'running') $('r-run').disabled = this.invalid;
    this.root.dataset.valid = this.invalid ? 'no' : 'yes';
    this.estimate();
    return msgs;
  }

  /**
   * Before Compute: about how long it takes, from the runs, the simulated time per run and the
   * costs measured in this browser (per sample and per run, `cost`), divided among the workers.
   * An estimate, and said so.
   */
  estimate() {
    const $ = this.$; const e = $('r-estimate');
    if (this.invalid || this.state === 'running') { e.textContent = ''; e.hidden = true; return; }
    let exp, runs;
    try {
      exp = JSON.parse(this.experimentText());
      const { spec } = this.spec(); const s = JSON.parse(spec);
      runs = s.monte_carlo ? s.monte_carlo.samples * s.laws.length : s.axes.reduce((p, a) => p * a.n, s.laws.length);
    } catch { e.hidden = true; return; }
    const { us, cellMs } = this.cost(exp);
    if (!(us > 0)) { e.hidden = true; return; }
    const ts = Number(exp.ts_s ?? exp.controller?.ts_s ?? 5e-4) || 5e-4;
    const dur = Number(exp.duration_s) || 0;
    const workers = Math.max(1, Math.min(Number($('r-workers').value) || 1, navigator.hardwareConcurrency || 1, runs));
    const secs = (runs * ((dur / ts) * us * 1e-6 + cellMs * 1e-3)) / workers;
    const said = secs < 1 ? 'under a second' : secs < 90 ? `${Math.round(secs)} s` : `${(secs / 60).toFixed(1)} min`;
    e.textContent = `Estimate: about ${said} (${runs} runs × ${dur} s simulated, ${us.toFixed(2)} µs per sample and ${cellMs.toFixed(1)} ms per run measured in this browser, on ${workers} worker${workers > 1 ? 's' : ''}).`;
    e.hidden = false;
    this.root.dataset.estimateS = String(secs); this.root.dataset.usPerSample = String(us); this.root.dataset.msPerRun = String(cellMs);
  }

  /**
   * What a run of `exp` costs in this browser: `us` per simulated sample and `cellMs` per run
   * besides (building the run, its linearised-loop analysis). Two cut runs, 0.25 s and 2 s of
   * simulated time (best of two each, after one to warm up); the slope is the per-sample cost,
   * the rest the per-run cost. Once per experiment (~10 ms on the main thread).
   */
  cost(exp) {
    const key = JSON.stringify(exp);
    this.rates ||= new Map();
    if (this.rates.has(key)) return this.rates.get(key);
    let out = { us: NaN, cellMs: 0 };
    try {
      const ts = Number(exp.ts_s ?? exp.controller?.ts_s ?? 5e-4) || 5e-4;
      const time = (d) => {
        const job = new this.api.MapJob(JSON.stringify({ ...exp, duration_s: d }), JSON.stringify({ axes: [{ factor: 'm2', from: 1, to: 1, n: 1 }], laws: ['prc'] }));
        try {
          job.compute(0, 1).free();
          let best = Infinity;
          for (let k = 0; k < 2; k++) { const t0 = performance.now(); job.compute(0, 1).free(); best = Math.min(best, performance.now() - t0); }
          return best;
        } finally { job.free(); }
      };
      const d2 = Math.min(2, Number(exp.duration_s) || 2), d1 = Math.min(0.25, d2 / 4);
      const t1 = time(d1), t2 = time(d2);
      const n1 = Math.round(d1 / ts), n2 = Math.round(d2 / ts);
      const us = Math.max((t2 - t1) / (n2 - n1), t2 / n2 / 4) * 1000; // (a timer tick can make the slope ~0)
      out = { us, cellMs: Math.max(0, t1 - (n1 * us) / 1000) };
    } catch { /* no estimate */ }
    this.rates.set(key, out);
    return out;
  }

  /** Rows of axes / distributions set to "none" disable their number fields. */
  enableRows() {
    const $ = this.$;
    for (let i = 1; i < N_AXES; i++) for (const k of ['from', 'to', 'n']) $(`r-${k}${i}`).disabled = !$(`r-f${i}`).value;
    for (let i = 1; i < N_DISTS; i++) for (const k of ['dk', 'da', 'db']) $(`r-${k}${i}`).disabled = !$(`r-df${i}`).value;
  }

  showMode() {
    const mc = this.$('r-mode').value === 'mc';
    this.$('r-grid').hidden = mc; this.$('r-mc').hidden = !mc;
    this.$('r-run').textContent = mc ? 'Run Monte Carlo' : 'Compute map';
  }

  /** The metric choices of the chosen experiment (scalar metrics and its windows' metrics). */
  refreshMetrics(cols) {
    const metric = this.$('r-metric');
    const keep = this.wantMetric || metric.value;
    if (!cols) {
      try {
        const j = new this.api.MapJob(this.experimentText(), JSON.stringify({ axes: [{ factor: 'm2', from: 1, to: 1, n: 1 }], laws: ['prc'] }));
        cols = j.columns(); j.free();
      } catch { return; }
    }
    metric.replaceChildren(...cols.filter((c) => !['stable', 'samples', 'linear_stable'].includes(c)).map((c) => el('option', { value: c, text: c })));
    metric.value = cols.includes(keep) ? keep : 'rms_error';
    this.wantMetric = null;
  }

  experimentText() {
    const name = this.$('r-scenario').value;
    return name === 'lab' ? this.api.labExperiment() : this.api.scenario(name);
  }

  /** The experiment JSON and study spec JSON the form describes (throws with a message). */
  spec() {
    const $ = this.$;
    const laws = ['prc', 'dfc'].filter((l) => $(`r-law-${l}`).checked);
    const experiment = this.experimentText();
    if ($('r-mode').value === 'mc') {
      const samples = Number($('r-mc-n').value), seed = Number($('r-mc-seed').value);
      if (!Number.isSafeInteger(samples) || !Number.isSafeInteger(seed) || seed < 0) throw new Error('Monte Carlo: N and the seed must be whole numbers (seed >= 0)');
      const dists = [];
      for (let i = 0; i < N_DISTS; i++) {
        const factor = $(`r-df${i}`).value;
        if (!factor) continue;
        const a = Number($(`r-da${i}`).value), b = Number($(`r-db${i}`).value);
        if (![a, b].every(Number.isFinite)) throw new Error(`factor ${i + 1}: the distribution's parameters must be numbers`);
        dists.push({ factor, kind: $(`r-dk${i}`).value, a, b });
      }
      return { experiment, spec: JSON.stringify({ monte_carlo: { samples, seed, dists }, laws }) };
    }
    const axes = [];
    for (let i = 0; i < N_AXES; i++) {
      const factor = $(`r-f${i}`).value;
      if (!factor) continue;
      const from = Number($(`r-from${i}`).value), to = Number($(`r-to${i}`).value), n = Number($(`r-n${i}`).value);
      if (![from, to].every(Number.isFinite) || !Number.isInteger(n)) throw new Error(`axis ${i + 1}: from and to must be numbers, points a whole number`);
      axes.push({ factor, from, to, n });
    }
    return { experiment, spec: JSON.stringify({ axes, laws }) };
  }

  // ---- share link ----------------------------------------------------------------------------

  /** Every map setting as typed (strings), for the page's link. */
  settings() {
    const $ = this.$; const v = (id) => $(id).value;
    const s = { mode: v('r-mode'), scenario: v('r-scenario'), laws: ['prc', 'dfc'].filter((l) => $(`r-law-${l}`).checked), metric: v('r-metric') };
    if (s.mode === 'mc') {
      s.n = v('r-mc-n'); s.seed = v('r-mc-seed');
      s.dists = [];
      for (let i = 0; i < N_DISTS; i++) if (v(`r-df${i}`)) s.dists.push([v(`r-df${i}`), v(`r-dk${i}`), v(`r-da${i}`), v(`r-db${i}`)]);
    } else {
      s.axes = [];
      for (let i = 0; i < N_AXES; i++) if (v(`r-f${i}`)) s.axes.push([v(`r-f${i}`), v(`r-from${i}`), v(`r-to${i}`), v(`r-n${i}`)]);
      if (this.grid?.axes?.length === 3 && this.iz) s.slice = this.iz;
    }
    return s;
  }

  /** The `map` value of the page's link ('' until a map setting is changed or came in a link). */
  linkParam() { return this.touched ? encodeURIComponent(JSON.stringify(this.settings())) : ''; }

  changed() { this.touched = true; this.api.linkChanged?.(); }

  /**
   * Puts the settings of a link's `map` value (URI-encoded JSON of `settings()`) into the form;
   * nothing is computed (the Compute button runs them). Values that do not fit are refused and
   * named in the status line.
   */
  restoreLink(param) {
    let s;
    const top = (text, bad) => { const t = this.$('r-link'); t.textContent = text; t.hidden = false; t.classList.toggle('bad', bad); };
    try { s = JSON.parse(decodeURIComponent(param)); } catch { s = null; }
    if (!s || typeof s !== 'object' || Array.isArray(s)) {
      const msg = 'The link\'s map settings could not be read; the form shows the defaults.';
      top(msg, true); this.setState('idle', msg); return;
    }
    this.note('');
    const refused = this.applySettings(s);
    const msg = `settings from the link${refused.length ? ` (refused: ${refused.join(', ')})` : ''}; press ${this.$('r-run').textContent} to compute`;
    top(refused.length ? `The link's map settings were partly refused: ${refused.join(', ')} (the form keeps its value there).` : `The form holds the link's map settings; ${this.$('r-run').textContent} computes them.`, refused.length > 0);
    this.setState('idle', msg);
    this.check();
  }

  /**
   * Puts settings in the shape of `settings()` (from a link, or from an opened file through
   * `MapJob.formSettings`) into the form, each value checked as it goes in; returns the values
   * refused (by name). Nothing is computed.
   */
  applySettings(s) {
    const $ = this.$; const refused = [];
    const str = (x) => typeof x === 'string' && x.length <= 40;
    const put = (id, value, what) => {
      const e = $(id);
      if (!str(value)) { refused.push(what); return; }
      if (e.tagName === 'SELECT' && ![...e.options].some((o) => o.value === value)) { refused.push(`${what}=${value}`); return; }
      if (e.tagName === 'INPUT' && !Number.isFinite(Number(value))) { refused.push(`${what}=${value}`); return; }
      e.value = value;
    };
    if (s.mode !== undefined) put('r-mode', s.mode, 'mode');
    if (s.scenario !== undefined) put('r-scenario', s.scenario, 'scenario');
    if (Array.isArray(s.laws)) for (const l of ['prc', 'dfc']) $(`r-law-${l}`).checked = s.laws.includes(l);
    const rows = (list, n, ids, what) => {
      if (!Array.isArray(list)) return;
      if (list.length > n) refused.push(`${what}s beyond ${n}`);
      for (let i = 0; i < n; i++) {
        const row = list[i];
        if (!row) { if (i) $(`${ids[0]}${i}`).value = ''; continue; }
        if (!Array.isArray(row) || row.length !== ids.length) { refused.push(`${what} ${i + 1}`); continue; }
        ids.forEach((id, k) => put(`${id}${i}`, row[k], `${what} ${i + 1}`));
      }
    };
    rows(s.axes, N_AXES, ['r-f', 'r-from', 'r-to', 'r-n'], 'axis');
    rows(s.dists, N_DISTS, ['r-df', 'r-dk', 'r-da', 'r-db'], 'factor');
    if (s.n !== undefined) put('r-mc-n', s.n, 'n');
    if (s.seed !== undefined) put('r-mc-seed', s.seed, 'seed');
    for (let i = 0; i < N_DISTS; i++) $(`r-dk${i}`).dispatchEvent(new Event('change'));
    this.refreshMetrics();
    if (str(s.metric)) { if ([...$('r-metric').options].some((o) => o.value === s.metric)) $('r-metric').value = s.metric; else refused.push(`metric=${s.metric}`); }
    this.wantSlice = Number.isInteger(s.slice) ? s.slice : 0;
    this.enableRows(); this.showMode();
    this.touched = true;
    return refused;
  }

  /** The line under the form saying what an opened file did to it ('' hides it). */
  note(text) { const n = this.$('r-note'); n.textContent = text; n.hidden = !text; }

  /**
   * After opening a map file: its study in the form (`MapJob.formSettings`, through the link's
   * checks, `applySettings`), so Compute recomputes it and the link carries it; the note says
   * what Compute does (the whole study for a shard) or why it cannot recompute the file.
   */
  fillForm(job, info) {
    let f;
    try { f = JSON.parse(job.formSettings()); } catch (err) { this.note(`the form was not changed: ${err.message || err}`); return; }
    const why = [...f.why];
    const s = { mode: f.mode, laws: f.laws, metric: this.$('r-metric').value };
    if (f.scenario) s.scenario = f.scenario;
    else if (this.isLab(job.experiment())) s.scenario = 'lab';
    else why.unshift(f.experiment_why);
    if (f.mode === 'grid') s.axes = f.axes.map((a) => [a.factor, String(a.from), String(a.to), String(a.n)]);
    else { s.n = String(f.samples); s.seed = String(f.seed); s.dists = f.dists.map((d) => [d.factor, d.kind, String(d.a), String(d.b)]); }
    const refused = this.applySettings(s);
    this.refreshMetrics(this.cols); // the shown map's columns (the file's experiment)
    if (refused.length) why.push(`the form refused ${refused.join(', ')}`);
    this.changed();
    this.root.dataset.recompute = why.length ? 'no' : 'yes';
    const cells = `${this.total} ${this.mc ? 'runs' : 'cells'}`;
    this.note(why.length ? `The form cannot recompute this file: ${why.join('; ')}. It opened for viewing; ${this.$('r-run').textContent} computes the form's settings${s.scenario ? '' : ' on the experiment chosen above'}, not the file's.`
      : info.shard ? `The form holds the whole study of this shard (${cells}, not only shard ${info.shard.index + 1} of ${info.shard.count}): ${this.$('r-run').textContent} computes all of it.`
        : `The form holds this file's study (${f.scenario ? f.scenario : 'the current lab settings'}, ${cells}): ${this.$('r-run').textContent} recomputes it.`);
  }

  /** Whether `experimentJson` (canonical, from a MapJob) is the lab's current experiment. */
  isLab(experimentJson) {
    try {
      const j = new this.api.MapJob(this.api.labExperiment(), JSON.stringify({ axes: [{ factor: 'm2', from: 1, to: 1, n: 1 }], laws: ['prc'] }));
      const same = j.experiment() === experimentJson; j.free();
      return same;
    } catch { return false; }
  }

  // ---- computing -----------------------------------------------------------------------------

  start() {
    if (this.state === 'running') return;
    this.note(''); delete this.root.dataset.recompute;
    if (this.check().length) { this.setState('error', 'fix the fields marked above first'); this.$('r-run').disabled = true; return; }
    let job;
    try {
      const { experiment, spec } = this.spec();
      job = new this.api.MapJob(experiment, spec);
      this.inputs = { experiment, spec };
    } catch (err) { this.setState('error', `error: ${userWords(err.message || err)}`); return; }
    const workers = Number(this.$('r-workers').value);
    if (!Number.isInteger(workers) || workers < 1 || workers > MAX_WORKERS) { job.free(); this.setState('error', `error: workers must be 1..${MAX_WORKERS}`); return; }
    this.setJob(job, JSON.parse(this.inputs.experiment).name || 'map');
    this.opened = null;
    this.t0 = performance.now(); this.seconds = 0;
    this.chunk = Math.min(16, Math.max(1, Math.ceil(this.total / (workers * 16))));
    this.next = 0; this.busy = 0;
    this.workers = [];
    this.setState('running');
    const n = Math.min(workers, this.total);
    for (let k = 0; k < n; k++) {
      const w = new Worker(new URL('./robust-worker.js', import.meta.url), { type: 'module' });
      w.onmessage = (ev) => this.onMessage(w, ev.data);
      w.onerror = (ev) => this.fail(`a worker failed: ${ev.message || 'could not start'}`);
      w.postMessage({ type: 'job', ...this.inputs });
      this.workers.push(w);
    }
    this.nWorkers = n;
    this.progress();
  }

  /** Makes `job` the shown map: its study, columns, empty cells, the layout. */
  setJob(job, name) {
    this.job?.free();
    this.job = job; this.name = name;
    this.grid = JSON.parse(job.spec());
    this.mc = this.grid.kind === 'monte_carlo';
    this.cols = job.columns();
    this.total = job.cellCount();
    this.values = new Float64Array(this.total * this.cols.length).fill(NaN);
    this.lines = new Array(this.total).fill(null);
    this.done = 0; this.focus = 0;
    this.iz = 0;
    if (this.grid.axes?.length === 3 && Number.isInteger(this.wantSlice) && this.wantSlice < this.grid.axes[2].values.length) this.iz = this.wantSlice;
    this.wantSlice = 0;
    this.refreshMetrics(this.cols);
    const cell = this.$('r-cell'); delete cell.dataset.index;
    cell.textContent = this.mc ? 'Hover a point of the CDF for that run\'s values; click it (or focus the plot, move with the arrow keys, Enter) to run it in the lab with its PRC and DFC twins.'
      : 'Hover a cell for its values; click it (or focus the map, move with the arrow keys, Enter) to run it in the lab with its PRC and DFC twins.';
    this.layout();
  }

  hand(w) {
    if (this.state !== 'running') return;
    if (this.next >= this.total) return;
    const from = this.next, to = Math.min(this.total, from + this.chunk);
    this.next = to; this.busy++;
    w.postMessage({ type: 'cells', from, to });
  }

  onMessage(w, m) {
    if (this.state !== 'running' || !this.workers.includes(w)) return;
    if (m.type === 'ready') { this.hand(w); return; }
    if (m.type === 'error') { this.fail(`error: ${userWords(m.message)}`); return; }
    if (m.type !== 'cells') return;
    this.busy--;
    const nc = this.cols.length;
    this.values.set(m.values, m.from * nc);
    const ls = m.lines.split('\n');
    for (let i = m.from; i < m.to; i++) this.lines[i] = ls[i - m.from];
    this.done += m.to - m.from;
    this.hand(w);
    if (this.done === this.total) {
      this.seconds = (performance.now() - this.t0) / 1000;
      this.stopWorkers();
      this.setState('done');
    }
    this.progress();
    this.scheduleDraw();
  }

  fail(msg) { this.stopWorkers(); this.setState('error', msg); this.progress(); }

  cancel() {
    if (this.state !== 'running') return;
    this.seconds = (performance.now() - this.t0) / 1000;
    this.stopWorkers();
    this.setState('cancelled');
    this.progress();
    this.draw();
  }

  stopWorkers() { for (const w of this.workers) w.terminate(); this.workers = []; }

  setState(s, msg) {
    this.state = s; this.root.dataset.state = s;
    const $ = this.$;
    $('r-run').disabled = s === 'running' || !!this.invalid; $('r-cancel').disabled = s !== 'running'; $('r-open').disabled = s === 'running';
    const any = this.lines?.some((l) => l !== null);
    $('r-json').disabled = s === 'running' || !any; $('r-csv').disabled = s === 'running' || !any;
    if (msg) $('r-status').textContent = msg;
  }

  progress() {
    const $ = this.$;
    if (this.state === 'error' || this.state === 'opened') return;
    $('r-progress').max = String(this.total); $('r-progress').value = String(this.done);
    this.root.dataset.done = String(this.done);
    const secs = this.state === 'running' ? (performance.now() - this.t0) / 1000 : this.seconds;
    this.root.dataset.seconds = String(secs);
    const rate = this.done / Math.max(secs, 1e-9);
    const what = { running: 'computing', done: 'done', cancelled: 'cancelled (partial map)' }[this.state] || this.state;
    $('r-status').textContent = `${what}: ${this.done} of ${this.total} ${this.mc ? 'runs' : 'cells'}, ${secs.toFixed(1)} s on ${this.nWorkers} worker(s)${this.done ? `, ${rate.toFixed(1)} cells/s` : ''}`;
  }

  // ---- open a map file -----------------------------------------------------------------------

  /** Opens a sea-map/1 file's text: checked (a bad or cut file is an error message), drawn. */
  openText(text, name = 'map file') {
    if (this.state === 'running') return;
    let job;
    try { job = this.api.MapJob.openFile(text); } catch (err) { this.setState('error', `error: ${name}: ${err.message || err}`); return; }
    this.setJob(job, JSON.parse(job.experiment()).name || 'map');
    const c = job.opened();
    const nc = this.cols.length; const ls = c.lines ? c.lines.split('\n') : [];
    c.indices.forEach((idx, k) => { this.values.set(c.values.subarray(k * nc, (k + 1) * nc), idx * nc); this.lines[idx] = ls[k]; });
    c.free();
    this.done = ls.length;
    const info = JSON.parse(job.openedInfo());
    this.opened = { name, ...info };
    const whole = info.shard === null;
    const what = !whole ? `shard ${info.shard.index + 1} of ${info.shard.count} (cells ${info.shard.from}..${info.shard.to}), ${info.complete ? 'complete' : 'INTERRUPTED: partial'}`
      : info.complete ? 'complete' : 'INTERRUPTED map: partial';
    this.root.dataset.complete = String(info.complete && whole);
    this.root.dataset.done = String(this.done);
    this.$('r-progress').max = String(this.total); this.$('r-progress').value = String(this.done);
    this.fillForm(job, info);
    this.setState('opened', `opened ${name}: ${this.done} of ${this.total} ${this.mc ? 'runs' : 'cells'} (${what})${this.done === this.total ? '' : this.mc ? '; the runs not in the file are left out of the plots and the table' : '; grey cells are not in the file'}`);
    this.draw();
  }

  // ---- drawing -------------------------------------------------------------------------------

  /** Cell `i`'s value of column `name`. */
  value(i, name) { return this.values[i * this.cols.length + this.cols.indexOf(name)]; }

  /** The cell index of law `li`, first-axis index `ix`, second `iy`, in the shown slice. */
  idx(li, ix, iy) { return li * this.pts + (ix * this.ny + iy) * this.nz + this.iz; }

  layout() {
    const s = this.svg;
    s.replaceChildren();
    this.rects = null; this.points = null;
    const bar = this.$('r-slicebar');
    bar.hidden = true;
    if (this.mc) { this.layoutMc(); return; }
    const g = this.grid; const nx = g.axes[0].values.length; const ny = g.axes[1] ? g.axes[1].values.length : 1;
    const nz = g.axes[2] ? g.axes[2].values.length : 1;
    const cw = Math.max(360 / nx, 4), ch = Math.max(300 / ny, 4);
    const pw = cw * nx, ph = ch * ny; const left = 70, top = 40, gap = 60;
    const width = left + g.laws.length * (pw + gap) + 110, height = top + ph + 70;
    Object.assign(this, { nx, ny, nz, pts: nx * ny * nz, cw, ch, pw, ph, left, top, gap });
    if (g.axes[2]) {
      const az = g.axes[2]; const sel = this.$('r-slice');
      this.$('r-slice-label').firstChild.textContent = `Slice: ${az.factor} × `;
      if (sel.options.length !== nz || sel.dataset.factor !== az.factor) {
        sel.replaceChildren(...az.values.map((v, k) => el('option', { value: String(k), text: tick(v) })));
        sel.dataset.factor = az.factor;
      }
      sel.value = String(this.iz);
      bar.hidden = false;
    }
    s.setAttribute('viewBox', `0 0 ${width} ${height}`);
    const defs = svg('defs'); const pat = svg('pattern', { id: 'r-hatch', width: 6, height: 6, patternUnits: 'userSpaceOnUse', patternTransform: 'rotate(45)' });
    pat.append(svg('rect', { width: 6, height: 6, fill: '#ccc' }), svg('line', { x1: 0, y1: 0, x2: 0, y2: 6, stroke: '#888', 'stroke-width': 2 }));
    defs.append(pat); s.append(defs);
    const text = (x, y, t, attrs = {}) => { const e = svg('text', { x, y, ...attrs }); e.textContent = t; s.append(e); return e; };
    this.rects = new Map();
    this.paths = [];
    const ax = g.axes[0], ay = g.axes[1], az = g.axes[2];
    g.laws.forEach((law, li) => {
      const x0 = left + li * (pw + gap);
      text(x0 + pw / 2, top - 8, law.toUpperCase() + (az ? ` (${az.factor} × ${tick(az.values[this.iz])})` : ''), { 'text-anchor': 'middle', class: 'r-law' });
      for (let ix = 0; ix < nx; ix++) for (let iy = 0; iy < ny; iy++) {
        const i = this.idx(li, ix, iy);
        const r = svg('rect', { x: (x0 + ix * cw).toFixed(1), y: (top + (ny - 1 - iy) * ch).toFixed(1), width: cw.toFixed(1), height: ch.toFixed(1), fill: '#eef0f3', 'data-index': i, class: 'r-cellrect' });
        this.rects.set(i, r); s.append(r);
      }
      const p = svg('path', { d: '', stroke: '#000', 'stroke-width': 3, fill: 'none', 'pointer-events': 'none' });
      const q = svg('path', { d: '', stroke: '#d62728', 'stroke-width': 2, 'stroke-dasharray': '5 3', fill: 'none', 'pointer-events': 'none' });
      this.paths.push([p, q]); s.append(p, q);
      s.append(svg('rect', { x: x0, y: top, width: pw, height: ph, fill: 'none', stroke: '#000', 'pointer-events': 'none' }));
      // Even ticks at round values (an even axis: cell centres are linear in the value).
      const ticks = (vs) => {
        if (!even(vs)) return [...new Set([0, vs.length >> 1, vs.length - 1])].map((i) => ({ at: i, label: tick(vs[i]) }));
        const v0 = vs[0], v1 = vs[vs.length - 1];
        const [a, b] = v0 <= v1 ? [v0, v1] : [v1, v0];
        return niceTicks(a, b, Math.min(5, Math.max(2, vs.length))).map((t) => ({ at: vs.length > 1 ? (t.v - v0) / (v1 - v0) * (vs.length - 1) : 0, label: t.label }));
      };
      for (const t of ticks(ax.values)) text(x0 + (t.at + 0.5) * cw, top + ph + 14, t.label, { 'text-anchor': 'middle', class: 'r-tick r-xtick' });
      text(x0 + pw / 2, top + ph + 30, `${ax.factor} scale`, { 'text-anchor': 'middle', class: 'r-tick' });
      if (ay) {
        for (const t of ticks(ay.values)) text(x0 - 4, top + (ny - t.at - 0.5) * ch + 4, t.label, { 'text-anchor': 'end', class: 'r-tick r-ytick' });
        text(x0 - 40, top + ph / 2, `${ay.factor} scale`, { 'text-anchor': 'middle', transform: `rotate(-90 ${x0 - 40} ${top + ph / 2})`, class: 'r-tick' });
      }
    });
    const bx = width - 90;
    for (let k = 0; k < 50; k++) s.append(svg('rect', { x: bx, y: (top + k * ph / 50).toFixed(1), width: 14, height: (ph / 50 + 0.3).toFixed(2), fill: colour(1 - k / 49), 'pointer-events': 'none' }));
    // the colour bar names what it scales (the metric, its unit when known, the log scale)
    const metric = this.$('r-metric').value;
    const unit = /error|p2p/.test(metric) ? ' (rad, N m in force mode)' : /u_noise|effort|estimate/.test(metric) ? ' (N m)' : '';
    this.barTitle = text(width - 2, top - 8, `${metric}, log`, { class: 'r-tick', id: 'r-bar-title', 'text-anchor': 'end' });
    this.barTitle.append(svg('title')); this.barTitle.lastChild.textContent = `colour: ${metric}${unit}, log scale`;
    this.hiText = text(bx + 16, top + 8, '', { class: 'r-tick' });
    this.loText = text(bx + 16, top + ph, '', { class: 'r-tick' });
    text(bx - 10, top + ph + 30, 'hatched: diverged', { class: 'r-tick' });
    text(left, height - 8, `black: stability boundary of the runs; dashed red: of the linearised loop${az ? '; one colour scale for all slices' : ''}`, { class: 'r-tick' });
    this.focusRect = svg('rect', { fill: 'none', stroke: '#fca311', 'stroke-width': 2.5, 'pointer-events': 'none', visibility: 'hidden' });
    s.append(this.focusRect);
    s.setAttribute('aria-label', `Heat map of ${this.$('r-metric').value}: ${g.laws.map((l) => l.toUpperCase()).join(' and ')} over ${g.axes.slice(0, 2).map((a) => `${a.factor} ${tick(a.values[0])}…${tick(a.values[a.values.length - 1])}`).join(' by ')}${az ? `, slice ${az.factor} × ${tick(az.values[this.iz])}` : ''}`);
  }

  /** Monte Carlo: a histogram (left) and an ECDF (right) of the metric, the laws overlaid. */
  layoutMc() {
    const s = this.svg;
    const W = 760, H = 330, m = { l: 60, r: 20, t: 30, b: 60 }, pw = (W - m.l - m.r - 60) / 2, ph = H - m.t - m.b;
    Object.assign(this, { mcBox: { W, H, m, pw, ph } });
    s.setAttribute('viewBox', `0 0 ${W} ${H}`);
    this.mcLayer = svg('g'); s.append(this.mcLayer);
    s.setAttribute('aria-label', `Monte Carlo: histogram and empirical CDF of ${this.$('r-metric').value} over the stable runs, ${this.grid.laws.map((l) => l.toUpperCase()).join(' and ')}`);
    this.focusRect = null;
  }

  scheduleDraw() {
    if (this.drawPending) return;
    this.drawPending = true;
    requestAnimationFrame(() => { this.drawPending = false; this.draw(); });
  }

  draw() {
    if (!this.job) return;
    this.drawSummary();
    if (this.mc) { this.drawMc(); return; }
    if (!this.rects) return;
    this.svg.setAttribute('aria-label', this.svg.getAttribute('aria-label').replace(/^Heat map of [^:]+:/, `Heat map of ${this.$('r-metric').value}:`));
    const metric = this.$('r-metric').value;
    const lg = new Array(this.total).fill(null);
    let lo = Infinity, hi = -Infinity;
    for (let i = 0; i < this.total; i++) {
      if (this.lines[i] === null) continue;
      const v = this.value(i, metric);
      if (this.value(i, 'stable') === 1 && v > 0 && Number.isFinite(v)) { lg[i] = Math.log10(v); lo = Math.min(lo, lg[i]); hi = Math.max(hi, lg[i]); }
    }
    const span = hi > lo ? hi - lo : 1;
    for (const [i, r] of this.rects) {
      const fill = this.lines[i] === null ? '#eef0f3' : lg[i] === null ? 'url(#r-hatch)' : colour((lg[i] - lo) / span);
      r.setAttribute('fill', fill);
    }
    if (this.barTitle) this.barTitle.firstChild.textContent = `${this.$('r-metric').value}, log`;
    this.hiText.textContent = Number.isFinite(hi) ? (10 ** hi).toExponential(2) : '';
    this.loText.textContent = Number.isFinite(lo) ? (10 ** lo).toExponential(2) : '';
    const { nx, ny, cw, ch, pw, left, top, gap } = this;
    this.grid.laws.forEach((_, li) => {
      const x0 = left + li * (pw + gap);
      // Boundaries between stable and unstable computed neighbours: of the runs (black) and of the
      // linearised mismatched loop (dashed red), as `sea map --plot` draws them.
      ['stable', 'linear_stable'].forEach((col, k) => {
        const st = (ix, iy) => { const i = this.idx(li, ix, iy); const v = this.lines[i] === null ? NaN : this.value(i, col); return Number.isNaN(v) ? null : v; };
        let d = '';
        for (let ix = 0; ix < nx; ix++) for (let iy = 0; iy < ny; iy++) {
          const a = st(ix, iy); if (a === null) continue;
          const x = x0 + ix * cw, y = top + (ny - 1 - iy) * ch;
          if (ix + 1 < nx) { const b = st(ix + 1, iy); if (b !== null && b !== a) d += `M${(x + cw).toFixed(1)} ${y.toFixed(1)}v${ch.toFixed(1)}`; }
          if (iy + 1 < ny) { const b = st(ix, iy + 1); if (b !== null && b !== a) d += `M${x.toFixed(1)} ${y.toFixed(1)}h${cw.toFixed(1)}`; }
        }
        this.paths[li][k].setAttribute('d', d);
      });
    });
  }

  /** The stable runs' metric values per law (sorted) and the cells they come from. */
  mcRuns(metric) {
    const per = this.grid.laws.map(() => []);
    const n = this.grid.samples;
    for (let i = 0; i < this.total; i++) {
      if (this.lines[i] === null || this.value(i, 'stable') !== 1) continue;
      const v = this.value(i, metric);
      if (Number.isFinite(v)) per[Math.floor(i / n)].push([v, i]);
    }
    for (const p of per) p.sort((a, b) => a[0] - b[0]);
    return per;
  }

  drawMc() {
    const metric = this.$('r-metric').value;
    const { H, m, pw, ph } = this.mcBox;
    const g = this.mcLayer; g.replaceChildren();
    this.svg.setAttribute('aria-label', this.svg.getAttribute('aria-label').replace(/of [^ ]+ over/, `of ${metric} over`));
    const text = (x, y, t, attrs = {}) => { const e = svg('text', { x, y, ...attrs }); e.textContent = t; g.append(e); return e; };
    const per = this.mcRuns(metric);
    const all = per.flat().map((p) => p[0]);
    const log = all.length > 0 && all.every((v) => v > 0);
    const tf = (v) => (log ? Math.log10(v) : v);
    // (a loop, not Math.min(...all): a million runs would overflow the argument list)
    let lo = Infinity, hi = -Infinity;
    for (const v of all) { const t = tf(v); if (t < lo) lo = t; if (t > hi) hi = t; }
    if (!all.length) { lo = 0; hi = 1; }
    if (hi <= lo) { lo -= 0.5; hi += 0.5; }
    const X = (x0, v) => x0 + (tf(v) - lo) / (hi - lo) * pw;
    const panels = [m.l, m.l + pw + 60];
    const bins = Math.max(5, Math.min(40, Math.round(Math.sqrt(Math.max(all.length / Math.max(per.length, 1), 1)) * 2)));
    const counts = per.map((p) => { const c = new Array(bins).fill(0); for (const [v] of p) c[Math.min(bins - 1, Math.floor((tf(v) - lo) / (hi - lo) * bins))]++; return c; });
    const cmax = counts.flat().reduce((a, c) => Math.max(a, c), 1);
    panels.forEach((x0, k) => {
      g.append(svg('rect', { x: x0, y: m.t, width: pw, height: ph, fill: '#fff', stroke: '#000', 'pointer-events': 'none' }));
      text(x0 + pw / 2, m.t - 10, k ? 'empirical CDF (stable runs)' : 'histogram (stable runs)', { 'text-anchor': 'middle', class: 'r-law' });
      for (const t of niceTicks(lo, hi, 5, log)) text(x0 + (t.v - lo) / (hi - lo) * pw, m.t + ph + 14, t.label, { 'text-anchor': 'middle', class: 'r-tick r-xtick' });
      text(x0 + pw / 2, m.t + ph + 30, `${metric}${log ? ' (log scale)' : ''}`, { 'text-anchor': 'middle', class: 'r-tick' });
      // Counts: whole 1-2-5 steps up to the tallest bin; the CDF: 0, 0.5, 1 in one format.
      const yt = k ? niceTicks(0, 1, 3) : niceTicks(0, cmax, Math.min(5, cmax + 1)).filter((t) => Number.isInteger(Math.round(t.v * 1e9) / 1e9));
      for (const t of yt) text(x0 - 4, m.t + ph * (1 - t.v / (k ? 1 : cmax)) + 4, t.label, { 'text-anchor': 'end', class: 'r-tick r-ytick' });
    });
    text(14, m.t + ph / 2, 'runs', { transform: `rotate(-90 14 ${m.t + ph / 2})`, 'text-anchor': 'middle', class: 'r-tick' });
    this.points = new Map();
    const draws = per.reduce((a, p) => a + p.length, 0) <= this.maxPoints;
    // The ECDF panel's hit area, under the points: the pointer picks the nearest run
    // (nearestRun), whatever the number of runs, with no element per run.
    const x1 = panels[1];
    g.append(svg('rect', { id: 'r-hit', x: x1, y: m.t, width: pw, height: ph, fill: 'none', 'pointer-events': 'all', 'data-lo': lo, 'data-hi': hi, 'data-log': String(log) }));
    // Each law's runs on screen (viewBox units), in value order: x rising, the CDF level rising;
    // and grouped by the half-unit cell they fall in (gx, gy: its first run; g0: first ranks).
    this.mcXY = per.map((p) => {
      const n = p.length; const xs = new Float64Array(n), ys = new Float64Array(n);
      const gx = [], gy = [], g0 = []; let qx = NaN, qy = NaN;
      p.forEach(([v], k) => {
        xs[k] = X(x1, v); ys[k] = m.t + ph - (k + 1) / n * ph;
        const a = Math.floor(xs[k] * 2), b = Math.floor(ys[k] * 2);
        if (a !== qx || b !== qy) { gx.push(xs[k]); gy.push(ys[k]); g0.push(k); qx = a; qy = b; }
      });
      g0.push(n);
      return { xs, ys, gx, gy, g0 };
    });
    this.mcRank = new Int32Array(this.total).fill(-1);
    per.forEach((p) => p.forEach(([, i], k) => { this.mcRank[i] = k; }));
    this.grid.laws.forEach((law, li) => {
      const col = LAW_COLOUR[law];
      // Histogram: outlined steps, lightly filled, so both laws stay readable overlaid.
      let d = `M${panels[0]} ${m.t + ph}`;
      counts[li].forEach((c, b) => { const y = m.t + ph - c / cmax * ph; d += `V${y.toFixed(1)}H${(panels[0] + (b + 1) / bins * pw).toFixed(1)}`; });
      d += `V${m.t + ph}`;
      g.append(svg('path', { d, stroke: col, 'stroke-width': 2, fill: col, 'fill-opacity': 0.15, 'pointer-events': 'none' }));
      const p = per[li]; const n = p.length;
      if (!n) return;
      let e = `M${panels[1]} ${m.t + ph}`;
      p.forEach(([v], k) => { const x = X(panels[1], v).toFixed(1); e += `H${x}V${(m.t + ph - (k + 1) / n * ph).toFixed(1)}`; });
      e += `H${panels[1] + pw}`;
      g.append(svg('path', { d: e, stroke: col, 'stroke-width': 2, fill: 'none', 'pointer-events': 'none' }));
      if (draws) {
        p.forEach(([v, i], k) => {
          const c = svg('circle', { cx: X(panels[1], v).toFixed(1), cy: (m.t + ph - (k + 1) / n * ph).toFixed(1), r: 3.5, fill: col, 'data-index': i, class: 'r-cellrect' });
          this.points.set(i, c); g.append(c);
        });
      }
    });
    const leg = this.grid.laws.map((l, li) => `${l.toUpperCase()} (${LAW_COLOUR[l] === '#0072b2' ? 'blue' : 'orange'}): ${per[li].length} stable`).join('; ');
    text(m.l, H - 10, `${leg}. Hover the CDF for the nearest run${draws ? '' : ` (over ${this.maxPoints} runs: no points drawn)`}; click to run it.`, { class: 'r-tick' });
    this.focusRect = svg('circle', { r: 6, fill: 'none', stroke: '#fca311', 'stroke-width': 2.5, 'pointer-events': 'none', visibility: 'hidden' });
    // The marked run's tooltip: law, draw, metric and factor scales (all in the values line too).
    this.tip = svg('text', { id: 'r-tip', class: 'r-tick r-tip', 'pointer-events': 'none', visibility: 'hidden' });
    g.append(this.focusRect, this.tip);
    this.mcPer = per;
  }

  /**
   * The stable run nearest (on screen) to the pointer at client (cx, cy) on the ECDF, -1 if none.
   * Per law the runs lie on a staircase (x non-decreasing, y falling with the rank), kept as
   * `mcXY` with the runs grouped into the half-unit screen cells they fall in (consecutive ranks;
   * a law has at most a few thousand cells whatever N). The nearest cell by `stairNearest`, then
   * the nearest run in it and its two neighbour cells: never farther than the nearest run by
   * more than a cell's diagonal (0.71 screen units).
   */
  nearestRun(cx, cy) {
    const ctm = this.svg.getScreenCTM(); if (!ctm || !this.mcXY) return -1;
    const p = new DOMPoint(cx, cy).matrixTransform(ctm.inverse());
    let best = -1, bd = Infinity;
    this.mcXY.forEach(({ xs, ys, gx, gy, g0 }, li) => {
      const c = stairNearest(gx, gy, p.x, p.y); if (c < 0) return;
      const to = Math.min(g0.length - 1, c + 2);
      for (let k = g0[Math.max(0, c - 1)]; k < g0[to]; k++) {
        const d = (xs[k] - p.x) ** 2 + (ys[k] - p.y) ** 2;
        if (d < bd) { bd = d; best = this.mcPer[li][k][1]; }
      }
    });
    return best;
  }

  /** Puts the ECDF marker on run `i` (a stable run) and makes it the focus. */
  mark(i) {
    const k = this.mcRank?.[i] ?? -1; if (k < 0 || !this.focusRect) return;
    const { xs, ys } = this.mcXY[Math.floor(i / this.grid.samples)];
    this.focus = i;
    this.focusRect.setAttribute('cx', xs[k].toFixed(1)); this.focusRect.setAttribute('cy', ys[k].toFixed(1));
    this.focusRect.setAttribute('visibility', 'visible');
    if (!this.tip) return;
    const { law, at } = this.describe(i);
    const { m, pw, ph } = this.mcBox; const x1 = m.l + pw + 60;
    const left = xs[k] > x1 + pw / 2; // the tip on the side with room
    this.tip.textContent = `${law.toUpperCase()} ${at}: ${this.$('r-metric').value} ${fmt(this.value(i, this.$('r-metric').value))}`;
    this.tip.setAttribute('x', (xs[k] + (left ? -10 : 10)).toFixed(1));
    this.tip.setAttribute('y', Math.min(m.t + ph - 6, Math.max(m.t + 12, ys[k] - 10)).toFixed(1));
    this.tip.setAttribute('text-anchor', left ? 'end' : 'start');
    this.tip.setAttribute('visibility', 'visible');
  }

  /** The summary table `sea map` prints (per law: runs, stable, percentiles), for the cells done. */
  drawSummary() {
    // While cells arrive, at most every 0.5 s (it reads every cell done); always at the end.
    const now = performance.now();
    if (this.state === 'running' && now - (this.summaryAt || 0) < 500) return;
    this.summaryAt = now;
    const box = this.$('r-summary');
    const metric = this.$('r-metric').value;
    let sum;
    try { sum = JSON.parse(this.job.summary(this.lines.filter((l) => l !== null).join('\n'), metric)); } catch (err) { box.textContent = `summary: ${err.message || err}`; return; }
    const heads = ['law', 'runs', 'stable', 'diverged', 'lin. stable', ...sum.levels.map((q) => (this.mc ? `p${q}` : q === 0 ? 'min' : q === 100 ? 'max' : q === 50 ? 'median' : `p${q}`))];
    const t = el('table', { class: 'r-table', id: 'r-summary-table' },
      el('caption', { text: `${metric} over the stable runs${this.mc ? ' (percentiles, as sea map prints them)' : ' (spread over the grid, as sea map prints it)'}; lin. stable: the linearised mismatched sampled loop has spectral radius < 1` }),
      el('thead', {}, el('tr', {}, ...heads.map((h) => el('th', { scope: 'col', text: h })))));
    const body = el('tbody');
    for (const r of sum.rows) {
      body.append(el('tr', { 'data-law': r.law }, el('th', { scope: 'row', text: r.law.toUpperCase() }),
        ...[r.runs, r.stable, r.runs - r.stable, r.linear_stable].map((v) => el('td', { text: String(v) })),
        ...r.printed.map((v) => el('td', { text: v }))));
    }
    t.append(body);
    box.replaceChildren(t);
    box.dataset.text = sum.text;
  }

  describe(i) {
    const g = this.grid;
    if (this.mc) {
      const n = g.samples; const law = g.laws[Math.floor(i / n)];
      const line = this.lines[i]; const scales = line ? JSON.parse(line).scales : [];
      return { law, at: `draw ${i % n}${scales.length ? `: ${g.factors.map(([f], k) => `${f} × ${fmt(scales[k])}`).join(', ')}` : ''}` };
    }
    const law = g.laws[Math.floor(i / this.pts)]; let rest = i % this.pts;
    const at = new Array(g.axes.length);
    for (let k = g.axes.length - 1; k >= 0; k--) { const n = g.axes[k].values.length; at[k] = rest % n; rest = Math.floor(rest / n); }
    return { law, at: g.axes.map((a, k) => `${a.factor} × ${tick(a.values[at[k]])}`).join(', ') };
  }

  show(i) {
    if (!this.job || i < 0 || i >= this.total) return;
    const { law, at } = this.describe(i);
    const metric = this.$('r-metric').value;
    const p = this.root.querySelector('#r-cell');
    if (this.lines[i] === null) { p.textContent = `${law.toUpperCase()} ${at}: not computed yet`; return; }
    const stable = this.value(i, 'stable') === 1;
    p.textContent = `${law.toUpperCase()} ${at}: ${metric} = ${fmt(this.value(i, metric))}, max |e| = ${fmt(this.value(i, 'max_abs_error'))}, `
      + `steady-state e = ${fmt(this.value(i, 'steady_state_error'))}, ${stable ? 'stable' : 'DIVERGED'} (${this.value(i, 'samples')} samples); `
      + `linearised loop: spectral radius ${fmt(this.value(i, 'spectral_radius'))} (${this.value(i, 'linear_stable') === 1 ? 'stable' : this.value(i, 'linear_stable') === 0 ? 'unstable' : 'unknown'}). Click to run it in the lab.`;
    p.dataset.index = String(i);
  }

  run(i) {
    if (!this.job || i < 0 || i >= this.total) return;
    const { law, at } = this.describe(i);
    let json;
    try { json = this.job.cellExperiment(i); } catch (err) { this.$('r-status').textContent = `error: ${err.message || err}`; return; }
    this.api.runCell(json, `robustness ${this.mc ? 'Monte Carlo run' : 'map cell'} ${law.toUpperCase()} ${at}`);
  }

  key(ev) {
    if (!this.job) return;
    if (ev.key === 'Enter' || ev.key === ' ') { ev.preventDefault(); this.run(this.focus); return; }
    if (this.mc) {
      // Along the CDF points: left/right within a law, up/down to the other law.
      const per = this.mcPer || []; if (!per.some((p) => p.length)) return;
      let k = this.mcRank?.[this.focus] ?? -1;
      let li = k < 0 ? per.findIndex((p) => p.length) : Math.floor(this.focus / this.grid.samples);
      if (ev.key === 'ArrowRight') k = Math.min(per[li].length - 1, k + 1);
      else if (ev.key === 'ArrowLeft') k = Math.max(0, k - 1);
      else if (ev.key === 'ArrowUp' || ev.key === 'ArrowDown') {
        // The other law's run at the same CDF level.
        const other = per.findIndex((p, j) => j !== li && p.length);
        if (other >= 0) { k = Math.min(per[other].length - 1, Math.round((k + 1) / per[li].length * per[other].length) - 1); k = Math.max(0, k); li = other; }
      } else return;
      ev.preventDefault();
      this.mark(per[li][k][1]);
      this.show(this.focus);
      return;
    }
    if (!this.rects) return;
    const { nx, ny, pts } = this;
    const laws = this.grid.laws.length;
    let li = Math.floor(this.focus / pts); const cell = Math.floor((this.focus % pts) / this.nz);
    let ix = Math.floor(cell / ny), iy = cell % ny;
    if (ev.key === 'ArrowRight') { if (ix + 1 < nx) ix++; else if (li + 1 < laws) { ix = 0; li++; } }
    else if (ev.key === 'ArrowLeft') { if (ix > 0) ix--; else if (li > 0) { ix = nx - 1; li--; } }
    else if (ev.key === 'ArrowUp') iy = Math.min(ny - 1, iy + 1);
    else if (ev.key === 'ArrowDown') iy = Math.max(0, iy - 1);
    else return;
    ev.preventDefault();
    this.focus = this.idx(li, ix, iy);
    const r = this.rects.get(this.focus);
    for (const k of ['x', 'y', 'width', 'height']) this.focusRect.setAttribute(k, r.getAttribute(k));
    this.focusRect.setAttribute('visibility', 'visible');
    this.show(this.focus);
  }

  /** The map file text (sea-map/1, `sea map --out`); partial (`"complete": false`) if cancelled;
   * an opened file's own text. */
  fileText() {
    const lines = this.lines.filter((l) => l !== null);
    return this.job.fileText(lines.join('\n'), lines.length === this.total);
  }

  csvText() { return this.job.csvText(this.lines.filter((l) => l !== null).join('\n')); }

  download(kind) {
    if (!this.job) return;
    const name = this.name || 'map';
    const [text, type, ext] = kind === 'json' ? [this.fileText(), 'application/json', 'json'] : [this.csvText(), 'text/csv', 'csv'];
    const url = URL.createObjectURL(new Blob([text], { type }));
    const a = el('a', { href: url, download: `${name}-${this.mc ? 'mc' : 'map'}.${ext}` });
    document.body.append(a); a.click(); a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
  }
}
