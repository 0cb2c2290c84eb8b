// Replay of a recorded rig run (a server recording: `GET api/runs/{id}.json` and `.csv`) beside
// the wasm prediction of the same experiment, synchronised by time: play/pause, speed, seek. The
// prediction's controller (law, poles, g) can be changed; the new prediction replaces the old
// one, the recording never changes. Only files are read from the server (a class watching
// replays costs it what serving the files costs), so it works without a rig connected. Opened
// from the Rig tab's run list (its `sea-replay` event) or by a link `#replay=<run id>` (docs/browser.md "Replay").
import { fmtNum } from './config.js';
import {
  MAX_BUCKETS,
  MAX_BYTES,
  MAX_ROWS,
  ReplayError,
  envelope,
  envelopeX,
  errorFigures,
  indexAt,
  readRunCsv,
  trackedColumn,
} from './replay-data.js';
import { ReplayPlot } from './replay-plot.js';
import { SettingError, predict, settingsOf, withSettings } from './replay-predict.js';

const SPEEDS = [0.25, 0.5, 1, 2, 4, 8];
const REC = '#0072b2'; // Okabe-Ito blue: the recording
const PRED = '#d55e00'; // vermillion: the prediction
// The run a link asks for, read when this module loads (before the page rewrites its hash).
let linked = new URLSearchParams(location.hash.slice(1)).get('replay');
let view = null;

/** True if the page was opened with a `replay=` link (the Rig tab is then shown). */
export const wantsReplay = () => Boolean(linked);
/** The link's part for the open replay (`&replay=<id>`), '' without one. */
export function replayLink() {
  const id = view ? view.id : linked;
  return id ? `&replay=${encodeURIComponent(id)}` : '';
}
// The Rig tab's run list asks for a replay with a `sea-replay` event ({detail: {id}}).
document.addEventListener('sea-replay', (ev) => {
  if (view && ev.detail?.id) view.open(ev.detail.id);
});

function el(tag, attrs = {}, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs))
    if (k === 'text') e.textContent = v;
    else e.setAttribute(k, v);
  e.append(...kids);
  return e;
}

// A run id as the server makes them (run_files::valid_id); anything else is not asked for.
const validId = (id) => /^[A-Za-z0-9_-]{1,128}$/.test(id);

async function* chunksOf(stream) {
  const reader = stream.getReader();
  let done = false;
  try {
    for (;;) {
      const r = await reader.read();
      if (r.done) {
        done = true;
        return;
      }
      yield r.value;
    }
  } finally {
    if (!done) reader.cancel().catch(() => {});
  }
}

/** Mounts the replay panel in `root` (hidden until a replay opens); opens the linked run. */
export function mountReplay(root, deps) {
  view = new ReplayView(root, deps);
  window.seaReplay = view; // for tests and the console
  if (linked) view.open(linked);
  return view;
}

class ReplayView {
  /** deps: {Lab, FIELDS, NF, validate, stability, token() -> string|null, rig() -> the watched rig|null}. */
  constructor(root, deps) {
    this.root = root;
    this.deps = deps;
    this.id = null;
    this.seq = 0;
    this.predSeq = 0;
    this.t = 0;
    this.playing = false;
    this.rec = null;
    this.pred = null;
    this.build();
  }

