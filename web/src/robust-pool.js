// The worker pool: one wasm instance per web worker, cells handed out in chunks, results in index order.
// Methods of RobustView (robust.js), mixed into its prototype; `this` is the view.

import { MAX_WORKERS, userWords } from './robust-util.js';

export const poolMethods = {
  start() {
    if (this.state === 'running') return;
    this.note('');
    delete this.root.dataset.recompute;
    if (this.check().length) {
      this.setState('error', 'fix the fields marked above first');
      this.$('r-run').disabled = true;
      return;
    }
    let job;
    try {
      const { experiment, spec } = this.spec();
      job = new this.api.MapJob(experiment, spec);
      this.inputs = { experiment, spec };
    } catch (err) {
      this.setState('error', `error: ${userWords(err.message || err)}`);
      return;
    }
    const workers = Number(this.$('r-workers').value);
    if (!Number.isInteger(workers) || workers < 1 || workers > MAX_WORKERS) {
      job.free();
      this.setState('error', `error: workers must be 1..${MAX_WORKERS}`);
      return;
    }
    this.setJob(job, JSON.parse(this.inputs.experiment).name || 'map');
    this.opened = null;
    this.t0 = performance.now();
    this.seconds = 0;
    this.chunk = Math.min(16, Math.max(1, Math.ceil(this.total / (workers * 16))));
    this.next = 0;
    this.busy = 0;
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
  },

  /** Makes `job` the shown map: its study, columns, empty cells, the layout. */
  setJob(job, name) {
    this.job?.free();
    this.job = job;
    this.name = name;
    this.grid = JSON.parse(job.spec());
    this.mc = this.grid.kind === 'monte_carlo';
    this.cols = job.columns();
    this.verdicts = this.api.MapJob.verdicts();
    this.stableCode = this.verdicts.indexOf('stable');
    this.total = job.cellCount();
    this.values = new Float64Array(this.total * this.cols.length).fill(NaN);
    this.lines = new Array(this.total).fill(null);
    this.done = 0;
    this.focus = 0;
    this.iz = 0;
    if (
      this.grid.axes?.length === 3 &&
      Number.isInteger(this.wantSlice) &&
      this.wantSlice < this.grid.axes[2].values.length
    )
      this.iz = this.wantSlice;
    this.wantSlice = 0;
    this.refreshMetrics(this.cols);
    const cell = this.$('r-cell');
    delete cell.dataset.index;
    cell.textContent = this.mc
      ? "Hover a point of the CDF for that run's values; click it (or focus the plot, move with the arrow keys, " +
        'Enter) to run it in the lab with its PRC and DFC twins.'
      : 'Hover a cell for its values; click it (or focus the map, move with the arrow keys, Enter) to run it in ' +
        'the lab with its PRC and DFC twins.';
    this.$('r-figure').hidden = false;
    this.layout();
  },

  hand(w) {
    if (this.state !== 'running') return;
    if (this.next >= this.total) return;
    const from = this.next,
      to = Math.min(this.total, from + this.chunk);
    this.next = to;
    this.busy++;
    w.postMessage({ type: 'cells', from, to });
  },

  onMessage(w, m) {
    if (this.state !== 'running' || !this.workers.includes(w)) return;
    if (m.type === 'ready') {
      this.hand(w);
      return;
    }
    if (m.type === 'error') {
      this.fail(`error: ${userWords(m.message)}`);
      return;
    }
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
  },

  fail(msg) {
    this.stopWorkers();
    this.setState('error', msg);
    this.progress();
  },

  cancel() {
    if (this.state !== 'running') return;
    this.seconds = (performance.now() - this.t0) / 1000;
    this.stopWorkers();
    this.setState('cancelled');
    this.progress();
    this.draw();
  },

  stopWorkers() {
    for (const w of this.workers) w.terminate();
    this.workers = [];
  },

  setState(s, msg) {
    this.state = s;
    this.root.dataset.state = s;
    const $ = this.$;
    $('r-run').disabled = s === 'running' || !!this.invalid;
    $('r-cancel').disabled = s !== 'running';
    $('r-open').disabled = s === 'running';
    const any = this.lines?.some((l) => l !== null);
    $('r-json').disabled = s === 'running' || !any;
    $('r-csv').disabled = s === 'running' || !any;
    if (msg) $('r-status').textContent = msg;
  },

  progress() {
    const $ = this.$;
    if (this.state === 'error' || this.state === 'opened') return;
    $('r-progress').max = String(this.total);
    $('r-progress').value = String(this.done);
    this.root.dataset.done = String(this.done);
    const secs = this.state === 'running' ? (performance.now() - this.t0) / 1000 : this.seconds;
    this.root.dataset.seconds = String(secs);
    const rate = this.done / Math.max(secs, 1e-9);
    const what = { running: 'computing', done: 'done', cancelled: 'cancelled (partial map)' }[this.state] || this.state;
    $('r-status').textContent =
      `${what}: ${this.done} of ${this.total} ${this.mc ? 'runs' : 'cells'}, ${secs.toFixed(1)} s ` +
      `on ${this.nWorkers} worker(s)${this.done ? `, ${rate.toFixed(1)} cells/s` : ''}`;
  },
};
