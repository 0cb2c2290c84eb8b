// The robustness map's heat map: one panel per law, cells coloured by the metric, the axes' ticks,
// the colour bar. Methods of RobustView (robust.js), mixed into its prototype; `this` is the view.

import { colour, niceTicks, even, tick, el, svg } from './robust-util.js';

export const heatmapMethods = {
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
};
