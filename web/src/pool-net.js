// What the Pool panel's modules share: the REST call (the token as a Bearer header, the JSON
// answer or the server's error) and small DOM builders.

/**
 * `method path` with `token` (null: none) and a JSON `body`: resolves to `{status, body, ok,
 * sent, date}` (`body` the parsed JSON, null when there is none; `sent` when the request left,
 * ms; `date` the server's Date header, if any); a network failure is status 0.
 */
export async function api(path, { token = null, method = 'GET', body } = {}) {
  const headers = {};
  if (token) headers.Authorization = `Bearer ${token}`;
  if (body !== undefined) headers['Content-Type'] = 'application/json';
  let r;
  const sent = Date.now();
  try {
    r = await fetch(path, {
      method,
      cache: 'no-store',
      headers,
      body: body === undefined ? undefined : JSON.stringify(body),
    });
  } catch (err) {
    return { status: 0, ok: false, body: { error: { code: 'network', message: String(err.message || err) } } };
  }
  let parsed = null;
  const text = await r.text().catch(() => '');
  if (text)
    try {
      parsed = JSON.parse(text);
    } catch {
      parsed = null;
    }
  return { status: r.status, ok: r.ok, body: parsed, sent, date: r.headers.get('date') };
}

/** An element with attributes (`text` sets its text) and children. */
export function el(tag, attrs = {}, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs))
    if (v == null || v === false) continue;
    else if (k === 'text') e.textContent = v;
    else e.setAttribute(k, v === true ? '' : v);
  e.append(...kids);
  return e;
}

const SVG = 'http://www.w3.org/2000/svg';
/** An SVG element with attributes. */
export function svg(tag, attrs = {}, ...kids) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  e.append(...kids);
  return e;
}

/** `table` in a region that scrolls sideways on a narrow screen (focusable, so a keyboard can scroll it). */
export function scroller(table, label) {
  return el(
    'div',
    {
      class: 'pool-scroll',
      role: 'region',
      'aria-label': `${label} (scrolls sideways on a narrow screen)`,
      tabindex: '0',
    },
    table,
  );
}

/** A button. */
export function button(id, text, onClick, attrs = {}) {
  const b = el('button', { type: 'button', id, ...attrs, text });
  b.addEventListener('click', onClick);
  return b;
}