  build() {
    const $ = (tag, attrs, ...kids) => el(tag, attrs, ...kids);
    this.title = $('h2', { id: 'rp-title', text: 'Replay' });
    this.closeBtn = $('button', { type: 'button', id: 'rp-close', text: 'Close replay' });
    this.playBtn = $('button', { type: 'button', id: 'rp-play', 'aria-pressed': 'false', text: 'Play' });
    this.speed = $('select', { id: 'rp-speed' });
    for (const s of SPEEDS) this.speed.append($('option', { value: String(s), text: `${s}x` }));
    this.speed.value = '1';
    this.seek = $('input', { type: 'range', id: 'rp-seek', min: '0', max: '1', step: '0.01', value: '0' });
    this.time = $('output', { id: 'rp-time', for: 'rp-seek', 'data-t': '0', text: 't = 0 s' });
    this.msg = $('span', { id: 'rp-msg', class: 'msg', role: 'status' });
    this.law = $('select', { id: 'rp-law', 'aria-describedby': 'rp-err-law' });
    for (const l of ['prc', 'dfc']) this.law.append($('option', { value: l, text: l.toUpperCase() }));
    this.poles = $('input', { id: 'rp-poles', size: '22', 'aria-describedby': 'rp-err-poles', autocomplete: 'off' });
    this.g = $('input', { id: 'rp-g', size: '6', inputmode: 'decimal', 'aria-describedby': 'rp-err-g' });
    this.resetBtn = $('button', { type: 'button', id: 'rp-reset', text: "Back to the run's settings" });
    const err = (k) => $('span', { class: 'err', id: `rp-err-${k}`, role: 'status' });
    this.errs = { law: err('law'), poles: err('poles'), g: err('g'), form: err('form') };
    this.predMsg = $('p', { id: 'rp-pred', class: 'msg', 'data-state': 'none' });
    this.now = $('p', { id: 'rp-now', class: 'msg' });
    this.table = $('table', { id: 'rp-errors', class: 'replay-errors' });
    this.plotsBox = $('div', { class: 'replay-plots' });
    this.root.append(
      $('div', { class: 'replay-head' }, this.title, this.closeBtn),
      $('p', { class: 'msg' }, 'The recorded run (solid) and the wasm prediction of the same experiment (dashed).'),
      $(
        'div',
        { class: 'replay-bar', role: 'toolbar', 'aria-label': 'Replay controls' },
        this.playBtn,
        $('label', {}, 'Speed ', this.speed),
        $('label', { class: 'replay-seek' }, 'Time ', this.seek),
        this.time,
        this.msg,
      ),
      $(
        'fieldset',
        { class: 'replay-form' },
        $('legend', { text: "The prediction's controller (the recording stays as it was)" }),
        $('label', {}, 'Law ', this.law, this.errs.law),
        $('label', {}, 'Poles (rad/s) ', this.poles, this.errs.poles),
        $('label', {}, 'DOb g (rad/s) ', this.g, this.errs.g),
        this.resetBtn,
        this.errs.form,
      ),
      this.predMsg,
      this.now,
      this.plotsBox,
      $('div', { class: 'replay-errors-wrap', role: 'region', 'aria-label': 'Errors', tabindex: '0' }, this.table),
    );
    this.closeBtn.addEventListener('click', () => this.close());
    this.playBtn.addEventListener('click', () => (this.playing ? this.pause() : this.play()));
    // the slider's last step may fall short of the run's end (its value is a multiple of the step)
    this.seek.addEventListener('input', () => {
      const v = Number(this.seek.value);
      this.seekTo(v > this.span - Number(this.seek.step) / 2 ? this.span : v);
    });
    for (const f of [this.law, this.poles, this.g]) f.addEventListener('change', () => this.settingsChanged());
    this.resetBtn.addEventListener('click', () => {
      if (!this.rec) return;
      this.fillForm(settingsOf(this.exp));
      this.settingsChanged();
    });
    window.addEventListener('hashchange', () => {
      const id = new URLSearchParams(location.hash.slice(1)).get('replay');
      if (id && id !== this.id) this.open(id);
    });
  }

  setUrl() {
    const p = new URLSearchParams(location.hash.slice(1));
    if (this.id) p.set('replay', this.id);
    else p.delete('replay');
    history.replaceState(null, '', `#${p.toString()}`);
  }

  say(text, kind = '') {
    this.msg.textContent = text;
    this.msg.className = kind ? 'err' : 'msg';
    this.root.dataset.state = kind ? 'error' : this.rec ? 'ready' : 'loading';
    if (kind) this.root.dataset.error = kind;
    else delete this.root.dataset.error;
  }

