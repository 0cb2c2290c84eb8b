// Design view: the four design poles in the s-plane (draggable, keyboard too), the sampled loop's
// equivalent poles, the z-plane eigenvalues with the DOb root locus (g draggable along it), and
// the Bode curves of disturbance -> error for PRC and DFC. Every number comes from sea-core in
// WebAssembly (designView / designLocus / designLoop): the sampled loop that actually runs.
import { pythonScript } from './design-export.js';
import { keepLegible, svgScale } from './legible.js';
import { loopGain, margins, bandwidth } from './design-margins.js';
import { el, fmt, Axes, niceTicks } from './design-axes.js';
import { drawBode, drawTime, drawNyquist } from './design-plots.js';
import { drawLabels, pick, readoutText, dominant } from './design-locus.js';

export const BODE_POINTS = 200; // the page's grid: `sea bode --points 200` gives the same frequencies
const LOCUS_POINTS = 60;
const G_MIN = 1;
const G_MAX = 5000;
const LOOP_FIGURES_MS = 250; // during a drag the time responses, margins and Nyquist are redrawn at most this often
const HOVER_PX = 14; // a pointer this close (screen px) to a locus branch shows its readout
const COMMIT_MS = 200; // during a drag the running simulation takes new settings at most this often
const RESPONSES = [
  ['link_disturbance_to_error', 'link disturbance τmis → error'],
  ['motor_disturbance_to_error', 'motor disturbance τm → error'],
  ['reference_to_output', 'reference → q2'],
  ['link_estimate_over_disturbance', 'estimate / true τmis'],
  ['motor_estimate_over_disturbance', 'estimate / true τm'],
];

const round = (v) => Math.round(v * 10) / 10;
/** The pole list as the Poles field writes it: `-100, -60+40j, -60-40j, -80`. */
export function polesText(poles) {
  return poles.map((p) => (p.im ? `${p.re}${p.im < 0 ? '-' : '+'}${Math.abs(p.im)}j` : `${p.re}`)).join(', ');
}
function normPoles(list) {
  return list.map((p) => (typeof p === 'number' ? { re: p, im: 0 } : { re: p.re, im: p.im || 0 }));
}

export class DesignView {
  /**
   * @param root the section to fill
   * @param api {designView, designLocus, designLoop, getConfig, apply(key, value), sim()}
   */
  constructor(root, api) {
    this.root = root;
    this.api = api;
    this.poles = [];
    this.g = 700;
    this.data = null;
    this.locus = null;
    this.locusKey = '';
    this.dragging = null;
    this.lastCommit = 0;
    this.commitTimer = 0;
    this.selected = 0;
    this.gesture = null;
    this.gestures = 0;
    this.history = []; // [{poles, g}] before each change made in this view (Undo)
    this.updateMs = [];
    this.zoomZ = true;
    this.response = RESPONSES[0][0];
    this.nyqWide = false;
    this.zRead = null;
    this.build();
  }

