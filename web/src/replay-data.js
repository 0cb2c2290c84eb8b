// The replay's data, without the DOM: a server run's CSV read from its stream into typed arrays
// (only the columns the replay draws, bounded in bytes and rows, every bad line named), the
// min/max envelope the plots draw (a 60 s run at 2 kHz is 120 000 rows; the plots get at most
// 2 x MAX_BUCKETS points whatever its length), and the error figures of a recording and its
// prediction matched by sample index (the gateway may skip ticks, so rows are matched by
// round(t / Ts), as the Rig tab's live prediction does).

/** Columns the replay keeps: time, reference, both tracked outputs, torque, tracking error. */
export const REPLAY_COLUMNS = ['t', 'r', 'q2_meas', 'spring_force_meas', 'u', 'error'];
/** Columns a file must have to be replayed (`error` and the other output can be empty cells). */
const REQUIRED = ['t', 'r', 'q2_meas', 'u'];
/** A run's CSV is read only up to this many bytes (a 60 s run at 2 kHz is ~30 MB). */
export const MAX_BYTES = 256 * 1024 * 1024;
/** ... and this many rows (5 min at 2 kHz: 6 columns of 8 bytes, 28.8 MB, for the recording). */
export const MAX_ROWS = 600000;
/** Buckets of the drawn envelope (two points each: the bucket's min and max). */
export const MAX_BUCKETS = 1000;

/** A replay failure the page shows as it is: `kind` is `not_found`, `too_big`, `bad_csv`, `http`. */
export class ReplayError extends Error {
  constructor(kind, message) {
    super(message);
    this.kind = kind;
  }
}

const mib = (b) => (b >= 1048576 ? `${+(b / 1048576).toFixed(1)} MiB` : `${b} bytes`);
const tooBig = (what) => new ReplayError('too_big', `the run is too big to replay here: ${what}`);

/**
 * Reads a telemetry CSV (docs/telemetry.md: one header, one row per sample, empty cells for
 * absent values) from `chunks` (an async iterable of Uint8Array, e.g. a fetch body) into
 * `{ rows, cols: {name: Float64Array(rows)} }` of REPLAY_COLUMNS (a column the file lacks is all
 * NaN). `expectRows` sizes the arrays at once (the run's JSON says how many samples it has).
 * Throws a ReplayError naming the line of a bad row, or saying which bound a file passes.
 */
export async function readRunCsv(chunks, { maxBytes = MAX_BYTES, maxRows = MAX_ROWS, expectRows = 0 } = {}) {
  const dec = new TextDecoder();
  let cap = Math.min(maxRows, Math.max(16, expectRows | 0 || 4096));
  let cols = REPLAY_COLUMNS.map(() => new Float64Array(cap));
  let idx = null; // file column of each REPLAY_COLUMNS entry (-1: absent)
  let width = 0;
  let rows = 0;
  let line = 0;
  let bytes = 0;
  let rest = '';
  let lastT = -Infinity;
  const row = (text) => {
    line++;
    if (text.endsWith('\r')) text = text.slice(0, -1);
    if (idx === null) {
      const names = text.split(',').map((s) => s.trim());
      for (const n of REQUIRED)
        if (!names.includes(n)) throw new ReplayError('bad_csv', `not a run's telemetry CSV: no "${n}" column`);
      idx = REPLAY_COLUMNS.map((n) => names.indexOf(n));
      width = names.length;
      return;
    }
    if (text === '') return;
    const cells = text.split(',');
    if (cells.length !== width)
      throw new ReplayError('bad_csv', `line ${line}: ${cells.length} cells, the header has ${width}`);
    if (rows === cap) {
      if (cap >= maxRows) throw tooBig(`more than ${maxRows} rows`);
      cap = Math.min(maxRows, cap * 2);
      cols = cols.map((c) => {
        const n = new Float64Array(cap);
        n.set(c);
        return n;
      });
    }
    for (let j = 0; j < idx.length; j++) {
      const c = idx[j] < 0 ? '' : cells[idx[j]];
      const v = c === '' ? NaN : Number(c);
      if (c !== '' && !Number.isFinite(v))
        throw new ReplayError(
          'bad_csv',
          `line ${line}, column ${REPLAY_COLUMNS[j]}: "${c.slice(0, 20)}" is not a number`,
        );
      cols[j][rows] = v;
    }
    const t = cols[0][rows];
    if (!(t > lastT))
      throw new ReplayError('bad_csv', `line ${line}: t = ${cells[idx[0]]} s does not follow ${lastT} s`);
    lastT = t;
    rows++;
  };
  for await (const chunk of chunks) {
    bytes += chunk.byteLength;
    if (bytes > maxBytes) throw tooBig(`more than ${mib(maxBytes)}`);
    const text = rest + dec.decode(chunk, { stream: true });
    let from = 0;
    for (let nl = text.indexOf('\n'); nl >= 0; nl = text.indexOf('\n', from)) {
      row(text.slice(from, nl));
      from = nl + 1;
    }
    rest = text.slice(from);
  }
  rest += dec.decode();
  if (rest !== '') row(rest);
  if (idx === null) throw new ReplayError('bad_csv', 'the file is empty');
  if (rows === 0) throw new ReplayError('bad_csv', 'the run has no samples');
  return { rows, cols: Object.fromEntries(REPLAY_COLUMNS.map((n, j) => [n, cols[j].subarray(0, rows)])) };
}

