// Live plots with uPlot. Samples arrive at 2 kHz; each plot keeps a min/max envelope per bucket
// of samples (so noise in u stays visible), at most ~MAXB buckets in the window.
import uPlot from './vendor/uPlot.esm.js';
import { XYPlot, interpolate, labelOf, nearestIndex } from './plot-extra.js';

const MAXB = 1400;
export const COLORS = {
  prc: '#1f6fd1',
  dfc: '#e07b00',
  ref: '#222222',
  true: '#2a9d3a',
  push: '#9b59b6',
  mark: '#2a9d3a',
  rig: '#c0392b',
  sim: '#1f6fd1',
};
// Sweep twins: distinct hues (Okabe-Ito, colour-blind safe), not shades of one colour.
const PALETTE = ['#009e73', '#0072b2', '#d55e00', '#cc79a7', '#56b4e9', '#e69f00', '#000000', '#999933'];
/** Colour of a twin: PRC blue, DFC orange, sweep twins one distinct hue each (low g first). */
export function twinColor(label, i) {
  return COLORS[label] || PALETTE[i % PALETTE.length];
}

/** Envelope buffer for a set of columns, sharing one x. */
class Envelope {
  constructor(ncols, bucket, maxBuckets) {
    this.n = ncols;
    this.bucket = bucket;
    this.maxB = maxBuckets;
    this.x = [];
    this.cols = Array.from({ length: ncols }, () => []);
    this.cnt = 0;
    this.t0 = 0;
    this.tl = 0;
    this.mn = new Float64Array(ncols);
    this.mx = new Float64Array(ncols);
    this.imn = new Int32Array(ncols);
    this.imx = new Int32Array(ncols);
    this.tmn = new Float64Array(ncols);
    this.tmx = new Float64Array(ncols);
  }
  push(t, vals) {
    if (this.cnt === 0) {
      this.t0 = t;
      for (let j = 0; j < this.n; j++) {
        this.mn[j] = this.mx[j] = vals[j];
        this.tmn[j] = this.tmx[j] = t;
      }
    } else {
      for (let j = 0; j < this.n; j++) {
        const v = vals[j];
        if (v < this.mn[j] || Number.isNaN(this.mn[j])) {
          this.mn[j] = v;
          this.tmn[j] = t;
        }
        if (v > this.mx[j] || Number.isNaN(this.mx[j])) {
          this.mx[j] = v;
          this.tmx[j] = t;
        }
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
/** Decimals needed to write `x` exactly to 6 significant digits (0.00025 -> 5, 2.5 -> 1, 200 -> 0). */
function decimals(x) {
  const s = String(+Math.abs(x).toPrecision(6));
  const [m, e] = s.split('e');
  const d = (m.split('.')[1] || '').length - (e ? Number(e) : 0);
  return Math.max(0, d);
}
/**
 * Axis tick labels: as many decimals as the tick step needs, the same for every tick, so that
 * neighbours never read the same (2.285 and 2.29 were both "2.29") and a small step is not
 * rounded away (only "0" was left); exponent form for very small or large values.
 */
export function tickLabels(vals, incr) {
  const fin = vals.filter((v) => v != null && Number.isFinite(v));
  if (!fin.length) return vals.map(() => '');
  const step = incr > 0 ? incr : fin.length > 1 ? Math.abs(fin[1] - fin[0]) : Math.abs(fin[0]) || 1;
  const big = Math.max(...fin.map(Math.abs));
  const dec = decimals(step);
  const expo = big >= 1e6 || dec > 6;
  const ed = expo ? Math.max(0, Math.min(6, Math.floor(Math.log10(big || 1)) - Math.floor(Math.log10(step)))) : 0;
  return vals.map((v) => {
    if (v == null || !Number.isFinite(v)) return '';
    if (Math.abs(v) < step * 1e-6) return '0';
    return expo ? v.toExponential(ed) : v.toFixed(dec);
  });
}
const LIM = 1e6;
/** Width available inside `el` (its content box), px; at least 160. */
function contentWidth(el) {
  const cs = getComputedStyle(el);
  const w = el.clientWidth - parseFloat(cs.paddingLeft || '0') - parseFloat(cs.paddingRight || '0');
  return Math.max(160, Math.floor(w || 0));
}
/** Width of a y axis holding the labels `vals`: the widest label in the axis font, plus the tick and gaps. */
function axisSize(u, vals) {
  if (!vals || !vals.length) return 48;
  const ctx = u.ctx;
  const ax = u.axes[1];
  ctx.save();
  ctx.font = Array.isArray(ax.font) ? ax.font[0] : ax.font || '12px system-ui, sans-serif';
  const w = Math.max(...vals.map((v) => ctx.measureText(String(v)).width)) / devicePixelRatio;
  ctx.restore();
  const size = Math.ceil(w + (ax.ticks?.size ?? 10) + (ax.gap ?? 5) + 8);
  const host = u.root.parentElement;
  if (host) {
    host.dataset.yaxis = String(size);
    host.dataset.ylabel = String(Math.ceil(w));
  }
  return Math.max(36, size);
}
function fin(v) {
  return Number.isFinite(v) && Math.abs(v) < LIM ? v : null;
}
// Opened files over the live lines: dark greys and muted hues, dashed (the live colours stay the run's).
const OVERLAY_COLORS = ['#555b66', '#8c6d1f', '#4f7a5a', '#7a4f6d'];
/** uPlot options of one series of a time plot. */
function seriesOpts(s) {
  return {
    label: s.label,
    stroke: s.color,
    width: 1.25,
    dash: s.dash,
    spanGaps: false,
    value: (u, v) => (v == null ? '–' : (+v.toPrecision(4)).toString()),
  };
}

/**
 * The set of plots for one run. `twins`: labels; `fields`: name -> index. Plots depend on the
 * mode. `append(batches)` adds samples; `redraw()` pushes data to uPlot.
 */
export class Plots {
  /**
   * `yHint`: {plot id: [lo, hi]} the y range a plot starts with (the scale the run will have, so
   * that flat lines at the start are not read on an arbitrary 0..100 axis); `measured`: plot the
   * measured link angle and spring force (`q2_meas`, `spring_force_meas`: a rig has no true
   * ones) instead of the simulator's true ones; `omit`: fields with no
   * data here (a rig has no true disturbances), left out of the plots.
   */
  /**
   * `custom`: extra plots [{x, y}] of any telemetry columns (x 't': against time, with the
   * others' cursor, zoom and overlays; else an XY plot); `overlays`: opened CSVs [{name, cols}]
   * drawn over the matching series; `cursors`: the delta cursors {on, a, b} (s), shared with the
   * page so they survive a restart; `onCursors()` is called when a click on a plot moves one.
   */
  constructor(
    container,
    {
      twins,
      fields,
      mode,
      ts,
      total,
      window,
      yHint = {},
      omit = [],
      ghost = null,
      measured = false,
      custom = [],
      overlays = [],
      cursors = { on: false, a: null, b: null },
      onCursors = null,
      onRemove = null,
    },
  ) {
    this.container = container;
    this.mode = mode;
    this.cursors = cursors;
    this.onCursors = onCursors;
    this.onRemove = onRemove;
    this.fields = fields;
    this.twins = twins;
    const first = twins[0];
    // A prediction (Rig mode's 'sim' twin) is drawn dashed on top of the measured line.
    // Columns by name (sea_core::telemetry::COLUMNS); legends name the quantity without its source suffix.
    const Q2 = measured ? 'q2_meas' : 'q2_true';
    const SF = measured ? 'spring_force_meas' : 'spring_force_true';
    const tw = (f, scale = 1, unit = '') =>
      twins.map((l, i) => ({
        label: `${f.replace(/_(true|meas)$/, '')} ${l.toUpperCase()}${unit}`,
        twin: l,
        field: f,
        scale,
        color: twinColor(l, i),
        dash: l === 'sim' ? [5, 4] : undefined,
      }));
    const one = (f, label, color, scale = 1, dash) => ({ label, twin: first, field: f, scale, color, dash });
    const force = mode === 'force';
    this.defs = [
      force
        ? {
            id: 'track',
            title: 'Spring force (mN m) and reference',
            series: [one('r', 'reference', COLORS.ref, 1e3, [6, 4]), ...tw(SF, 1e3)],
          }
        : {
            id: 'track',
            title: 'Link angle q2 (rad) and reference',
            series: [one('r', 'reference', COLORS.ref, 1, [6, 4]), ...tw(Q2)],
          },
      ...(force ? [{ id: 'q2', title: 'Link angle q2 (rad)', yLabel: 'q2 (rad)', series: tw(Q2) }] : []),
      { id: 'u', title: 'Motor torque u (mN m)', yLabel: 'u (mN m)', series: tw('u', 1e3) },
      {
        id: 'dist',
        title: `Disturbances (mN m), ${first.toUpperCase()}: estimated vs true`,
        series: [
          one('tau_m_hat', 'τm est', '#1f6fd1', 1e3),
          one('tau_m_true', 'τm true', '#0b3d91', 1e3, [4, 3]),
          one('tau_mis_hat', 'τmis est', '#c0392b', 1e3),
          one('tau_mis_true', 'τmis true', '#6e0f0f', 1e3, [4, 3]),
          one('ext_link_true', 'push + load', COLORS.push, 1e3, [2, 2]),
        ].filter((x) => !omit.includes(x.field)),
      },
      { id: 'y', title: 'Flat output y', yLabel: 'y (rad)', series: tw('y') },
      // The user's plots: any column against time (unscaled, SI units) or against another column.
      ...custom.map((c, i) =>
        c.x === 't'
          ? {
              id: `c${i}`,
              custom: c,
              title: `${labelOf(c.y, mode)} against time`,
              yLabel: labelOf(c.y, mode),
              series: tw(c.y),
            }
          : {
              id: `c${i}`,
              custom: c,
              xy: true,
              title: `${labelOf(c.y, mode)} against ${labelOf(c.x, mode)}`,
              yLabel: labelOf(c.y, mode),
              xLabel: labelOf(c.x, mode),
              series: [],
            },
      ),
    ];
    this.defs[0].yLabel = force ? 'spring force (mN m)' : 'q2 (rad)';
    this.defs.find((d) => d.id === 'dist').yLabel = 'torque (mN m)';
    // The previous run's tracked output, grey and dotted under this run's lines ("overlay previous run").
    if (ghost) {
      this.defs[0].series.unshift({
        label: `previous run (${ghost.label})`,
        ghost: true,
        ext: ghost,
        color: '#8a8f98',
        dash: [2, 3],
      });
      this.ghost = ghost;
    }
    // The reference is drawn last, on top of the lines that track it (dashed, so they show through).
    for (const d of this.defs) d.series.sort((a, b) => (a.field === 'r') - (b.field === 'r'));
    this.overlays = [];
    for (const ov of overlays) {
      for (const d of this.defs) if (!d.xy) d.series.push(...this.overlaySeries(d, ov));
      this.overlays.push(ov.name);
    }
    const samples = window === 'run' ? total : Math.round(Number(window) / ts);
    this.bucket = Math.max(1, Math.ceil(samples / MAXB));
    this.maxB = Math.ceil(samples / this.bucket) + 2;
    container.replaceChildren();
    const hint = document.createElement('p');
    hint.className = 'hint';
    hint.textContent =
      'Click a legend entry to hide or show that series (the axis rescales to what is shown); ' +
      'drag across a plot to zoom, double-click to zoom out.';
    container.append(hint);
    this.plots = [];
    this.width = contentWidth(container);
    this.marks = [];
    container.dataset.marks = '0';
    const marks = this.marks;
    // Live settings changes: a dashed vertical line at the time they took effect, labelled.
    const drawMarks = (u) => {
      this.drawCursors(u);
      if (!marks.length) return;
      const { ctx } = u;
      const { top, height, left, width } = u.bbox;
      ctx.save();
      ctx.strokeStyle = COLORS.mark;
      ctx.fillStyle = COLORS.mark;
      ctx.lineWidth = 1.5 * devicePixelRatio;
      ctx.setLineDash([5 * devicePixelRatio, 4 * devicePixelRatio]);
      ctx.font = `${11 * devicePixelRatio}px system-ui, sans-serif`;
      marks.forEach((m, i) => {
        const x = u.valToPos(m.t, 'x', true);
        if (!(x >= left && x <= left + width)) return;
        ctx.beginPath();
        ctx.moveTo(x, top);
        ctx.lineTo(x, top + height);
        ctx.stroke();
        if (u.root.parentElement?.id === 'plot-track') {
          // right of the line, or left of it near the right edge, so the label is never cut off
          const w = ctx.measureText(m.label).width;
          const gap = 3 * devicePixelRatio;
          const tx = x + gap + w > left + width ? x - gap - w : x + gap;
          ctx.fillText(m.label, Math.max(left, tx), top + (12 + 12 * (i % 3)) * devicePixelRatio);
        }
      });
      ctx.restore();
    };
    for (const d of this.defs) {
      const div = document.createElement('div');
      div.className = 'plot';
      div.id = `plot-${d.id}`;
      div.setAttribute('role', 'figure');
      div.setAttribute(
        'aria-label',
        d.xy
          ? `${d.title}, one line per twin`
          : `${d.title}: ${d.series.map((x) => x.label).join(', ')} against time (values under the cursor in ` +
              `the legend)`,
      );
      const h = document.createElement('h3');
      const title = document.createElement('span');
      title.textContent = d.title;
      h.append(title);
      const png = document.createElement('button');
      png.type = 'button';
      png.className = 'plot-png';
      png.textContent = 'PNG';
      png.title = `Save "${d.title}" as a PNG image`;
      png.setAttribute('aria-label', png.title);
      png.addEventListener('click', () => this.savePng(d));
      h.append(' ', png);
      if (d.custom) {
        const rm = document.createElement('button');
        rm.type = 'button';
        rm.className = 'plot-png plot-remove';
        rm.textContent = 'Remove';
        rm.title = `Remove the plot "${d.title}"`;
        rm.setAttribute('aria-label', rm.title);
        rm.dataset.plot = d.id;
        rm.addEventListener('click', () => this.onRemove?.(d.custom));
        h.append(' ', rm);
      }
      div.append(h);
      container.append(div);
      if (d.xy) {
        d.xyPlot = new XYPlot(div, {
          x: d.custom.x,
          y: d.custom.y,
          twins,
          fields,
          colors: twins.map((l, i) => twinColor(l, i)),
          width: this.width,
          height: 220,
          every: this.bucket,
          maxPoints: this.maxB,
          mode,
        });
        d.u = d.xyPlot.u;
        this.plots.push(d);
        continue;
      }
      d.delta = document.createElement('p');
      d.delta.className = 'delta';
      d.delta.id = `delta-${d.id}`;
      d.delta.hidden = true;
      d.delta.setAttribute('aria-live', 'polite');
      div.append(d.delta);
      d.live = d.series.filter((x) => !x.ext);
      d.cols = d.live.map((s) => ({ twin: twins.indexOf(s.twin), f: fields[s.field], scale: s.scale }));
      d.env = new Envelope(d.live.length, this.bucket, this.maxB);
      d.vals = new Float64Array(d.live.length);
      const opts = {
        width: this.width,
        height: d.id === 'track' ? 190 : 140,
        scales: { x: { time: false } },
        cursor: { sync: { key: 'sea' }, drag: { x: true, y: false } },
        legend: { live: true },
        series: [{ label: 't (s)', value: (u, v) => (v == null ? '–' : v.toFixed(3)) }, ...d.series.map(seriesOpts)],
        // y axis as wide as its longest label (e.g. "-0.00025"), so no label is cut off
        // y axis as wide as its longest label (e.g. "-0.00025"), measured in the axis font, so no
        // label is cut off; the labels are kept on the plot's element for tests and the console
        axes: [
          { size: 30, values: (u, vals, ax, space, incr) => tickLabels(vals, incr) },
          // ticks at least 20 px apart (uPlot's 30 px left a 140 px plot of ±80 with one "0" tick)
          {
            space: 20,
            values: (u, vals, ax, space, incr) => {
              const l = tickLabels(vals, incr);
              div.dataset.yticks = JSON.stringify(l);
              return l;
            },
            size: (u, vals) => axisSize(u, vals),
          },
        ],
        hooks: { draw: [drawMarks] },
      };
      if (window === 'run') opts.scales.x = { time: false, range: () => [0, total * ts] };
      // y: the data's range, never narrower than the hint (the scale the run will have) or a
      // minimal span (so that a flat line near zero is not read on a 0..100 axis).
      const hint = yHint[d.id];
      const minSpan = d.id === 'track' || d.id === 'q2' || d.id === 'y' ? 1e-3 : 0.5;
      opts.scales.y = {
        range: (u, lo, hi) => {
          if (!(hi >= lo)) {
            lo = hint ? hint[0] : -minSpan;
            hi = hint ? hint[1] : minSpan;
          }
          if (hint) {
            lo = Math.min(lo, hint[0]);
            hi = Math.max(hi, hint[1]);
          }
          if (hi - lo < minSpan) {
            const c = (hi + lo) / 2;
            lo = c - minSpan / 2;
            hi = c + minSpan / 2;
          }
          const pad = (hi - lo) * 0.06;
          return [lo - pad, hi + pad];
        },
      };
      if (force && d.id === 'track' && twins.length > 1) {
        // DFC cannot hold a force in contact and runs into the torque limit; scale to the
        // reference and the first twin (PRC) so that the staircase stays readable.
        opts.scales.y = {
          range: (u) => {
            let lo = Infinity,
              hi = -Infinity;
            const first = d.series.findIndex((x) => !x.ext && x.field !== 'r') + 1;
            for (const k of [first, d.series.length])
              for (const v of u.data[k] || [])
                if (v != null) {
                  if (v < lo) lo = v;
                  if (v > hi) hi = v;
                }
            if (hint) {
              lo = Math.min(lo, hint[0]);
              hi = Math.max(hi, hint[1]);
            }
            if (!(hi >= lo)) return [0, 1];
            const pad = Math.max((hi - lo) * 0.1, 1e-3);
            return [lo - pad, hi + pad];
          },
        };
        d.title += ' (scaled to the reference and PRC; DFC may run off the scale)';
        title.textContent = d.title;
      }
      d.u = new uPlot(opts, this.data(d), div);
      d.div = div;
      // Delta cursors: with them on, a click (no drag) on a plot puts cursor A, the next B, ...
      d.u.over.addEventListener('click', () => {
        if (!this.cursors.on || d.u.cursor.left == null || d.u.cursor.left < 0) return;
        const t = d.u.posToVal(d.u.cursor.left, 'x');
        const which = this.cursors.next === 'b' ? 'b' : 'a';
        this.cursors[which] = +t.toFixed(4);
        this.cursors.next = which === 'a' ? 'b' : 'a';
        this.cursorsChanged();
        this.onCursors?.();
      });
      this.plots.push(d);
    }
    this.dirty = true;
    // Follow the container's width, whenever and however often it changes (a phone rotating, a
    // panel opening, a slow first layout): the plots are sized from their container, never from a
    // width captured once.
    this.ro = typeof ResizeObserver === 'undefined' ? null : new ResizeObserver(() => this.resize());
    this.ro?.observe(container);
  }

  /** Appends the rows of one batch per twin (row-major Float64Arrays of nf values). */
  append(batches, nf) {
    const n = batches[0].length / nf;
    const tIdx = this.fields.t;
    for (const d of this.plots) {
      if (d.xy) {
        d.xyPlot.append(batches, nf);
        continue;
      }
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
    this.container.dataset.marks = String(this.marks.length);
    this.dirty = true;
  }

  redraw() {
    if (!this.dirty) return;
    for (const d of this.plots)
      if (d.xy) d.xyPlot.redraw();
      else d.u.setData(this.data(d));
    this.dirty = false;
    if (this.cursors.on) this.updateDelta();
  }

  /** uPlot data of plot `d`: the envelope, with the previous run and opened files interpolated at its x. */
  data(d) {
    const env = d.env.data();
    const xs = env[0];
    let k = 1;
    return [xs, ...d.series.map((s) => (s.ext ? interpolate(s.ext.x, s.ext.y, xs) : env[k++]))];
  }

  /**
   * The series an opened CSV `ov` ({name, cols}) adds to plot `d`: one per column the plot shows
   * (not the reference), grey and dashed, scaled like the plot; a rig's file has no `_true`
   * columns, so those fall back to its `_meas` ones.
   */
  overlaySeries(d, ov) {
    const out = [];
    const seen = new Set();
    for (const s of d.series) {
      if (s.ext || s.field === 'r' || seen.has(s.field)) continue;
      seen.add(s.field);
      let f = s.field;
      let y = ov.cols[f];
      const empty = (a) => !a || !a.some(Number.isFinite);
      if (empty(y) && f.endsWith('_true')) {
        f = f.replace(/_true$/, '_meas');
        y = ov.cols[f];
      }
      if (empty(y) || !ov.cols.t) continue;
      const scaled = s.scale === 1 ? y : Float64Array.from(y, (v) => v * s.scale);
      const i = this.overlays.length;
      out.push({
        label: `${f.replace(/_(true|meas)$/, '')} (${ov.name})`,
        ext: { x: ov.cols.t, y: scaled },
        overlay: ov.name,
        color: OVERLAY_COLORS[i % OVERLAY_COLORS.length],
        dash: [3, 3],
      });
    }
    return out;
  }

  /** Overlays an opened CSV on every time plot (now, without a restart). Returns the series added. */
  addOverlay(ov) {
    let n = 0;
    for (const d of this.plots) {
      if (d.xy) continue;
      for (const s of this.overlaySeries(d, ov)) {
        d.series.push(s);
        d.u.addSeries(seriesOpts(s));
        n++;
      }
    }
    this.overlays.push(ov.name);
    this.dirty = true;
    this.redraw();
    return n;
  }

  /** Draws the delta cursors A (solid) and B (dashed) on plot `u`. */
  drawCursors(u) {
    const c = this.cursors;
    if (!c.on) return;
    const { ctx } = u;
    const { top, height, left, width } = u.bbox;
    const dpr = devicePixelRatio;
    ctx.save();
    ctx.strokeStyle = '#6b2fb3';
    ctx.fillStyle = '#6b2fb3';
    ctx.lineWidth = 1.5 * dpr;
    ctx.font = `${11 * dpr}px system-ui, sans-serif`;
    for (const [k, dash] of [
      ['a', []],
      ['b', [4 * dpr, 3 * dpr]],
    ]) {
      if (c[k] == null) continue;
      const x = u.valToPos(c[k], 'x', true);
      if (!(x >= left && x <= left + width)) continue;
      ctx.setLineDash(dash);
      ctx.beginPath();
      ctx.moveTo(x, top);
      ctx.lineTo(x, top + height);
      ctx.stroke();
      ctx.fillText(k.toUpperCase(), Math.min(x + 3 * dpr, left + width - 10 * dpr), top + height - 4 * dpr);
    }
    ctx.restore();
  }

  /** Redraws the cursors and the readouts (the cursors were moved). */
  cursorsChanged() {
    for (const d of this.plots) if (!d.xy) d.u.redraw(false, false);
    this.updateDelta();
  }

  /** Under each time plot: A, B, Δt and, for every shown series, its value at A and B and Δ. */
  updateDelta() {
    const { on, a, b } = this.cursors;
    for (const d of this.plots) {
      if (d.xy) continue;
      const p = d.delta;
      p.hidden = !on;
      if (!on) continue;
      if (a == null || b == null) {
        p.textContent = `Δ cursors: click a plot to put cursor ${a == null ? 'A' : 'B'}`;
        delete p.dataset.dt;
        continue;
      }
      const xs = d.u.data[0];
      const ia = nearestIndex(xs, a);
      const ib = nearestIndex(xs, b);
      const f = (v) => (v == null ? '–' : (+v.toPrecision(4)).toString());
      p.replaceChildren(`A ${a.toFixed(4)} s, B ${b.toFixed(4)} s, Δt = ${(b - a).toFixed(4)} s`);
      p.dataset.dt = String(b - a);
      d.series.forEach((s, i) => {
        if (!d.u.series[i + 1]?.show || ia < 0) return;
        const ya = d.u.data[i + 1][ia];
        const yb = d.u.data[i + 1][ib];
        const dy = ya == null || yb == null ? null : yb - ya;
        const sp = document.createElement('span');
        sp.className = 'dy';
        sp.dataset.label = s.label;
        sp.dataset.ya = String(ya);
        sp.dataset.yb = String(yb);
        sp.dataset.dy = String(dy);
        sp.textContent = `; ${s.label}: ${f(ya)} → ${f(yb)}, Δ = ${f(dy)}`;
        p.append(sp);
      });
    }
  }

  /** The tracked output of the first twin so far ({x, y, label}), to overlay on the next run. */
  trackOf() {
    const d = this.plots[0];
    const data = d.env.data();
    const k = d.live.findIndex((x) => x.field !== 'r');
    if (k < 0 || !data[0].length) return null;
    return {
      x: Float64Array.from(data[0]),
      y: Float64Array.from(data[k + 1], (v) => (v == null ? NaN : v)),
      label: d.live[k].label,
    };
  }

  /**
   * Downloads plot `d` as a PNG: its title, the y axis label (rotated, left), the canvas, the x
   * axis label and the legend's labels of the series shown.
   */
  savePng(d) {
    const src = d.u.ctx.canvas;
    const dpr = devicePixelRatio || 1;
    const head = 24 * dpr;
    const left = 20 * dpr;
    const xl = 18 * dpr;
    const foot = 24 * dpr;
    const c = document.createElement('canvas');
    c.width = src.width + left;
    c.height = head + src.height + xl + foot;
    const x = c.getContext('2d');
    x.fillStyle = '#fff';
    x.fillRect(0, 0, c.width, c.height);
    x.fillStyle = '#1b1f24';
    x.font = `${13 * dpr}px sans-serif`;
    x.fillText(d.title, 8 * dpr, 16 * dpr);
    x.drawImage(src, left, head);
    x.font = `${12 * dpr}px sans-serif`;
    x.textAlign = 'center';
    x.fillText(d.xLabel || 't (s)', left + src.width / 2, head + src.height + 13 * dpr);
    x.save();
    x.translate(14 * dpr, head + src.height / 2);
    x.rotate(-Math.PI / 2);
    x.fillText(d.yLabel || '', 0, 0);
    x.restore();
    x.textAlign = 'left';
    let lx = left;
    const ly = head + src.height + xl;
    const shown = d.xy ? d.u.series.slice(1).map((s) => ({ label: s.label, color: s._stroke || s.stroke })) : d.series;
    shown.forEach((s, i) => {
      if (!d.u.series[i + 1]?.show) return;
      x.fillStyle = typeof s.color === 'string' ? s.color : '#1b1f24';
      x.fillRect(lx, ly + 8 * dpr, 14 * dpr, 3 * dpr);
      x.fillStyle = '#1b1f24';
      x.fillText(s.label, lx + 18 * dpr, ly + 14 * dpr);
      lx += (26 + 7 * s.label.length) * dpr;
    });
    this.lastPng = {
      width: c.width,
      height: c.height,
      canvas: { x: left, y: head, width: src.width, height: src.height },
      xLabel: d.xLabel || 't (s)',
      yLabel: d.yLabel || '',
    };
    c.toBlob((b) => {
      if (!b) return;
      const a = document.createElement('a');
      a.href = URL.createObjectURL(b);
      a.download = `sea-lab-${d.id}.png`;
      document.body.append(a);
      a.click();
      a.remove();
      setTimeout(() => URL.revokeObjectURL(a.href), 5000);
    }, 'image/png');
  }

  /** Flush partial buckets (at the end of a run). */
  finish() {
    for (const d of this.plots) d.env?.flush();
    this.dirty = true;
    this.redraw();
  }

  /** Fits the plots to the container's content width (called by the ResizeObserver; the argument is ignored). */
  resize() {
    if (this.destroyed || this.container.clientWidth === 0) return; // hidden: keep the size until shown
    const w = contentWidth(this.container);
    if (w === this.width) return;
    this.width = w;
    for (const d of this.plots) d.u.setSize({ width: w, height: d.u.height });
  }

  destroy() {
    this.destroyed = true;
    this.ro?.disconnect();
    for (const d of this.plots) d.u.destroy();
    this.container.replaceChildren();
  }
}

/**
 * The point of a bandwidth sweep (paper fig. 5): error and noise against the DOb bandwidth g, one
 * point per sweep twin, error on the left axis, u noise on the right. Returns the uPlot.
 */
export function sweepChart(container, { gs, error, noise, errorLabel, width }) {
  const div = document.createElement('div');
  div.className = 'plot';
  div.id = 'plot-sweep';
  div.setAttribute('role', 'figure');
  div.setAttribute(
    'aria-label',
    `${errorLabel} and u noise (mN m) against the DOb bandwidth g: ` +
      `${gs.map((g, i) => `g ${g}: ${+error[i].toPrecision(3)}, ${+noise[i].toPrecision(3)}`).join('; ')}`,
  );
  const h = document.createElement('h3');
  h.textContent = `Sweep: ${errorLabel} and u noise against g`;
  div.append(h);
  container.append(div);
  const u = new uPlot(
    {
      width: Math.max(160, width),
      height: 180,
      scales: { x: { time: false }, err: {}, noise: {} },
      series: [
        { label: 'g (rad/s)' },
        { label: errorLabel, scale: 'err', stroke: COLORS.prc, width: 2, points: { size: 7 } },
        { label: 'u noise (mN m)', scale: 'noise', stroke: COLORS.dfc, width: 2, dash: [5, 3], points: { size: 7 } },
      ],
      axes: [
        { label: 'g (rad/s)', size: 40 },
        { scale: 'err', size: 56, values: (x, v) => v.map((a) => +a.toPrecision(3)) },
        { scale: 'noise', side: 1, size: 56, grid: { show: false }, values: (x, v) => v.map((a) => +a.toPrecision(3)) },
      ],
    },
    [gs, error, noise],
    div,
  );
  new ResizeObserver(() => {
    if (div.clientWidth) u.setSize({ width: div.clientWidth, height: 180 });
  }).observe(div);
  return u;
}