  async getOk(url, what) {
    const t = this.deps.token();
    const r = await fetch(url, { cache: 'no-store', headers: t ? { Authorization: `Bearer ${t}` } : {} });
    if (r.status === 404) throw new ReplayError('not_found', `${what} is not on this server (HTTP 404)`);
    if (r.status === 401)
      throw new ReplayError('http', 'the server wants the viewer token (enter it in the Rig tab and connect)');
    if (!r.ok) throw new ReplayError('http', `${what}: HTTP ${r.status}`);
    return r;
  }

  /** Loads run `id` (its JSON, then its CSV streamed) and predicts it with the run's settings. */
  async open(id) {
    id = String(id).replace(/\.(csv|json)$/, '');
    const seq = ++this.seq;
    this.pause();
    this.id = id;
    linked = null;
    this.rec = null;
    this.pred = null;
    this.predSeq++;
    this.root.hidden = false;
    this.setUrl();
    this.title.textContent = `Replay of run ${id}`;
    this.clearPlots();
    this.table.replaceChildren();
    this.now.textContent = '';
    this.predMsg.textContent = '';
    this.predMsg.dataset.state = 'none';
    this.say(`reading run ${id}…`);
    this.root.scrollIntoView({ block: 'start' });
    try {
      if (!validId(id)) throw new ReplayError('not_found', `"${id.slice(0, 40)}" is not a run id`);
      const base = `api/runs/${encodeURIComponent(id)}`;
      // A pool server's run ids are unique per rig: ask for the watched rig's (`rig=`).
      const rig = this.deps.rig?.() || null;
      const q = rig ? `?rig=${encodeURIComponent(rig)}` : '';
      const meta = await (await this.getOk(`${base}.json${q}`, `run ${id}`)).json();
      if (seq !== this.seq) return;
      if (!meta?.experiment_json?.controller || !(meta.ts_s > 0))
        throw new ReplayError('bad_csv', `run ${id}'s JSON has no experiment or sample time`);
      if (meta.samples > MAX_ROWS)
        throw new ReplayError(
          'too_big',
          `the run is too big to replay here: ${meta.samples} samples, at most ${MAX_ROWS}`,
        );
      const r = await this.getOk(`${base}.csv${q}`, `run ${id}'s CSV`);
      const len = Number(r.headers.get('content-length'));
      if (len > MAX_BYTES) {
        r.body?.cancel().catch(() => {});
        throw new ReplayError('too_big', `the run is too big to replay here: ${(len / 1048576).toFixed(0)} MiB`);
      }
      const rec = await readRunCsv(chunksOf(r.body), { expectRows: meta.samples });
      if (seq !== this.seq) return;
      this.meta = meta;
      this.exp = meta.experiment_json;
      this.ts = meta.ts_s;
      this.mode = this.exp.controller.mode === 'force' ? 'force' : 'position';
      this.rec = rec;
      this.span = Math.max(rec.cols.t[rec.rows - 1], this.ts);
      this.buckets = Math.min(MAX_BUCKETS, rec.rows);
      this.seek.max = String(this.span);
      this.seek.step = String(Math.max(this.ts, this.span / 200));
      this.say(
        `${rec.rows} samples, ${fmtNum(this.span)} s at Ts = ${fmtNum(this.ts * 1e3)} ms ` +
          `(${meta.experiment}, ${meta.end_reason || 'not ended'})`,
      );
      this.fillForm(settingsOf(this.exp));
      this.makePlots();
      this.seekTo(0);
      await this.settingsChanged();
    } catch (err) {
      if (seq !== this.seq) return;
      this.say(`could not replay: ${err.message || err}`, err.kind || 'http');
    }
  }

  close() {
    this.seq++;
    this.predSeq++;
    this.pause();
    this.id = null;
    this.rec = null;
    this.pred = null;
    this.clearPlots();
    this.root.hidden = true;
    this.setUrl();
  }

