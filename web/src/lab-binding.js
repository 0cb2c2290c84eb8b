// The page's binding to the lab module (web/dist/pkg, feature `lab` of crates/wasm): loading it,
// the telemetry columns, stepping the current run (`run.lab`, state.js) and handing its batches to
// the plots, max speed in tasks between frames, the step records of the metrics table, the
// design view's step response, and reading the lab's history back (CSV chunks: the plots'
// replay, the streamed CSV download). Every number is computed by sea-core in wasm.
import init, { Lab, fields as wasmFields } from './pkg/sea_wasm.js';
import { csvRows } from './plot-extra.js';
import { st, run, ui } from './state.js';

const STEP_MAX = 4096; // samples per Lab.step call (sea-wasm's MAX_BATCH)
const MAX_SLICE_MS = 8; // ms of simulation per task at max speed
const CSV_CHUNK = 4096; // rows per Lab.csvChunk call (sea-wasm's MAX_CSV_CHUNK_ROWS)

/** Telemetry column name -> index in a batch row (`fields()`), filled by loadLab(). */
export const FIELDS = {};
/** The module: its exports (memory, for the memory check) and the columns per row. */
export const wasm = { exports: null, NF: 0 };

/** Loads and instantiates the lab module, reads the columns. */
export async function loadLab() {
  wasm.exports = await init();
  const names = wasmFields();
  wasm.NF = names.length;
  names.forEach((n, i) => {
    FIELDS[n] = i;
  });
  return names;
}

// The design view's step response: the settings given (poles, g, observer, truth plant), PRC and
// DFC, a step at STEP_T0 s of the experiment's amplitude and prefilter, no disturbances, simulated
// by the same Lab as the run (sea-core), STEP_S s.
const STEP_T0 = 0.05;
const STEP_S = 1.5;
export function stepResponse(json) {
  const e = JSON.parse(json);
  const force = e.controller.mode === 'force';
  const r0 = e.reference;
  const amplitude = r0.kind === 'step' && r0.amplitude ? r0.amplitude : force ? 0.005 : 0.1;
  const reference = {
    kind: 'step',
    t0_s: STEP_T0,
    amplitude,
    ...(r0.kind === 'step' && r0.prefilter_rad_s ? { prefilter_rad_s: r0.prefilter_rad_s } : {}),
  };
  const x = {
    ...e,
    duration_s: STEP_S,
    reference,
    disturbances: [],
    windows: [],
    compare: true,
    sweep_twins: false,
    endless: false,
    history_s: STEP_S,
  };
  delete x.sweep;
  const l = new Lab(JSON.stringify(x));
  try {
    while (!l.done()) if (l.step(STEP_MAX) === 0) break;
    const f = force ? 'spring_force_true' : 'q2_true';
    const t = Array.from(l.series('prc', 't'));
    const out = {
      t,
      r: Array.from(l.series('prc', 'r')),
      prc: Array.from(l.series('prc', f)),
      dfc: Array.from(l.series('dfc', f)),
      amplitude,
      unit: force ? 'spring force (N m)' : 'q2 (rad)',
      figures: {},
    };
    for (const law of ['prc', 'dfc']) {
      const y = out[law];
      let peak = 0;
      let settle = null;
      for (let k = 0; k < y.length; k++) if (t[k] >= STEP_T0) peak = Math.max(peak, y[k] / amplitude);
      for (let k = y.length - 1; k >= 0; k--)
        if (Math.abs(y[k] - amplitude) > 0.02 * Math.abs(amplitude)) {
          settle = k + 1 < y.length ? t[k + 1] - STEP_T0 : null;
          break;
        }
      out.figures[law] = { overshoot: Math.max(0, (peak - 1) * 100), settle };
    }
    return out;
  } finally {
    l.free();
  }
}

// Where a frame's time goes (bench/max-speed.js reads it through window.seaLab.frameStats).
export const stats = { frames: 0, step: 0, append: 0, redraw: 0, draw: 0 };
export function frameStats(reset = false) {
  const out = { ...stats };
  if (reset) for (const k of Object.keys(stats)) stats[k] = 0;
  return out;
}
/** Steps the lab by up to n samples and hands the batch to the plots; returns the samples done. */
export function stepAndConsume(n) {
  const t0 = performance.now();
  const k = run.lab.step(n);
  const t1 = performance.now();
  if (k > 0) {
    const batches = run.twins.map((t) => run.lab.batch(t));
    run.plots.append(batches, wasm.NF);
    if (run.stepRec) recordStep(batches);
  }
  stats.step += t1 - t0;
  stats.append += performance.now() - t1;
  return k;
}

