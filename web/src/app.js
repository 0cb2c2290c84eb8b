// The page: wires the form, the URL, the drawing and the plots to the wasm Lab. All control and
// simulation happens in sea-core (WebAssembly); this file only moves numbers around.
import { Lab, scenarios, scenario, validate, analyze, stability } from './pkg/sea_wasm.js';
import {
  FIELDS,
  wasm,
  loadLab,
  frameStats,
  stats,
  scheduleMax,
  stepBy,
  startStepRecord,
  stepFigures,
  STEP_WIN_S,
  stepResponse,
  replayHistory,
  csvParts,
} from './lab-binding.js';
import { st, run, ui } from './state.js';
import { CONTROLS, CONTROL, controlForPath, encodeState, decodeState, refUnit, fmtNum, nominalLink } from './config.js';
import { Plots, twinColor, sweepChart } from './plots.js';
import { PlotTools } from './plot-tools.js';
import { SeaDrawing } from './drawing.js';
import { Rig, detectServer } from './rig.js';
import { mountReplay, replayLink, wantsReplay } from './replay.js';
import { DesignView } from './design.js';
import { mountIdent, mountIdentRig } from './ident.js';
import { RobustView } from './robust.js';

const $ = (id) => document.getElementById(id);
const clone = (o) => JSON.parse(JSON.stringify(o));
const KD = 0.03; // N m/rad: drag stiffness between the pointer and the link
const TMAX = 0.01; // N m: largest push from the pointer
const KEY_PUSH = 0.008; // N m: arrow-key push (for KEY_PUSH_S; a drag pushes up to TMAX)
const KEY_PUSH_S = 0.5;
// Paper figures that are a bandwidth sweep: their button runs the sweep the caption describes
// (a link #s=fig5 still opens PRC vs DFC; #s=fig5&law=sweep is the sweep).
const SWEEP_FIGURES = new Set(['fig5']);
// The second wasm module (feature `tools`: Design, Identification, Robustness; web/dist/pkg-tools)
// is imported only after the lab's first moving plot, so the first download is the lab alone and
// compiling the tools module does not compete with the first samples.
let firstMoving = null;
const firstMovingSeen = new Promise((r) => {
  firstMoving = r;
});
const tools = firstMovingSeen.then(async () => {
  const m = await import('./pkg-tools/sea_wasm.js');
  await m.default();
  return m;
});
const drag = { active: false, row: 0, angle: 0, torque: 0 };

// ---- helpers -------------------------------------------------------------------------------

function fieldError(key, msg, warn = false) {
  const inp = $(`c-${key}`);
  const e = $(`e-${key}`);
  if (inp) inp.setAttribute('aria-invalid', msg && !warn ? 'true' : 'false');
  if (e) {
    e.textContent = msg || '';
    e.classList.toggle('warn', !!warn);
  }
}
function clearErrors() {
  for (const c of CONTROLS) fieldError(c.key, '');
  $('form-msg').textContent = '';
}
function formMsg(msg) {
  $('form-msg').textContent = msg;
}
/**
 * The loader's serde wording in the page's words: `invalid type: string "abc", expected f64 at
 * line 1 column 594` -> `must be a number, got the string "abc"`.
 */
