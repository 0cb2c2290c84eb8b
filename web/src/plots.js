// Live plots with uPlot. Samples arrive at 2 kHz; each plot keeps a min/max envelope per bucket
// of samples (so noise in u stays visible), at most ~MAXB buckets in the window.
import uPlot from './vendor/uPlot.esm.js';

const MAXB = 1400;
export const COLORS = { prc: '#1f6fd1', dfc: '#e07b00', ref: '#222222', true: '#2a9d3a', push: '#9b59b6', mark: '#2a9d3a', rig: '#c0392b', sim: '#1f6fd1' };
const PALETTE = ['#7fb3e6', '#3d8bd9', '#1f5fb0', '#123f7a', '#0a2247', '#5e3c99', '#b2182b', '#1b7837'];
/** Colour of a twin: PRC blue, DFC orange, sweep twins light (low g) to dark (high g). */
export function twinColor(label, i) { return COLORS[label] || PALETTE[i % PALETTE.length]; }

/** Envelope buffer for a set of columns, sharing one x. */
class Envelope {
  constructor(ncols, bucket, maxBuckets) {
    this.n = ncols; this.bucket = bucket; this.maxB = maxBuckets;
    this.x = []; this.cols = Array.from({ length: ncols }, () => []);
    this.cnt = 0; this.t0 = 0; this.tl = 0;
    this.mn = new Float64Array(ncols); this.mx = new Float64Array(ncols);
    this.imn = new Int32Array(ncols); this.imx = new Int32Array(ncols);
    this.tmn = new Float64Array(ncols); this.tmx = new Float64Array(ncols);
  }
  push(t, vals) {
    if (this.cnt === 0) {
      this.t0 = t;
      for (let j = 0; j < this.n; j++) { this.mn[j] = this.mx[j] = vals[j]; this.tmn[j] = this.tmx[j] = t; }
    } else {
      for (let j = 0; j < this.n; j++) {
        const v = vals[j];
        if (v < this.mn[j] || Number.isNaN(this.mn[j])) { this.mn[j] = v; this.tmn[j] = t; }
        if (v > this.mx[j] || Number.isNaN(this.mx[j])) { this.mx[j] = v; this.tmx[j] = t; }
      }
    }
    this.tl = t;
    if (++this.cnt >= this.bucket) this.flush();
  }
  flush() {
    if (this.cnt === 0) return;
    const tm = this.bucket > 1 ? (this.t0 + this.tl) / 2 : this.t0;
    if (this.bucket === 1) {
      this.x.push(this.t0);
      for (let j = 0; j < this.n; j++) this.cols[j].push(fin(this.mn[j]));
    } else {
      this.x.push(this.t0, tm);
      for (let j = 0; j < this.n; j++) {
        const first = this.tmn[j] <= this.tmx[j];
        this.cols[j].push(fin(first ? this.mn[j] : this.mx[j]), fin(first ? this.mx[j] : this.mn[j]));
      }
    }
    this.cnt = 0;
    const per = this.bucket === 1 ? 1 : 2;
    if (this.x.length > this.maxB * per * 1.2) {
      const drop = this.x.length - this.maxB * per;
      this.x.splice(0, drop);
      for (const c of this.cols) c.splice(0, drop);
    }
  }
  data() {
    return [this.x, ...this.cols];
  }
}
const LIM = 1e6;
function fin(v) { return Number.isFinite(v) && Math.abs(v) < LIM ? v : null; }

/**
 * The set of plots for one run. `twins`: labels; `fields`: name -> index. Plots depend on the
 * mode. `append(batches)` adds samples; `redraw()` pushes data to uPlot.
 */