/** The tracked output's column in a control mode: q2 (position) or the spring force (force). */
export const trackedColumn = (mode) => (mode === 'force' ? 'spring_force_meas' : 'q2_meas');

/**
 * Min/max envelope of `ys` (sampled at `ts`, ascending) on `buckets` equal buckets of [0, span]:
 * two values per bucket (min and max, in the order they occur; NaN where the bucket has no finite
 * sample), at the shared abscissa of `envelopeX`. Several series on the same grid share one x.
 */
export function envelope(ts, ys, span, buckets) {
  const out = new Float64Array(2 * buckets).fill(NaN);
  const lo = new Float64Array(buckets).fill(Infinity);
  const hi = new Float64Array(buckets).fill(-Infinity);
  const loAt = new Int32Array(buckets);
  const hiAt = new Int32Array(buckets);
  const n = Math.min(ts.length, ys.length);
  for (let i = 0; i < n; i++) {
    const y = ys[i];
    if (!Number.isFinite(y)) continue;
    const b = Math.min(buckets - 1, Math.max(0, Math.floor((ts[i] / span) * buckets)));
    if (y < lo[b]) {
      lo[b] = y;
      loAt[b] = i;
    }
    if (y > hi[b]) {
      hi[b] = y;
      hiAt[b] = i;
    }
  }
  for (let b = 0; b < buckets; b++) {
    if (lo[b] === Infinity) continue;
    const minFirst = loAt[b] <= hiAt[b];
    out[2 * b] = minFirst ? lo[b] : hi[b];
    out[2 * b + 1] = minFirst ? hi[b] : lo[b];
  }
  return out;
}

/** The abscissa of `envelope`: a quarter and three quarters into each bucket. */
export function envelopeX(span, buckets) {
  const x = new Float64Array(2 * buckets);
  const w = span / buckets;
  for (let b = 0; b < buckets; b++) {
    x[2 * b] = (b + 0.25) * w;
    x[2 * b + 1] = (b + 0.75) * w;
  }
  return x;
}

/** Index of the last sample of `ts` (ascending) at or before `t`; 0 if `t` is before the first. */
export function indexAt(ts, t) {
  let lo = 0;
  let hi = ts.length - 1;
  if (hi < 0 || t <= ts[0]) return 0;
  if (t >= ts[hi]) return hi;
  while (hi - lo > 1) {
    const m = (lo + hi) >> 1;
    if (ts[m] <= t) lo = m;
    else hi = m;
  }
  return lo;
}

/**
 * Error figures of the recording `rec` and the prediction `pred` (both `{rows, cols}` as
 * readRunCsv returns; the prediction's row k is sample k, at k Ts), over the recorded samples the
 * prediction has: rms tracking error (the `error` column, else output - reference), peak |u|,
 * and the rms of recorded - predicted output (the model error the Rig tab shows live).
 */
export function errorFigures(rec, pred, ts, mode) {
  const out = trackedColumn(mode);
  const acc = () => ({ se: 0, n: 0, peakU: 0 });
  const a = acc();
  const b = acc();
  let diff = 0;
  let nd = 0;
  const err = (d, i) => {
    const e = d.cols.error[i];
    return Number.isFinite(e) ? e : d.cols[out][i] - d.cols.r[i];
  };
  const add = (s, e, u) => {
    if (Number.isFinite(e)) {
      s.se += e * e;
      s.n++;
    }
    if (Math.abs(u) > s.peakU) s.peakU = Math.abs(u);
  };
  for (let i = 0; i < rec.rows; i++) {
    const k = Math.round(rec.cols.t[i] / ts);
    if (k < 0 || k >= pred.rows) continue;
    add(a, err(rec, i), rec.cols.u[i]);
    add(b, err(pred, k), pred.cols.u[k]);
    const d = rec.cols[out][i] - pred.cols[out][k];
    if (Number.isFinite(d)) {
      diff += d * d;
      nd++;
    }
  }
  const fig = (s) => ({ rms: s.n ? Math.sqrt(s.se / s.n) : NaN, peakU: s.peakU, n: s.n });
  return { recording: fig(a), prediction: fig(b), modelRms: nd ? Math.sqrt(diff / nd) : NaN, matched: nd };
}
