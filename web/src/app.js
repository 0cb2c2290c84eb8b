// The page: wires the form, the URL, the drawing and the plots to the wasm Lab. All control and
// simulation happens in sea-core (WebAssembly); this file only moves numbers around.
import init, { Lab, scenarios, scenario, validate, analyze, fields as wasmFields, identDesign, identSimulate, identCsv } from './pkg/sea_wasm.js';
import { CONTROLS, CONTROL, controlForPath, encodeState, decodeState, refUnit, fmtNum } from './config.js';
import { Plots, twinColor } from './plots.js';
import { SeaDrawing } from './drawing.js';
import { Rig, detectServer } from './rig.js';
import { mountIdent, mountIdentRig } from './ident.js';

const $ = (id) => document.getElementById(id);
const clone = (o) => JSON.parse(JSON.stringify(o));
const KD = 0.03; // N m/rad: drag stiffness between the pointer and the link
const TMAX = 0.01; // N m: largest push from the pointer
const KEY_PUSH = 0.003; // N m: arrow-key push
const FREE_PLAY_S = 3600;

const st = {
  base: 'fig4', custom: null, baseExp: null, baseCompare: true, exp: null, lab: { compare: true },
  speed: '1', window: 'run', anyway: false, running: false, unstable: false, analysis: null,
};
let FIELDS = {}; let NF = 0;
let lab = null; let plots = null; let drawing = null; let twins = []; let drawn = [];
let rig = null; let rigShown = false;
let acc = 0; let lastFrame = 0; let doneShown = false; let readyMark = false;
const drag = { active: false, row: 0, angle: 0, torque: 0 };

// ---- helpers -------------------------------------------------------------------------------

function fieldError(key, msg, warn = false) {
  const inp = $(`c-${key}`); const e = $(`e-${key}`);
  if (inp) inp.setAttribute('aria-invalid', msg && !warn ? 'true' : 'false');
  if (e) { e.textContent = msg || ''; e.classList.toggle('warn', !!warn); }
}
function clearErrors() { for (const c of CONTROLS) fieldError(c.key, ''); $('form-msg').textContent = ''; }
function formMsg(msg) { $('form-msg').textContent = msg; }
function fileMsg(msg, error = false) { const m = $('file-msg'); m.textContent = msg; m.classList.toggle('error', error); }
function isFree(e) { return e.duration_s >= 600; }
function configJson(e = st.exp, labOpt = st.lab) {
  return JSON.stringify({ ...e, compare: !!labOpt.compare, sweep_twins: !!labOpt.sweep, history_s: Math.min(e.duration_s, 120) });
}

// ---- form ----------------------------------------------------------------------------------

