// The page's one DOM-building helper: an element with attributes (`text` sets its text) and
// children. Plain, so that the modules that build tables and panels share it.

/**
 * `<tag attrs...>kids</tag>`; the attribute `text` becomes the element's text, `true` an empty
 * attribute, and `null`, `undefined` or `false` leave the attribute out.
 */
export function el(tag, attrs = {}, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs))
    if (v == null || v === false) continue;
    else if (k === 'text') e.textContent = v;
    else e.setAttribute(k, v === true ? '' : v);
  e.append(...kids);
  return e;
}