  build() {
    const r = this.root;
    r.innerHTML = `
<h2>Design view <span class="d-sub">computed from the sampled loop that runs (sea-core in WebAssembly)</span></h2>
<p class="d-hint">Drag a design pole (a conjugate pair moves together; a real pole stays real). Keyboard: Tab to a pole,
 ←/→ move it (Shift: finely), ↑/↓ change the imaginary part of a pair, <kbd>c</kbd> joins a real pole with the nearest other
 real one into a complex pair, <kbd>r</kbd> splits a pair back into two real poles. The running simulation takes the new K live.</p>
<div class="d-grid3">
  <figure class="d-fig"><figcaption>s-plane: design poles <span class="d-key d-design">●</span>, sampled loop's equivalent poles
    ln(z)/Ts <span class="d-key d-sampled">×</span>, state feedback alone sampled <span class="d-key d-sfk">□</span>, stable region shaded</figcaption><svg id="d-splane" viewBox="0 0 420 300" role="group" aria-label="s-plane with the design poles"></svg></figure>
  <figure class="d-fig"><figcaption>z-plane: eigenvalues of the sampled loop (PRC) at g <span class="d-key d-sampled">●</span>, DOb root locus
    for g = ${G_MIN}…${G_MAX} rad/s (blue low g → red high g); drag along it to set g.
    <button type="button" id="d-zoom" aria-pressed="true">zoom near z = 1</button></figcaption>
    <svg id="d-zplane" viewBox="0 0 420 300" role="img" aria-label="z-plane with the unit circle and the DOb root locus, g marked along its branches"></svg>
    <label class="d-g">g <input type="range" id="d-g" min="0" max="1" step="0.001" aria-label="DOb bandwidth g (logarithmic)"> <output id="d-g-out"></output> rad/s</label>
    <output id="d-zread" class="d-zread" aria-live="polite">Point at a branch of the locus (or drag along it, or use the g slider) to read g and the pole there.</output></figure>
  <figure class="d-fig d-wide"><figcaption>Bode: <select id="d-resp" aria-label="Response">${RESPONSES.map(([k, t]) => `<option value="${k}">${t}</option>`).join('')}</select>
    magnitude and phase, <span class="d-key d-prc">PRC</span> <span class="d-key d-dfc">DFC</span> (dashed: g)</figcaption>
    <svg id="d-bode" viewBox="0 0 860 400" role="img" aria-label="Bode magnitude and phase of the selected response, PRC and DFC"></svg></figure>
  <figure class="d-fig"><figcaption>Step response of the designed loop (reference → q2, simulated: truth plant, no disturbances)
    <span class="d-key d-prc">PRC</span> <span class="d-key d-dfc">DFC</span> <span class="d-key">reference dashed</span></figcaption>
    <svg id="d-step" viewBox="0 0 420 240" role="img" aria-label="Step response of the designed loop, PRC and DFC"></svg></figure>
  <figure class="d-fig"><figcaption>Disturbance response of the designed loop: a link-side torque step of <output id="d-dist-nm">–</output> at 0.05 s
    (q2 held at 0, simulated: truth plant) <span class="d-key d-prc">PRC</span> <span class="d-key d-dfc">DFC</span></figcaption>
    <svg id="d-dist" viewBox="0 0 420 240" role="img" aria-label="Disturbance response of the designed loop, PRC and DFC"></svg></figure>
  <figure class="d-fig"><figcaption>Nyquist: L, the loop broken at the plant input (torque), <span class="d-key d-prc">PRC</span> <span class="d-key d-dfc">DFC</span>;
    −1 marked, unit circle dashed (● phase margin), | gain margin, dotted circle radius 1/Ms
    <button type="button" id="d-nyq-wide" aria-pressed="false">wider view</button></figcaption>
    <svg id="d-nyq" viewBox="0 0 420 300" role="img" aria-label="Nyquist plot of the loop broken at the plant input"></svg></figure>
  <figure class="d-fig"><figcaption>Loop figures (linearised sampled loop, opened at the motor torque)</figcaption>
    <table id="d-margins" class="d-margins"></table></figure>
</div>
<p id="d-sf-note" class="d-hint d-note"></p>
<div class="d-readout" aria-live="polite">
  <div>K = <output id="d-K"></output></div>
  <div id="d-stab"></div>
  <div id="d-cross"></div>
  <details class="d-timing"><summary>how fast this view follows a drag</summary>recomputed in <output id="d-ms">–</output> (the last drag step; the median over the drag)</details>
</div>
<div class="d-tools"><button type="button" id="d-pair" title="Join the selected real pole with the nearest other real pole into a complex pair (key c)">Selected pole: make a complex pair</button>
  <button type="button" id="d-real" title="Split the selected complex pair into two real poles (key r)">make real</button>
  <button type="button" id="d-undo" disabled title="Back to the poles and g before the last change in this view">Undo</button>
  <button type="button" id="d-paper" title="The poles and g of the experiment as the paper gives them">Back to the paper's poles</button>
  <button type="button" id="d-export">Export python-control script</button>
  <span id="d-msg" class="msg" role="status"></span></div>`;
    this.s = new Axes(r.querySelector('#d-splane'), 420, 300, { l: 44, r: 8, t: 8, b: 30 });
    this.z = new Axes(r.querySelector('#d-zplane'), 420, 300, { l: 44, r: 8, t: 8, b: 30 });
    // Bode: magnitude above phase in one SVG (one frequency axis, labelled under the phase)
    this.b = new Axes(r.querySelector('#d-bode'), 860, 400, { l: 54, r: 10, t: 8, b: 400 - 190 });
    this.bp = new Axes(this.b.svg, 860, 400, { l: 54, r: 10, t: 200, b: 30 });
    this.st = new Axes(r.querySelector('#d-step'), 420, 240, { l: 50, r: 8, t: 8, b: 30 });
    this.di = new Axes(r.querySelector('#d-dist'), 420, 240, { l: 58, r: 8, t: 8, b: 30 });
    this.ny = new Axes(r.querySelector('#d-nyq'), 420, 300, { l: 44, r: 8, t: 8, b: 30 });
    this.b.logx = true;
    r.querySelector('#d-zoom').addEventListener('click', (ev) => {
      this.zoomZ = !this.zoomZ;
      ev.target.setAttribute('aria-pressed', String(this.zoomZ));
      this.drawZ();
    });
    r.querySelector('#d-resp').addEventListener('change', (ev) => {
      this.response = ev.target.value;
      this.drawBode();
    });
    r.querySelector('#d-nyq-wide').addEventListener('click', (ev) => {
      this.nyqWide = !this.nyqWide;
      ev.target.setAttribute('aria-pressed', String(this.nyqWide));
      this.drawNyquist();
    });
    const gIn = r.querySelector('#d-g');
    // Sliding is one gesture (one change in the run's log) until the slider's change event.
    gIn.addEventListener('input', () => {
      if (this.gesture == null) this.remember();
      this.gesture ??= ++this.gestures;
      this.setG(Math.round(G_MIN * (G_MAX / G_MIN) ** Number(gIn.value)), true);
      this.readAtG();
    });
    gIn.addEventListener('change', () => {
      this.commit(true);
      this.gesture = null;
    });
    r.querySelector('#d-export').addEventListener('click', () => this.exportPython());
    r.querySelector('#d-undo').addEventListener('click', () => this.undo());
    r.querySelector('#d-paper').addEventListener('click', () => this.toPaper());
    r.querySelector('#d-pair').addEventListener('click', () => {
      this.remember();
      if (this.joinComplex(this.selected)) this.poleChanged(true);
      else this.history.pop();
    });
    r.querySelector('#d-real').addEventListener('click', () => {
      this.remember();
      if (this.splitReal(this.selected)) this.poleChanged(true);
      else this.history.pop();
    });
    this.setupSDrag();
    this.setupZDrag();
    // phone widths: labels at their CSS size, pole circles at least 24 px across (a tap target)
    keepLegible(this.s.svg, () => {
      if (this.data) this.drawS();
    });
    keepLegible(this.z.svg);
    keepLegible(this.b.svg);
    keepLegible(this.st.svg);
    keepLegible(this.di.svg);
    keepLegible(this.ny.svg);
    // The view belongs to the simulation: hidden with it while the Rig tab is shown.
    const main = document.querySelector('main');
    if (main)
      new MutationObserver(() => {
        this.root.hidden = main.hidden;
      }).observe(main, { attributes: true, attributeFilter: ['hidden'] });
  }

