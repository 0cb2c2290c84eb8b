// Drawing: the heat map (or the Monte Carlo histogram and ECDF), the summary table and the hovered cell.
// Methods of RobustView (robust.js), mixed into its prototype; `this` is the view.

import { LAW_COLOUR, VERDICT_WORDS, colour, niceTicks, even, fmt, tick, el, svg, stairNearest } from './robust-util.js';

export const drawMethods = {
  /** Cell `i`'s value of column `name`. */
  value(i, name) {
    return this.values[i * this.cols.length + this.cols.indexOf(name)];
  },

  /** The cell index of law `li`, first-axis index `ix`, second `iy`, in the shown slice. */
  idx(li, ix, iy) {
    return li * this.pts + (ix * this.ny + iy) * this.nz + this.iz;
  },

  layout() {
    const s = this.svg;
    s.replaceChildren();
    this.rects = null;
    this.points = null;
    const bar = this.$('r-slicebar');
    bar.hidden = true;
    if (this.mc) {
      this.layoutMc();
      return;
    }
    const g = this.grid;
    const nx = g.axes[0].values.length;
    const ny = g.axes[1] ? g.axes[1].values.length : 1;
    const nz = g.axes[2] ? g.axes[2].values.length : 1;
    const cw = Math.max(360 / nx, 4),
      ch = Math.max(300 / ny, 4);
    const pw = cw * nx,
      ph = ch * ny;
    const left = 70,
      top = 40,
      gap = 60;
    const width = left + g.laws.length * (pw + gap) + 110,
      height = top + ph + 70;
    Object.assign(this, { nx, ny, nz, pts: nx * ny * nz, cw, ch, pw, ph, left, top, gap });
    if (g.axes[2]) {
      const az = g.axes[2];
      const sel = this.$('r-slice');
      this.$('r-slice-label').firstChild.textContent = `Slice: ${az.factor} × `;
      if (sel.options.length !== nz || sel.dataset.factor !== az.factor) {
        sel.replaceChildren(...az.values.map((v, k) => el('option', { value: String(k), text: tick(v) })));
        sel.dataset.factor = az.factor;
      }
      sel.value = String(this.iz);
      bar.hidden = false;
    }
    s.setAttribute('viewBox', `0 0 ${width} ${height}`);
    const defs = svg('defs');
    const pat = svg('pattern', {
      id: 'r-hatch',
      width: 6,
      height: 6,
      patternUnits: 'userSpaceOnUse',
      patternTransform: 'rotate(45)',
    });
    pat.append(
      svg('rect', { width: 6, height: 6, fill: '#ccc' }),
      svg('line', { x1: 0, y1: 0, x2: 0, y2: 6, stroke: '#888', 'stroke-width': 2 }),
    );
    defs.append(pat);
    s.append(defs);
    const text = (x, y, t, attrs = {}) => {
      const e = svg('text', { x, y, ...attrs });
      e.textContent = t;
      s.append(e);
      return e;
    };
    this.rects = new Map();
    this.paths = [];
    const ax = g.axes[0],
      ay = g.axes[1],
      az = g.axes[2];
    g.laws.forEach((law, li) => {
      const x0 = left + li * (pw + gap);
      text(x0 + pw / 2, top - 8, law.toUpperCase() + (az ? ` (${az.factor} × ${tick(az.values[this.iz])})` : ''), {
        'text-anchor': 'middle',
        class: 'r-law',
      });
      for (let ix = 0; ix < nx; ix++)
        for (let iy = 0; iy < ny; iy++) {
          const i = this.idx(li, ix, iy);
          const r = svg('rect', {
            x: (x0 + ix * cw).toFixed(1),
            y: (top + (ny - 1 - iy) * ch).toFixed(1),
            width: cw.toFixed(1),
            height: ch.toFixed(1),
            fill: '#eef0f3',
            'data-index': i,
            class: 'r-cellrect',
          });
          this.rects.set(i, r);
          s.append(r);
        }
      const p = svg('path', { d: '', stroke: '#000', 'stroke-width': 3, fill: 'none', 'pointer-events': 'none' });
      const q = svg('path', {
        d: '',
        stroke: '#d62728',
        'stroke-width': 2,
        'stroke-dasharray': '5 3',
        fill: 'none',
        'pointer-events': 'none',
      });
      this.paths.push([p, q]);
      s.append(p, q);
      s.append(
        svg('rect', { x: x0, y: top, width: pw, height: ph, fill: 'none', stroke: '#000', 'pointer-events': 'none' }),
      );
      // Even ticks at round values (an even axis: cell centres are linear in the value).
      const ticks = (vs) => {
        if (!even(vs))
          return [...new Set([0, vs.length >> 1, vs.length - 1])].map((i) => ({ at: i, label: tick(vs[i]) }));
        const v0 = vs[0],
          v1 = vs[vs.length - 1];
        const [a, b] = v0 <= v1 ? [v0, v1] : [v1, v0];
        return niceTicks(a, b, Math.min(5, Math.max(2, vs.length))).map((t) => ({
          at: vs.length > 1 ? ((t.v - v0) / (v1 - v0)) * (vs.length - 1) : 0,
          label: t.label,
        }));
      };
      for (const t of ticks(ax.values))
        text(x0 + (t.at + 0.5) * cw, top + ph + 14, t.label, { 'text-anchor': 'middle', class: 'r-tick r-xtick' });
      text(x0 + pw / 2, top + ph + 30, `${ax.factor} scale`, { 'text-anchor': 'middle', class: 'r-tick' });
      if (ay) {
        for (const t of ticks(ay.values))
          text(x0 - 4, top + (ny - t.at - 0.5) * ch + 4, t.label, { 'text-anchor': 'end', class: 'r-tick r-ytick' });
        text(x0 - 40, top + ph / 2, `${ay.factor} scale`, {
          'text-anchor': 'middle',
          transform: `rotate(-90 ${x0 - 40} ${top + ph / 2})`,
          class: 'r-tick',
        });
      }
    });
    const bx = width - 90;
    for (let k = 0; k < 50; k++)
      s.append(
        svg('rect', {
          x: bx,
          y: (top + (k * ph) / 50).toFixed(1),
          width: 14,
          height: (ph / 50 + 0.3).toFixed(2),
          fill: colour(1 - k / 49),
          'pointer-events': 'none',
        }),
      );
    // the colour bar names what it scales (the metric, its unit when known, the log scale)
    const metric = this.$('r-metric').value;
    const unit = /error|p2p/.test(metric)
      ? ' (rad, N m in force mode)'
      : /u_noise|effort|estimate/.test(metric)
        ? ' (N m)'
        : '';
    this.barTitle = text(width - 2, top - 8, `${metric}, log`, {
      class: 'r-tick',
      id: 'r-bar-title',
      'text-anchor': 'end',
    });
    this.barTitle.append(svg('title'));
    this.barTitle.lastChild.textContent = `colour: ${metric}${unit}, log scale`;
    this.hiText = text(bx + 16, top + 8, '', { class: 'r-tick' });
    this.loText = text(bx + 16, top + ph, '', { class: 'r-tick' });
    text(bx - 10, top + ph + 30, 'hatched: diverged', { class: 'r-tick' });
    text(
      left,
      height - 8,
      'black: boundary of the stable verdict; dashed red: of the linearised loop alone' +
        (az ? '; one colour scale for all slices' : ''),
      { class: 'r-tick' },
    );
    this.focusRect = svg('rect', {
      fill: 'none',
      stroke: '#fca311',
      'stroke-width': 2.5,
      'pointer-events': 'none',
      visibility: 'hidden',
    });
    s.append(this.focusRect);
    s.setAttribute(
      'aria-label',
      `Heat map of ${this.$('r-metric').value}: ${g.laws.map((l) => l.toUpperCase()).join(' and ')} over ${g.axes
        .slice(0, 2)
        .map((a) => `${a.factor} ${tick(a.values[0])}…${tick(a.values[a.values.length - 1])}`)
        .join(' by ')}${az ? `, slice ${az.factor} × ${tick(az.values[this.iz])}` : ''}`,
    );
  },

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

  scheduleDraw() {
    if (this.drawPending) return;
    this.drawPending = true;
    requestAnimationFrame(() => {
      this.drawPending = false;
      this.draw();
    });
  },

  draw() {
    if (!this.job) return;
    this.drawSummary();
    if (this.mc) {
      this.drawMc();
      return;
    }
    if (!this.rects) return;
    this.svg.setAttribute(
      'aria-label',
      this.svg.getAttribute('aria-label').replace(/^Heat map of [^:]+:/, `Heat map of ${this.$('r-metric').value}:`),
    );
    const metric = this.$('r-metric').value;
    const lg = new Array(this.total).fill(null);
    let lo = Infinity,
      hi = -Infinity;
    for (let i = 0; i < this.total; i++) {
      if (this.lines[i] === null) continue;
      const v = this.value(i, metric);
      if (this.value(i, 'bounded') === 1 && v > 0 && Number.isFinite(v)) {
        lg[i] = Math.log10(v);
        lo = Math.min(lo, lg[i]);
        hi = Math.max(hi, lg[i]);
      }
    }
    const span = hi > lo ? hi - lo : 1;
    for (const [i, r] of this.rects) {
      const fill = this.lines[i] === null ? '#eef0f3' : lg[i] === null ? 'url(#r-hatch)' : colour((lg[i] - lo) / span);
      r.setAttribute('fill', fill);
    }
    if (this.barTitle) this.barTitle.firstChild.textContent = `${this.$('r-metric').value}, log`;
    this.hiText.textContent = Number.isFinite(hi) ? (10 ** hi).toExponential(2) : '';
    this.loText.textContent = Number.isFinite(lo) ? (10 ** lo).toExponential(2) : '';
    const { nx, ny, cw, ch, pw, left, top, gap } = this;
    this.grid.laws.forEach((_, li) => {
      const x0 = left + li * (pw + gap);
      // Boundaries between stable and not stable computed neighbours: of the verdict (black) and
      // of the linearised mismatched loop alone (dashed red), as `sea map --plot` draws them.
      [(i) => Number(this.value(i, 'verdict') === this.stableCode), (i) => this.value(i, 'linear_stable')].forEach(
        (get, k) => {
          const st = (ix, iy) => {
            const i = this.idx(li, ix, iy);
            const v = this.lines[i] === null ? NaN : get(i);
            return Number.isNaN(v) ? null : v;
          };
          let d = '';
          for (let ix = 0; ix < nx; ix++)
            for (let iy = 0; iy < ny; iy++) {
              const a = st(ix, iy);
              if (a === null) continue;
              const x = x0 + ix * cw,
                y = top + (ny - 1 - iy) * ch;
              if (ix + 1 < nx) {
                const b = st(ix + 1, iy);
                if (b !== null && b !== a) d += `M${(x + cw).toFixed(1)} ${y.toFixed(1)}v${ch.toFixed(1)}`;
              }
              if (iy + 1 < ny) {
                const b = st(ix, iy + 1);
                if (b !== null && b !== a) d += `M${x.toFixed(1)} ${y.toFixed(1)}h${cw.toFixed(1)}`;
              }
            }
          this.paths[li][k].setAttribute('d', d);
        },
      );
    });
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

  /** The summary table `sea map` prints (per law: runs, stable, percentiles), for the cells done. */
  drawSummary() {
    // While cells arrive, at most every 0.5 s (it reads every cell done); always at the end.
    const now = performance.now();
    if (this.state === 'running' && now - (this.summaryAt || 0) < 500) return;
    this.summaryAt = now;
    const box = this.$('r-summary');
    const metric = this.$('r-metric').value;
    let sum;
    try {
      sum = JSON.parse(this.job.summary(this.lines.filter((l) => l !== null).join('\n'), metric));
    } catch (err) {
      box.textContent = `summary: ${err.message || err}`;
      return;
    }
    const level = (q) => (this.mc ? `p${q}` : q === 0 ? 'min' : q === 100 ? 'max' : q === 50 ? 'median' : `p${q}`);
    const heads = [
      'law',
      'runs',
      'stable',
      'oscillates',
      'large error',
      'lin. unstable',
      'diverged',
      ...sum.levels.map(level),
    ];
    const spread = this.mc ? ' (percentiles, as sea map prints them)' : ' (spread over the grid, as sea map prints it)';
    const caption =
      `Verdict per cell, worst first: diverged; lin. unstable: bounded, but the linearised mismatched ` +
      `sampled loop has spectral radius ≥ 1; large error: rms error above the reference span ` +
      `(${fmt(this.job.referenceSpan())}); oscillates: steady-state peak to peak above 5 % of it; ` +
      `stable: none of these. ${metric} over the runs that did not diverge${spread}.`;
    const t = el(
      'table',
      { class: 'r-table', id: 'r-summary-table' },
      el('caption', { text: caption }),
      el('thead', {}, el('tr', {}, ...heads.map((h) => el('th', { scope: 'col', text: h })))),
    );
    const body = el('tbody');
    for (const r of sum.rows) {
      body.append(
        el(
          'tr',
          { 'data-law': r.law },
          el('th', { scope: 'row', text: r.law.toUpperCase() }),
          ...[r.runs, ...[...r.verdicts].reverse()].map((v) => el('td', { text: String(v) })),
          ...r.printed.map((v) => el('td', { text: v })),
        ),
      );
    }
    t.append(body);
    box.replaceChildren(t);
    box.dataset.text = sum.text;
  },

  describe(i) {
    const g = this.grid;
    if (this.mc) {
      const n = g.samples;
      const law = g.laws[Math.floor(i / n)];
      const line = this.lines[i];
      const scales = line ? JSON.parse(line).scales : [];
      return {
        law,
        at:
          `draw ${i % n}` +
          (scales.length ? `: ${g.factors.map(([f], k) => `${f} × ${fmt(scales[k])}`).join(', ')}` : ''),
      };
    }
    const law = g.laws[Math.floor(i / this.pts)];
    let rest = i % this.pts;
    const at = new Array(g.axes.length);
    for (let k = g.axes.length - 1; k >= 0; k--) {
      const n = g.axes[k].values.length;
      at[k] = rest % n;
      rest = Math.floor(rest / n);
    }
    return { law, at: g.axes.map((a, k) => `${a.factor} × ${tick(a.values[at[k]])}`).join(', ') };
  },

  show(i) {
    if (!this.job || i < 0 || i >= this.total) return;
    const { law, at } = this.describe(i);
    const metric = this.$('r-metric').value;
    const p = this.root.querySelector('#r-cell');
    if (this.lines[i] === null) {
      p.textContent = `${law.toUpperCase()} ${at}: not computed yet`;
      return;
    }
    const lin = this.value(i, 'linear_stable');
    const linear = lin === 1 ? 'stable' : lin === 0 ? 'unstable' : 'unknown';
    const verdict = VERDICT_WORDS[this.verdicts[this.value(i, 'verdict')]] || 'unknown';
    p.textContent =
      `${law.toUpperCase()} ${at}: ${metric} = ${fmt(this.value(i, metric))}, ` +
      `max |e| = ${fmt(this.value(i, 'max_abs_error'))}, ` +
      `steady-state e = ${fmt(this.value(i, 'steady_state_error'))}, ` +
      `steady-state p2p = ${fmt(this.value(i, 'steady_state_p2p'))}: ` +
      `${verdict} (${this.value(i, 'samples')} samples); ` +
      `linearised loop: spectral radius ${fmt(this.value(i, 'spectral_radius'))} (${linear}). ` +
      'Click to run it in the lab.';
    p.dataset.index = String(i);
  },
};
