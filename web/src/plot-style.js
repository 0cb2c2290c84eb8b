// How the live plots look: the run's colours, the tick labels, the y axis width, one series's
// uPlot options. Leaf module (no imports).

export const COLORS = {
  prc: '#1f6fd1',
  dfc: '#e07b00',
  ref: '#222222',
  true: '#2a9d3a',
  push: '#9b59b6',
  mark: '#2a9d3a',
  rig: '#c0392b',
  sim: '#1f6fd1',
};
// Sweep twins: distinct hues (Okabe-Ito, colour-blind safe), not shades of one colour.
const PALETTE = ['#009e73', '#0072b2', '#d55e00', '#cc79a7', '#56b4e9', '#e69f00', '#000000', '#999933'];
/** Colour of a twin: PRC blue, DFC orange, sweep twins one distinct hue each (low g first). */
export function twinColor(label, i) {
  return COLORS[label] || PALETTE[i % PALETTE.length];
}

/** Decimals needed to write `x` exactly to 6 significant digits (0.00025 -> 5, 2.5 -> 1, 200 -> 0). */
function decimals(x) {
  const s = String(+Math.abs(x).toPrecision(6));
  const [m, e] = s.split('e');
  const d = (m.split('.')[1] || '').length - (e ? Number(e) : 0);
  return Math.max(0, d);
}
/**
 * Axis tick labels: as many decimals as the tick step needs, the same for every tick, so that
 * neighbours never read the same (2.285 and 2.29 were both "2.29") and a small step is not
 * rounded away (only "0" was left); exponent form for very small or large values.
 */
export function tickLabels(vals, incr) {
  const fin = vals.filter((v) => v != null && Number.isFinite(v));
  if (!fin.length) return vals.map(() => '');
  const step = incr > 0 ? incr : fin.length > 1 ? Math.abs(fin[1] - fin[0]) : Math.abs(fin[0]) || 1;
  const big = Math.max(...fin.map(Math.abs));
  const dec = decimals(step);
  const expo = big >= 1e6 || dec > 6;
  const ed = expo ? Math.max(0, Math.min(6, Math.floor(Math.log10(big || 1)) - Math.floor(Math.log10(step)))) : 0;
  return vals.map((v) => {
    if (v == null || !Number.isFinite(v)) return '';
    if (Math.abs(v) < step * 1e-6) return '0';
    return expo ? v.toExponential(ed) : v.toFixed(dec);
  });
}
/** Width available inside `el` (its content box), px; at least 160. */
export function contentWidth(el) {
  const cs = getComputedStyle(el);
  const w = el.clientWidth - parseFloat(cs.paddingLeft || '0') - parseFloat(cs.paddingRight || '0');
  return Math.max(160, Math.floor(w || 0));
}
/** Width of a y axis holding the labels `vals`: the widest label in the axis font, plus the tick and gaps. */
export function axisSize(u, vals) {
  if (!vals || !vals.length) return 48;
  const ctx = u.ctx;
  const ax = u.axes[1];
  ctx.save();
  ctx.font = Array.isArray(ax.font) ? ax.font[0] : ax.font || '12px system-ui, sans-serif';
  const w = Math.max(...vals.map((v) => ctx.measureText(String(v)).width)) / devicePixelRatio;
  ctx.restore();
  const size = Math.ceil(w + (ax.ticks?.size ?? 10) + (ax.gap ?? 5) + 8);
  const host = u.root.parentElement;
  if (host) {
    host.dataset.yaxis = String(size);
    host.dataset.ylabel = String(Math.ceil(w));
  }
  return Math.max(36, size);
}
// Opened files over the live lines: dark greys and muted hues, dashed (the live colours stay the run's).
export const OVERLAY_COLORS = ['#555b66', '#8c6d1f', '#4f7a5a', '#7a4f6d'];
/** uPlot options of one series of a time plot. */
export function seriesOpts(s) {
  return {
    label: s.label,
    stroke: s.color,
    width: 1.25,
    dash: s.dash,
    spanGaps: false,
    value: (u, v) => (v == null ? '–' : (+v.toPrecision(4)).toString()),
  };
}