const SERDE_TYPES = {
  f64: 'a number',
  u32: 'a whole number',
  u64: 'a whole number',
  usize: 'a whole number',
  bool: 'true or false',
  'a string': 'a text',
  'a sequence': 'a list',
};
export function plainError(msg) {
  return String(msg)
    .replace(
      /invalid type: (\w+)(?: ("[^"]*"|[^,]+))?, expected ([\w ]+?)(?= at line|$)/,
      (m, kind, val, want) =>
        `must be ${SERDE_TYPES[want] || want}, got ` +
        (kind === 'string' ? `the text ${val}` : `${kind}${val ? ` ${val}` : ''}`),
    )
    .replace(/ at line \d+ column \d+$/, '');
}
function fileMsg(msg, error = false) {
  const m = $('file-msg');
  m.textContent = msg;
  m.classList.toggle('error', error);
}
/** Free play: the run has no end (an `endless` lab; metrics would cover the experiment's duration). */
function isFree() {
  return st.free;
}
function configJson(e = st.exp, labOpt = st.lab) {
  // History for the CSV: the whole run (free play: as much as fits); sea-wasm caps it at 48 MiB over all twins.
  return JSON.stringify({
    ...e,
    compare: !!labOpt.compare,
    sweep_twins: !!labOpt.sweep,
    history_s: st.free ? 3600 : e.duration_s,
    endless: st.free,
  });
}
/** A message about the link the page was opened with; it stays until dismissed or another experiment is chosen. */
function linkMsg(msg) {
  const m = $('link-msg');
  m.querySelector('span').textContent = msg;
  m.hidden = !msg;
}
/** Field errors for values the link carried but the page refused (kept across restarts). */
function forgetLink() {
  st.linkBad = [];
  linkMsg('');
}
function showLinkErrors() {
  for (const [k, msg] of st.linkBad) fieldError(k, msg);
}

// ---- form ----------------------------------------------------------------------------------

const RATIOS = new Set(['m1x', 'm2x', 'kx']);
function fillForm() {
  for (const c of CONTROLS) {
    const el = $(`c-${c.key}`);
    if (!el) continue;
    const v = c.get(st.exp, st.lab);
    // Truth / nominal ratios to 4 significant digits (after an identified nominal model they are
    // 0.916284881299...); the exact ratio stays in the experiment and in the field's title.
    const short = RATIOS.has(c.key) && v !== '' ? String(+Number(v).toPrecision(4)) : v;
    el.value = short;
    if (RATIOS.has(c.key)) {
      if (short !== v) el.title = `${v} × the nominal value (shown to 4 digits)`;
      else el.removeAttribute('title');
    }
    fieldError(c.key, '');
  }
  showLinkErrors();
  $('c-law').querySelector('option[value="sweep"]').disabled = !st.exp.sweep?.dob_bandwidths_rad_s?.length;
  // In a sweep every twin has its own g: the field does not apply (it would still read 300).
  $('c-g').disabled = !!st.lab.sweep;
  if (st.lab.sweep) $('c-g').value = `per twin: ${(st.exp.sweep?.dob_bandwidths_rad_s || []).join(', ')}`;
  const kind = st.exp.reference.kind;
  for (const f of document.querySelectorAll('#controls .field[data-for]'))
    f.hidden = !f.dataset.for.split(' ').includes(kind);
  for (const u of document.querySelectorAll('#controls .unit')) u.textContent = refUnit(st.exp).name;
  const sw = $('sweep-presets');
  sw.replaceChildren();
  const bws = st.exp.sweep?.dob_bandwidths_rad_s || [];
  if (bws.length) {
    const lbl = document.createElement('span');
    lbl.className = 'msg';
    lbl.textContent = 'paper sweep:';
    sw.append(lbl);
    for (const g of bws) {
      const b = document.createElement('button');
      b.type = 'button';
      b.textContent = String(g);
      b.title = `Set g = ${g} rad/s`;
      b.addEventListener('click', () => {
        $('c-g').value = String(g);
        change('g', String(g));
      });
      sw.append(b);
    }
  }
}

// Settings that change a running simulation live (sea-core's Simulation::set_controller /
// set_reference through Lab.setController / setReference); everything else restarts the run.
const LIVE_CTL = new Set(['poles', 'design', 'obs', 'g', 'vel', 'tlim']);
const LIVE_REF = new Set(['ref', 'amp', 'freq', 'offset', 't0', 'steps', 'pre']);

/**
 * Applies a valid candidate live if a run is going and the setting allows it (and the candidate is
 * stable, or "run anyway" is ticked). Returns true if applied, false to restart instead.
 */
function applyLive(key, cand, labOpt, gesture = null) {
  if (!run.lab || run.lab.done() || run.lab.samplesDone() === 0 || !(LIVE_CTL.has(key) || LIVE_REF.has(key)))
    return false;
  if (key === 'g' && labOpt.sweep) return false; // sweep twins keep their own g: nothing to change live
  const before = CONTROL[key].get(st.exp, st.lab);
  if (LIVE_CTL.has(key)) {
    let a = null;
    try {
      a = JSON.parse(stability(configJson(cand, labOpt)));
    } catch {
      return false;
    }
    if (!a.stable && !st.anyway) {
      if (key === 'g') {
        try {
          a = JSON.parse(analyze(configJson(cand, labOpt)));
        } catch {
          return false;
        }
      }
      // Refused, the run goes on with the value it has (a restart would lose the run and then
      // wait behind "run anyway"); the field shows the value in use again.
      const lim = a.max_stable_bandwidth?.max_stable;
      const el = $(`c-${key}`);
      if (el) el.value = before;
      fieldError(
        key,
        `refused ${CONTROL[key].get(cand, labOpt)}: the sampled loop would be unstable (spectral radius ` +
          `${a.spectral_radius.toFixed(4)}` +
          `${key === 'g' && lim != null ? `; largest stable g ${fmtNum(lim)} rad/s` : ''}); the run goes on ` +
          `with ${before}. Tick "run anyway" to try it.`,
      );
      ui.design?.update();
      st.refused = [key, CONTROL[key].get(cand, labOpt)]; // ticking "run anyway" applies it live
      $('anyway-box').hidden = false;
      $('c-anyway').checked = false;
      return true;
    }
  }
  st.refused = null;
  try {
    if (LIVE_CTL.has(key)) run.lab.setController(JSON.stringify(cand.controller));
    else run.lab.setReference(JSON.stringify(cand.reference));
  } catch (err) {
    const msg = String(err.message || err);
    fieldError(controlForPath(msg.split(':')[0]) || key, msg);
    return true;
  }
  st.exp = cand;
  st.lab = labOpt;
  fillForm();
  updateAnalysis();
  updateURL();
  const t = run.lab.time();
  // One gesture (a drag in the design view) is one change: one log line and one mark, updated
  // as the drag goes on, from the value before the drag to the latest.
  const last = $('live-log').lastElementChild;
  const same = gesture != null && last && last.dataset.gesture === String(gesture) && last.dataset.key === key;
  const li = same ? last : document.createElement('li');
  if (!same) {
    li.dataset.t = String(t);
    li.dataset.key = key;
    li.dataset.before = before;
    if (gesture != null) li.dataset.gesture = String(gesture);
    run.plots.mark(t, key);
  }
  const t0 = Number(li.dataset.t);
  const label = `${key} ${li.dataset.before} → ${CONTROL[key].get(st.exp, st.lab)}`;
  li.textContent = same
    ? `t = ${t0.toFixed(3)}…${t.toFixed(3)} s: ${label} (dragged, live, the run goes on)`
    : `t = ${t.toFixed(3)} s: ${label} (live, the run goes on)`;
  if (!same) $('live-log').append(li);
  $('live-log').hidden = false;
  return true;
}

/**
 * A setting changed: check it (field, then whole experiment, then stability); apply it live to a
 * running simulation where possible, else restart.
 */
function change(key, value, gesture = null) {
  st.linkBad = st.linkBad.filter(([k]) => k !== key); // the user set it: the link's refused value is moot
  // Enter and then blur both report a change: the second (same value) must not restart the run,
  // nor restart a finished one (that replaced the plots under the user's next click).
  if (run.lab && CONTROL[key].get(st.exp, st.lab) === String(value).trim()) {
    if (!$(`e-${key}`)?.classList.contains('warn')) fieldError(key, ''); // keep a stability warning
    return true;
  }
  const cand = clone(st.exp);
  const labOpt = { ...st.lab };
  try {
    CONTROL[key].set(cand, value, labOpt);
  } catch (err) {
    fieldError(key, err.message);
    return false;
  }
  try {
    validate(configJson(cand, labOpt));
  } catch (err) {
    const msg = String(err.message || err);
    const target = controlForPath(msg.split(':')[0]) || key;
    fieldError(target, msg);
    if (target !== key) fieldError(key, `refused: see ${target}`);
    return false;
  }
  if (applyLive(key, cand, labOpt, gesture)) return true;
  st.exp = cand;
  st.lab = labOpt;
  if (key === 'g' || key === 'poles' || key === 'obs' || key === 'design' || key === 'vel') st.anyway = false;
  fillForm();
  restart(st.running || !run.lab || run.lab.done());
  return true;
}

// The stable-bandwidth scan (~10x the rest of the analysis) is not needed to decide whether a
// run may start: `stability` decides, and the scan follows once the first samples are plotted,
// so it never delays the first moving plot. `scanGen` drops the scan of a superseded setting.
function updateAnalysis() {
  const box = $('analysis');
  let a;
  try {
    a = JSON.parse(stability(configJson()));
  } catch (err) {
    box.textContent = `analysis failed: ${err.message}`;
    st.unstable = false;
    return;
  }
  renderAnalysis(a);
  const gen = ++run.scanGen;
  const json = configJson();
  firstMovingSeen.then(() =>
    setTimeout(() => {
      if (gen !== run.scanGen) return;
      try {
        renderAnalysis(JSON.parse(analyze(json)));
      } catch (err) {
        box.textContent = `analysis failed: ${err.message}`;
      }
    }, 0),
  );
}
function renderAnalysis(a) {
  const box = $('analysis');
  st.analysis = a;
  st.unstable = !a.stable;
  const ms = a.max_stable_bandwidth;
  const lim = !ms
    ? '(scanning…)'
    : ms.max_stable == null
      ? 'none (unstable even at 1 rad/s)'
      : ms.beyond_range
        ? `above ${ms.scanned_to} rad/s`
        : `${fmtNum(ms.max_stable)} rad/s`;
  const slow = a.closed_loop_poles
    .slice(-3)
    .map((p) => (p.im ? `${fmtNum(p.re)}±${fmtNum(Math.abs(p.im))}j` : fmtNum(p.re)))
    .join(', ');
  box.className = 'analysis' + (st.unstable ? ' unstable' : '');
  box.dataset.scanned = ms ? '1' : '0';
  box.innerHTML = '';
  box.append(
    `Sampled closed loop (${a.observer} observer, ${1 / a.ts_s} Hz): spectral radius ` +
      `${a.spectral_radius.toFixed(5)} – ${a.stable ? 'stable' : 'UNSTABLE'}. ` +
      `Largest stable g for these poles: ${lim}. Slowest closed-loop poles: ${slow} rad/s. K = ` +
      `[${a.gain.map((k) => k.toFixed(4)).join(', ')}].`,
  );
  $('anyway-box').hidden = !st.unstable && !st.refused;
  $('c-anyway').checked = st.anyway;
  if (st.unstable)
    fieldError(
      'g',
      `the sampled loop is unstable at g = ${fmtNum(a.dob_bandwidth_rad_s)} rad/s (largest stable: ${lim}); ` +
        `tick "run anyway" to see it diverge`,
      true,
    );
  ui.design?.update();
}

// ---- runs ----------------------------------------------------------------------------------

function restart(start = true) {
  st.refused = null;
  if (run.lab) {
    run.lab.free();
    run.lab = null;
  }
  // "overlay previous run": the tracked output of the run being replaced, grey under the new one
  const ghost = $('overlay').checked && run.plots ? run.plots.trackOf() : null;
  if (run.plots) {
    run.plots.destroy();
    run.plots = null;
  }
  clearErrors();
  updateAnalysis();
  showLinkErrors();
  try {
    run.lab = new Lab(configJson());
  } catch (err) {
    formMsg(`cannot run: ${err.message}`);
    return;
  }
  run.twins = Array.from(run.lab.twins());
  const win = st.window === 'run' && isFree() ? '10' : st.window;
  run.plotOpts = {
    twins: run.twins,
    fields: FIELDS,
    mode: st.exp.controller.mode,
    ts: run.lab.sampleTime(),
    total: run.lab.totalSamples(),
    window: win,
    yHint: yHints(st.exp),
    ghost,
  };
  run.plots = new Plots($('plots'), { ...run.plotOpts, ...ui.plotTools.options() });
  // The drawing shows at most two actuators (a sweep: the lowest and the highest g).
  run.drawn = run.twins.length <= 2 ? run.twins : [run.twins[0], run.twins[run.twins.length - 1]];
  ui.drawing.layout(
    run.drawn,
    run.drawn.map((t) => twinColor(t, run.twins.indexOf(t))),
  );
  run.acc = 0;
  run.doneShown = false;
  startStepRecord();
  $('metrics').replaceChildren();
  $('live-log').replaceChildren();
  $('live-log').hidden = true;
  document.body.dataset.runs = String(Number(document.body.dataset.runs || 0) + 1);
  renderCaption();
  renderCsvButtons();
  updateURL();
  st.running = start && !(st.unstable && !st.anyway);
  setRunState();
  drawState();
  run.plots.redraw();
}

/** The range the reference will cover (plot units: rad, or mN m in force mode), as the track plot's starting scale. */
function yHints(e) {
  const r = e.reference;
  const f = e.controller.mode === 'force' ? 1e3 : 1;
  let v = [0];
  if (r.kind === 'step') v = [0, r.amplitude];
  else if (r.kind === 'sine') v = [(r.offset ?? 0) - r.amplitude, (r.offset ?? 0) + r.amplitude];
  else if (r.kind === 'staircase') v = [0, ...r.steps.map((x) => x[1])];
  else if (r.kind === 'constant') v = [0, r.value];
  v = v.filter(Number.isFinite).map((x) => x * f);
  const lo = Math.min(...v);
  const hi = Math.max(...v);
  return hi > lo ? { track: [lo, hi] } : {};
}

/**
 * The plot set changed (a plot added or removed, overlays cleared): new Plots for the same run,
 * refilled from the lab's history (the CSV chunks), so the added plot shows the run from its start.
 */
function rebuildPlots() {
  if (!run.lab || !run.plots) return;
  run.plots.destroy();
  run.plots = new Plots($('plots'), { ...run.plotOpts, ...ui.plotTools.options() });
  replayHistory();
  if (run.lab.done()) run.plots.finish();
  else run.plots.redraw();
}

function setRunState() {
  const rs = $('runstate');
  rs.className = '';
  $('run').textContent = st.running ? 'Pause' : 'Run';
  $('run').setAttribute('aria-pressed', String(st.running));
  if (!run.lab) {
    rs.textContent = 'no run';
    return;
  }
  if (run.lab.done()) {
    rs.textContent = 'done';
    rs.className = 'done';
    $('run').textContent = 'Run again';
    return;
  }
  if (st.unstable && !st.anyway) {
    rs.textContent = 'blocked: unstable setting (tick "run anyway")';
    rs.className = 'diverged';
    return;
  }
  const div = run.twins.filter((t) => run.lab.diverged(t));
  if (div.length) {
    rs.textContent = `diverged: ${div.join(', ')}`;
    rs.className = 'diverged';
  } else rs.textContent = st.running ? (isFree() ? 'free play' : 'running') : 'paused';
}

function showTab(rigTab) {
  ui.rigShown = rigTab;
  // The design and robustness views belong to the simulation: hidden with it.
  $('rig').hidden = !rigTab;
  $('sim').hidden = rigTab;
  $('design').hidden = rigTab;
  $('robust').hidden = rigTab;
  $('tab-rig').setAttribute('aria-selected', String(rigTab));
  $('tab-sim').setAttribute('aria-selected', String(!rigTab));
  if (rigTab) {
    if (st.running) {
      st.running = false;
      setRunState();
    } // the simulation waits while the rig is shown
    ui.rig.show();
    ui.rig.resize();
  } else ui.plotTools.listRuns(ui.plotTools.token); // runs recorded meanwhile can be overlaid
  updateURL();
}

// Max speed (lab-binding.js scheduleMax): the pointer's push before each slice, the run state after the last.
const maxHooks = {
  beforeSlice: () => {
    if (drag.active) applyDrag();
  },
  done: () => setRunState(),
};

function frame(now) {
  if (ui.rigShown) {
    ui.rig.frame();
    run.lastFrame = now;
    requestAnimationFrame(frame);
    return;
  }
  const dt = Math.min(0.1, (now - (run.lastFrame || now)) / 1000);
  run.lastFrame = now;
  if (run.lab && st.running && !run.lab.done() && !st.exporting) {
    if (drag.active) applyDrag();
    const ts = run.lab.sampleTime();
    if (st.speed === 'max')
      scheduleMax(maxHooks); // simulated in tasks between frames (lab-binding.js)
    else {
      run.acc += (dt * Number(st.speed)) / ts;
      let n = Math.floor(run.acc);
      run.acc -= n;
      n = Math.min(n, 40000);
      stepBy(n);
    }
    if (run.lab.done()) {
      st.running = false;
      run.plots.finish();
    }
    setRunState();
  }
  if (run.lab) {
    stats.frames++;
    const t0 = performance.now();
    drawState();
    const t1 = performance.now();
    stats.draw += t1 - t0;
    // At max speed the plots are redrawn at ~10 Hz (the drawing every frame): redrawing five
    // plots every frame is what made the page slow to answer.
    if (st.speed !== 'max' || !st.running || now - run.lastPlot > 100 || run.lab.done()) {
      run.plots.redraw();
      run.lastPlot = now;
      stats.redraw += performance.now() - t1;
    }
    if (!run.readyMark) {
      run.readyMark = true;
      performance.mark('sea-first-plot');
      document.body.dataset.ready = '1';
    }
    // the first plot with samples on it (bench/first-plot.js measures it)
    if (!run.movingMark && run.lab.samplesDone() > 0) {
      run.movingMark = true;
      performance.mark('sea-first-moving-plot');
      firstMoving();
    }
    if (run.lab.done() && !run.doneShown) {
      run.doneShown = true;
      renderMetrics();
      setRunState();
    }
  }
  requestAnimationFrame(frame);
}

function drawState() {
  const states = run.drawn.map((t) => {
    const v = run.lab.last(t);
    const pos = st.exp.controller.mode === 'position';
    return {
      q1: v[FIELDS.q1_true],
      q2: v[FIELDS.q2_true],
      r: pos ? v[FIELDS.r] : null,
      force: v[FIELDS.spring_force_true],
      ext: v[FIELDS.ext_link_true],
      contact: st.exp.plant.contact || null,
      diverged: run.lab.diverged(t),
    };
  });
  ui.drawing.draw(states, { active: drag.active, torque: drag.torque });
  const q2 = states[0].q2;
  $('clock').textContent = `t = ${run.lab.time().toFixed(3)} s`;
  $('clock').dataset.t = String(run.lab.time());
  const r = $('q2-readout');
  r.dataset.value = String(q2);
  r.textContent = `q2 (${run.drawn[0].toUpperCase()}) = ${q2.toFixed(4)} rad`;
  const c = $('sea');
  const tip = ui.drawing.tip(0, q2);
  c.dataset.tipX = tip.x.toFixed(1);
  c.dataset.tipY = tip.y.toFixed(1);
}

// ---- caption, metrics, files ---------------------------------------------------------------

function renderCaption() {
  const e = st.exp;
  const cap = $('caption');
  cap.replaceChildren();
  const h = document.createElement('h2');
  h.textContent = isFree()
    ? `Free play (from ${st.base === 'custom' ? e.name : st.base})`
    : `${e.name}: ${e.description}`;
  cap.append(h);
  if (isFree()) {
    // not the experiment's timed caption: free play has no end
    const p = document.createElement('p');
    p.textContent =
      `An endless run of the settings below: push the link, change settings live. The reference ` +
      `and the disturbances of ${e.name} keep their times; the metrics cover its first ${fmtNum(e.duration_s)} s.`;
    cap.append(p);
    const d = document.createElement('details');
    d.className = 'more';
    const sm = document.createElement('summary');
    sm.textContent = `about ${e.name}`;
    d.append(sm);
    const q = document.createElement('p');
    q.textContent = e.description;
    d.append(q);
    cap.append(d);
  } else if (e.notes) renderNotes(cap, e.notes);
  for (const b of document.querySelectorAll('#experiments button'))
    b.setAttribute('aria-pressed', String(b.dataset.name === st.base && !isFree()));
  $('free-play').setAttribute('aria-pressed', String(isFree()));
}

// The sentences every paper scenario repeats (units, disturbance scale, encoders) go into one
// folded "units, disturbances, encoders" note; the rest is the caption, its first sentence shown.
const COMMON_NOTE = /^(Units:|The paper's disturbance magnitudes|Encoders:|with 2048\/1024 counts)/;
function renderNotes(cap, notes) {
  const sentences = notes.split(/(?<=\.)\s+(?=[A-Z])/); // "fig. 7" and "0.107" stay whole
  const own = [];
  const common = [];
  for (const x of sentences) (COMMON_NOTE.test(x.trim()) ? common : own).push(x.trim());
  const text = (parent, str) => {
    // file names of the repository as code, not as prose
    for (const part of str.split(/(\b[\w./-]+\.md\b(?: section \d+)?)/)) {
      if (!part) continue;
      if (/\.md\b/.test(part)) {
        const c = document.createElement('code');
        c.textContent = part;
        parent.append(c);
      } else parent.append(part);
    }
  };
  const p = document.createElement('p');
  text(p, own[0] || '');
  cap.append(p);
  const more = own.slice(1).join(' ');
  if (more || common.length) {
    const d = document.createElement('details');
    d.className = 'more';
    const sm = document.createElement('summary');
    sm.textContent = 'more about this experiment';
    d.append(sm);
    if (more) {
      const q = document.createElement('p');
      text(q, more);
      d.append(q);
    }
    if (common.length) {
      const q = document.createElement('p');
      q.className = 'msg';
      text(q, common.join(' '));
      d.append(q);
    }
    cap.append(d);
  }
}

// [key, label, torque-valued (shown in mN m like the plots)]; errors are torques in force mode.
const METRIC_ROWS = [
  ['stable', 'did not diverge'],
  ['rms_error', 'rms error', 'err'],
  ['max_abs_error', 'max |error|', 'err'],
  ['steady_state_error', 'steady-state error (last 1 s)', 'err'],
  ['steady_state_p2p', 'steady-state p2p (last 1 s)', 'err'],
  ['control_effort', 'control effort (mN m rms)', true],
  ['u_noise', 'u noise (mN m)', true],
  ['estimate_error_matched', 'estimate error τm (mN m)', true],
  ['estimate_error_mismatched', 'estimate error τmis (mN m)', true],
  ['samples', 'samples'],
];
const STABLE_NOTE =
  '"did not diverge" (the metrics key "stable") only says the run stayed inside the divergence bound; ' +
  'a run can still oscillate (limit cycle) or chatter at the torque limit: see the next row and the steady-state p2p.';

function renderMetrics() {
  const m = JSON.parse(run.lab.metrics());
  const force = st.exp.controller.mode === 'force';
  const unit = force ? 'mN m' : 'rad';
  const t = document.createElement('table');
  t.id = 'metrics-table';
  const cap = document.createElement('caption');
  cap.textContent = `Measured (errors in ${unit})`;
  t.append(cap);
  const head = t.insertRow();
  head.append(th('metric'), ...run.twins.map((l) => th(l.toUpperCase())));
  const row = (label, key, get, torque) => {
    const r = t.insertRow();
    r.insertCell().textContent = label;
    const scale = torque === true || (torque === 'err' && force) ? 1e3 : 1;
    for (const l of run.twins) {
      const v = get(m[l]);
      const c = r.insertCell();
      c.textContent = fmtNum(typeof v === 'number' ? v * scale : v);
      c.dataset.twin = l;
      c.dataset.key = key;
      c.dataset.value = JSON.stringify(v);
      c.dataset.scale = String(scale);
    }
    return r;
  };
  for (const [k, label, torque] of METRIC_ROWS) {
    const r = row(label, k, (x) => x[k], torque);
    if (k === 'stable') {
      r.title = STABLE_NOTE;
      r.cells[0].textContent += ' (?)';
    }
  }
  // Flags what "did not diverge" does not say: a steady oscillation, or chatter at the torque limit.
  const span = (() => {
    const h = yHints(st.exp).track;
    return h ? (h[1] - h[0]) / (force ? 1e3 : 1) : 0;
  })();
  const flags = t.insertRow();
  flags.insertCell().textContent = 'oscillation or chatter';
  flags.title =
    'oscillates: steady-state p2p over 5 % of the reference span; chatter: u noise over 25 % of the torque limit';
  for (const l of run.twins) {
    const x = m[l];
    const f = [];
    if (span > 0 && x.steady_state_p2p > 0.05 * span)
      f.push(`oscillates (p2p ${fmtNum(x.steady_state_p2p * (force ? 1e3 : 1))})`);
    if (x.u_noise > 0.25 * st.exp.controller.torque_limit_nm)
      f.push(`chatter (u noise ${fmtNum(x.u_noise * 1e3)} mN m)`);
    const c = flags.insertCell();
    c.textContent = f.length ? f.join(', ') : 'no';
    c.className = f.length ? 'flag' : '';
  }
  if (run.stepRec) {
    const f = run.twins.map((l, k) => stepFigures(k));
    const srow = (label, get) => {
      const r = t.insertRow();
      r.insertCell().textContent = label;
      f.forEach((x) => {
        const c = r.insertCell();
        const v = x && get(x);
        c.textContent = v == null ? `not within ${STEP_WIN_S} s` : fmtNum(+v.toPrecision(4));
      });
    };
    srow(`step at ${run.stepRec.t0} s: rise time 10-90 % (s)`, (x) => x.rise);
    srow('overshoot (%)', (x) => x.overshoot);
    srow(`settling time 2 % (s, within ${fmtNum(run.stepRec.t1 - run.stepRec.t0)} s)`, (x) => x.settle);
  }
  (m[run.twins[0]].windows || []).forEach((w, i) => {
    row(
      `window ${w.name} [${w.t0_s}, ${w.t1_s}) s rms`,
      `windows.${i}.rms_error`,
      (x) => x.windows[i].rms_error,
      'err',
    );
    row(`window ${w.name} mean`, `windows.${i}.mean_error`, (x) => x.windows[i].mean_error, 'err');
  });
  const pre = document.createElement('details');
  pre.innerHTML = '<summary>metrics JSON</summary>';
  const code = document.createElement('pre');
  code.id = 'metrics-json';
  code.textContent = JSON.stringify(m, null, 1);
  pre.append(code);
  // The table scrolls inside its box on a narrow screen (a sweep has 5 columns); the page never does.
  const wrap = document.createElement('div');
  wrap.className = 'table-wrap';
  wrap.append(t);
  wrap.tabIndex = 0;
  wrap.setAttribute('role', 'region');
  wrap.setAttribute('aria-label', 'Measured metrics (the table scrolls sideways on a narrow screen)');
  $('metrics').replaceChildren(wrap, pre);
  if (st.lab.sweep && run.twins.length > 1) {
    const gs = run.twins.map((l) => Number(l.slice(1)));
    const k = force ? 1e3 : 1;
    sweepChart($('metrics'), {
      gs,
      error: run.twins.map((l) => m[l].rms_error * k),
      noise: run.twins.map((l) => m[l].u_noise * 1e3),
      errorLabel: `rms error (${unit})`,
      width: $('metrics').clientWidth,
    });
  }
}
function th(s) {
  const e = document.createElement('th');
  e.textContent = s;
  return e;
}

function download(name, text, type) {
  downloadBlob(name, new Blob([text], { type }));
}
function downloadBlob(name, blob) {
  const url = URL.createObjectURL(blob);
  const a = document.createElement('a');
  a.href = url;
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 5000);
}

/**
 * The CSV of twin `l`, streamed: chunks of CSV_CHUNK rows from the wasm history, each turned into a
 * Blob at once, so neither wasm memory nor the JS heap ever holds the whole file; the run pauses
 * while the rows are read (the history would move on), and the page stays responsive between chunks.
 */
async function downloadCsv(l, button) {
  if (st.exporting || !run.lab) return;
  st.exporting = true;
  button.disabled = true;
  try {
    const parts = await csvParts(l);
    if (parts) downloadBlob(`${st.exp.name}-${l}.csv`, new Blob(parts, { type: 'text/csv' }));
  } finally {
    st.exporting = false;
    button.disabled = false;
  }
}

function renderCsvButtons() {
  const box = $('csv-buttons');
  box.replaceChildren();
  for (const l of run.twins) {
    const b = document.createElement('button');
    b.type = 'button';
    b.id = `csv-${l}`;
    b.textContent = `CSV ${l.toUpperCase()}`;
    b.title = 'Download the samples run so far (one row per 0.5 ms sample)';
    b.addEventListener('click', () => downloadCsv(l, b));
    box.append(b);
  }
}

function loadExperimentText(text, source) {
  let norm;
  try {
    norm = validate(text);
  } catch (err) {
    fileMsg(`${source}: ${plainError(err.message)}`, true);
    return;
  }
  const obj = JSON.parse(text);
  const compare = typeof obj.compare === 'boolean' ? obj.compare : true;
  delete obj.compare;
  delete obj.history_s;
  delete obj.lab;
  st.base = 'custom';
  st.custom = JSON.parse(norm);
  st.baseExp = clone(st.custom);
  st.exp = clone(st.custom);
  st.baseCompare = compare;
  st.lab = { compare, sweep: false };
  st.anyway = false;
  st.free = false;
  forgetLink();
  fillForm();
  restart(true);
  fileMsg(`loaded ${source}`);
}

// ---- URL -----------------------------------------------------------------------------------

// The Robustness view's settings ride along in the link as `map=` (robust.js linkParam/restoreLink).
const mapLink = () => {
  const m = window.seaRobust ? window.seaRobust.linkParam() : st.mapLink;
  return m ? `&map=${m}` : '';
};
// The Rig tab rides along as `tab=rig` (kept while the page waits to know whether a server serves it).
const tabLink = () => (ui.rigShown || st.wantRig ? `&tab=rig${rigLink()}` : '');
// The watched rig of a pool server rides along as `rig=ID` (rig.js `watch`).
const rigLink = () => {
  const id = ui.rig ? ui.rig.rigId : st.wantRigId;
  return id ? `&rig=${encodeURIComponent(id)}` : '';
};
// A scenario with a nominal model of its own (the identified one) links as `s=NAME&nom=...`
// (config.js nominalLink), not as the whole experiment in base64; checked once per experiment.
function rebuildNominal(name, nominal) {
  const e = JSON.parse(scenario(name));
  e.nominal = { ...e.nominal, ...nominal };
  return JSON.parse(validate(JSON.stringify(e)));
}
let shortCache = [null, null];
const shortLink = (custom) => {
  if (shortCache[0] !== custom) shortCache = [custom, nominalLink(custom, rebuildNominal)];
  return shortCache[1];
};
const pageHash = () => '#' + encodeState(st, st.baseExp, st.exp, shortLink) + mapLink() + tabLink() + replayLink();

function updateURL() {
  const h = pageHash();
  if (location.hash !== h) history.replaceState(null, '', h);
}

function loadBase(name) {
  st.base = name;
  st.custom = null;
  st.baseExp = JSON.parse(scenario(name));
  st.exp = clone(st.baseExp);
  st.baseCompare = true;
  st.lab = { compare: true, sweep: false };
}

function fromURL() {
  let d;
  const msgs = [];
  st.linkBad = [];
  st.mapLink = encodeURIComponent(new URLSearchParams(location.hash.slice(1)).get('map') || '');
  try {
    d = decodeState(location.hash.slice(1));
  } catch (err) {
    d = decodeState('');
    msgs.push(`could not read the link: ${err.message}; showing fig4`);
  }
  if (d.error) msgs.push(`could not read the link: ${d.error}; showing fig4.`);
  try {
    if (d.base === 'custom') {
      validate(JSON.stringify(d.custom));
      st.base = 'custom';
      st.custom = d.custom;
      st.baseExp = clone(d.custom);
      st.exp = clone(d.custom);
      st.baseCompare = true;
      st.lab = { compare: true, sweep: false };
    } else loadBase(d.base);
  } catch (err) {
    msgs.push(`unknown experiment in the link (${err.message}); showing fig4`);
    loadBase('fig4');
  }
  if (d.nominalError) msgs.push(`${d.nominalError}; using ${st.base}'s nominal model`);
  else if (d.nominal && st.base !== 'custom') {
    try {
      const e = rebuildNominal(st.base, d.nominal);
      st.base = 'custom';
      st.custom = e;
      st.baseExp = clone(e);
      st.exp = clone(e);
    } catch (err) {
      msgs.push(
        `the nominal model in the link (nom=) was refused (${plainError(err.message || err)}); using ${st.base}'s`,
      );
    }
  }
  const bad = [];
  for (const [k, v] of d.overrides) {
    const cand = clone(st.exp);
    const labOpt = { ...st.lab };
    try {
      CONTROL[k].set(cand, v, labOpt);
      validate(configJson(cand, labOpt));
      st.exp = cand;
      st.lab = labOpt;
    } catch (err) {
      const m = plainError(err.message || err);
      // a 5000-digit value is not echoed whole
      const vs = v.length > 40 ? `${v.slice(0, 40)}… (${v.length} characters)` : v;
      bad.push(`${k}=${vs}: ${m.length > 200 ? `${m.slice(0, 200)}…` : m}`);
      st.linkBad.push([
        k,
        `the link's value "${vs}" was refused (${m.length > 200 ? `${m.slice(0, 200)}…` : m}); using ` +
          `${CONTROL[k].get(st.exp, st.lab)}`,
      ]);
    }
  }
  st.free = d.free;
  const SPEEDS = ['0.1', '0.25', '0.5', '1', '2', '5', '10', 'max'];
  const WINDOWS = ['run', '2', '5', '10', '30'];
  st.speed = SPEEDS.includes(d.speed) ? d.speed : '1';
  if (st.speed !== d.speed) bad.push(`speed=${d.speed.slice(0, 40)}: must be one of ${SPEEDS.join(', ')}; using 1`);
  st.window = d.window && WINDOWS.includes(d.window) ? d.window : 'run';
  if (d.window != null && st.window !== d.window)
    bad.push(`win=${d.window.slice(0, 40)}: must be one of ${WINDOWS.join(', ')} (s); using the whole run`);
  st.anyway = d.anyway;
  $('speed').value = st.speed;
  $('window').value = st.window;
  fillForm();
  if (bad.length) msgs.push(`ignored from the link: ${bad.join('; ')}`);
  linkMsg(msgs.join(' '));
}

// ---- drag and keys -------------------------------------------------------------------------

function pointer(ev) {
  const r = $('sea').getBoundingClientRect();
  return { x: ev.clientX - r.left, y: ev.clientY - r.top };
}
function applyDrag() {
  const q2 = run.lab.last(run.drawn[Math.min(drag.row, run.drawn.length - 1)])[FIELDS.q2_true];
  drag.torque = Math.max(-TMAX, Math.min(TMAX, KD * (drag.angle - q2)));
  // Re-issued every frame; lasts a little longer than a frame so it is continuous.
  const dur = st.speed === 'max' ? 0.05 : Math.max(0.05, 0.1 * Number(st.speed));
  run.lab.push(drag.torque, dur);
}
function setupDrag() {
  const c = $('sea');
  c.addEventListener('pointerdown', (ev) => {
    if (!run.lab) return;
    const p = pointer(ev);
    drag.row = ui.drawing.rowAt(p.y);
    drag.angle = ui.drawing.angleAt(drag.row, p.x, p.y);
    drag.active = true;
    c.setPointerCapture(ev.pointerId);
    c.classList.add('dragging');
    if (!st.running && !run.lab.done()) {
      st.running = true;
      setRunState();
    }
    ev.preventDefault();
  });
  c.addEventListener('pointermove', (ev) => {
    if (!drag.active) return;
    const p = pointer(ev);
    drag.angle = ui.drawing.angleAt(drag.row, p.x, p.y);
  });
  const end = () => {
    if (!drag.active) return;
    drag.active = false;
    drag.torque = 0;
    c.classList.remove('dragging');
    if (run.lab) run.lab.push(0, 0);
  };
  c.addEventListener('pointerup', end);
  c.addEventListener('pointercancel', end);
  c.addEventListener('lostpointercapture', end);
  c.addEventListener('keydown', (ev) => {
    if (!run.lab) return;
    if (ev.key === 'ArrowRight' || ev.key === 'ArrowLeft') {
      run.lab.push(ev.key === 'ArrowRight' ? KEY_PUSH : -KEY_PUSH, KEY_PUSH_S);
      ev.preventDefault();
    } else if (ev.key === ' ') {
      toggleRun();
      ev.preventDefault();
    }
  });
}

function toggleRun() {
  if (!run.lab) return;
  if (run.lab.done()) {
    restart(true);
    return;
  }
  if (st.unstable && !st.anyway) {
    setRunState();
    return;
  }
  st.running = !st.running;
  setRunState();
}

// ---- start ---------------------------------------------------------------------------------

async function main() {
  const wantRig = new URLSearchParams(location.hash.slice(1)).get('tab') === 'rig' || wantsReplay();
  st.wantRig = wantRig;
  st.wantRigId = new URLSearchParams(location.hash.slice(1)).get('rig');
  performance.mark('sea-main');
  const names = await loadLab();
  performance.mark('sea-wasm-ready');
  // for tests, benches and the console
  window.seaLab = { wasmBytes: () => wasm.exports.memory.buffer.byteLength, frameStats, plots: () => run.plots };
  $('link-msg-close').addEventListener('click', forgetLink);
  ui.drawing = new SeaDrawing($('sea'));
  ui.plotTools = new PlotTools({ plots: () => run.plots, names, changed: rebuildPlots });
  const nav = $('experiments');
  for (const s of JSON.parse(scenarios())) {
    const b = document.createElement('button');
    b.type = 'button';
    b.textContent = s.name;
    b.dataset.name = s.name;
    b.id = `exp-${s.name}`;
    b.title = s.description;
    b.addEventListener('click', () => {
      loadBase(s.name);
      st.anyway = false;
      st.free = false;
      forgetLink();
      st.window = 'run';
      $('window').value = 'run';
      if (SWEEP_FIGURES.has(s.name)) CONTROL.law.set(st.exp, 'sweep', st.lab); // the figure is the sweep
      fillForm();
      restart(true);
    });
    nav.append(b);
  }
  for (const c of CONTROLS) {
    const el = $(`c-${c.key}`);
    if (!el) continue;
    el.addEventListener('change', () => change(c.key, el.value));
    if (el.tagName === 'INPUT')
      el.addEventListener('keydown', (ev) => {
        if (ev.key === 'Enter') {
          ev.preventDefault();
          change(c.key, el.value);
        }
      });
  }
  $('controls').addEventListener('submit', (ev) => ev.preventDefault());
  $('c-anyway').addEventListener('change', (ev) => {
    st.anyway = ev.target.checked;
    // after a refused unstable value mid-run: "run anyway" applies that value live to the run
    if (st.anyway && st.refused && run.lab && !run.lab.done()) {
      const [k, v] = st.refused;
      st.refused = null;
      change(k, v);
      updateURL();
      return;
    }
    updateURL();
    restart(st.anyway);
  });
  $('run').addEventListener('click', toggleRun);
  $('restart').addEventListener('click', () => restart(true));
  $('speed').addEventListener('change', (ev) => {
    st.speed = ev.target.value;
    run.acc = 0;
    updateURL();
  });
  $('window').addEventListener('change', (ev) => {
    st.window = ev.target.value;
    restart(st.running);
  });
  const freePlay = () => {
    const preset = $('free-preset').value;
    if (preset) {
      loadBase(preset);
      st.anyway = false;
      $('free-preset').value = '';
      forgetLink();
    } else if (isFree() && run.lab) {
      st.running = !(st.unstable && !st.anyway);
      setRunState();
      return;
    }
    if (st.window === 'run') {
      st.window = '10';
      $('window').value = '10';
    }
    st.free = true; // an endless run of the current settings (or the preset)
    fillForm();
    restart(true);
  };
  $('free-play').addEventListener('click', freePlay);
  $('free-preset').addEventListener('change', freePlay);
  $('save-json').addEventListener('click', () =>
    download(`${st.exp.name}.json`, validate(JSON.stringify(st.exp)), 'application/json'),
  );
  // A sea-map/1 file (robustness map) opens in the Robustness view, anything else in the lab.
  const openAny = (text, name) => {
    if (text.startsWith('{"format": "sea-map/1"') && window.seaRobust) {
      window.seaRobust.openText(text, name);
      $('robust').scrollIntoView();
    } else loadExperimentText(text, name);
  };
  $('load-json').addEventListener('change', async (ev) => {
    const f = ev.target.files[0];
    if (f) openAny(await f.text(), f.name);
    ev.target.value = '';
  });
  $('copy-link').addEventListener('click', async () => {
    updateURL();
    try {
      await navigator.clipboard.writeText(location.href);
      fileMsg('link copied');
    } catch {
      fileMsg(`link: ${location.href}`);
    }
  });
  // drag and drop of experiment files anywhere on the page
  let depth = 0;
  window.addEventListener('dragenter', (ev) => {
    if (ev.dataTransfer?.types?.includes('Files')) {
      depth++;
      $('dropzone').hidden = false;
    }
  });
  window.addEventListener('dragleave', () => {
    depth = Math.max(0, depth - 1);
    if (!depth) $('dropzone').hidden = true;
  });
  window.addEventListener('dragover', (ev) => ev.preventDefault());
  window.addEventListener('drop', async (ev) => {
    ev.preventDefault();
    depth = 0;
    $('dropzone').hidden = true;
    const f = ev.dataTransfer?.files?.[0];
    if (f) openAny(await f.text(), f.name);
  });
  // help
  const help = $('help');
  let screen = 1;
  const showScreen = () => {
    for (const s of help.querySelectorAll('.help-screen')) s.hidden = Number(s.dataset.screen) !== screen;
    $('help-prev').disabled = screen === 1;
    $('help-next').disabled = screen === 2;
  };
  $('help-open').addEventListener('click', () => {
    screen = 1;
    showScreen();
    help.showModal();
  });
  $('help-next').addEventListener('click', () => {
    screen = 2;
    showScreen();
  });
  $('help-prev').addEventListener('click', () => {
    screen = 1;
    showScreen();
  });
  $('help-close').addEventListener('click', () => help.close());
  window.addEventListener('hashchange', () => {
    if (location.hash !== pageHash()) {
      fromURL();
      if (st.mapLink) window.seaRobust?.restoreLink(st.mapLink);
      restart(true);
    }
  });
  setupDrag();
  new ResizeObserver(() => {
    if (ui.drawing && run.drawn.length) {
      ui.drawing.layout(
        run.drawn,
        run.drawn.map((t) => twinColor(t, run.twins.indexOf(t))),
      );
      if (run.lab) drawState();
    }
  }).observe($('sea'));
  fromURL();
  performance.mark('sea-url-read');
  restart(true);
  performance.mark('sea-lab-built');
  requestAnimationFrame(frame);
  setTimeout(firstMoving, 5000); // the views load even if no lab ever plots (bad link, rig tab, blocked)
  // The views of the tools module, mounted once it is loaded (body[data-tools="1"]).
  tools
    .then(({ designView, designLocus, designLoop, designDisturbance, identDesign, identSimulate, MapJob }) => {
      mountIdent($('ident'), {
        identDesign,
        identSimulate,
        labPlant: () => st.exp.plant,
        // the lab restarts with it: brought into view, the file message says what happened
        useNominal: (p) => {
          loadExperimentText(
            JSON.stringify({ ...st.exp, nominal: p }),
            'the identified nominal model (the lab restarted with it)',
          );
          $('stage').scrollIntoView({ block: 'start' });
        },
      });
      ui.design = new DesignView($('design'), {
        designView,
        designLocus,
        designLoop,
        designDisturbance,
        getConfig: () => configJson(),
        apply: (key, value, gesture) => change(key, value, gesture),
        stepResponse,
        paper: () => ({ poles: st.baseExp.controller.poles, g: st.baseExp.controller.dob_bandwidth_rad_s }),
      });
      window.seaDesign = ui.design; // for tests and the console
      ui.design.update();
      window.seaRobust = new RobustView($('robust'), {
        MapJob,
        scenarios,
        scenario,
        labExperiment: () => JSON.stringify(st.exp),
        runCell: (json, what) => {
          loadExperimentText(json, what);
          $('sim').scrollIntoView();
        },
        link: () => st.mapLink,
        linkChanged: updateURL,
      });
      document.body.dataset.tools = '1';
    })
    .catch((err) => {
      formMsg(`the design, identification and robustness views could not load: ${err.message || err}`);
      console.warn(err);
    });
  // Rig mode when served by sea-server.
  const served = await detectServer();
  st.wantRig = false;
  if (served) {
    ui.plotTools.listRuns(
      () => $('rig-token')?.value.trim() || null,
      () => ui.rig?.rigId || null,
    );
    ui.rig = new Rig({ Lab, FIELDS, NF: wasm.NF, scenario, rigId: st.wantRigId, changed: () => updateURL() });
    // replays of recorded runs beside their prediction (replay.js; `replay=` in the link)
    mountReplay($('replay'), {
      Lab,
      FIELDS,
      NF: wasm.NF,
      validate,
      stability,
      token: () => $('rig-token').value.trim() || null,
      rig: () => ui.rig?.rigId || null,
    });
    window.seaRig = ui.rig; // for tests and the console
    tools
      .then(({ identDesign, identCsv }) =>
        mountIdentRig($('rig-ident'), { rig: ui.rig, identDesign, identCsv, scenario }),
      )
      .catch(() => {});
    $('tabs').hidden = false;
    $('tab-rig').addEventListener('click', () => showTab(true));
    $('tab-sim').addEventListener('click', () => showTab(false));
    // The paper experiments and free play belong to the simulation: they switch back to it.
    for (const id of ['experiments', 'free-play', 'free-preset'])
      $(id).addEventListener(
        'click',
        (ev) => {
          if (ui.rigShown && ev.target.closest('button, select')) showTab(false);
        },
        true,
      );
    if (wantRig) showTab(true);
  }
  updateURL();
  // Offline once loaded (not where service workers are unavailable, e.g. file://).
  if ('serviceWorker' in navigator && window.isSecureContext) navigator.serviceWorker.register('sw.js').catch(() => {});
}

// "ResizeObserver loop completed with undelivered notifications" is the browser's notice that a
// layout took another frame (a resize, a phone rotating), not an error of the page.
const BENIGN_ERROR = /^ResizeObserver loop/;
window.addEventListener('error', (ev) => {
  if (!BENIGN_ERROR.test(ev.message || '')) formMsg(`error: ${ev.message}`);
});
main().catch((err) => {
  formMsg(`the lab could not start: ${err.message || err}`);
  console.warn(err);
});