  /** Settings changed in the app (form, URL, experiment): take them over and redraw. */
  update() {
    if (this.dragging) return;
    const exp = JSON.parse(this.api.getConfig());
    this.poles = normPoles(exp.controller.poles);
    this.g = exp.controller.dob_bandwidth_rad_s;
    this.recompute();
    this.refreshLocus();
    this.scaleS();
    this.drawAll();
  }

  config() {
    const c = JSON.parse(this.api.getConfig());
    c.controller.poles = this.poles.map((p) => (p.im ? { re: p.re, im: p.im } : p.re));
    c.controller.dob_bandwidth_rad_s = this.g;
    return JSON.stringify(c);
  }

  recompute() {
    const t0 = performance.now();
    try {
      this.data = JSON.parse(this.api.designView(this.config(), BODE_POINTS));
      this.error = '';
    } catch (err) {
      this.error = String(err.message || err);
    }
    const ms = performance.now() - t0;
    if (this.dragging) this.updateMs.push(ms);
    this.lastMs = ms;
  }

  refreshLocus() {
    const c = JSON.parse(this.config());
    delete c.controller.dob_bandwidth_rad_s;
    delete c.controller.law;
    const key = JSON.stringify(c.controller) + JSON.stringify(c.nominal);
    if (key === this.locusKey) return;
    this.locusKey = key;
    try {
      this.locus = JSON.parse(this.api.designLocus(this.config(), G_MIN, G_MAX, LOCUS_POINTS));
    } catch (err) {
      this.locus = null;
      this.error = String(err.message || err);
    }
  }

  /** Sends the current poles / g to the app (the live-settings path), throttled during a drag. */
  commit(now = false) {
    clearTimeout(this.commitTimer);
    const go = () => {
      this.lastCommit = performance.now();
      const cur = JSON.parse(this.api.getConfig()).controller;
      const want = polesText(this.poles);
      const g = this.g; // applying the poles redraws this view from the app's settings
      // a drag is one change: its commits carry the drag's number (one log line, one mark)
      const gesture = this.gesture;
      if (polesText(normPoles(cur.poles)) !== want) this.api.apply('poles', want, gesture);
      if (cur.dob_bandwidth_rad_s !== g) this.api.apply('g', String(g), gesture);
      this.root.dataset.commits = String(Number(this.root.dataset.commits || 0) + 1);
    };
    const wait = COMMIT_MS - (performance.now() - this.lastCommit);
    if (now || wait <= 0) go();
    else this.commitTimer = setTimeout(go, wait);
  }

  // ---- poles ----------------------------------------------------------------------------------