function fillForm() {
  for (const c of CONTROLS) {
    const el = $(`c-${c.key}`);
    if (!el) continue;
    el.value = c.get(st.exp, st.lab);
    fieldError(c.key, '');
  }
  $('c-law').querySelector('option[value="sweep"]').disabled = !(st.exp.sweep?.dob_bandwidths_rad_s?.length);
  const kind = st.exp.reference.kind;
  for (const f of document.querySelectorAll('#controls .field[data-for]')) f.hidden = !f.dataset.for.split(' ').includes(kind);
  for (const u of document.querySelectorAll('#controls .unit')) u.textContent = refUnit(st.exp).name;
  const sw = $('sweep-presets');
  sw.replaceChildren();
  const bws = st.exp.sweep?.dob_bandwidths_rad_s || [];
  if (bws.length) {
    const lbl = document.createElement('span'); lbl.className = 'msg'; lbl.textContent = 'paper sweep:'; sw.append(lbl);
    for (const g of bws) {
      const b = document.createElement('button'); b.type = 'button'; b.textContent = String(g);
      b.title = `Set g = ${g} rad/s`; b.addEventListener('click', () => { $('c-g').value = String(g); change('g', String(g)); });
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
function applyLive(key, cand, labOpt) {
  if (!lab || lab.done() || lab.samplesDone() === 0 || !(LIVE_CTL.has(key) || LIVE_REF.has(key))) return false;
  if (key === 'g' && labOpt.sweep) return false; // sweep twins keep their own g: nothing to change live
  if (LIVE_CTL.has(key)) {
    let a = null;
    try { a = JSON.parse(analyze(configJson(cand, labOpt))); } catch { return false; }
    if (!a.stable && !st.anyway) return false; // restart: blocked behind "run anyway"
  }
  const before = CONTROL[key].get(st.exp, st.lab);
  try {
    if (LIVE_CTL.has(key)) lab.setController(JSON.stringify(cand.controller));
    else lab.setReference(JSON.stringify(cand.reference));
  } catch (err) {
    const msg = String(err.message || err);
    fieldError(controlForPath(msg.split(':')[0]) || key, msg);
    return true;
  }
  st.exp = cand; st.lab = labOpt;
  fillForm();
  updateAnalysis();
  updateURL();
  const t = lab.time();
  const label = `${key} ${before} → ${CONTROL[key].get(st.exp, st.lab)}`;
  plots.mark(t, key);
  const li = document.createElement('li');
  li.dataset.t = String(t); li.dataset.key = key;
  li.textContent = `t = ${t.toFixed(3)} s: ${label} (live, the run goes on)`;
  $('live-log').append(li);
  $('live-log').hidden = false;
  return true;
}

/**
 * A setting changed: check it (field, then whole experiment, then stability); apply it live to a
 * running simulation where possible, else restart.
 */
function change(key, value) {
  // Enter and then blur both report a change: the second (same value) must not restart the run.
  if (lab && !lab.done() && CONTROL[key].get(st.exp, st.lab) === String(value).trim()) {
    if (!$(`e-${key}`)?.classList.contains('warn')) fieldError(key, ''); // keep a stability warning
    return true;
  }
  const cand = clone(st.exp); const labOpt = { ...st.lab };
  try { CONTROL[key].set(cand, value, labOpt); } catch (err) { fieldError(key, err.message); return false; }
  try { validate(configJson(cand, labOpt)); } catch (err) {
    const msg = String(err.message || err);
    const target = controlForPath(msg.split(':')[0]) || key;
    fieldError(target, msg);
    if (target !== key) fieldError(key, `refused: see ${target}`);
    return false;
  }
  if (applyLive(key, cand, labOpt)) return true;
  st.exp = cand; st.lab = labOpt;
  if (key === 'g' || key === 'poles' || key === 'obs' || key === 'design' || key === 'vel') st.anyway = false;
  fillForm();
  restart(st.running || !lab || lab.done());
  return true;
}

function updateAnalysis() {
  const box = $('analysis');
  let a;
  try { a = JSON.parse(analyze(configJson())); } catch (err) { box.textContent = `analysis failed: ${err.message}`; st.unstable = false; return; }
  st.analysis = a;
  st.unstable = !a.stable;
  const ms = a.max_stable_bandwidth;
  const lim = ms.max_stable == null ? 'none (unstable even at 1 rad/s)' : ms.beyond_range ? `above ${ms.scanned_to} rad/s` : `${fmtNum(ms.max_stable)} rad/s`;
  const slow = a.closed_loop_poles.slice(-3).map((p) => (p.im ? `${fmtNum(p.re)}±${fmtNum(Math.abs(p.im))}j` : fmtNum(p.re))).join(', ');
  box.className = 'analysis' + (st.unstable ? ' unstable' : '');
  box.innerHTML = '';
  box.append(`Sampled closed loop (${a.observer} observer, ${1 / a.ts_s} Hz): spectral radius ${a.spectral_radius.toFixed(5)} – ${a.stable ? 'stable' : 'UNSTABLE'}. `
    + `Largest stable g for these poles: ${lim}. Slowest closed-loop poles: ${slow} rad/s. K = [${a.gain.map((k) => k.toFixed(4)).join(', ')}].`);
  $('anyway-box').hidden = !st.unstable;
  $('c-anyway').checked = st.anyway;
  if (st.unstable) fieldError('g', `the sampled loop is unstable at g = ${fmtNum(a.dob_bandwidth_rad_s)} rad/s (largest stable: ${lim}); tick "run anyway" to see it diverge`, true);
}

// ---- runs ----------------------------------------------------------------------------------

function restart(run = true) {
  if (lab) { lab.free(); lab = null; }
  if (plots) { plots.destroy(); plots = null; }
  clearErrors();
  updateAnalysis();
  try { lab = new Lab(configJson()); } catch (err) { formMsg(`cannot run: ${err.message}`); return; }
  twins = Array.from(lab.twins());
  const win = st.window === 'run' && isFree(st.exp) ? '10' : st.window;
  plots = new Plots($('plots'), { twins, fields: FIELDS, mode: st.exp.controller.mode, ts: lab.sampleTime(), total: lab.totalSamples(), window: win });
  // The drawing shows at most two actuators (a sweep: the lowest and the highest g).
  drawn = twins.length <= 2 ? twins : [twins[0], twins[twins.length - 1]];
  drawing.layout(drawn, drawn.map((t) => twinColor(t, twins.indexOf(t))));
  acc = 0; doneShown = false;
  $('metrics').replaceChildren();
  $('live-log').replaceChildren(); $('live-log').hidden = true;
  document.body.dataset.runs = String(Number(document.body.dataset.runs || 0) + 1);
  renderCaption();
  renderCsvButtons();
  updateURL();
  st.running = run && !(st.unstable && !st.anyway);
  setRunState();
  drawState();
  plots.redraw();
}

function setRunState() {
  const rs = $('runstate');
  rs.className = '';
  $('run').textContent = st.running ? 'Pause' : 'Run';
  $('run').setAttribute('aria-pressed', String(st.running));
  if (!lab) { rs.textContent = 'no run'; return; }
  if (lab.done()) { rs.textContent = 'done'; rs.className = 'done'; $('run').textContent = 'Run again'; return; }
  if (st.unstable && !st.anyway) { rs.textContent = 'blocked: unstable setting (tick "run anyway")'; rs.className = 'diverged'; return; }
  const div = twins.filter((t) => lab.diverged(t));
  if (div.length) { rs.textContent = `diverged: ${div.join(', ')}`; rs.className = 'diverged'; }
  else rs.textContent = st.running ? (isFree(st.exp) ? 'free play' : 'running') : 'paused';
}

function consume() {
  const batches = twins.map((t) => lab.batch(t));
  plots.append(batches, NF);
}

function showTab(rigTab) {
  rigShown = rigTab;
  $('rig').hidden = !rigTab; document.querySelector('main').hidden = rigTab;
  $('tab-rig').setAttribute('aria-pressed', String(rigTab)); $('tab-rig').setAttribute('aria-selected', String(rigTab));
  $('tab-sim').setAttribute('aria-pressed', String(!rigTab)); $('tab-sim').setAttribute('aria-selected', String(!rigTab));
  if (rigTab) {
    if (st.running) { st.running = false; setRunState(); } // the simulation waits while the rig is shown
    rig.show();
    rig.resize($('rig-plots').clientWidth);
  }
}

function frame(now) {
  if (rigShown) { rig.frame(); lastFrame = now; requestAnimationFrame(frame); return; }
  const dt = Math.min(0.1, (now - (lastFrame || now)) / 1000);
  lastFrame = now;
  if (lab && st.running && !lab.done()) {
    if (drag.active) applyDrag();
    const ts = lab.sampleTime();
    if (st.speed === 'max') {
      const t0 = performance.now();
      while (performance.now() - t0 < 14 && !lab.done()) { if (lab.step(1000) === 0) break; consume(); }
    } else {
      acc += (dt * Number(st.speed)) / ts;
      let n = Math.floor(acc); acc -= n;
      n = Math.min(n, 40000);
      if (n > 0) { lab.step(n); consume(); }
    }
    if (lab.done()) { st.running = false; plots.finish(); }
    setRunState();
  }
  if (lab) {
    drawState();
    plots.redraw();
    if (!readyMark) { readyMark = true; performance.mark('sea-first-plot'); document.body.dataset.ready = '1'; }
    if (lab.done() && !doneShown) { doneShown = true; renderMetrics(); setRunState(); }
  }
  requestAnimationFrame(frame);
}

function drawState() {
  const states = drawn.map((t) => {
    const v = lab.last(t);
    const pos = st.exp.controller.mode === 'position';
    return { q1: v[FIELDS.q1], q2: v[FIELDS.q2], r: pos ? v[FIELDS.r] : null, force: v[FIELDS.spring_force], ext: v[FIELDS.ext_link],
      contact: st.exp.plant.contact || null, diverged: lab.diverged(t) };
  });
  drawing.draw(states, { active: drag.active, torque: drag.torque });
  const q2 = states[0].q2;
  $('clock').textContent = `t = ${lab.time().toFixed(3)} s`;
  $('clock').dataset.t = String(lab.time());
  const r = $('q2-readout'); r.dataset.value = String(q2); r.textContent = `q2 (${drawn[0].toUpperCase()}) = ${q2.toFixed(4)} rad`;
  const c = $('sea');
  const tip = drawing.tip(0, q2); c.dataset.tipX = tip.x.toFixed(1); c.dataset.tipY = tip.y.toFixed(1);
}

// ---- caption, metrics, files ---------------------------------------------------------------

function renderCaption() {
  const e = st.exp; const cap = $('caption');
  cap.replaceChildren();
  const h = document.createElement('h2');
  h.textContent = isFree(e) ? `Free play (from ${st.base === 'custom' ? e.name : st.base})` : `${e.name}: ${e.description}`;
  cap.append(h);
  if (e.notes) { const p = document.createElement('p'); p.textContent = e.notes; cap.append(p); }
  for (const b of document.querySelectorAll('#experiments button')) b.setAttribute('aria-pressed', String(b.dataset.name === st.base && !isFree(e)));
  $('free-play').setAttribute('aria-pressed', String(isFree(e)));
}

const METRIC_ROWS = [
  ['stable', 'stable'], ['rms_error', 'rms error'], ['max_abs_error', 'max |error|'], ['steady_state_error', 'steady-state error (last 1 s)'],
  ['steady_state_p2p', 'steady-state p2p'], ['control_effort', 'control effort (N m rms)'], ['u_noise', 'u noise (N m)'],
  ['estimate_error_matched', 'estimate error τm (N m)'], ['estimate_error_mismatched', 'estimate error τmis (N m)'], ['samples', 'samples'],
];

function renderMetrics() {
  const m = JSON.parse(lab.metrics());
  const unit = st.exp.controller.mode === 'force' ? 'N m' : 'rad';
  const t = document.createElement('table'); t.id = 'metrics-table';
  const cap = document.createElement('caption'); cap.textContent = `Measured (errors in ${unit})`; t.append(cap);
  const head = t.insertRow(); head.append(th('metric'), ...twins.map((l) => th(l.toUpperCase())));
  const row = (label, key, get) => {
    const r = t.insertRow(); r.insertCell().textContent = label;
    for (const l of twins) {
      const v = get(m[l]); const c = r.insertCell();
      c.textContent = fmtNum(v); c.dataset.twin = l; c.dataset.key = key; c.dataset.value = JSON.stringify(v);
    }
  };
  for (const [k, label] of METRIC_ROWS) row(label, k, (x) => x[k]);
  (m[twins[0]].windows || []).forEach((w, i) => {
    row(`window ${w.name} [${w.t0_s}, ${w.t1_s}) s rms`, `windows.${i}.rms_error`, (x) => x.windows[i].rms_error);
    row(`window ${w.name} mean`, `windows.${i}.mean_error`, (x) => x.windows[i].mean_error);
  });
  const pre = document.createElement('details');
  pre.innerHTML = '<summary>metrics JSON</summary>';
  const code = document.createElement('pre'); code.id = 'metrics-json'; code.textContent = JSON.stringify(m, null, 1); pre.append(code);
  $('metrics').replaceChildren(t, pre);
}
function th(s) { const e = document.createElement('th'); e.textContent = s; return e; }

function download(name, text, type) {
  const url = URL.createObjectURL(new Blob([text], { type }));
  const a = document.createElement('a'); a.href = url; a.download = name;
  document.body.append(a); a.click(); a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 5000);
}

function renderCsvButtons() {
  const box = $('csv-buttons'); box.replaceChildren();
  for (const l of twins) {
    const b = document.createElement('button'); b.type = 'button'; b.id = `csv-${l}`;
    b.textContent = `CSV ${l.toUpperCase()}`; b.title = 'Download the samples run so far (one row per 0.5 ms sample)';
    b.addEventListener('click', () => download(`${st.exp.name}-${l}.csv`, lab.csv(l), 'text/csv'));
    box.append(b);
  }
}

function loadExperimentText(text, source) {
  let norm;
  try { norm = validate(text); } catch (err) { fileMsg(`${source}: ${err.message}`, true); return; }
  const obj = JSON.parse(text);
  const compare = typeof obj.compare === 'boolean' ? obj.compare : true;
  delete obj.compare; delete obj.history_s; delete obj.lab;
  st.base = 'custom'; st.custom = JSON.parse(norm); st.baseExp = clone(st.custom); st.exp = clone(st.custom);
  st.baseCompare = compare; st.lab = { compare, sweep: false }; st.anyway = false;
  fillForm();
  restart(true);
  fileMsg(`loaded ${source}`);
}

// ---- URL -----------------------------------------------------------------------------------

function updateURL() {
  const h = '#' + encodeState(st, st.baseExp, st.exp);
  if (location.hash !== h) history.replaceState(null, '', h);
}

function loadBase(name) {
  st.base = name; st.custom = null;
  st.baseExp = JSON.parse(scenario(name));
  st.exp = clone(st.baseExp);
  st.baseCompare = true; st.lab = { compare: true, sweep: false };
}

function fromURL() {
  let d;
  try { d = decodeState(location.hash.slice(1)); } catch (err) { d = decodeState(''); formMsg(`could not read the link: ${err.message}`); }
  try {
    if (d.base === 'custom') {
      validate(JSON.stringify(d.custom));
      st.base = 'custom'; st.custom = d.custom; st.baseExp = clone(d.custom); st.exp = clone(d.custom);
      st.baseCompare = true; st.lab = { compare: true, sweep: false };
    } else loadBase(d.base);
  } catch (err) { formMsg(`unknown experiment in the link (${err.message}); showing fig4`); loadBase('fig4'); }
  const bad = [];
  for (const [k, v] of d.overrides) {
    const cand = clone(st.exp); const labOpt = { ...st.lab };
    try { CONTROL[k].set(cand, v, labOpt); validate(configJson(cand, labOpt)); st.exp = cand; st.lab = labOpt; } catch (err) { bad.push(`${k}: ${err.message}`); }
  }
  st.speed = ['0.1', '0.25', '0.5', '1', '2', '5', '10', 'max'].includes(d.speed) ? d.speed : '1';
  st.window = d.window && ['run', '2', '5', '10', '30'].includes(d.window) ? d.window : 'run';
  st.anyway = d.anyway;
  $('speed').value = st.speed; $('window').value = st.window;
  fillForm();
  if (bad.length) formMsg(`ignored from the link: ${bad.join('; ')}`);
}

// ---- drag and keys -------------------------------------------------------------------------

function pointer(ev) {
  const r = $('sea').getBoundingClientRect();
  return { x: ev.clientX - r.left, y: ev.clientY - r.top };
}
function applyDrag() {
  const q2 = lab.last(drawn[Math.min(drag.row, drawn.length - 1)])[FIELDS.q2];
  drag.torque = Math.max(-TMAX, Math.min(TMAX, KD * (drag.angle - q2)));
  // Re-issued every frame; lasts a little longer than a frame so it is continuous.
  const dur = st.speed === 'max' ? 0.05 : Math.max(0.05, 0.1 * Number(st.speed));
  lab.push(drag.torque, dur);
}
function setupDrag() {
  const c = $('sea');
  c.addEventListener('pointerdown', (ev) => {
    if (!lab) return;
    const p = pointer(ev);
    drag.row = drawing.rowAt(p.y); drag.angle = drawing.angleAt(drag.row, p.x, p.y); drag.active = true;
    c.setPointerCapture(ev.pointerId); c.classList.add('dragging');
    if (!st.running && !lab.done()) { st.running = true; setRunState(); }
    ev.preventDefault();
  });
  c.addEventListener('pointermove', (ev) => {
    if (!drag.active) return;
    const p = pointer(ev); drag.angle = drawing.angleAt(drag.row, p.x, p.y);
  });
  const end = () => {
    if (!drag.active) return;
    drag.active = false; drag.torque = 0; c.classList.remove('dragging');
    if (lab) lab.push(0, 0);
  };
  c.addEventListener('pointerup', end); c.addEventListener('pointercancel', end); c.addEventListener('lostpointercapture', end);
  c.addEventListener('keydown', (ev) => {
    if (!lab) return;
    if (ev.key === 'ArrowRight' || ev.key === 'ArrowLeft') {
      lab.push(ev.key === 'ArrowRight' ? KEY_PUSH : -KEY_PUSH, 0.3); ev.preventDefault();
    } else if (ev.key === ' ') { toggleRun(); ev.preventDefault(); }
  });
}

function toggleRun() {
  if (!lab) return;
  if (lab.done()) { restart(true); return; }
  if (st.unstable && !st.anyway) { setRunState(); return; }
  st.running = !st.running; setRunState();
}

// ---- start ---------------------------------------------------------------------------------

async function main() {
  const wantRig = new URLSearchParams(location.hash.slice(1)).get('tab') === 'rig';
  await init();
  const names = wasmFields(); NF = names.length;
  names.forEach((n, i) => { FIELDS[n] = i; });
  drawing = new SeaDrawing($('sea'));
  const nav = $('experiments');
  for (const s of JSON.parse(scenarios())) {
    const b = document.createElement('button'); b.type = 'button'; b.textContent = s.name; b.dataset.name = s.name;
    b.id = `exp-${s.name}`; b.title = s.description;
    b.addEventListener('click', () => { loadBase(s.name); st.anyway = false; st.window = 'run'; $('window').value = 'run'; fillForm(); restart(true); });
    nav.append(b);
  }
  for (const c of CONTROLS) {
    const el = $(`c-${c.key}`);
    if (!el) continue;
    el.addEventListener('change', () => change(c.key, el.value));
    if (el.tagName === 'INPUT') el.addEventListener('keydown', (ev) => { if (ev.key === 'Enter') { ev.preventDefault(); change(c.key, el.value); } });
  }
  $('controls').addEventListener('submit', (ev) => ev.preventDefault());
  $('c-anyway').addEventListener('change', (ev) => { st.anyway = ev.target.checked; updateURL(); restart(st.anyway); });
  $('run').addEventListener('click', toggleRun);
  $('restart').addEventListener('click', () => restart(true));
  $('speed').addEventListener('change', (ev) => { st.speed = ev.target.value; acc = 0; updateURL(); });
  $('window').addEventListener('change', (ev) => { st.window = ev.target.value; restart(st.running); });
  const freePlay = () => {
    const preset = $('free-preset').value;
    if (preset) { loadBase(preset); st.anyway = false; $('free-preset').value = ''; }
    else if (isFree(st.exp)) { st.running = true; setRunState(); return; }
    if (st.window === 'run') { st.window = '10'; $('window').value = '10'; }
    fillForm();
    $('c-dur').value = String(FREE_PLAY_S);
    if (change('dur', String(FREE_PLAY_S))) { st.running = !(st.unstable && !st.anyway); setRunState(); }
  };
  $('free-play').addEventListener('click', freePlay);
  $('free-preset').addEventListener('change', freePlay);
  $('save-json').addEventListener('click', () => download(`${st.exp.name}.json`, validate(JSON.stringify(st.exp)), 'application/json'));
  $('load-json').addEventListener('change', async (ev) => {
    const f = ev.target.files[0]; if (f) loadExperimentText(await f.text(), f.name); ev.target.value = '';
  });
  $('copy-link').addEventListener('click', async () => {
    updateURL();
    try { await navigator.clipboard.writeText(location.href); fileMsg('link copied'); } catch { fileMsg(`link: ${location.href}`); }
  });
  // drag and drop of experiment files anywhere on the page
  let depth = 0;
  window.addEventListener('dragenter', (ev) => { if (ev.dataTransfer?.types?.includes('Files')) { depth++; $('dropzone').hidden = false; } });
  window.addEventListener('dragleave', () => { depth = Math.max(0, depth - 1); if (!depth) $('dropzone').hidden = true; });
  window.addEventListener('dragover', (ev) => ev.preventDefault());
  window.addEventListener('drop', async (ev) => {
    ev.preventDefault(); depth = 0; $('dropzone').hidden = true;
    const f = ev.dataTransfer?.files?.[0]; if (f) loadExperimentText(await f.text(), f.name);
  });
  // help
  const help = $('help'); let screen = 1;
  const showScreen = () => {
    for (const s of help.querySelectorAll('.help-screen')) s.hidden = Number(s.dataset.screen) !== screen;
    $('help-prev').disabled = screen === 1; $('help-next').disabled = screen === 2;
  };
  $('help-open').addEventListener('click', () => { screen = 1; showScreen(); help.showModal(); });
  $('help-next').addEventListener('click', () => { screen = 2; showScreen(); });
  $('help-prev').addEventListener('click', () => { screen = 1; showScreen(); });
  $('help-close').addEventListener('click', () => help.close());
  window.addEventListener('hashchange', () => { if (location.hash !== '#' + encodeState(st, st.baseExp, st.exp)) { fromURL(); restart(true); } });
  setupDrag();
  mountIdent($('ident'), { identDesign, identSimulate,
    useNominal: (p) => loadExperimentText(JSON.stringify({ ...st.exp, nominal: p }), 'the identified nominal model') });
  new ResizeObserver(() => { if (plots) plots.resize($('plots').clientWidth); }).observe($('plots'));
  new ResizeObserver(() => { if (drawing && drawn.length) { drawing.layout(drawn, drawn.map((t) => twinColor(t, twins.indexOf(t)))); if (lab) drawState(); } }).observe($('sea'));
  fromURL();
  restart(true);
  requestAnimationFrame(frame);
  // Rig mode when served by sea-server.
  if (await detectServer()) {
    rig = new Rig({ Lab, FIELDS, NF });
    window.seaRig = rig; // for tests and the console
    mountIdentRig($('rig-ident'), { rig, identDesign, identCsv, scenario });
    $('tabs').hidden = false;
    $('tab-rig').addEventListener('click', () => showTab(true));
    $('tab-sim').addEventListener('click', () => showTab(false));
    new ResizeObserver(() => { if (rigShown) rig.resize($('rig-plots').clientWidth); }).observe($('rig-plots'));
    // The paper experiments and free play belong to the simulation: they switch back to it.
    for (const id of ['experiments', 'free-play', 'free-preset']) $(id).addEventListener('click', (ev) => { if (rigShown && ev.target.closest('button, select')) showTab(false); }, true);
    if (wantRig) showTab(true);
  }
  // Offline once loaded (not where service workers are unavailable, e.g. file://).
  if ('serviceWorker' in navigator && window.isSecureContext) navigator.serviceWorker.register('sw.js').catch(() => {});
}

window.addEventListener('error', (ev) => formMsg(`error: ${ev.message}`));
main().catch((err) => { formMsg(`the lab could not start: ${err.message || err}`); console.warn(err); });
