// Robustness view: a map of a tracking metric over truth-plant mismatch (up to two factors), PRC and
// DFC side by side, computed in navigator.hardwareConcurrency web workers (robust-worker.js, one
// wasm instance each; cells handed out in chunks) with sea-core's map::grid_cell, so the numbers
// are `sea map`'s. The heat map fills in as cells arrive (log colour scale with a legend, diverged
// cells hatched, the stability boundary drawn as `sea map --plot` draws it); hovering shows a
// cell, clicking runs it live in the lab with its PRC and DFC twins; the map exports as the
// sea-map/1 JSON of `sea map --out` (same bytes) and the CSV of `sea map --csv`.

const FACTORS = [
  ['m2', 'link inertia m2'], ['m1', 'motor inertia m1'], ['k', 'spring stiffness k'], ['friction', 'friction levels'],
  ['load', 'disturbance load'], ['encoder', 'encoder resolution'], ['dob', 'DOb bandwidth g'],
];
const MAX_WORKERS = 32;
// The ramp of `sea map --plot` (crates/cli/src/map.rs `colour`): dark blue -> yellow.
const STOPS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
const SVG = 'http://www.w3.org/2000/svg';

export function colour(t) {
  const x = Math.min(Math.max(t, 0), 1) * (STOPS.length - 1);
  const i = Math.min(Math.floor(x), STOPS.length - 2); const f = x - i;
  const c = STOPS[i].map((a, k) => Math.round(a + (STOPS[i + 1][k] - a) * f));
  return `#${c.map((v) => v.toString(16).padStart(2, '0')).join('')}`;
}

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

export class RobustView {
  /**
   * @param root the section to fill
   * @param api {MapJob, scenarios(): string, scenario(name): string, labExperiment(): string,
   *   runCell(experimentJson, what)}
   */
  constructor(root, api) {
    this.root = root; this.api = api;
    this.job = null; this.workers = []; this.state = 'idle';
    this.build();
  }

