// The Monte Carlo view of the robustness map: a histogram and an ECDF of the metric per law, the
// hovered run. Methods of RobustView (robust.js), mixed into its prototype; `this` is the view.

import { LAW_COLOUR, niceTicks, fmt, tick, svg, stairNearest } from './robust-util.js';

export const mcMethods = {
  /** Monte Carlo: a histogram (left) and an ECDF (right) of the metric, the laws overlaid. */
  layoutMc() {
    const s = this.svg;
    const W = 760,
      H = 330,
      m = { l: 60, r: 20, t: 30, b: 60 },
      pw = (W - m.l - m.r - 60) / 2,
      ph = H - m.t - m.b;
    Object.assign(this, { mcBox: { W, H, m, pw, ph } });
    s.setAttribute('viewBox', `0 0 ${W} ${H}`);
    this.mcLayer = svg('g');
    s.append(this.mcLayer);
    s.setAttribute(
      'aria-label',
      `Monte Carlo: histogram and empirical CDF of ${this.$('r-metric').value} over the runs that did not diverge, ` +
        this.grid.laws.map((l) => l.toUpperCase()).join(' and '),
    );
    this.focusRect = null;
  },

  /** The bounded runs' (those that did not diverge) metric values per law (sorted) and their cells. */
  mcRuns(metric) {
    const per = this.grid.laws.map(() => []);
    const n = this.grid.samples;
    for (let i = 0; i < this.total; i++) {
      if (this.lines[i] === null || this.value(i, 'bounded') !== 1) continue;
      const v = this.value(i, metric);
      if (Number.isFinite(v)) per[Math.floor(i / n)].push([v, i]);
    }
    for (const p of per) p.sort((a, b) => a[0] - b[0]);
    return per;
  },

  drawMc() {
    const metric = this.$('r-metric').value;
    const { H, m, pw, ph } = this.mcBox;
    const g = this.mcLayer;
    g.replaceChildren();
    this.svg.setAttribute(
      'aria-label',
      this.svg.getAttribute('aria-label').replace(/of [^ ]+ over/, `of ${metric} over`),
    );
    const text = (x, y, t, attrs = {}) => {
      const e = svg('text', { x, y, ...attrs });
      e.textContent = t;
      g.append(e);
      return e;
    };
    const per = this.mcRuns(metric);
    const all = per.flat().map((p) => p[0]);
    const log = all.length > 0 && all.every((v) => v > 0);
    const tf = (v) => (log ? Math.log10(v) : v);
    // (a loop, not Math.min(...all): a million runs would overflow the argument list)
    let lo = Infinity,
      hi = -Infinity;
    for (const v of all) {
      const t = tf(v);
      if (t < lo) lo = t;
      if (t > hi) hi = t;
    }
    if (!all.length) {
      lo = 0;
      hi = 1;
    }
    if (hi <= lo) {
      lo -= 0.5;
      hi += 0.5;
    }
    const X = (x0, v) => x0 + ((tf(v) - lo) / (hi - lo)) * pw;
    const panels = [m.l, m.l + pw + 60];
    const bins = Math.max(
      5,
      Math.min(40, Math.round(Math.sqrt(Math.max(all.length / Math.max(per.length, 1), 1)) * 2)),
    );
    const counts = per.map((p) => {
      const c = new Array(bins).fill(0);
      for (const [v] of p) c[Math.min(bins - 1, Math.floor(((tf(v) - lo) / (hi - lo)) * bins))]++;
      return c;
    });
    const cmax = counts.flat().reduce((a, c) => Math.max(a, c), 1);
    panels.forEach((x0, k) => {
      g.append(
        svg('rect', { x: x0, y: m.t, width: pw, height: ph, fill: '#fff', stroke: '#000', 'pointer-events': 'none' }),
      );
      text(x0 + pw / 2, m.t - 10, k ? 'empirical CDF (bounded runs)' : 'histogram (bounded runs)', {
        'text-anchor': 'middle',
        class: 'r-law',
      });
      for (const t of niceTicks(lo, hi, 5, log))
        text(x0 + ((t.v - lo) / (hi - lo)) * pw, m.t + ph + 14, t.label, {
          'text-anchor': 'middle',
          class: 'r-tick r-xtick',
        });
      text(x0 + pw / 2, m.t + ph + 30, `${metric}${log ? ' (log scale)' : ''}`, {
        'text-anchor': 'middle',
        class: 'r-tick',
      });
      // Counts: whole 1-2-5 steps up to the tallest bin; the CDF: 0, 0.5, 1 in one format.
      const yt = k
        ? niceTicks(0, 1, 3)
        : niceTicks(0, cmax, Math.min(5, cmax + 1)).filter((t) => Number.isInteger(Math.round(t.v * 1e9) / 1e9));
      for (const t of yt)
        text(x0 - 4, m.t + ph * (1 - t.v / (k ? 1 : cmax)) + 4, t.label, {
          'text-anchor': 'end',
          class: 'r-tick r-ytick',
        });
    });
    text(14, m.t + ph / 2, 'runs', {
      transform: `rotate(-90 14 ${m.t + ph / 2})`,
      'text-anchor': 'middle',
      class: 'r-tick',
    });
    this.points = new Map();
    const draws = per.reduce((a, p) => a + p.length, 0) <= this.maxPoints;
    // The ECDF panel's hit area, under the points: the pointer picks the nearest run
    // (nearestRun), whatever the number of runs, with no element per run.
    const x1 = panels[1];
    g.append(
      svg('rect', {
        id: 'r-hit',
        x: x1,
        y: m.t,
        width: pw,
        height: ph,
        fill: 'none',
        'pointer-events': 'all',
        'data-lo': lo,
        'data-hi': hi,
        'data-log': String(log),
      }),
    );
    // Each law's runs on screen (viewBox units), in value order: x rising, the CDF level rising;
    // and grouped by the half-unit cell they fall in (gx, gy: its first run; g0: first ranks).
    this.mcXY = per.map((p) => {
      const n = p.length;
      const xs = new Float64Array(n),
        ys = new Float64Array(n);
      const gx = [],
        gy = [],
        g0 = [];
      let qx = NaN,
        qy = NaN;
      p.forEach(([v], k) => {
        xs[k] = X(x1, v);
        ys[k] = m.t + ph - ((k + 1) / n) * ph;
        const a = Math.floor(xs[k] * 2),
          b = Math.floor(ys[k] * 2);
        if (a !== qx || b !== qy) {
          gx.push(xs[k]);
          gy.push(ys[k]);
          g0.push(k);
          qx = a;
          qy = b;
        }
      });
      g0.push(n);
      return { xs, ys, gx, gy, g0 };
    });
    this.mcRank = new Int32Array(this.total).fill(-1);
    per.forEach((p) =>
      p.forEach(([, i], k) => {
        this.mcRank[i] = k;
      }),
    );
    this.grid.laws.forEach((law, li) => {
      const col = LAW_COLOUR[law];
      // Histogram: outlined steps, lightly filled, so both laws stay readable overlaid.
      let d = `M${panels[0]} ${m.t + ph}`;
      counts[li].forEach((c, b) => {
        const y = m.t + ph - (c / cmax) * ph;
        d += `V${y.toFixed(1)}H${(panels[0] + ((b + 1) / bins) * pw).toFixed(1)}`;
      });
      d += `V${m.t + ph}`;
      g.append(
        svg('path', { d, stroke: col, 'stroke-width': 2, fill: col, 'fill-opacity': 0.15, 'pointer-events': 'none' }),
      );
      const p = per[li];
      const n = p.length;
      if (!n) return;
      let e = `M${panels[1]} ${m.t + ph}`;
      p.forEach(([v], k) => {
        const x = X(panels[1], v).toFixed(1);
        e += `H${x}V${(m.t + ph - ((k + 1) / n) * ph).toFixed(1)}`;
      });
      e += `H${panels[1] + pw}`;
      g.append(svg('path', { d: e, stroke: col, 'stroke-width': 2, fill: 'none', 'pointer-events': 'none' }));
      if (draws) {
        p.forEach(([v, i], k) => {
          const c = svg('circle', {
            cx: X(panels[1], v).toFixed(1),
            cy: (m.t + ph - ((k + 1) / n) * ph).toFixed(1),
            r: 3.5,
            fill: col,
            'data-index': i,
            class: 'r-cellrect',
          });
          this.points.set(i, c);
          g.append(c);
        });
      }
    });
    const leg = this.grid.laws
      .map(
        (l, li) => `${l.toUpperCase()} (${LAW_COLOUR[l] === '#0072b2' ? 'blue' : 'orange'}): ${per[li].length} bounded`,
      )
      .join('; ');
    text(
      m.l,
      H - 10,
      `${leg}. Hover the CDF for the nearest run` +
        `${draws ? '' : ` (over ${this.maxPoints} runs: no points drawn)`}; click to run it.`,
      { class: 'r-tick' },
    );
    this.focusRect = svg('circle', {
      r: 6,
      fill: 'none',
      stroke: '#fca311',
      'stroke-width': 2.5,
      'pointer-events': 'none',
      visibility: 'hidden',
    });
    // The marked run's tooltip: law, draw, metric and factor scales (all in the values line too).
    this.tip = svg('text', { id: 'r-tip', class: 'r-tick r-tip', 'pointer-events': 'none', visibility: 'hidden' });
    g.append(this.focusRect, this.tip);
    this.mcPer = per;
  },

  /**
   * The bounded run nearest (on screen) to the pointer at client (cx, cy) on the ECDF, -1 if none.
   * Per law the runs lie on a staircase (x non-decreasing, y falling with the rank), kept as
   * `mcXY` with the runs grouped into the half-unit screen cells they fall in (consecutive ranks;
   * a law has at most a few thousand cells whatever N). The nearest cell by `stairNearest`, then
   * the nearest run in it and its two neighbour cells: never farther than the nearest run by
   * more than a cell's diagonal (0.71 screen units).
   */
  nearestRun(cx, cy) {
    const ctm = this.svg.getScreenCTM();
    if (!ctm || !this.mcXY) return -1;
    const p = new DOMPoint(cx, cy).matrixTransform(ctm.inverse());
    let best = -1,
      bd = Infinity;
    this.mcXY.forEach(({ xs, ys, gx, gy, g0 }, li) => {
      const c = stairNearest(gx, gy, p.x, p.y);
      if (c < 0) return;
      const to = Math.min(g0.length - 1, c + 2);
      for (let k = g0[Math.max(0, c - 1)]; k < g0[to]; k++) {
        const d = (xs[k] - p.x) ** 2 + (ys[k] - p.y) ** 2;
        if (d < bd) {
          bd = d;
          best = this.mcPer[li][k][1];
        }
      }
    });
    return best;
  },

  /** Puts the ECDF marker on run `i` (a bounded run) and makes it the focus. */
  mark(i) {
    const k = this.mcRank?.[i] ?? -1;
    if (k < 0 || !this.focusRect) return;
    const { xs, ys } = this.mcXY[Math.floor(i / this.grid.samples)];
    this.focus = i;
    this.focusRect.setAttribute('cx', xs[k].toFixed(1));
    this.focusRect.setAttribute('cy', ys[k].toFixed(1));
    this.focusRect.setAttribute('visibility', 'visible');
    if (!this.tip) return;
    const { law, at } = this.describe(i);
    const { m, pw, ph } = this.mcBox;
    const x1 = m.l + pw + 60;
    const left = xs[k] > x1 + pw / 2; // the tip on the side with room
    const metric = this.$('r-metric').value;
    this.tip.textContent = `${law.toUpperCase()} ${at}: ${metric} ${fmt(this.value(i, metric))}`;
    this.tip.setAttribute('x', (xs[k] + (left ? -10 : 10)).toFixed(1));
    this.tip.setAttribute('y', Math.min(m.t + ph - 6, Math.max(m.t + 12, ys[k] - 10)).toFixed(1));
    this.tip.setAttribute('text-anchor', left ? 'end' : 'start');
    this.tip.setAttribute('visibility', 'visible');
  },
};
