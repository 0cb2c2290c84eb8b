// What the plots take in and give out, as methods of Plots (plots.js mixes them in): opened CSV
// files drawn over the live lines, the tracked output kept for the next run's overlay, and a plot
// saved as a PNG with its title, axis labels and legend. Imports only the leaf plot-style.js.
import { OVERLAY_COLORS, seriesOpts } from './plot-style.js';

export const fileMethods = {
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
  },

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
  },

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
  },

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
  },
};
