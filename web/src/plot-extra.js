// What the live plots add to uPlot: the unit of every telemetry column, a CSV reader for the
// lab's own export and a server run's (docs/telemetry.md: one header, one row per sample, empty
// cells for absent values), the value of a series at a time (delta cursors), and the XY plot
// (one column against another, e.g. q1 against q2) with a bounded, decimated point buffer.
import uPlot from './vendor/uPlot.esm.js';

// Units of sea_core::telemetry::COLUMNS (crates/core/src/telemetry.rs); `r`, `error` and
// `error_true` follow the control mode (rad in position mode, N m in force mode).
const RAD = /^(q1_meas|q2_meas|q1_ref|q2_ref|y|q1_true|q2_true)$/;
const RAD_S = /^(dq1_est|dq2_est|dq1_true|dq2_true)$/;
const NM = new RegExp(
  '^(u|u_ref|tau_m_hat|tau_mis_hat|spring_force_meas|tau_m_true|tau_mis_true' +
    '|spring_force_true|ext_link_true|contact_true)$',
);
/** SI unit of telemetry column `name` in control mode `mode` ('' for counts and numbers). */
export function unitOf(name, mode = 'position') {
  if (name === 't') return 's';
  if (name === 't_gateway_us') return 'us';
  if (RAD.test(name)) return 'rad';
  if (RAD_S.test(name)) return 'rad/s';
  if (NM.test(name)) return 'N m';
  if (name === 'r' || name === 'error' || name === 'error_true') return mode === 'force' ? 'N m' : 'rad';
  return '';
}
/** `name (unit)`, or the name alone for a unitless column. */
export function labelOf(name, mode) {
  const u = unitOf(name, mode);
  return u ? `${name} (${u})` : name;
}

/**
 * Reads a telemetry CSV: `{ names, cols: {name: Float64Array}, rows }`, empty cells as NaN. Throws
 * (naming the line) if there is no `t` column, a row has the wrong number of cells, or a cell is
 * not a number.
 */
export function parseCsv(text) {
  const lines = text.split(/\r?\n/);
  while (lines.length && lines[lines.length - 1] === '') lines.pop();
  if (!lines.length) throw new Error('empty file');
  const names = lines[0].split(',').map((s) => s.trim());
  if (!names.includes('t')) throw new Error('not a telemetry CSV: no "t" column in the header');
  const n = lines.length - 1;
  const cols = Object.fromEntries(names.map((k) => [k, new Float64Array(n)]));
  const arr = names.map((k) => cols[k]);
  for (let i = 0; i < n; i++) {
    const cells = lines[i + 1].split(',');
    if (cells.length !== names.length) {
      throw new Error(`line ${i + 2}: ${cells.length} cells, the header has ${names.length}`);
    }
    for (let j = 0; j < cells.length; j++) {
      const c = cells[j];
      const v = c === '' ? NaN : Number(c);
      if (c !== '' && !Number.isFinite(v) && !/^(-?inf|NaN)$/i.test(c)) {
        throw new Error(`line ${i + 2}, column ${names[j]}: "${c.slice(0, 20)}" is not a number`);
      }
      arr[j][i] = v;
    }
  }
  return { names, cols, rows: n };
}

/** Index of the point of `xs` (ascending) nearest to `t`, or -1 if `xs` is empty. */
export function nearestIndex(xs, t) {
  if (!xs.length) return -1;
  let lo = 0;
  let hi = xs.length - 1;
  while (hi - lo > 1) {
    const m = (lo + hi) >> 1;
    if (xs[m] < t) lo = m;
    else hi = m;
  }
  return Math.abs(xs[lo] - t) <= Math.abs(xs[hi] - t) ? lo : hi;
}

/** `ys` of a series with abscissa `xs` resampled at `at` (linear; null outside or at gaps). */
export function interpolate(xs, ys, at) {
  const out = new Array(at.length);
  let j = 0;
  for (let i = 0; i < at.length; i++) {
    const t = at[i];
    while (j + 1 < xs.length && xs[j + 1] < t) j++;
    const ok = j + 1 < xs.length && xs[j] <= t;
    const v = ok ? ys[j] + ((ys[j + 1] - ys[j]) * (t - xs[j])) / (xs[j + 1] - xs[j] || 1) : NaN;
    out[i] = Number.isFinite(v) ? v : null;
  }
  return out;
}

/**
 * An XY plot: column `x` against column `y` for every twin (one coloured line each), as uPlot's
 * mode 2. Keeps every `every`-th sample, at most `maxPoints` per twin (the oldest dropped), so
 * a free-play run never grows it.
 */
export class XYPlot {
  constructor(div, { x, y, twins, fields, colors, width, height, every, maxPoints, mode, scale }) {
    this.fx = fields[x];
    this.fy = fields[y];
    this.every = Math.max(1, every);
    this.maxPoints = maxPoints;
    this.k = 0;
    this.scale = scale;
    this.pts = twins.map(() => ({ x: [], y: [] }));
    this.u = new uPlot(
      {
        mode: 2,
        width,
        height,
        scales: { x: { time: false } },
        legend: { live: false },
        cursor: { drag: { x: false, y: false } },
        series: [
          {},
          ...twins.map((l, i) => ({
            label: `${y} ${l.toUpperCase()}`,
            stroke: colors[i],
            width: 1.25,
            facets: [
              { scale: 'x', auto: true },
              { scale: 'y', auto: true },
            ],
          })),
        ],
        axes: [
          { label: labelOf(x, mode), size: 40 },
          { label: labelOf(y, mode), size: 64 },
        ],
      },
      this.data(),
      div,
    );
  }

  /** Adds the rows of one batch per twin (row-major, nf values a row). */
  append(batches, nf) {
    const n = batches[0].length / nf;
    for (let i = 0; i < n; i++, this.k++) {
      if (this.k % this.every) continue;
      batches.forEach((b, t) => {
        const p = this.pts[t];
        const xv = b[i * nf + this.fx];
        const yv = b[i * nf + this.fy];
        p.x.push(Number.isFinite(xv) ? xv : null);
        p.y.push(Number.isFinite(yv) ? yv : null);
        if (p.x.length > this.maxPoints * 1.2) {
          const d = p.x.length - this.maxPoints;
          p.x.splice(0, d);
          p.y.splice(0, d);
        }
      });
    }
  }

  data() {
    return [null, ...this.pts.map((p) => [p.x, p.y])];
  }
  redraw() {
    this.u.setData(this.data());
  }
  points() {
    return this.pts.map((p) => p.x.length);
  }
}

/**
 * Rows of a CSV chunk of the lab's history (`Lab.csvChunk`: header line only in the first) as
 * one row-major Float64Array of `nf` values a row, the layout of `Lab.batch`; empty cells NaN.
 */
export function csvRows(text, nf) {
  const lines = text.split('\n');
  let start = lines.length && lines[0].startsWith('t,') ? 1 : 0;
  let end = lines.length;
  while (end > start && lines[end - 1] === '') end--;
  const out = new Float64Array((end - start) * nf);
  for (let i = start, o = 0; i < end; i++) {
    const cells = lines[i].split(',');
    for (let j = 0; j < nf; j++, o++) {
      const c = cells[j];
      out[o] = c === '' || c === undefined ? NaN : Number(c);
    }
  }
  return out;
}
