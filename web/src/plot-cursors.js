// The plots' marks and delta cursors, as methods of Plots (plots.js mixes them in): the dashed
// lines of live settings changes, cursors A and B put by clicks, and the readout under each time
// plot (dt, and each shown series's values at A and B and their difference). Imports only the
// leaves plot-style.js and plot-extra.js.
import { COLORS } from './plot-style.js';
import { nearestIndex } from './plot-extra.js';

export const cursorMethods = {
  /** uPlot's draw hook: the delta cursors, then the live settings changes (dashed, labelled). */
  drawMarks(u) {
    this.drawCursors(u);
    const marks = this.marks;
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
  },

  /** With the cursors on, a click (no drag) on plot `d` puts cursor A, the next B, and so on. */
  listenForCursors(d) {
    d.u.over.addEventListener('click', () => {
      if (!this.cursors.on || d.u.cursor.left == null || d.u.cursor.left < 0) return;
      const t = d.u.posToVal(d.u.cursor.left, 'x');
      const which = this.cursors.next === 'b' ? 'b' : 'a';
      this.cursors[which] = +t.toFixed(4);
      this.cursors.next = which === 'a' ? 'b' : 'a';
      this.cursorsChanged();
      this.onCursors?.();
    });
  },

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
  },

  /** Redraws the cursors and the readouts (the cursors were moved). */
  cursorsChanged() {
    for (const d of this.plots) if (!d.xy) d.u.redraw(false, false);
    this.updateDelta();
  },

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
  },
};