  build() {
    const r = this.root;
    r.append(el('h2', {}, 'Robustness map ', el('span', { class: 'r-sub', text: 'tracking over model mismatch, PRC and DFC, in web workers (the numbers of sea map)' })));
    const form = el('div', { class: 'r-form', role: 'group', 'aria-label': 'Map settings' });
    const sel = (id, label, opts, value) => {
      const s = el('select', { id });
      for (const [v, t] of opts) s.append(el('option', { value: v, text: t }));
      if (value !== undefined) s.value = value;
      return el('label', { for: id }, `${label} `, s);
    };
    const num = (id, label, value, attrs = {}) => el('label', { for: id }, `${label} `, el('input', { id, value: String(value), inputmode: 'decimal', size: '5', autocomplete: 'off', ...attrs }));
    const names = JSON.parse(this.api.scenarios()).map((s) => [s.name, s.name]);
    form.append(sel('r-scenario', 'Experiment', [...names, ['lab', 'current lab settings']], 'fig4'));
    const axis = (i, f, from, to, n) => el('div', { class: 'r-axis' },
      sel(`r-f${i}`, `Axis ${i + 1}`, i ? [['', 'none'], ...FACTORS] : FACTORS, f),
      num(`r-from${i}`, 'from ×', from), num(`r-to${i}`, 'to ×', to), num(`r-n${i}`, 'points', n, { inputmode: 'numeric', size: '3' }));
    form.append(axis(0, 'm2', 0.5, 2, 16), axis(1, 'k', 0.6, 1.4, 16));
    const law = (v, t) => el('label', {}, el('input', { type: 'checkbox', id: `r-law-${v}`, checked: '' }), ` ${t}`);
    form.append(el('span', { class: 'r-laws', role: 'group', 'aria-label': 'Laws' }, law('prc', 'PRC'), law('dfc', 'DFC')));
    form.append(sel('r-metric', 'Metric', [['rms_error', 'rms_error']], 'rms_error'));
    const cores = Math.min(Math.max(navigator.hardwareConcurrency || 1, 1), MAX_WORKERS);
    form.append(num('r-workers', 'Workers', cores, { inputmode: 'numeric', size: '3' }));
    r.append(form);
    const bar = el('div', { class: 'r-bar', role: 'toolbar', 'aria-label': 'Map commands' },
      el('button', { type: 'button', id: 'r-run', class: 'primary', text: 'Compute map' }),
      el('button', { type: 'button', id: 'r-cancel', text: 'Cancel', disabled: '' }),
      el('progress', { id: 'r-progress', max: '1', value: '0', 'aria-label': 'Map progress' }),
      el('span', { id: 'r-status', class: 'msg', role: 'status', text: 'not computed yet' }),
      el('button', { type: 'button', id: 'r-json', text: 'Map JSON', disabled: '', title: 'The sea map --out file (sea-map/1)' }),
      el('button', { type: 'button', id: 'r-csv', text: 'Map CSV', disabled: '', title: 'The sea map --csv file' }));
    r.append(bar);
    this.svg = svg('svg', { id: 'r-map', viewBox: '0 0 600 300', role: 'img', tabindex: '0', 'aria-label': 'Heat map: no map computed yet', 'aria-describedby': 'r-cell' });
    r.append(el('figure', { class: 'r-fig' }, this.svg));
    r.append(el('p', { id: 'r-cell', class: 'r-cell', 'aria-live': 'polite', text: 'Hover a cell for its values; click it (or focus the map, move with the arrow keys, Enter) to run it in the lab with its PRC and DFC twins.' }));
    r.dataset.state = 'idle';
    const $ = (id) => r.querySelector(`#${id}`);
    this.$ = $;
    $('r-run').addEventListener('click', () => this.start());
    $('r-cancel').addEventListener('click', () => this.cancel());
    $('r-json').addEventListener('click', () => this.download('json'));
    $('r-csv').addEventListener('click', () => this.download('csv'));
    $('r-metric').addEventListener('change', () => this.draw());
    $('r-f1').addEventListener('change', () => { for (const k of ['from1', 'to1', 'n1']) $(`r-${k}`).disabled = !$('r-f1').value; });
    this.svg.addEventListener('mousemove', (ev) => { const i = ev.target?.dataset?.index; if (i !== undefined) this.show(Number(i)); });
    this.svg.addEventListener('click', (ev) => { const i = ev.target?.dataset?.index; if (i !== undefined) this.run(Number(i)); });
    this.svg.addEventListener('keydown', (ev) => this.key(ev));
  }

  /** The experiment JSON and grid spec JSON the form describes (throws with a message). */
  spec() {
    const $ = this.$;
    const axes = [];
    for (const i of [0, 1]) {
      const factor = $(`r-f${i}`).value;
      if (!factor) continue;
      const from = Number($(`r-from${i}`).value), to = Number($(`r-to${i}`).value), n = Number($(`r-n${i}`).value);
      if (![from, to].every(Number.isFinite) || !Number.isInteger(n)) throw new Error(`axis ${i + 1}: from and to must be numbers, points a whole number`);
      axes.push({ factor, from, to, n });
    }
    const laws = ['prc', 'dfc'].filter((l) => $(`r-law-${l}`).checked);
    const name = $('r-scenario').value;
    const experiment = name === 'lab' ? this.api.labExperiment() : this.api.scenario(name);
    return { experiment, spec: JSON.stringify({ axes, laws }) };
  }