  fillForm(s) {
    this.law.value = s.law;
    this.poles.value = s.poles;
    this.g.value = s.g;
  }

  /** Checks the form and, if it passes, predicts again; an error is shown beside its field. */
  async settingsChanged() {
    if (!this.rec) return;
    for (const e of Object.values(this.errs)) e.textContent = '';
    const settings = { law: this.law.value, poles: this.poles.value, g: this.g.value };
    let e;
    try {
      e = withSettings(this.exp, settings, this.deps);
    } catch (err) {
      const box = this.errs[err instanceof SettingError ? err.field : 'form'] || this.errs.form;
      box.textContent = err.message;
      this.predMsg.dataset.state = 'refused';
      return;
    }
    const seq = ++this.predSeq;
    this.predMsg.dataset.state = 'computing';
    this.predMsg.textContent = 'predicting…';
    const samples = Math.round(this.rec.cols.t[this.rec.rows - 1] / this.ts) + 1;
    let pred;
    try {
      pred = await predict(this.deps.Lab, e, samples, { ...this.deps, cancelled: () => seq !== this.predSeq });
    } catch (err) {
      if (seq !== this.predSeq) return;
      this.errs.form.textContent = `prediction failed: ${err.message || err}`;
      this.predMsg.dataset.state = 'error';
      return;
    }
    if (!pred || seq !== this.predSeq) return;
    this.pred = pred;
    const c = e.controller;
    this.predMsg.textContent =
      `prediction: wasm simulation of ${e.name} (${c.law.toUpperCase()}, poles ${settingsOf(e).poles}, ` +
      `g = ${fmtNum(c.dob_bandwidth_rad_s)} rad/s)` +
      (pred.diverged ? ', diverged' : '');
    this.predMsg.dataset.state = 'done';
    this.predMsg.dataset.version = String(seq);
    this.drawPrediction();
    this.figures();
  }

  clearPlots() {
    for (const p of this.plots || []) p.destroy();
    this.plots = [];
    this.plotsBox.replaceChildren();
  }

  makePlots() {
    this.clearPlots();
    const out = this.mode === 'force' ? 'tau_s (N m)' : 'q2 (rad)';
    this.plots = [
      new ReplayPlot(this.plotsBox, {
        title: out,
        series: [
          { label: 'reference', stroke: '#000', dash: [4, 4], width: 1 },
          { label: 'recorded', stroke: REC },
          { label: 'predicted', stroke: PRED, dash: [6, 3] },
        ],
      }),
      new ReplayPlot(this.plotsBox, {
        title: 'u (N m)',
        series: [
          { label: 'recorded', stroke: REC },
          { label: 'predicted', stroke: PRED, dash: [6, 3] },
        ],
      }),
    ];
    this.x = envelopeX(this.span, this.buckets);
    const env = (d, name) => envelope(d.cols.t, d.cols[name], this.span, this.buckets);
    this.recEnv = { r: env(this.rec, 'r'), y: env(this.rec, trackedColumn(this.mode)), u: env(this.rec, 'u') };
    this.drawPrediction();
  }

  drawPrediction() {
    if (!this.rec || !this.plots.length) return;
    const none = new Float64Array(2 * this.buckets).fill(NaN);
    let py = none;
    let pu = none;
    if (this.pred) {
      // the prediction's sample k is at k Ts (its own t column), on the recording's grid
      const env = (name) => envelope(this.pred.cols.t, this.pred.cols[name], this.span, this.buckets);
      py = env(trackedColumn(this.mode));
      pu = env('u');
    }
    this.plots[0].setData(this.x, [this.recEnv.r, this.recEnv.y, py], this.span);
    this.plots[1].setData(this.x, [this.recEnv.u, pu], this.span);
    this.reveal();
  }