  partner(i) {
    const p = this.poles[i];
    if (!p.im) return -1;
    let best = -1;
    let d = Infinity;
    this.poles.forEach((q, j) => {
      if (j !== i && q.im && Math.sign(q.im) !== Math.sign(p.im)) {
        const dd = Math.abs(q.re - p.re) + Math.abs(q.im + p.im);
        if (dd < d) {
          d = dd;
          best = j;
        }
      }
    });
    return best;
  }
  movePole(i, re, im) {
    re = Math.min(-1, round(re));
    const p = this.poles[i];
    const j = this.partner(i);
    if (j < 0) {
      p.re = re;
      return;
    }
    const a = Math.max(0.1, round(Math.abs(im)));
    const s = Math.sign(p.im) || 1;
    p.re = re;
    p.im = s * a;
    this.poles[j].re = re;
    this.poles[j].im = -s * a;
  }
  joinComplex(i) {
    const p = this.poles[i];
    if (p.im) return false;
    let best = -1;
    let d = Infinity;
    this.poles.forEach((q, j) => {
      if (j !== i && !q.im && Math.abs(q.re - p.re) < d) {
        d = Math.abs(q.re - p.re);
        best = j;
      }
    });
    if (best < 0) return false;
    const re = round((p.re + this.poles[best].re) / 2);
    const im = Math.max(0.1, round(0.3 * Math.abs(re)));
    p.re = re;
    p.im = im;
    this.poles[best].re = re;
    this.poles[best].im = -im;
    return true;
  }
  splitReal(i) {
    const j = this.partner(i);
    if (j < 0) return false;
    const re = this.poles[i].re;
    this.poles[i].im = 0;
    this.poles[j].im = 0;
    this.poles[j].re = re;
    return true;
  }
  /** Keeps the poles and g as they are now, for Undo. */
  remember() {
    this.history.push({ poles: this.poles.map((p) => ({ ...p })), g: this.g });
    if (this.history.length > 100) this.history.shift();
    this.syncUndo();
  }
  syncUndo() {
    const b = this.root.querySelector('#d-undo');
    b.disabled = !this.history.length;
    this.root.dataset.undo = String(this.history.length);
  }
  /** Sets poles and g (Undo, the paper's) and sends them to the run. */
  restore({ poles, g }) {
    this.poles = poles.map((p) => ({ ...p }));
    this.g = g;
    this.recompute();
    this.refreshLocus();
    this.scaleS();
    this.drawAll();
    this.commit(true);
  }
  undo() {
    const h = this.history.pop();
    this.syncUndo();
    if (h) this.restore(h);
  }
  toPaper() {
    const p = this.api.paper?.();
    if (!p) return;
    this.remember();
    this.restore({ poles: normPoles(p.poles), g: p.g });
  }

  poleChanged(final) {
    this.recompute();
    if (final) {
      this.refreshLocus();
      this.scaleS();
    }
    this.drawAll();
    this.commit(final);
  }

  setupSDrag() {
    const svg = this.s.svg;
    svg.addEventListener('pointerdown', (ev) => {
      const t = ev.target.closest('[data-pole]');
      if (!t) return;
      this.remember();
      this.dragging = { kind: 'pole', i: Number(t.dataset.pole) };
      this.updateMs = [];
      this.selected = this.dragging.i;
      this.gesture = ++this.gestures;
      svg.setPointerCapture(ev.pointerId);
      ev.preventDefault();
    });
    svg.addEventListener('pointermove', (ev) => {
      if (this.dragging?.kind !== 'pole') return;
      const { x, y } = this.s.at(ev);
      this.movePole(this.dragging.i, x, y);
      this.poleChanged(false);
    });
    const end = () => {
      if (this.dragging?.kind !== 'pole') return;
      this.dragging = null;
      this.poleChanged(true);
      this.gesture = null;
      this.reportMs();
    };
    svg.addEventListener('pointerup', end);
    svg.addEventListener('pointercancel', end);
    svg.addEventListener('keydown', (ev) => {
      const t = ev.target.closest('[data-pole]');
      if (!t) return;
      const i = Number(t.dataset.pole);
      const p = this.poles[i];
      const f = ev.shiftKey ? 1.01 : 1.05;
      let done = true;
      this.remember();
      if (ev.key === 'ArrowLeft') this.movePole(i, p.re * f, p.im);
      else if (ev.key === 'ArrowRight') this.movePole(i, p.re / f, p.im);
      else if (ev.key === 'ArrowUp' && p.im) this.movePole(i, p.re, Math.abs(p.im) * f + 0.5);
      else if (ev.key === 'ArrowDown' && p.im) this.movePole(i, p.re, Math.abs(p.im) / f);
      else if (ev.key === 'c') done = this.joinComplex(i);
      else if (ev.key === 'r') done = this.splitReal(i);
      else done = false;
      if (!done) {
        this.history.pop();
        this.syncUndo();
        return;
      }
      ev.preventDefault();
      this.selected = i;
      this.poleChanged(true);
      this.s.svg.querySelector(`[data-pole="${i}"]`)?.focus();
    });
  }

  // ---- g along the locus ----------------------------------------------------------------------