  start() {
    if (this.state === 'running') return;
    let job;
    try {
      const { experiment, spec } = this.spec();
      job = new this.api.MapJob(experiment, spec);
      this.inputs = { experiment, spec };
    } catch (err) { this.setState('error', `error: ${err.message || err}`); return; }
    const workers = Number(this.$('r-workers').value);
    if (!Number.isInteger(workers) || workers < 1 || workers > MAX_WORKERS) { job.free(); this.setState('error', `error: workers must be 1..${MAX_WORKERS}`); return; }
    this.job?.free();
    this.job = job;
    this.grid = JSON.parse(job.spec());
    this.cols = job.columns();
    this.total = job.cellCount();
    this.values = new Float64Array(this.total * this.cols.length).fill(NaN);
    this.lines = new Array(this.total).fill(null);
    this.done = 0; this.cursor = 0; this.focus = 0;
    const metric = this.$('r-metric');
    const keep = metric.value;
    metric.replaceChildren(...this.cols.filter((c) => !['stable', 'samples', 'linear_stable'].includes(c)).map((c) => el('option', { value: c, text: c })));
    metric.value = this.cols.includes(keep) ? keep : 'rms_error';
    this.layout();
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
    if (m.type === 'error') { this.fail(`error: ${m.message}`); return; }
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
    $('r-run').disabled = s === 'running'; $('r-cancel').disabled = s !== 'running';
    const any = this.lines?.some((l) => l !== null);
    $('r-json').disabled = s === 'running' || !any; $('r-csv').disabled = s === 'running' || !any;
    if (msg) $('r-status').textContent = msg;
  }

  progress() {
    const $ = this.$;
    if (this.state === 'error') return;
    $('r-progress').max = String(this.total); $('r-progress').value = String(this.done);
    this.root.dataset.done = String(this.done);
    const secs = this.state === 'running' ? (performance.now() - this.t0) / 1000 : this.seconds;
    this.root.dataset.seconds = String(secs);
    const rate = this.done / Math.max(secs, 1e-9);
    const what = { running: 'computing', done: 'done', cancelled: 'cancelled (partial map)' }[this.state] || this.state;
    $('r-status').textContent = `${what}: ${this.done} of ${this.total} cells, ${secs.toFixed(1)} s on ${this.nWorkers} worker(s)${this.done ? `, ${rate.toFixed(1)} cells/s` : ''}`;
  }

  /** Cell `i`'s value of column `name`. */
  value(i, name) { return this.values[i * this.cols.length + this.cols.indexOf(name)]; }

