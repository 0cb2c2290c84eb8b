// The min/max envelope a live plot keeps: samples arrive at 2 kHz, each plot keeps per bucket of
// samples its minimum and maximum (so noise in u stays visible), at most a window's worth of
// buckets. Leaf module.

const LIM = 1e6;
function fin(v) {
  return Number.isFinite(v) && Math.abs(v) < LIM ? v : null;
}

/** Envelope buffer for a set of columns, sharing one x. */
export class Envelope {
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