  setG(g, live) {
    this.g = Math.max(G_MIN, Math.min(G_MAX, g));
    this.recompute();
    this.drawAll();
    if (live) this.commit(false);
  }
  setupZDrag() {
    const svg = this.z.svg;
    // A drag (mouse or touch) sets g to the locus point under the pointer and reads it out.
    const set = (ev) => {
      if (!this.locus) return;
      const p = pick(this.z, this.locus, ev);
      if (!p) return;
      this.setG(Math.round(p.g), true);
      this.showRead(p.g, p.z);
    };
    svg.addEventListener('pointerdown', (ev) => {
      this.remember();
      this.dragging = { kind: 'g' };
      this.updateMs = [];
      this.gesture = ++this.gestures;
      svg.setPointerCapture(ev.pointerId);
      set(ev);
      ev.preventDefault();
    });
    svg.addEventListener('pointermove', (ev) => {
      if (this.dragging?.kind === 'g') {
        set(ev);
        return;
      }
      // Hover: the branch point nearest the pointer, if near enough; nothing changes.
      const p = this.locus && pick(this.z, this.locus, ev, HOVER_PX);
      if (p) this.showRead(p.g, p.z);
    });
    const end = () => {
      if (this.dragging?.kind !== 'g') return;
      this.dragging = null;
      this.commit(true);
      this.gesture = null;
      this.reportMs();
      this.drawAll();
    };
    svg.addEventListener('pointerup', end);
    svg.addEventListener('pointercancel', end);
  }

  /** The readout of eigenvalue z at gain g, and its ring on the z-plane. */
  showRead(g, z) {
    this.zRead = { g, z };
    const out = this.root.querySelector('#d-zread');
    out.textContent = readoutText(g, z, this.data?.ts_s ?? 5e-4);
    out.dataset.g = String(g);
    out.dataset.z = JSON.stringify(z);
    this.drawZRead();
  }
  /** After a g change from the slider (keyboard): the branch pole nearest the unit circle at that g. */
  readAtG() {
    if (!this.locus) return;
    const d = dominant(this.locus, this.g);
    // the eigenvalue of the loop at exactly this g nearest the locus' branch point
    const ev = this.data?.sampled.prc.z || [];
    const z = ev.length
      ? ev.reduce((a, q) =>
          Math.hypot(q[0] - d.z[0], q[1] - d.z[1]) < Math.hypot(a[0] - d.z[0], a[1] - d.z[1]) ? q : a,
        )
      : d.z;
    this.showRead(this.g, z);
  }
  drawZRead() {
    const A = this.z;
    A.svg.querySelector('.d-zring')?.remove();
    if (!this.zRead) return;
    const [re, im] = this.zRead.z;
    if (re < A.x0 || re > A.x1 || im < A.y0 || im > A.y1) return;
    el('circle', { cx: A.X(re), cy: A.Y(im), r: 7, class: 'd-zring' }, A.svg);
  }

  reportMs() {
    const v = [...this.updateMs].sort((a, b) => a - b);
    if (!v.length) return;
    const med = v[Math.floor(v.length / 2)];
    this.root.querySelector('#d-ms').textContent =
      `${this.lastMs.toFixed(1)} ms; median ${med.toFixed(1)} ms over ${v.length} steps`;
    this.root.dataset.medianMs = med.toFixed(2);
  }

  // ---- drawing --------------------------------------------------------------------------------

  scaleS() {
    const d = this.poles.map((p) => Math.abs(p.re));
    const sp = (this.data?.sampled.prc.s || [])
      .filter((p) => Math.abs(p.re) < 3 * Math.max(...d))
      .map((p) => Math.abs(p.re));
    const xmax = 1.3 * Math.max(50, ...d, ...sp);
    const imax = Math.max(
      ...this.poles.map((p) => Math.abs(p.im)),
      ...(this.data?.sampled.prc.s || []).filter((p) => Math.abs(p.re) < xmax).map((p) => Math.abs(p.im)),
    );
    const ymax = Math.max(0.5 * xmax, 1.3 * imax);
    this.s.set(-xmax, 0.12 * xmax, -ymax, ymax);
  }

  drawAll() {
    this.drawS();
    this.drawZ();
    this.drawBode();
    this.drawReadout();
    // the step response and the margins (~40 ms) follow a drag at most every LOOP_FIGURES_MS
    const now = performance.now();
    if (!this.dragging || !(now - (this.lastFigures || 0) < LOOP_FIGURES_MS)) {
      this.lastFigures = now;
      this.drawStep();
      this.drawDisturbance();
      this.drawMargins();
      this.drawNyquist();
    }
  }