  layout() {
    const g = this.grid; const nx = g.axes[0].values.length; const ny = g.axes[1] ? g.axes[1].values.length : 1;
    const cw = Math.max(360 / nx, 4), ch = Math.max(300 / ny, 4);
    const pw = cw * nx, ph = ch * ny; const left = 70, top = 40, gap = 60;
    const width = left + g.laws.length * (pw + gap) + 110, height = top + ph + 70;
    Object.assign(this, { nx, ny, cw, ch, pw, ph, left, top, gap });
    const s = this.svg;
    s.replaceChildren();
    s.setAttribute('viewBox', `0 0 ${width} ${height}`);
    const defs = svg('defs'); const pat = svg('pattern', { id: 'r-hatch', width: 6, height: 6, patternUnits: 'userSpaceOnUse', patternTransform: 'rotate(45)' });
    pat.append(svg('rect', { width: 6, height: 6, fill: '#ccc' }), svg('line', { x1: 0, y1: 0, x2: 0, y2: 6, stroke: '#888', 'stroke-width': 2 }));
    defs.append(pat); s.append(defs);
    const text = (x, y, t, attrs = {}) => { const e = svg('text', { x, y, ...attrs }); e.textContent = t; s.append(e); return e; };
    this.rects = new Array(this.total);
    this.paths = [];
    const ax = g.axes[0], ay = g.axes[1];
    g.laws.forEach((law, li) => {
      const x0 = left + li * (pw + gap);
      text(x0 + pw / 2, top - 8, law.toUpperCase(), { 'text-anchor': 'middle', class: 'r-law' });
      const pts = nx * ny;
      for (let ix = 0; ix < nx; ix++) for (let iy = 0; iy < ny; iy++) {
        const i = li * pts + ix * ny + iy;
        const r = svg('rect', { x: (x0 + ix * cw).toFixed(1), y: (top + (ny - 1 - iy) * ch).toFixed(1), width: cw.toFixed(1), height: ch.toFixed(1), fill: '#eef0f3', 'data-index': i, class: 'r-cellrect' });
        this.rects[i] = r; s.append(r);
      }
      const p = svg('path', { d: '', stroke: '#000', 'stroke-width': 3, fill: 'none', 'pointer-events': 'none' });
      const q = svg('path', { d: '', stroke: '#d62728', 'stroke-width': 2, 'stroke-dasharray': '5 3', fill: 'none', 'pointer-events': 'none' });
      this.paths.push([p, q]); s.append(p, q);
      s.append(svg('rect', { x: x0, y: top, width: pw, height: ph, fill: 'none', stroke: '#000', 'pointer-events': 'none' }));
      for (const ix of new Set([0, nx >> 1, nx - 1])) text(x0 + (ix + 0.5) * cw, top + ph + 14, tick(ax.values[ix]), { 'text-anchor': 'middle', class: 'r-tick' });
      text(x0 + pw / 2, top + ph + 30, `${ax.factor} scale`, { 'text-anchor': 'middle', class: 'r-tick' });
      if (ay) {
        for (const iy of new Set([0, ny >> 1, ny - 1])) text(x0 - 4, top + (ny - iy - 0.5) * ch + 4, tick(ay.values[iy]), { 'text-anchor': 'end', class: 'r-tick' });
        text(x0 - 40, top + ph / 2, `${ay.factor} scale`, { 'text-anchor': 'middle', transform: `rotate(-90 ${x0 - 40} ${top + ph / 2})`, class: 'r-tick' });
      }
    });
    const bx = width - 90;
    for (let k = 0; k < 50; k++) s.append(svg('rect', { x: bx, y: (top + k * ph / 50).toFixed(1), width: 14, height: (ph / 50 + 0.3).toFixed(2), fill: colour(1 - k / 49), 'pointer-events': 'none' }));
    this.hiText = text(bx + 16, top + 8, '', { class: 'r-tick' });
    this.loText = text(bx + 16, top + ph, '', { class: 'r-tick' });
    text(bx - 10, top + ph + 30, 'hatched: diverged', { class: 'r-tick' });
    text(left, height - 8, 'black: stability boundary of the runs; dashed red: of the linearised loop', { class: 'r-tick' });
    this.focusRect = svg('rect', { fill: 'none', stroke: '#fca311', 'stroke-width': 2.5, 'pointer-events': 'none', visibility: 'hidden' });
    s.append(this.focusRect);
    s.setAttribute('aria-label', `Heat map of ${this.$('r-metric').value}: ${g.laws.map((l) => l.toUpperCase()).join(' and ')} over ${g.axes.map((a) => `${a.factor} ${tick(a.values[0])}…${tick(a.values[a.values.length - 1])}`).join(' by ')}`);
  }

  scheduleDraw() {
    if (this.drawPending) return;
    this.drawPending = true;
    requestAnimationFrame(() => { this.drawPending = false; this.draw(); });
  }

