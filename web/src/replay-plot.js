// One plot of the replay: a few series on a fixed time axis (the whole run) and a fixed y range
// (so the axes do not move while the run plays back), drawn by uPlot from the envelopes of
// replay-data.js and revealed up to the playback time: a point count, not a new data set.
import uPlot from './vendor/uPlot.esm.js';

const toPlot = (a) => Array.from(a, (v) => (Number.isFinite(v) ? v : null));

export class ReplayPlot {
  /** `series`: [{label, stroke, dash?, width?}]; `title` names the y axis (with its unit). */
  constructor(parent, { title, series }) {
    this.box = document.createElement('div');
    this.box.className = 'replay-plot';
    parent.append(this.box);
    this.title = title;
    this.series = series;
    this.x = [];
    this.ys = series.map(() => []);
    this.shown = -1;
    this.range = [0, 1];
    this.span = 1;
    this.u = null;
    new ResizeObserver(() => {
      const w = this.box.clientWidth;
      if (this.u && w > 0 && w !== this.u.width) this.u.setSize({ width: w, height: this.u.height });
    }).observe(this.box);
  }

  build() {
    if (this.u) this.u.destroy();
    const range = () => this.range;
    this.u = new uPlot(
      {
        width: Math.max(200, this.box.clientWidth || 600),
        height: 200,
        scales: { x: { time: false, auto: false, range: () => [0, this.span] }, y: { auto: false, range } },
        axes: [{ label: 'time (s)' }, { label: this.title, size: 60 }],
        cursor: { drag: { x: false, y: false } },
        series: [
          { label: 't (s)' },
          ...this.series.map((s) => ({
            label: s.label,
            stroke: s.stroke,
            width: s.width || 1.5,
            dash: s.dash,
            spanGaps: false,
            points: { show: false },
          })),
        ],
      },
      [[], ...this.series.map(() => [])],
      this.box,
    );
    this.shown = -1;
  }

  /** The whole run: abscissa `x` (s), one envelope per series (NaN: no point), time span (s). */
  setData(x, ys, span) {
    this.x = toPlot(x);
    this.ys = ys.map(toPlot);
    this.span = span;
    let lo = Infinity;
    let hi = -Infinity;
    for (const y of this.ys)
      for (const v of y)
        if (v !== null) {
          if (v < lo) lo = v;
          if (v > hi) hi = v;
        }
    if (!(hi >= lo)) [lo, hi] = [-1, 1];
    const pad = Math.max((hi - lo) * 0.05, Math.abs(hi) * 1e-3, 1e-9);
    this.range = [lo - pad, hi + pad];
    this.build();
  }

  /** Shows the first `n` points of every series (the run up to the playback time). */
  reveal(n) {
    if (!this.u || n === this.shown) return;
    this.shown = n;
    this.u.setData([this.x.slice(0, n), ...this.ys.map((y) => y.slice(0, n))]);
  }

  destroy() {
    if (this.u) this.u.destroy();
    this.u = null;
  }
}