// Step-response figures of a step reference in position mode: the tracked output of each twin is
// kept from the step for STEP_WIN_S (at most 4 s: 8000 samples a twin) and read when the run ends.
export const STEP_WIN_S = 4;
export function startStepRecord() {
  const r = st.exp.reference;
  const e = st.exp;
  run.stepRec =
    r.kind === 'step' &&
    e.controller.mode === 'position' &&
    r.amplitude !== 0 &&
    r.t0_s + 0.5 < e.duration_s &&
    !st.free
      ? {
          t0: r.t0_s,
          a: r.amplitude,
          t1: Math.min(r.t0_s + STEP_WIN_S, e.duration_s),
          t: [],
          q: run.twins.map(() => []),
        }
      : null;
}
function recordStep(batches) {
  const n = batches[0].length / wasm.NF;
  for (let i = 0; i < n; i++) {
    const t = batches[0][i * wasm.NF + FIELDS.t];
    if (t < run.stepRec.t0 || t >= run.stepRec.t1) continue;
    run.stepRec.t.push(t);
    batches.forEach((b, k) => run.stepRec.q[k].push(b[i * wasm.NF + FIELDS.q2_true]));
  }
}
/** Rise time 10-90 %, overshoot and 2 % settling time of twin k's recorded step (null if not reached). */
export function stepFigures(k) {
  const { t, q, a, t0 } = run.stepRec;
  const y = q[k];
  if (!y.length) return null;
  const at = (f) => {
    for (let i = 0; i < y.length; i++) if ((y[i] - f * a) * Math.sign(a) >= 0) return t[i];
    return null;
  };
  const t10 = at(0.1);
  const t90 = at(0.9);
  let peak = 0;
  for (const v of y) peak = Math.max(peak, v / a);
  let settle = null;
  for (let i = y.length - 1; i >= 0; i--)
    if (Math.abs(y[i] - a) > 0.02 * Math.abs(a)) {
      settle = i + 1 < y.length ? t[i + 1] - t0 : null;
      break;
    }
  if (settle === null && Math.abs(y[0] - a) <= 0.02 * Math.abs(a)) settle = 0;
  return { rise: t10 != null && t90 != null ? t90 - t10 : null, overshoot: Math.max(0, (peak - 1) * 100), settle };
}

// At max speed the simulation runs in tasks of at most MAX_SLICE_MS between frames, not inside
// the frame: stepping a fixed slice per frame tied the simulated rate to the frame rate, so
// whatever made frames slower (free play's full sliding window of points, a busy machine) made
// the simulation slower too (free play ran 2.3-3.6x real time against fig4's 5.8-10x). Between
// slices the browser handles input and renders; the plots still redraw at ~10 Hz (frame()).
// `hooks.beforeSlice()` (the pointer's push) runs before each slice, `hooks.done()` when the run ends.
const maxTick = new MessageChannel();
const max = { queued: false, hooks: null };
maxTick.port1.onmessage = () => {
  max.queued = false;
  maxSlice();
};
/** Asks for a max-speed slice (at most one is queued). */
export function scheduleMax(hooks) {
  max.hooks = hooks;
  if (!max.queued) {
    max.queued = true;
    maxTick.port2.postMessage(0);
  }
}
function maxSlice() {
  if (!run.lab || !st.running || run.lab.done() || st.exporting || st.speed !== 'max' || ui.rigShown) return;
  max.hooks.beforeSlice();
  const t0 = performance.now();
  while (performance.now() - t0 < MAX_SLICE_MS && !run.lab.done()) if (stepAndConsume(500) === 0) break;
  if (run.lab.done()) {
    st.running = false;
    run.plots.finish();
    max.hooks.done();
    return;
  }
  scheduleMax(max.hooks);
}

/** Steps the run by `n` samples (speeds below max), STEP_MAX at a time. */
export function stepBy(n) {
  while (n > 0) {
    const k = stepAndConsume(Math.min(n, STEP_MAX));
    if (k === 0) break;
    n -= k;
  }
}

/** Replays the run's history (as far as the lab keeps it) into the current plots. */
export function replayHistory() {
  for (let from = 0; ; from += CSV_CHUNK) {
    const chunks = run.twins.map((t) => run.lab.csvChunk(t, from, CSV_CHUNK));
    if (!chunks[0]) break;
    run.plots.append(
      chunks.map((c) => csvRows(c, wasm.NF)),
      wasm.NF,
    );
  }
}

/**
 * The CSV of twin `l` as Blob parts: chunks of CSV_CHUNK rows from the wasm history, each turned
 * into a Blob at once, so neither wasm memory nor the JS heap ever holds the whole file; yields
 * between chunks. Null if the run was replaced meanwhile.
 */
export async function csvParts(l) {
  const myLab = run.lab;
  const parts = [];
  for (let from = 0; ; from += CSV_CHUNK) {
    if (run.lab !== myLab) return null; // restarted meanwhile
    const c = myLab.csvChunk(l, from, CSV_CHUNK);
    if (!c) break;
    parts.push(new Blob([c]));
    await new Promise((r) => setTimeout(r, 0));
  }
  return parts;
}
