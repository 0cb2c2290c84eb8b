// Text and targets in an SVG drawn narrower than its viewBox (the 860-unit Bode plot on a 350 px
// phone) shrink with it: 11 px labels became 4 px. keepLegible() sets `--text-k` on the SVG, the
// factor (>= 1) by which its CSS font sizes are multiplied so that they come out at their CSS
// size on screen, whatever the viewBox and the width (and whenever either changes).
/** Screen px per viewBox unit of `svg` (1 if unknown). */
export function svgScale(svg) {
  const vb = svg.viewBox?.baseVal;
  const w = svg.getBoundingClientRect().width;
  return vb && vb.width && w ? w / vb.width : 1;
}
/** Keeps `svg`'s text at its CSS size on screen; `onChange(k)` after a change of scale (e.g. to redraw targets). */
export function keepLegible(svg, onChange = null) {
  let last = 0;
  const fit = () => {
    const k = Math.min(1, svgScale(svg));
    if (Math.abs(k - last) < 1e-3) return;
    last = k;
    svg.style.setProperty('--text-k', String(1 / k));
    onChange?.(k);
  };
  if (typeof ResizeObserver !== 'undefined') new ResizeObserver(fit).observe(svg);
  new MutationObserver(fit).observe(svg, { attributes: true, attributeFilter: ['viewBox'] });
  fit();
}