export class Plots {
  constructor(container, { twins, fields, mode, ts, total, window }) {
    this.container = container;
    this.fields = fields;
    this.twins = twins;
    const first = twins[0];
    // A prediction (Rig mode's 'sim' twin) is drawn dashed on top of the measured line.
    const tw = (f, scale = 1, unit = '') => twins.map((l, i) => ({ label: `${f} ${l.toUpperCase()}${unit}`, twin: l, field: f, scale, color: twinColor(l, i), dash: l === 'sim' ? [5, 4] : undefined }));
    const one = (f, label, color, scale = 1, dash) => ({ label, twin: first, field: f, scale, color, dash });
    const force = mode === 'force';
    this.defs = [
      force
        ? { id: 'track', title: 'Spring force (mN m) and reference', series: [one('r', 'reference', COLORS.ref, 1e3, [6, 4]), ...tw('spring_force', 1e3)] }
        : { id: 'track', title: 'Link angle q2 (rad) and reference', series: [one('r', 'reference', COLORS.ref, 1, [6, 4]), ...tw('q2')] },
      ...(force ? [{ id: 'q2', title: 'Link angle q2 (rad)', series: tw('q2') }] : []),
      { id: 'u', title: 'Motor torque u (mN m)', series: tw('u', 1e3) },
      { id: 'dist', title: `Disturbances (mN m), ${first.toUpperCase()}: estimated vs true`,
        series: [one('tau_m_hat', 'τm est', '#1f6fd1', 1e3), one('tau_m_true', 'τm true', '#0b3d91', 1e3, [4, 3]),
          one('tau_mis_hat', 'τmis est', '#c0392b', 1e3), one('tau_mis_true', 'τmis true', '#6e0f0f', 1e3, [4, 3]),
          one('ext_link', 'push + load', COLORS.push, 1e3, [2, 2])] },
      { id: 'y', title: 'Flat output y', series: tw('y') },
    ];
    const samples = window === 'run' ? total : Math.round(Number(window) / ts);
    this.bucket = Math.max(1, Math.ceil(samples / MAXB));
    this.maxB = Math.ceil(samples / this.bucket) + 2;
    container.replaceChildren();
    this.plots = [];
    this.width = Math.max(280, container.clientWidth - 24);
    this.marks = [];
    const marks = this.marks;
    // Live settings changes: a dashed vertical line at the time they took effect, labelled.
    const drawMarks = (u) => {
      if (!marks.length) return;
      const { ctx } = u; const { top, height, left, width } = u.bbox;
      ctx.save();
      ctx.strokeStyle = COLORS.mark; ctx.fillStyle = COLORS.mark; ctx.lineWidth = 1.5 * devicePixelRatio;
      ctx.setLineDash([5 * devicePixelRatio, 4 * devicePixelRatio]);
      ctx.font = `${11 * devicePixelRatio}px system-ui, sans-serif`;
      marks.forEach((m, i) => {
        const x = u.valToPos(m.t, 'x', true);
        if (!(x >= left && x <= left + width)) return;
        ctx.beginPath(); ctx.moveTo(x, top); ctx.lineTo(x, top + height); ctx.stroke();
        if (u.root.parentElement?.id === 'plot-track') ctx.fillText(m.label, x + 3 * devicePixelRatio, top + (12 + 12 * (i % 3)) * devicePixelRatio);
      });
      ctx.restore();
    };
    for (const d of this.defs) {
      const div = document.createElement('div');
      div.className = 'plot';
      div.id = `plot-${d.id}`;
      div.setAttribute('role', 'figure');
      div.setAttribute('aria-label', `${d.title}: ${d.series.map((x) => x.label).join(', ')} against time (values under the cursor in the legend)`);
      const h = document.createElement('h3');
      h.textContent = d.title;
      div.append(h);
      container.append(div);
      d.cols = d.series.map((s) => ({ twin: twins.indexOf(s.twin), f: fields[s.field], scale: s.scale }));
      d.env = new Envelope(d.series.length, this.bucket, this.maxB);
      d.vals = new Float64Array(d.series.length);
      const opts = {
        width: this.width, height: d.id === 'track' ? 190 : 140,
        scales: { x: { time: false } },
        cursor: { sync: { key: 'sea' }, drag: { x: true, y: false } },
        legend: { live: true },
        series: [{ label: 't (s)', value: (u, v) => (v == null ? '–' : v.toFixed(3)) },
          ...d.series.map((s) => ({ label: s.label, stroke: s.color, width: 1.25, dash: s.dash, spanGaps: false,
            value: (u, v) => (v == null ? '–' : (+v.toPrecision(4)).toString()) }))],
        axes: [{ size: 30 }, { size: 56, values: (u, vals) => vals.map((v) => +v.toPrecision(3)) }],
        hooks: { draw: [drawMarks] },
      };
      if (window === 'run') opts.scales.x = { time: false, range: () => [0, total * ts] };
      if (force && d.id === 'track' && twins.length > 1) {
        // DFC cannot hold a force in contact and runs into the torque limit; scale to the
        // reference and the first twin (PRC) so that the staircase stays readable.
        opts.scales.y = { range: (u) => {
          let lo = Infinity, hi = -Infinity;
          for (const k of [1, 2]) for (const v of u.data[k] || []) if (v != null) { if (v < lo) lo = v; if (v > hi) hi = v; }
          if (!(hi >= lo)) return [0, 1];
          const pad = Math.max((hi - lo) * 0.1, 1e-3);
          return [lo - pad, hi + pad];
        } };
        d.title += ' (scaled to the reference and PRC; DFC may run off the scale)';
        h.textContent = d.title;
      }
      d.u = new uPlot(opts, d.env.data(), div);
      this.plots.push(d);
    }
    this.dirty = true;
  }

  /** Appends the rows of one batch per twin (row-major Float64Arrays of nf values). */
  append(batches, nf) {
    const n = batches[0].length / nf;
    const tIdx = this.fields.t;
    for (const d of this.plots) {
      const { cols, env, vals } = d;
      for (let i = 0; i < n; i++) {
        for (let j = 0; j < cols.length; j++) {
          const c = cols[j];
          const b = batches[c.twin];
          vals[j] = b[i * nf + c.f] * c.scale;
        }
        env.push(batches[0][i * nf + tIdx], vals);
      }
    }
    if (n > 0) this.dirty = true;
  }

  /** Marks a live settings change at run time `t` (s) with a short `label` on every plot. */
  mark(t, label) {
    this.marks.push({ t, label });
    this.dirty = true;
  }

  redraw() {
    if (!this.dirty) return;
    for (const d of this.plots) d.u.setData(d.env.data());
    this.dirty = false;
  }

  /** Flush partial buckets (at the end of a run). */
  finish() {
    for (const d of this.plots) d.env.flush();
    this.dirty = true;
    this.redraw();
  }

  resize(width) {
    this.width = Math.max(280, width - 24);
    for (const d of this.plots) d.u.setSize({ width: this.width, height: d.u.height });
  }

  destroy() {
    for (const d of this.plots) d.u.destroy();
    this.container.replaceChildren();
  }
}
