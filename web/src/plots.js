// Live plots with uPlot: one Plots per run, a time plot per quantity (and the user's XY plots).
// Samples arrive at 2 kHz; each plot keeps a min/max envelope per bucket of samples
// (plot-envelope.js), at most ~MAXB buckets in the window. Which plots and their scales:
// plot-defs.js; colours and tick labels: plot-style.js; marks and delta cursors: plot-cursors.js;
// opened files, the overlay of the previous run and PNG export: plot-files.js. All of them are
// leaves or import only leaves; nothing imports this module back.
import uPlot from './vendor/uPlot.esm.js';
import { XYPlot, interpolate } from './plot-extra.js';
import { Envelope } from './plot-envelope.js';
import { plotDefs, yScale } from './plot-defs.js';
import { twinColor, tickLabels, contentWidth, axisSize, seriesOpts } from './plot-style.js';
import { cursorMethods } from './plot-cursors.js';
import { fileMethods } from './plot-files.js';

// The run's colours and the bandwidth sweep's chart, for app.js, which imports them from here.
export { twinColor };
export { sweepChart } from './plot-sweep.js';

const MAXB = 1400;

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
   * data here (a rig has no true disturbances), left out of the plots;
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
    this.defs = plotDefs({ twins, mode, measured, omit, custom, ghost });
    this.ghost = ghost;
    const force = mode === 'force';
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
        hooks: { draw: [(u) => this.drawMarks(u)] },
      };
      if (window === 'run') opts.scales.x = { time: false, range: () => [0, total * ts] };
      const scaledToPrc = force && d.id === 'track' && twins.length > 1;
      opts.scales.y = yScale(d, yHint[d.id], scaledToPrc);
      if (scaledToPrc) {
        d.title += ' (scaled to the reference and PRC; DFC may run off the scale)';
        title.textContent = d.title;
      }
      d.u = new uPlot(opts, this.data(d), div);
      d.div = div;
      this.listenForCursors(d);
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

Object.assign(Plots.prototype, cursorMethods, fileMethods);