  /** The step response of the designed loop (simulated by the app: api.stepResponse). */
  drawStep() {
    let r = null;
    try {
      r = this.api.stepResponse?.(this.config());
    } catch (err) {
      r = null;
      this.stepError = String(err.message || err);
    }
    this.step = r;
    const amp = r ? Math.abs(r.amplitude) : 0;
    drawTime(this.st, r && { ...r, ref: r.r }, r && [-2 * amp, 3 * amp]);
    if (!r) return;
    const svg = this.st.svg;
    svg.dataset.overshootPrc = String(r.figures.prc.overshoot);
    svg.dataset.overshootDfc = String(r.figures.dfc.overshoot);
    svg.setAttribute(
      'aria-label',
      `Step response of the designed loop: ${['prc', 'dfc'].map((l) => `${l.toUpperCase()} overshoot ${fmt(r.figures[l].overshoot)} %, settling ${r.figures[l].settle == null ? 'not within the window' : `${fmt(r.figures[l].settle)} s`}`).join('; ')}`,
    );
  }

  /** The response to a link-side disturbance step (sea-core's Simulation in wasm: designDisturbance). */
  drawDisturbance() {
    let r = null;
    try {
      r = this.api.designDisturbance ? JSON.parse(this.api.designDisturbance(this.config())) : null;
    } catch (err) {
      r = null;
      this.disturbanceError = String(err.message || err);
    }
    this.disturbance = r;
    drawTime(this.di, r);
    const svg = this.di.svg;
    svg.dataset.updates = String(Number(svg.dataset.updates || 0) + 1);
    if (!r) return;
    this.root.querySelector('#d-dist-nm').textContent = `${fmt(r.torque_nm * 1e3)} mN m`;
    const u = r.unit.startsWith('q2') ? 'rad' : 'N m';
    svg.setAttribute(
      'aria-label',
      `Disturbance response of the designed loop: ${['prc', 'dfc'].map((l) => `${l.toUpperCase()} peak ${fmt(r.figures[l].peak)} ${u} after ${fmt(r.figures[l].peak_t_s)} s, ${fmt(r.figures[l].final)} ${u} at the end`).join('; ')}`,
    );
  }

  /** Nyquist plot of the loop broken at the plant input (L of drawMargins). */
  drawNyquist() {
    drawNyquist(this.ny, this.L, this.figures, this.nyqWide);
  }

  /** Gain and phase margins, Ms and bandwidth of PRC and DFC (design-margins.js). */
  drawMargins() {
    const T = this.root.querySelector('#d-margins');
    T.replaceChildren();
    const d = this.data;
    this.L = null;
    if (!d) return;
    let loop = null;
    try {
      loop = JSON.parse(this.api.designLoop(this.config()));
    } catch {
      return;
    }
    const w = d.frequencies_rad_s;
    const ref = d.responses?.reference_to_output;
    const out = {};
    this.L = {};
    for (const law of ['prc', 'dfc']) {
      this.L[law] = loopGain(loop[law], loop.ts_s, w);
      const m = margins(this.L[law], w);
      out[law] = {
        ...m,
        bandwidth_rad_s: ref ? bandwidth(ref[law].magnitude, w) : null,
        overshoot_pct: this.step?.figures[law].overshoot ?? null,
        settling_s: this.step?.figures[law].settle ?? null,
      };
    }
    this.figures = out;
    this.root.dataset.figures = JSON.stringify(out);
    const f = (v, u = '') => (v == null || !Number.isFinite(v) ? '–' : `${fmt(+v.toPrecision(3))}${u}`);
    const rows = [
      ['', 'PRC', 'DFC'],
      [
        'gain margin (smallest)',
        ...['prc', 'dfc'].map((l) =>
          out[l].gain_margin_db == null
            ? 'no phase crossover'
            : `${f(out[l].gain_margin_db, ' dB')} at ${f(out[l].phase_crossover_rad_s)} rad/s`,
        ),
      ],
      [
        'phase margin (smallest)',
        ...['prc', 'dfc'].map((l) =>
          out[l].phase_margin_deg == null
            ? 'no crossover'
            : `${f(out[l].phase_margin_deg, '°')} at ${f(out[l].gain_crossover_rad_s)} rad/s`,
        ),
      ],
      ['peak sensitivity Ms', ...['prc', 'dfc'].map((l) => `${f(out[l].ms)} at ${f(out[l].ms_rad_s)} rad/s`)],
      ['bandwidth (reference → q2, −3 dB)', ...['prc', 'dfc'].map((l) => f(out[l].bandwidth_rad_s, ' rad/s'))],
      ['step overshoot', ...['prc', 'dfc'].map((l) => f(out[l].overshoot_pct, ' %'))],
      [
        'step settling (2 %)',
        ...['prc', 'dfc'].map((l) => (out[l].settling_s == null ? 'not within 1.5 s' : f(out[l].settling_s, ' s'))),
      ],
    ];
    rows.forEach((row, i) => {
      const tr = T.insertRow();
      row.forEach((c) => {
        const x = document.createElement(i ? 'td' : 'th');
        x.textContent = c;
        tr.append(x);
      });
    });
  }