  /** Colours every computed cell on one log scale and redraws the stability boundaries. */
  draw() {
    if (!this.rects) return;
    const metric = this.$('r-metric').value;
    const lg = new Array(this.total).fill(null);
    let lo = Infinity, hi = -Infinity;
    for (let i = 0; i < this.total; i++) {
      if (this.lines[i] === null) continue;
      const v = this.value(i, metric);
      if (this.value(i, 'stable') === 1 && v > 0 && Number.isFinite(v)) { lg[i] = Math.log10(v); lo = Math.min(lo, lg[i]); hi = Math.max(hi, lg[i]); }
    }
    const span = hi > lo ? hi - lo : 1;
    for (let i = 0; i < this.total; i++) {
      const fill = this.lines[i] === null ? '#eef0f3' : lg[i] === null ? 'url(#r-hatch)' : colour((lg[i] - lo) / span);
      this.rects[i].setAttribute('fill', fill);
    }
    this.hiText.textContent = Number.isFinite(hi) ? (10 ** hi).toExponential(2) : '';
    this.loText.textContent = Number.isFinite(lo) ? (10 ** lo).toExponential(2) : '';
    const { nx, ny, cw, ch, pw, left, top, gap } = this;
    const pts = nx * ny;
    this.grid.laws.forEach((_, li) => {
      const x0 = left + li * (pw + gap);
      // Boundaries between stable and unstable computed neighbours: of the runs (black) and of the
      // linearised mismatched loop (dashed red), as `sea map --plot` draws them.
      ['stable', 'linear_stable'].forEach((col, k) => {
        const st = (ix, iy) => { const i = li * pts + ix * ny + iy; const v = this.lines[i] === null ? NaN : this.value(i, col); return Number.isNaN(v) ? null : v; };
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

  describe(i) {
    const g = this.grid; const pts = this.nx * this.ny;
    const law = g.laws[Math.floor(i / pts)]; const rest = i % pts;
    const ix = Math.floor(rest / this.ny), iy = rest % this.ny;
    const at = [`${g.axes[0].factor} × ${tick(g.axes[0].values[ix])}`];
    if (g.axes[1]) at.push(`${g.axes[1].factor} × ${tick(g.axes[1].values[iy])}`);
    return { law, at: at.join(', '), ix, iy };
  }

  show(i) {
    if (!this.rects || i < 0 || i >= this.total) return;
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
    this.api.runCell(json, `robustness map cell ${law.toUpperCase()} ${at}`);
  }

  key(ev) {
    if (!this.rects) return;
    const { nx, ny } = this; const pts = nx * ny;
    let i = this.focus;
    const li = Math.floor(i / pts); let ix = Math.floor((i % pts) / ny), iy = i % ny;
    const laws = this.grid.laws.length;
    if (ev.key === 'ArrowRight') { if (ix + 1 < nx) ix++; else if (li + 1 < laws) { ix = 0; i += pts; } }
    else if (ev.key === 'ArrowLeft') { if (ix > 0) ix--; else if (li > 0) { ix = nx - 1; i -= pts; } }
    else if (ev.key === 'ArrowUp') iy = Math.min(ny - 1, iy + 1);
    else if (ev.key === 'ArrowDown') iy = Math.max(0, iy - 1);
    else if (ev.key === 'Enter' || ev.key === ' ') { ev.preventDefault(); this.run(this.focus); return; }
    else return;
    ev.preventDefault();
    this.focus = Math.floor(i / pts) * pts + ix * ny + iy;
    const r = this.rects[this.focus];
    for (const k of ['x', 'y', 'width', 'height']) this.focusRect.setAttribute(k, r.getAttribute(k));
    this.focusRect.setAttribute('visibility', 'visible');
    this.show(this.focus);
  }

  /** The map file text (sea-map/1, `sea map --out`); partial (`"complete": false`) if cancelled. */
  fileText() {
    const lines = this.lines.filter((l) => l !== null);
    return this.job.fileText(lines.join('\n'), lines.length === this.total);
  }

  csvText() { return this.job.csvText(this.lines.filter((l) => l !== null).join('\n')); }

  download(kind) {
    if (!this.job) return;
    const name = JSON.parse(this.inputs.experiment).name || 'map';
    const [text, type, ext] = kind === 'json' ? [this.fileText(), 'application/json', 'json'] : [this.csvText(), 'text/csv', 'csv'];
    const url = URL.createObjectURL(new Blob([text], { type }));
    const a = el('a', { href: url, download: `${name}-map.${ext}` });
    document.body.append(a); a.click(); a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
  }
}
