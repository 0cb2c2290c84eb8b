// The design view's SVG helpers: elements, number format, an axes mapping (linear or log x)
// with its frame and ticks, and even 1-2-5 ticks. Shared by design.js and design-plots.js.
export const NS = 'http://www.w3.org/2000/svg';

export function el(name, attrs = {}, parent = null) {
  const e = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, String(v));
  if (parent) parent.append(e);
  return e;
}
export const fmt = (v) =>
  Math.abs(v) >= 1e4 || (Math.abs(v) < 1e-3 && v !== 0) ? v.toExponential(3) : String(+v.toPrecision(4));

/** Axes mapping for one SVG panel. */
export class Axes {
  constructor(svg, w, h, pad) {
    this.svg = svg;
    this.w = w;
    this.h = h;
    this.pad = pad;
  }
  set(x0, x1, y0, y1, logx = false) {
    Object.assign(this, { x0, x1, y0, y1, logx });
  }
  X(x) {
    const { pad, w } = this;
    const f = this.logx
      ? (Math.log(x) - Math.log(this.x0)) / (Math.log(this.x1) - Math.log(this.x0))
      : (x - this.x0) / (this.x1 - this.x0);
    return pad.l + f * (w - pad.l - pad.r);
  }
  Y(y) {
    const { pad, h } = this;
    return pad.t + (1 - (y - this.y0) / (this.y1 - this.y0)) * (h - pad.t - pad.b);
  }
  invX(px) {
    const { pad, w } = this;
    const f = (px - pad.l) / (w - pad.l - pad.r);
    return this.logx
      ? Math.exp(Math.log(this.x0) + f * (Math.log(this.x1) - Math.log(this.x0)))
      : this.x0 + f * (this.x1 - this.x0);
  }
  invY(py) {
    const { pad, h } = this;
    return this.y0 + (1 - (py - pad.t) / (h - pad.t - pad.b)) * (this.y1 - this.y0);
  }
  /** Pointer event -> data coordinates (the SVG scales with its box). */
  at(ev) {
    const r = this.svg.getBoundingClientRect();
    return {
      x: this.invX(((ev.clientX - r.left) / r.width) * this.w),
      y: this.invY(((ev.clientY - r.top) / r.height) * this.h),
    };
  }
  /** The panel's frame and axis labels (an empty `xlabel`: none, for the upper of stacked panels). */
  frame(g, xlabel, ylabel) {
    const { pad, w, h } = this;
    const yc = (pad.t + h - pad.b) / 2;
    el('rect', { x: pad.l, y: pad.t, width: w - pad.l - pad.r, height: h - pad.t - pad.b, class: 'd-frame' }, g);
    if (xlabel)
      el('text', { x: (w + pad.l - pad.r) / 2, y: h - 4, class: 'd-label', 'text-anchor': 'middle' }, g).textContent =
        xlabel;
    const t = el(
      'text',
      { x: 12, y: yc, class: 'd-label', 'text-anchor': 'middle', transform: `rotate(-90 12 ${yc})` },
      g,
    );
    t.textContent = ylabel;
  }
  /** Grid lines and tick labels (`fx` null: no x labels, for the upper of stacked panels). */
  ticks(g, xs, ys, fx = fmt, fy = fmt) {
    for (const x of xs) {
      el('line', { x1: this.X(x), x2: this.X(x), y1: this.pad.t, y2: this.h - this.pad.b, class: 'd-grid' }, g);
      if (fx)
        el(
          'text',
          { x: this.X(x), y: this.h - this.pad.b + 13, class: 'd-tick', 'text-anchor': 'middle' },
          g,
        ).textContent = fx(x);
    }
    for (const y of ys) {
      el('line', { x1: this.pad.l, x2: this.w - this.pad.r, y1: this.Y(y), y2: this.Y(y), class: 'd-grid' }, g);
      el('text', { x: this.pad.l - 4, y: this.Y(y) + 4, class: 'd-tick', 'text-anchor': 'end' }, g).textContent = fy(y);
    }
  }
}
export function niceTicks(a, b, n = 5) {
  const span = b - a;
  const step0 = span / n;
  const mag = 10 ** Math.floor(Math.log10(step0));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= step0) || mag * 10;
  const out = [];
  for (let v = Math.ceil(a / step) * step; v <= b + 1e-9 * span; v += step) out.push(+v.toPrecision(12));
  return out;
}