  drawS() {
    const A = this.s;
    const svg = A.svg;
    // A redraw replaces the pole circles: the one with the keyboard focus gets it back.
    const focused = svg.contains(document.activeElement) ? document.activeElement.dataset?.pole : undefined;
    svg.replaceChildren();
    const g = el('g', {}, svg);
    el(
      'rect',
      { x: A.X(A.x0), y: A.Y(A.y1), width: A.X(0) - A.X(A.x0), height: A.Y(A.y0) - A.Y(A.y1), class: 'd-stable' },
      g,
    );
    A.ticks(g, niceTicks(A.x0, A.x1), niceTicks(A.y0, A.y1));
    A.frame(g, 'Re s (rad/s)', 'Im s (rad/s)');
    el('line', { x1: A.X(0), x2: A.X(0), y1: A.Y(A.y0), y2: A.Y(A.y1), class: 'd-axis' }, g);
    el('line', { x1: A.X(A.x0), x2: A.X(A.x1), y1: A.Y(0), y2: A.Y(0), class: 'd-axis' }, g);
    const inView = (p) => p.re >= A.x0 && p.re <= A.x1 && p.im >= A.y0 && p.im <= A.y1;
    const sp = this.data?.sampled.prc.s || [];
    for (const p of sp.filter(inView)) {
      const x = A.X(p.re);
      const y = A.Y(p.im);
      el(
        'path',
        { d: `M${x - 4},${y - 4}L${x + 4},${y + 4}M${x - 4},${y + 4}L${x + 4},${y - 4}`, class: 'd-sampled-x' },
        g,
      );
    }
    // The state feedback alone, sampled (exact states, no observer): where ZOH moves the design poles.
    for (const p of (this.data?.state_feedback_poles || []).filter(inView)) {
      el('rect', { x: A.X(p.re) - 4, y: A.Y(p.im) - 4, width: 8, height: 8, class: 'd-sf' }, g);
    }
    const out = sp.length - sp.filter(inView).length;
    if (out)
      el('text', { x: A.pad.l + 4, y: A.pad.t + 12, class: 'd-tick' }, g).textContent =
        `${out} faster loop poles (observer, filters) left of the view`;
    this.poles.forEach((p, i) => {
      const c = el(
        'circle',
        {
          cx: A.X(p.re),
          cy: A.Y(p.im),
          r: Math.max(7, 12.5 / svgScale(A.svg)),
          class: 'd-pole' + (i === this.selected ? ' sel' : ''),
          'data-pole': i,
          tabindex: 0,
          role: 'slider',
          'aria-label': `design pole ${i + 1}: ${p.im ? `${p.re} ${p.im < 0 ? '−' : '+'} ${Math.abs(p.im)}j` : p.re} rad/s${p.im ? ' (conjugate pair)' : ' (real)'}`,
          'aria-valuenow': p.re,
          'aria-valuetext': `${p.re}${p.im ? ` ± ${Math.abs(p.im)}j` : ''} rad/s`,
        },
        g,
      );
      c.dataset.re = String(p.re);
      c.dataset.im = String(p.im);
      if (String(i) === focused) c.focus();
    });
  }

  drawZ() {
    const A = this.z;
    const svg = A.svg;
    svg.replaceChildren();
    const g = el('g', {}, svg);
    if (this.zoomZ) A.set(0.55, 1.1, -0.28, 0.28);
    else A.set(-1.4, 1.4, -1.05, 1.05);
    A.ticks(g, niceTicks(A.x0, A.x1, 4), niceTicks(A.y0, A.y1, 4));
    A.frame(g, 'Re z', 'Im z');
    const clip = el('clipPath', { id: 'd-zclip' }, g);
    el('rect', { x: A.pad.l, y: A.pad.t, width: A.w - A.pad.l - A.pad.r, height: A.h - A.pad.t - A.pad.b }, clip);
    const inner = el('g', { 'clip-path': 'url(#d-zclip)' }, g);
    let d = '';
    for (let k = 0; k <= 720; k++) {
      const t = (k / 720) * 2 * Math.PI;
      d += `${k ? 'L' : 'M'}${A.X(Math.cos(t)).toFixed(1)},${A.Y(Math.sin(t)).toFixed(1)}`;
    }
    el('path', { d: d + 'Z', class: 'd-unit' }, inner);
    if (this.locus) {
      // The locus layer (about 1300 dots) only changes with the locus or the zoom: built once, reused.
      if (this.locusLayer?.locus !== this.locus || this.locusLayer?.zoom !== this.zoomZ) {
        const layer = el('g', { class: 'd-locus-layer' });
        const n = this.locus.points.length;
        this.locus.points.forEach((p, k) => {
          const f = k / (n - 1);
          const col = `rgb(${Math.round(40 + 200 * f)},70,${Math.round(240 - 200 * f)})`;
          for (const [re, im] of p.z)
            el('circle', { cx: A.X(re), cy: A.Y(im), r: 1.6, fill: col, class: 'd-locus' }, layer);
        });
        drawLabels(A, this.locus, layer);
        this.locusLayer = { locus: this.locus, zoom: this.zoomZ, layer };
      }
      inner.append(this.locusLayer.layer);
    }
    for (const [re, im] of this.data?.sampled.prc.z || [])
      el('circle', { cx: A.X(re), cy: A.Y(im), r: 4.5, class: 'd-eig' }, inner);
    const gIn = this.root.querySelector('#d-g');
    gIn.value = String(Math.log(this.g / G_MIN) / Math.log(G_MAX / G_MIN));
    this.root.querySelector('#d-g-out').textContent = String(this.g);
    this.drawZRead();
  }