  figures() {
    const f = errorFigures(this.rec, this.pred, this.ts, this.mode);
    const unit = this.mode === 'force' ? 'N m' : 'rad';
    const row = (name, x) =>
      el(
        'tr',
        { 'data-row': name, 'data-rms': String(x.rms), 'data-peak-u': String(x.peakU) },
        el('th', { scope: 'row', text: name }),
        el('td', { text: fmtNum(x.rms) }),
        el('td', { text: fmtNum(x.peakU) }),
        el('td', { text: String(x.n) }),
      );
    this.table.replaceChildren(
      el('caption', { text: `Over the ${f.matched} recorded samples the prediction has` }),
      el(
        'tr',
        {},
        el('th', { scope: 'col', text: '' }),
        el('th', { scope: 'col', text: `rms tracking error (${unit})` }),
        el('th', { scope: 'col', text: 'peak |u| (N m)' }),
        el('th', { scope: 'col', text: 'samples' }),
      ),
      row('recording', f.recording),
      row('prediction', f.prediction),
    );
    this.table.dataset.modelRms = String(f.modelRms);
    this.figs = f;
  }

  /** Shows the run up to the playback time on every plot, the slider, the clock and the values. */
  reveal() {
    if (!this.rec) return;
    const n = Math.min(2 * this.buckets, Math.max(0, Math.ceil((this.t / this.span) * this.buckets - 1e-9) * 2));
    for (const p of this.plots) p.reveal(this.t >= this.span ? 2 * this.buckets : n);
    this.seek.value = String(this.t);
    this.time.dataset.t = String(this.t);
    this.time.textContent = `t = ${this.t.toFixed(3)} of ${fmtNum(this.span)} s`;
    const i = indexAt(this.rec.cols.t, this.t);
    const out = trackedColumn(this.mode);
    const k = Math.round(this.rec.cols.t[i] / this.ts);
    const pv = this.pred && k < this.pred.rows ? this.pred.cols[out][k] : NaN;
    const pu = this.pred && k < this.pred.rows ? this.pred.cols.u[k] : NaN;
    const rv = this.rec.cols[out][i];
    Object.assign(this.now.dataset, {
      sample: String(i),
      tRec: String(this.rec.cols.t[i]),
      rec: String(rv),
      pred: String(pv),
    });
    const name = this.mode === 'force' ? 'tau_s' : 'q2';
    const unit = this.mode === 'force' ? 'N m' : 'rad';
    this.now.textContent =
      `at t = ${fmtNum(this.rec.cols.t[i])} s: ${name} recorded ${fmtNum(rv)} ${unit}, ` +
      `predicted ${fmtNum(pv)} ${unit}; ` +
      `u recorded ${fmtNum(this.rec.cols.u[i])} N m, predicted ${fmtNum(pu)} N m`;
  }

  seekTo(t) {
    if (!this.rec) return;
    this.t = Math.min(this.span, Math.max(0, Number.isFinite(t) ? t : 0));
    this.reveal();
  }

  play() {
    if (!this.rec) return;
    if (this.t >= this.span) this.t = 0;
    this.playing = true;
    this.playBtn.textContent = 'Pause';
    this.playBtn.setAttribute('aria-pressed', 'true');
    let last = performance.now();
    const tick = (now) => {
      if (!this.playing) return;
      // a hidden tab or panel pauses the playback rather than jumping when it comes back
      if (this.root.offsetParent === null) return this.pause();
      const dt = Math.min(0.1, (now - last) / 1000);
      last = now;
      this.seekTo(this.t + dt * Number(this.speed.value));
      if (this.t >= this.span) return this.pause();
      this.raf = requestAnimationFrame(tick);
    };
    this.raf = requestAnimationFrame(tick);
  }

  pause() {
    this.playing = false;
    cancelAnimationFrame(this.raf);
    this.playBtn.textContent = 'Play';
    this.playBtn.setAttribute('aria-pressed', 'false');
  }
}
