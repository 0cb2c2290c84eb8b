// The study form: its fields, their checks as typed, the time estimate and the study spec the workers get.
// Methods of RobustView (robust.js), mixed into its prototype; `this` is the view.

import { FACTORS, KINDS, KIND_PARAMS, MAX_WORKERS, N_AXES, N_DISTS, tick, el, svg } from './robust-util.js';
import { keepLegible } from './legible.js';

export const formMethods = {
  build() {
    const r = this.root;
    r.append(
      el(
        'h2',
        {},
        'Robustness map ',
        el('span', {
          class: 'r-sub',
          text: 'tracking over model mismatch, PRC and DFC, in web workers (the numbers of sea map)',
        }),
      ),
    );
    // What a `map=` link brought (or refused): at the top of the view, where the eye lands.
    r.append(el('p', { id: 'r-link', class: 'r-link', role: 'status', hidden: '' }));
    const form = el('div', { class: 'r-form', role: 'group', 'aria-label': 'Map settings' });
    const sel = (id, label, opts, value) => {
      const s = el('select', { id });
      for (const [v, t] of opts) s.append(el('option', { value: v, text: t }));
      if (value !== undefined) s.value = value;
      return el('label', { for: id }, `${label} `, s);
    };
    const num = (id, label, value, attrs = {}) =>
      el(
        'label',
        { for: id },
        `${label} `,
        el('input', { id, value: String(value), inputmode: 'decimal', size: '5', autocomplete: 'off', ...attrs }),
      );
    const names = JSON.parse(this.api.scenarios()).map((s) => [s.name, s.name]);
    form.append(
      sel(
        'r-mode',
        'Study',
        [
          ['grid', 'grid map'],
          ['mc', 'Monte Carlo'],
        ],
        'grid',
      ),
    );
    form.append(sel('r-scenario', 'Experiment', [...names, ['lab', 'current lab settings']], 'fig4'));
    const laws = (v, t) => el('label', {}, el('input', { type: 'checkbox', id: `r-law-${v}`, checked: '' }), ` ${t}`);
    form.append(
      el('span', { class: 'r-laws', role: 'group', 'aria-label': 'Laws' }, laws('prc', 'PRC'), laws('dfc', 'DFC')),
    );
    form.append(sel('r-metric', 'Metric', [['rms_error', 'rms_error']], 'rms_error'));
    const cores = Math.min(Math.max(navigator.hardwareConcurrency || 1, 1), MAX_WORKERS);
    form.append(num('r-workers', 'Workers', cores, { inputmode: 'numeric', size: '3' }));
    form.append(el('span', { id: 'r-err-form', class: 'r-err', 'aria-live': 'polite' }));
    r.append(form);
    // Grid: up to three axes (`sea map --axis F=FROM:TO:N`).
    const grid = el('div', { class: 'r-form r-grid', id: 'r-grid', role: 'group', 'aria-label': 'Grid axes' });
    const axis = (i, f, from, to, n) =>
      el(
        'div',
        { class: 'r-axis' },
        sel(`r-f${i}`, `Axis ${i + 1}`, i ? [['', 'none'], ...FACTORS] : FACTORS, f),
        num(`r-from${i}`, 'from ×', from),
        num(`r-to${i}`, 'to ×', to),
        num(`r-n${i}`, 'points', n, { inputmode: 'numeric', size: '3' }),
        el('span', { id: `r-err-g${i}`, class: 'r-err', 'aria-live': 'polite' }),
      );
    grid.append(axis(0, 'm2', 0.5, 2, 16), axis(1, 'k', 0.6, 1.4, 16), axis(2, '', 0.5, 1.5, 3));
    r.append(grid);
    // Monte Carlo (`sea map --monte-carlo N --seed S --dist F=KIND:A:B`).
    const mc = el('div', {
      class: 'r-form r-mc',
      id: 'r-mc',
      role: 'group',
      'aria-label': 'Monte Carlo settings',
      hidden: '',
    });
    mc.append(
      num('r-mc-n', 'Draws N', 100, { inputmode: 'numeric', size: '4' }),
      num('r-mc-seed', 'Seed', 1, { inputmode: 'numeric', size: '6' }),
      el('span', { id: 'r-err-mc', class: 'r-err', 'aria-live': 'polite' }),
    );
    const dist = (i, f, kind, a, b) =>
      el(
        'div',
        { class: 'r-axis' },
        sel(`r-df${i}`, `Factor ${i + 1}`, i ? [['', 'none'], ...FACTORS] : FACTORS, f),
        sel(`r-dk${i}`, 'distribution', KINDS, kind),
        num(`r-da${i}`, KIND_PARAMS[kind][0], a),
        num(`r-db${i}`, KIND_PARAMS[kind][1], b),
        el('span', { id: `r-err-d${i}`, class: 'r-err', 'aria-live': 'polite' }),
      );
    mc.append(dist(0, 'm2', 'uniform', 0.8, 1.2), dist(1, 'k', 'normal', 1, 0.1), dist(2, '', 'lognormal', 1, 0.2));
    r.append(mc);
    const bar = el(
      'div',
      { class: 'r-bar', role: 'toolbar', 'aria-label': 'Map commands' },
      el('button', { type: 'button', id: 'r-run', class: 'primary', text: 'Compute map' }),
      el('button', { type: 'button', id: 'r-cancel', text: 'Cancel', disabled: '' }),
      el('progress', { id: 'r-progress', max: '1', value: '0', 'aria-label': 'Map progress' }),
      el('span', { id: 'r-status', class: 'msg', role: 'status', text: 'not computed yet' }),
      el('button', {
        type: 'button',
        id: 'r-json',
        text: 'Map JSON',
        disabled: '',
        title: 'The sea map --out file (sea-map/1)',
      }),
      el('button', { type: 'button', id: 'r-csv', text: 'Map CSV', disabled: '', title: 'The sea map --csv file' }),
      el(
        'label',
        { for: 'r-open', class: 'r-open' },
        'Open map file ',
        el('input', { type: 'file', id: 'r-open', accept: '.json,application/json' }),
      ),
    );
    r.append(bar);
    r.append(el('p', { id: 'r-estimate', class: 'r-note', 'aria-live': 'polite' }));
    r.append(el('p', { id: 'r-note', class: 'r-note', 'aria-live': 'polite', hidden: '' }));
    r.append(
      el(
        'div',
        { class: 'r-form', id: 'r-slicebar', hidden: '' },
        el('label', { for: 'r-slice', id: 'r-slice-label' }, 'Slice ', el('select', { id: 'r-slice' })),
      ),
    );
    this.svg = svg('svg', {
      id: 'r-map',
      viewBox: '0 0 600 300',
      role: 'img',
      tabindex: '0',
      'aria-label': 'Heat map: no map computed yet',
      'aria-describedby': 'r-cell',
    });
    // No box is reserved before a map exists: the figure appears with its first layout (setJob).
    r.append(el('figure', { class: 'r-fig', id: 'r-figure', hidden: '' }, this.svg));
    keepLegible(this.svg); // labels at their CSS size on a phone (the map's viewBox is wider than the screen)
    const before =
      'No map yet. Compute draws a heat map here (one panel per law, each cell coloured by the metric, ' +
      'the boundary of the stable verdict in black) or, for Monte Carlo, a histogram and ECDF per law; ' +
      'Open map file draws a saved one.';
    r.append(el('p', { id: 'r-cell', class: 'r-cell', 'aria-live': 'polite', text: before }));
    r.append(
      el('div', {
        id: 'r-summary',
        class: 'r-summary',
        role: 'region',
        'aria-label': 'Summary per law',
        tabindex: '0',
      }),
    );
    r.dataset.state = 'idle';
    const $ = (id) => r.querySelector(`#${id}`);
    this.$ = $;
    $('r-run').addEventListener('click', () => this.start());
    $('r-cancel').addEventListener('click', () => this.cancel());
    $('r-json').addEventListener('click', () => this.download('json'));
    $('r-csv').addEventListener('click', () => this.download('csv'));
    $('r-metric').addEventListener('change', () => {
      this.draw();
      this.changed();
    });
    $('r-slice').addEventListener('change', () => {
      this.iz = Number($('r-slice').value);
      this.layout();
      this.draw();
      this.changed();
    });
    $('r-mode').addEventListener('change', () => {
      this.showMode();
      this.changed();
    });
    $('r-scenario').addEventListener('change', () => this.refreshMetrics());
    $('r-open').addEventListener('change', async (ev) => {
      const f = ev.target.files[0];
      if (f) this.openText(await f.text(), f.name);
      ev.target.value = '';
    });
    for (let i = 0; i < N_DISTS; i++) {
      $(`r-dk${i}`).addEventListener('change', () => {
        const [a, b] = KIND_PARAMS[$(`r-dk${i}`).value];
        $(`r-da${i}`).parentElement.firstChild.textContent = `${a} `;
        $(`r-db${i}`).parentElement.firstChild.textContent = `${b} `;
      });
    }
    // A study setting changed by hand: an opened file's note about the form no longer holds.
    form.addEventListener('change', (ev) => {
      if (ev.target.id !== 'r-metric') this.note('');
      this.changed();
    });
    grid.addEventListener('change', () => {
      this.note('');
      this.enableRows();
      this.changed();
    });
    mc.addEventListener('change', () => {
      this.note('');
      this.enableRows();
      this.changed();
    });
    // Each field is checked as it is typed: the reason sits next to it, Compute waits for a fix.
    for (const part of [form, grid, mc]) {
      part.addEventListener('input', () => this.check());
      part.addEventListener('change', () => this.check());
    }
    this.enableRows();
    // A cell or CDF point under the pointer; on the ECDF's hit area (any number of runs), the run
    // nearest the pointer.
    const target = (ev) => {
      const i = ev.target?.dataset?.index;
      if (i !== undefined) return Number(i);
      return ev.target?.id === 'r-hit' ? this.nearestRun(ev.clientX, ev.clientY) : -1;
    };
    this.svg.addEventListener('mousemove', (ev) => {
      const i = target(ev);
      if (i >= 0) {
        if (this.mc) this.mark(i);
        this.show(i);
      }
    });
    this.svg.addEventListener('click', (ev) => {
      const i = target(ev);
      if (i >= 0) {
        if (this.mc) this.mark(i);
        this.run(i);
      }
    });
    this.svg.addEventListener('keydown', (ev) => this.key(ev));
    // A sea-map file dropped anywhere on the page opens here (app.js's drop handler routes it).
    this.refreshMetrics();
    this.check();
  },

  /**
   * Checks every field of the shown study, in the user's words (`axis 2: from must be below
   * to`), next to its row; marks the fields `aria-invalid` and keeps Compute disabled until they
   * are fixed; then the time estimate. Returns the messages ([] if all is well).
   */
  check() {
    const $ = this.$;
    const mc = $('r-mode').value === 'mc';
    const rows = {};
    const bad = new Set();
    const say = (row, id, text) => {
      (rows[row] ||= []).push(text);
      bad.add(id);
    };
    const num = (id) => {
      const t = $(id).value.trim();
      return t === '' ? NaN : Number(t);
    };
    if (!['prc', 'dfc'].some((l) => $(`r-law-${l}`).checked)) say('r-err-form', 'r-law-prc', 'tick PRC, DFC or both');
    const nLaws = Math.max(1, ['prc', 'dfc'].filter((l) => $(`r-law-${l}`).checked).length);
    const seen = new Map();
    const factorOnce = (i, f, row, id, what) => {
      if (seen.has(f)) say(row, id, `${f} is already ${what} ${seen.get(f) + 1}`);
      else seen.set(f, i);
    };
    if (!mc) {
      let cells = nLaws;
      for (let i = 0; i < N_AXES; i++) {
        const f = $(`r-f${i}`).value;
        if (!f) continue;
        const row = `r-err-g${i}`;
        factorOnce(i, f, row, `r-f${i}`, 'axis');
        const from = num(`r-from${i}`),
          to = num(`r-to${i}`),
          n = num(`r-n${i}`);
        if (!(from > 0)) say(row, `r-from${i}`, 'from must be a scale above 0 (1 = the nominal plant)');
        if (!(to > 0)) say(row, `r-to${i}`, 'to must be a scale above 0');
        if (!Number.isInteger(n) || n < 1 || n > 1000)
          say(row, `r-n${i}`, 'points must be a whole number from 1 to 1000');
        else if (n > 1 && from > 0 && to > 0 && !(to > from))
          say(
            row,
            `r-to${i}`,
            to === from ? 'from and to are equal: use 1 point' : 'from must be below to (swap them)',
          );
        if (Number.isInteger(n) && n > 0) cells *= n;
      }
      if (cells > 1e6 && !bad.size) say('r-err-g0', 'r-n0', `${cells} cells: at most 1000000 (all laws together)`);
    } else {
      const n = num('r-mc-n'),
        seed = num('r-mc-seed');
      if (!Number.isInteger(n) || n < 1 || n * nLaws > 1e6)
        say('r-err-mc', 'r-mc-n', `draws N must be a whole number from 1 to ${1e6 / nLaws}`);
      if (!Number.isSafeInteger(seed) || seed < 0)
        say('r-err-mc', 'r-mc-seed', 'the seed must be a whole number, 0 or more');
      let any = false;
      for (let i = 0; i < N_DISTS; i++) {
        const f = $(`r-df${i}`).value;
        if (!f) continue;
        any = true;
        const row = `r-err-d${i}`;
        const kind = $(`r-dk${i}`).value;
        const [pa, pb] = KIND_PARAMS[kind];
        factorOnce(i, f, row, `r-df${i}`, 'factor');
        const a = num(`r-da${i}`),
          b = num(`r-db${i}`);
        if (!(a > 0)) say(row, `r-da${i}`, `${pa} must be a scale above 0`);
        if (!Number.isFinite(b)) say(row, `r-db${i}`, `${pb} must be a number`);
        else if (kind === 'uniform' && a > 0 && b < a) say(row, `r-db${i}`, 'hi must be at least lo (swap them)');
        else if (kind !== 'uniform' && b < 0) say(row, `r-db${i}`, `${pb} must be 0 or more`);
      }
      if (!any) say('r-err-d0', 'r-df0', 'choose at least one factor');
    }
    for (const e of this.root.querySelectorAll('.r-err')) {
      const list = e.parentElement.closest('[hidden]') ? [] : rows[e.id] || [];
      e.textContent = list.join('; ');
      e.hidden = !list.length;
    }
    for (const e of this.root.querySelectorAll('input, select'))
      if (bad.has(e.id)) e.setAttribute('aria-invalid', 'true');
      else e.removeAttribute('aria-invalid');
    const msgs = Object.values(rows).flat();
    this.invalid = msgs.length > 0;
    if (this.state !== 'running') $('r-run').disabled = this.invalid;
    this.root.dataset.valid = this.invalid ? 'no' : 'yes';
    this.estimate();
    return msgs;
  },

  /**
   * Before Compute: about how long it takes, from the runs, the simulated time per run and the
   * costs measured in this browser (per sample and per run, `cost`), divided among the workers.
   * An estimate, and said so.
   */
  estimate() {
    const $ = this.$;
    const e = $('r-estimate');
    if (this.invalid || this.state === 'running') {
      e.textContent = '';
      e.hidden = true;
      return;
    }
    let exp, runs;
    try {
      exp = JSON.parse(this.experimentText());
      const { spec } = this.spec();
      const s = JSON.parse(spec);
      runs = s.monte_carlo ? s.monte_carlo.samples * s.laws.length : s.axes.reduce((p, a) => p * a.n, s.laws.length);
    } catch {
      e.hidden = true;
      return;
    }
    const { us, cellMs } = this.cost(exp);
    if (!(us > 0)) {
      e.hidden = true;
      return;
    }
    const ts = Number(exp.ts_s ?? exp.controller?.ts_s ?? 5e-4) || 5e-4;
    const dur = Number(exp.duration_s) || 0;
    const workers = Math.max(1, Math.min(Number($('r-workers').value) || 1, navigator.hardwareConcurrency || 1, runs));
    const secs = (runs * ((dur / ts) * us * 1e-6 + cellMs * 1e-3)) / workers;
    const said = secs < 1 ? 'under a second' : secs < 90 ? `${Math.round(secs)} s` : `${(secs / 60).toFixed(1)} min`;
    e.textContent =
      `Estimate: about ${said} (${runs} runs × ${dur} s simulated, ${us.toFixed(2)} µs per sample and ` +
      `${cellMs.toFixed(1)} ms per run measured in this browser, on ${workers} worker${workers > 1 ? 's' : ''}).`;
    e.hidden = false;
    this.root.dataset.estimateS = String(secs);
    this.root.dataset.usPerSample = String(us);
    this.root.dataset.msPerRun = String(cellMs);
  },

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
        const job = new this.api.MapJob(
          JSON.stringify({ ...exp, duration_s: d }),
          JSON.stringify({ axes: [{ factor: 'm2', from: 1, to: 1, n: 1 }], laws: ['prc'] }),
        );
        try {
          job.compute(0, 1).free();
          let best = Infinity;
          for (let k = 0; k < 2; k++) {
            const t0 = performance.now();
            job.compute(0, 1).free();
            best = Math.min(best, performance.now() - t0);
          }
          return best;
        } finally {
          job.free();
        }
      };
      const d2 = Math.min(2, Number(exp.duration_s) || 2),
        d1 = Math.min(0.25, d2 / 4);
      const t1 = time(d1),
        t2 = time(d2);
      const n1 = Math.round(d1 / ts),
        n2 = Math.round(d2 / ts);
      const us = Math.max((t2 - t1) / (n2 - n1), t2 / n2 / 4) * 1000; // (a timer tick can make the slope ~0)
      out = { us, cellMs: Math.max(0, t1 - (n1 * us) / 1000) };
    } catch {
      /* no estimate */
    }
    this.rates.set(key, out);
    return out;
  },

  /** Rows of axes / distributions set to "none" disable their number fields. */
  enableRows() {
    const $ = this.$;
    for (let i = 1; i < N_AXES; i++)
      for (const k of ['from', 'to', 'n']) $(`r-${k}${i}`).disabled = !$(`r-f${i}`).value;
    for (let i = 1; i < N_DISTS; i++)
      for (const k of ['dk', 'da', 'db']) $(`r-${k}${i}`).disabled = !$(`r-df${i}`).value;
  },

  showMode() {
    const mc = this.$('r-mode').value === 'mc';
    this.$('r-grid').hidden = mc;
    this.$('r-mc').hidden = !mc;
    this.$('r-run').textContent = mc ? 'Run Monte Carlo' : 'Compute map';
  },

  /** The metric choices of the chosen experiment (scalar metrics and its windows' metrics). */
  refreshMetrics(cols) {
    const metric = this.$('r-metric');
    const keep = this.wantMetric || metric.value;
    if (!cols) {
      try {
        const j = new this.api.MapJob(
          this.experimentText(),
          JSON.stringify({ axes: [{ factor: 'm2', from: 1, to: 1, n: 1 }], laws: ['prc'] }),
        );
        cols = j.columns();
        j.free();
      } catch {
        return;
      }
    }
    metric.replaceChildren(
      ...cols
        .filter((c) => !['bounded', 'samples', 'linear_stable', 'verdict'].includes(c))
        .map((c) => el('option', { value: c, text: c })),
    );
    metric.value = cols.includes(keep) ? keep : 'rms_error';
    this.wantMetric = null;
  },

  experimentText() {
    const name = this.$('r-scenario').value;
    return name === 'lab' ? this.api.labExperiment() : this.api.scenario(name);
  },

  /** The experiment JSON and study spec JSON the form describes (throws with a message). */
  spec() {
    const $ = this.$;
    const laws = ['prc', 'dfc'].filter((l) => $(`r-law-${l}`).checked);
    const experiment = this.experimentText();
    if ($('r-mode').value === 'mc') {
      const samples = Number($('r-mc-n').value),
        seed = Number($('r-mc-seed').value);
      if (!Number.isSafeInteger(samples) || !Number.isSafeInteger(seed) || seed < 0)
        throw new Error('Monte Carlo: N and the seed must be whole numbers (seed >= 0)');
      const dists = [];
      for (let i = 0; i < N_DISTS; i++) {
        const factor = $(`r-df${i}`).value;
        if (!factor) continue;
        const a = Number($(`r-da${i}`).value),
          b = Number($(`r-db${i}`).value);
        if (![a, b].every(Number.isFinite))
          throw new Error(`factor ${i + 1}: the distribution's parameters must be numbers`);
        dists.push({ factor, kind: $(`r-dk${i}`).value, a, b });
      }
      return { experiment, spec: JSON.stringify({ monte_carlo: { samples, seed, dists }, laws }) };
    }
    const axes = [];
    for (let i = 0; i < N_AXES; i++) {
      const factor = $(`r-f${i}`).value;
      if (!factor) continue;
      const from = Number($(`r-from${i}`).value),
        to = Number($(`r-to${i}`).value),
        n = Number($(`r-n${i}`).value);
      if (![from, to].every(Number.isFinite) || !Number.isInteger(n))
        throw new Error(`axis ${i + 1}: from and to must be numbers, points a whole number`);
      axes.push({ factor, from, to, n });
    }
    return { experiment, spec: JSON.stringify({ axes, laws }) };
  },

  /** The line under the form saying what an opened file did to it ('' hides it). */
  note(text) {
    const n = this.$('r-note');
    n.textContent = text;
    n.hidden = !text;
  },
};