  drawBode() {
    drawBode(this.b, this.bp, this.data, this.response, this.g);
  }

  drawReadout() {
    const d = this.data;
    const R = this.root;
    this.drawSfNote();
    R.dataset.poles = polesText(this.poles);
    R.dataset.g = String(this.g);
    if (!d) {
      R.querySelector('#d-stab').textContent = this.error;
      return;
    }
    R.querySelector('#d-K').textContent = `[${d.K.map((k) => k.toFixed(4)).join(', ')}]`;
    R.querySelector('#d-K').dataset.k = JSON.stringify(d.K);
    const s = d.sampled;
    R.querySelector('#d-stab').textContent =
      `g = ${this.g} rad/s: spectral radius PRC ${s.prc.spectral_radius.toFixed(5)} (${s.prc.stable ? 'stable' : 'UNSTABLE'}), ` +
      `DFC ${s.dfc.spectral_radius.toFixed(5)} (${s.dfc.stable ? 'stable' : 'UNSTABLE'}).${this.error ? ` ${this.error}` : ''}`;
    const cr = this.locus?.crossings || [];
    R.querySelector('#d-cross').textContent = !this.locus
      ? ''
      : cr.length
        ? `DOb root locus (PRC): ${cr.map((c) => `${c.loses_stability ? 'leaves' : 'enters'} the unit circle at g = ${c.g_rad_s.toFixed(1)} rad/s`).join('; ')}.`
        : `DOb root locus (PRC): no unit-circle crossing for g = ${G_MIN}…${G_MAX} rad/s (${this.locus.points[0].spectral_radius < 1 ? 'stable' : 'unstable'} throughout).`;
  }

  /** What the □ markers are and why they are not at the design poles (issue 24). */
  drawSfNote() {
    const n = this.root.querySelector('#d-sf-note');
    const sf = this.data?.state_feedback_poles;
    if (!sf?.length) {
      n.textContent = '';
      return;
    }
    const re = sf.map((p) => p.re);
    const lo = Math.max(...re);
    const hi = Math.min(...re);
    const ts = this.data.ts_s;
    const discrete = JSON.parse(this.api.getConfig()).controller.gain_design === 'discrete';
    const range = `${fmt(+lo.toPrecision(3))}…${fmt(+hi.toPrecision(3))} rad/s`;
    n.dataset.range = range;
    n.textContent =
      `□ = the state feedback alone as it runs: K applied through the sample-and-hold every Ts = ${fmt(ts * 1e3)} ms, exact states, no observer, ` +
      `its eigenvalues z shown as ln(z)/Ts (real parts ${range}). ` +
      (discrete
        ? 'Gain design "discrete" computes K for the sampled model, so they sit on the design poles ●. '
        : 'They differ from the design poles ● because K is the paper\'s continuous design (Gain design "continuous"), computed for the continuous model: ' +
          'the hold delays the torque by about half a sample, and a cluster of poles (e.g. four at −100) is very sensitive to such a small change ' +
          '(a 4-fold root moves with the change\'s 4th root). Gain design "discrete" places these sampled poles on the design poles. ') +
      '× = the whole sampled loop (observer, velocity filter and DOb included), the loop that runs.';
  }

  exportPython() {
    let loop, view;
    const config = this.config();
    try {
      loop = JSON.parse(this.api.designLoop(config));
      // The view of exactly this config (the one shown may lag a drag): the script checks itself
      // against its spectral radii and uses its frequency grid.
      view = JSON.parse(this.api.designView(config, BODE_POINTS));
    } catch (err) {
      this.root.querySelector('#d-msg').textContent = `export failed: ${err.message}`;
      return;
    }
    const text = pythonScript(loop, view, JSON.parse(config).controller, this.response);
    this.lastExport = text;
    const url = URL.createObjectURL(new Blob([text], { type: 'text/x-python' }));
    const a = document.createElement('a');
    a.href = url;
    a.download = 'sea_design.py';
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 5000);
    this.root.querySelector('#d-msg').textContent =
      'sea_design.py: run it with python3 (needs python-control, numpy, scipy)';
  }
}
