// The Pool panel's state logic as plain functions (JSON in, view model out), so that node can
// test them without a browser (e2e/pool-model.test.js). The shapes are the server's
// (crates/class: GET /api/rigs, /api/rigs/{id}/health, /api/queue, /api/bookings, the admin
// routes); nothing here touches the DOM, the network or the clock: `now` (ms) is passed in.

/** A rig's state (sea-class RigState): the word shown, a class for its colour, and a sentence. */
export const STATES = {
  offline: ['offline', 'off', 'its gateway is not connected'],
  suspended: ['suspended', 'off', 'an admin took it out of the pool'],
  in_session: ['in session', 'busy', "bound to a user's session, or running its health check"],
  unhealthy: ['unhealthy', 'bad', 'quarantined: the last health check failed or faulted; not handed out'],
  degraded: ['degraded', 'warn', 'handed out, flagged: the last health check drifted from the reference'],
  healthy: ['healthy', 'ok', 'the last health check is within limits'],
  unknown: ['unknown', 'muted', 'connected, not checked yet'],
};

/** What the panel shows for `state` (an unknown string is shown as it is, never dropped). */
export function stateView(state) {
  const s = STATES[state];
  return s
    ? { word: s[0], cls: s[1], explain: s[2] }
    : { word: String(state ?? '?'), cls: 'muted', explain: 'a state this page does not know' };
}

/** A number for people: at most 4 significant digits. */
export function num(v) {
  if (typeof v !== 'number' || !Number.isFinite(v)) return '–';
  if (Number.isInteger(v)) return String(v);
  return Math.abs(v) >= 1e-3 && Math.abs(v) < 1e4 ? String(+v.toPrecision(4)) : v.toExponential(3);
}

/** Seconds as a clock: "9:59", "1:02:03"; negative is "0:00". Whole seconds, rounded up (a
 * countdown that shows 0:00 is over). */
export function clock(s) {
  const t = Math.max(0, Math.ceil(Number(s) || 0));
  const h = Math.floor(t / 3600);
  const m = Math.floor((t % 3600) / 60);
  const sec = String(t % 60).padStart(2, '0');
  return h ? `${h}:${String(m).padStart(2, '0')}:${sec}` : `${m}:${sec}`;
}

/** A wait in words: "about 1:30", "under a minute" below 60 s, "unknown" without a number. */
export function waitText(s) {
  if (typeof s !== 'number' || !Number.isFinite(s) || s < 0) return 'unknown';
  return s < 60 ? 'under a minute' : `about ${clock(s)}`;
}

const pad = (n) => String(n).padStart(2, '0');
/** UTC, to the minute: "2026-12-22 07:30 UTC". */
export function utc(ms) {
  if (!Number.isFinite(ms)) return '–';
  return `${new Date(ms).toISOString().slice(0, 16).replace('T', ' ')} UTC`;
}
/** Local time, to the minute, in the browser's zone: "2026-12-22 08:30". */
export function local(ms) {
  if (!Number.isFinite(ms)) return '–';
  const d = new Date(ms);
  return `${d.getFullYear()}-${pad(d.getMonth() + 1)}-${pad(d.getDate())} ${pad(d.getHours())}:${pad(d.getMinutes())}`;
}
/** A `<input type="datetime-local">` value for `ms` (local time, to the minute). */
export function localInput(ms) {
  return local(ms).replace(' ', 'T');
}

/**
 * What a response means for the panel: `{mode, why}`. GET /api/rigs: 200 -> 'pool'; 404 -> 'single'
 * (a server without the class routes serves one rig, the Rig tab works as before); 401 -> 'locked'
 * (the server wants a viewer token for lab data); anything else -> 'error'.
 */
export function poolMode(status) {
  if (status === 200) return { mode: 'pool', why: '' };
  if (status === 404)
    return { mode: 'single', why: 'this server serves one rig (it has no pool): the Rig tab below is it' };
  if (status === 401)
    return { mode: 'locked', why: 'the server shows its rigs to token holders only: enter your token and connect' };
  return { mode: 'error', why: `could not read the rigs (HTTP ${status})` };
}

/** The server's reason from an error body `{"error": {"code", "message"}}`, else the status. */
export function errorText(status, body) {
  const e = body && typeof body === 'object' ? body.error : null;
  if (e && (e.message || e.code)) return e.code ? `${e.code}: ${e.message ?? ''}`.trim() : String(e.message);
  return `HTTP ${status}`;
}

/** The rig being watched: the one chosen, else the one the WebSocket's status names. */
export function watchedRig(chosen, status) {
  return chosen || status?.gateway?.rig?.name || null;
}

/**
 * The rows of the rig table from GET /api/rigs. `now` ms, `watching` the watched rig's id, `me`
 * the caller's name (to say "you"). Sorted by id (the server's order is not promised).
 */
export function rigRows(rigs, { now, watching = null, me = null } = {}) {
  if (!Array.isArray(rigs)) return [];
  return rigs
    .filter((r) => r && typeof r.id === 'string')
    .map((r) => {
      const st = stateView(r.state);
      const holder = r.holder ? (me && r.holder === me ? `${r.holder} (you)` : r.holder) : 'nobody';
      const s = r.session;
      const session =
        s && Number.isFinite(s.ends_ms)
          ? `${s.user}${me && s.user === me ? ' (you)' : ''}, ${clock((s.ends_ms - now) / 1000)} left (ends ${utc(s.ends_ms).slice(11)})`
          : 'none';
      const h = r.health;
      const health = h
        ? `${h.verdict}${h.k && Number.isFinite(h.k.value) ? `, k = ${num(h.k.value)} ± ${num(h.k.half_width)} N m/rad` : ''} (${utc(h.at_ms)})`
        : 'not checked yet';
      return {
        id: r.id,
        kind: r.kind === 'hardware' ? 'hardware' : r.kind === 'sim' ? 'sim' : String(r.kind ?? '?'),
        state: String(r.state ?? ''),
        word: st.word,
        cls: st.cls,
        explain: st.explain,
        holder,
        session,
        health,
        healthAt: h?.at_ms ?? null,
        verdict: h?.verdict ?? '',
        watching: r.id === watching,
      };
    })
    .sort((a, b) => (a.id < b.id ? -1 : a.id > b.id ? 1 : 0));
}

/** The kinds in the pool, sim first (the choices of "any rig of a kind"). */
export function kinds(rigs) {
  const ks = new Set((Array.isArray(rigs) ? rigs : []).map((r) => r?.kind).filter((k) => typeof k === 'string'));
  return [...ks].sort((a, b) => (a === 'sim' ? -1 : b === 'sim' ? 1 : a < b ? -1 : 1));
}

/**
 * k over time from GET /api/rigs/{id}/health (newest last): `{t, v, hw}` (ms, N m/rad, 95 %
 * half-width) of the records whose fit has a finite k, and a one-line summary.
 */
export function kSeries(records) {
  const t = [];
  const v = [];
  const hw = [];
  for (const r of Array.isArray(records) ? records : []) {
    const k = r?.fit?.k;
    if (!k || !Number.isFinite(k.value) || !Number.isFinite(r.at_ms)) continue;
    t.push(r.at_ms);
    v.push(k.value);
    hw.push(Number.isFinite(k.half_width) ? Math.abs(k.half_width) : 0);
  }
  const n = v.length;
  const summary = n
    ? `k over ${n} check${n === 1 ? '' : 's'}: last ${num(v[n - 1])} ± ${num(hw[n - 1])} N m/rad` +
      (n > 1 ? `, range ${num(Math.min(...v))} to ${num(Math.max(...v))}` : '')
    : 'no health check with a fitted k yet';
  return { t, v, hw, summary };
}

/**
 * An SVG drawing of `series` (kSeries) in a `w` x `h` box: `line` (the values) and `band` (value
 * ± half-width) as path data, y growing down; checks spaced evenly (their order matters, not the
 * hours between them). Null with no points.
 */
export function sparkPaths(series, w, h, pad = 2) {
  const n = series?.v?.length ?? 0;
  if (!n) return null;
  let lo = Infinity;
  let hi = -Infinity;
  for (let i = 0; i < n; i++) {
    lo = Math.min(lo, series.v[i] - series.hw[i]);
    hi = Math.max(hi, series.v[i] + series.hw[i]);
  }
  if (!(hi > lo)) {
    const d = Math.abs(lo) * 0.05 || 1;
    lo -= d;
    hi += d;
  }
  const x = (i) => (n === 1 ? w / 2 : pad + ((w - 2 * pad) * i) / (n - 1));
  const y = (v) => pad + ((h - 2 * pad) * (hi - v)) / (hi - lo);
  const f = (a) => a.toFixed(1);
  const pts = series.v.map((v, i) => `${f(x(i))},${f(y(v))}`);
  const line = n === 1 ? `M${f(x(0) - 3)},${f(y(series.v[0]))}H${f(x(0) + 3)}` : `M${pts.join('L')}`;
  const up = series.v.map((v, i) => `${f(x(i))},${f(y(v + series.hw[i]))}`);
  const down = series.v.map((v, i) => `${f(x(i))},${f(y(v - series.hw[i]))}`).reverse();
  const band = n === 1 ? '' : `M${up.join('L')}L${down.join('L')}Z`;
  return { line, band, lo, hi };
}

/**
 * Whether the caller may join the queue or book, and if not, the sentence why. `token` the token
 * field (null if empty), `role` the WebSocket's role for it ('operator' | 'viewer' | null),
 * `queue` the last GET /api/queue answer's status (401: the server has no caller for the token).
 */
export function joinGate({ token, role, queueStatus }) {
  if (!token)
    return {
      may: false,
      why: 'Watching is open to everyone; to join the queue or book, enter your token and connect.',
    };
  if (queueStatus === 404)
    return { may: false, why: 'This server lists its rigs but has no queue or bookings: watch any rig.' };
  // The server's answer decides (an admin token may be a viewer on /ws/ui and still a caller here).
  if (queueStatus === 401 || (role === 'viewer' && queueStatus !== 200))
    return {
      may: false,
      why: 'This token is a viewer’s: it may watch every rig but not join the queue or book (ask for an operator token).',
    };
  return { may: true, why: '' };
}

/** What "Join queue" sends for the chosen target ('kind:sim' or 'rig:sim-1'), or null. */
export function joinBody(target) {
  const m = /^(kind|rig):(.+)$/.exec(String(target || ''));
  return m ? { [m[1]]: m[2] } : null;
}

/** What a ticket waits for, in words. */
export function targetText(t) {
  if (!t) return '';
  return t.rig ? `rig ${t.rig}` : `any ${t.kind ?? '?'} rig`;
}

/** Below this many seconds left the session warns (the server's notice comes at 60 s). */
export const WARN_S = 60;

/**
 * The caller's place from GET /api/queue at `now` (ms): `{state, text, banner, watch, warn,
 * key}`. `holding`: this page holds the rig's operator lock (so "take control" is done).
 * `banner` (bound only) is the countdown line; `watch` the rig to watch (bound only); `warn` the
 * last minute; `key` changes when the place does (so an announcement is made once per change).
 */
export function queueView(q, now, { holding = false } = {}) {
  const len = Number.isFinite(q?.queue_len) ? q.queue_len : null;
  const all = len == null ? '' : `; ${len} waiting in all`;
  if (!q || q.state === 'none' || !q.state)
    return {
      state: 'none',
      text: `You are not in the queue${all}.`,
      banner: '',
      watch: null,
      warn: false,
      key: 'none',
    };
  if (q.state === 'waiting') {
    const pos = Number.isFinite(q.position) ? q.position : '?';
    return {
      state: 'waiting',
      text: `You are number ${pos} in the queue for ${targetText(q.ticket)}; estimated wait ${waitText(q.wait_s)}${all}.`,
      banner: '',
      watch: null,
      warn: false,
      key: `waiting:${q.ticket?.id ?? ''}`,
    };
  }
  if (q.state === 'bound') {
    const rig = q.rig ?? q.session?.rig ?? '?';
    const end = q.session?.end_ms;
    const left = Number.isFinite(end) ? (end - now) / 1000 : NaN;
    const showUp = Number.isFinite(q.show_up_by_ms) && !holding ? (q.show_up_by_ms - now) / 1000 : NaN;
    const warn = Number.isFinite(left) && left <= WARN_S;
    let banner = `Your session on ${rig}: ${Number.isFinite(left) ? clock(left) : '?'} left`;
    if (Number.isFinite(showUp) && showUp > 0) banner += ` — take control within ${Math.ceil(showUp)} s`;
    if (warn) banner += ' — less than a minute: the rig stops and is disabled at the end';
    return {
      state: 'bound',
      text: `You have ${rig} until ${Number.isFinite(end) ? utc(end) : '?'}${all}.`,
      banner,
      watch: rig,
      warn,
      key: `bound:${q.session?.id ?? rig}`,
    };
  }
  return {
    state: String(q.state),
    text: `Queue: ${q.state}${all}.`,
    banner: '',
    watch: null,
    warn: false,
    key: q.state,
  };
}

/** The sentence to announce (aria-live) when the place changes from `prev` to `next` (queueView), or ''. */
export function announcement(prev, next) {
  if (next.state === 'bound' && prev?.key !== next.key)
    return `${next.watch} is yours now: take control within 60 seconds or the place is lost.`;
  if (next.state === 'bound' && next.warn && !prev?.warn)
    return `One minute left on ${next.watch}: the rig stops and is disabled at the end of the session.`;
  if (prev?.state === 'bound' && next.state !== 'bound') return `Your session on ${prev.watch} ended.`;
  if (next.state === 'waiting' && prev?.state !== 'waiting') return next.text;
  return '';
}

/**
 * The booking form's request from its fields: `target` ('kind:sim' | 'rig:sim-1') and `start`
 * (an `<input type="datetime-local">` value, the browser's local time). `{body}` or `{error,
 * field}`.
 */
export function bookingRequest(target, start) {
  const t = joinBody(target);
  if (!t) return { error: 'choose a kind of rig or a rig', field: 'target' };
  if (!/^\d{4}-\d{2}-\d{2}T\d{2}:\d{2}(:\d{2})?$/.test(String(start || '')))
    return { error: 'choose the slot start (date and time)', field: 'start' };
  const ms = new Date(start).getTime(); // a datetime-local value without a zone is local time
  if (!Number.isFinite(ms)) return { error: 'not a date and time', field: 'start' };
  return { body: { ...t, start_ms: ms } };
}

/** A slot start for people: local time with UTC beside it. */
export function slotText(ms) {
  return `${local(ms)} your time (${utc(ms)})`;
}

/** The rows of the bookings table (the caller's; an admin's: everyone's), soonest first. */
export function bookingRows(list, now) {
  return (Array.isArray(list) ? list : [])
    .filter((b) => b && Number.isFinite(b.start_ms))
    .map((b) => ({
      id: b.id,
      start: b.start_ms,
      user: b.user,
      what: b.rig ? `rig ${b.rig}` : `any ${b.kind} rig`,
      when: `${slotText(b.start_ms)}, ${clock(((b.end_ms ?? b.start_ms) - b.start_ms) / 1000)} long`,
      state: b.cancelled ? 'cancelled' : b.end_ms <= now ? 'over' : b.start_ms <= now ? 'now' : 'booked',
      cancellable: !b.cancelled && b.end_ms > now,
    }))
    .sort((a, b) => a.start - b.start);
}

/** A group's fields: [key, label, what it is, integer?]. */
export const GROUP_FIELDS = [
  ['session_s', 'Session (s)', 'length of a session and of a booked slot', true],
  ['bookings_per_day', 'Bookings per day', 'most bookings a user may hold starting on one UTC day', true],
  ['book_ahead_s', 'Book ahead (s)', 'how far ahead a slot may be booked', true],
  ['total_hours', 'Total hours', 'most hours of sessions a user may use in total', false],
];

/** A Group (sea-class) from the form's strings: `{group}` or `{errors: {field: message}}`. */
export function groupFromForm(f) {
  const errors = {};
  const name = String(f.name ?? '').trim();
  if (!/^[A-Za-z0-9_.-]{1,64}$/.test(name)) errors.name = '1 to 64 characters of A-Z a-z 0-9 _ . -';
  const g = { name };
  for (const [key, , , int] of GROUP_FIELDS) {
    const s = String(f[key] ?? '').trim();
    const v = Number(s);
    if (s === '' || !Number.isFinite(v) || v < 0 || (int && !Number.isInteger(v)))
      errors[key] = int ? 'a whole number, 0 or more' : 'a number, 0 or more';
    else if (key === 'session_s' && v < 1) errors[key] = 'at least 1 s';
    else g[key] = v;
  }
  return Object.keys(errors).length ? { errors } : { group: g };
}

/**
 * GET /api/admin/usage's sessions as table rows, and the minutes per user (most first). A row's
 * minutes are the server's, else its start and end.
 */
export function usageView(sessions) {
  const rows = [];
  const per = new Map();
  for (const s of Array.isArray(sessions) ? sessions : []) {
    if (!s || typeof s.user !== 'string') continue;
    const min = Number.isFinite(s.minutes)
      ? s.minutes
      : Number.isFinite(s.end_ms) && Number.isFinite(s.start_ms)
        ? (s.end_ms - s.start_ms) / 60000
        : 0;
    rows.push({
      user: s.user,
      group: s.group ?? '',
      rig: s.rig ?? '',
      start: Number.isFinite(s.start_ms) ? utc(s.start_ms) : '–',
      minutes: num(Math.round(min * 10) / 10),
      ended: s.ended ?? (s.start_ms ? 'running' : ''),
    });
    per.set(s.user, (per.get(s.user) ?? 0) + min);
  }
  const totals = [...per]
    .sort((a, b) => b[1] - a[1])
    .map(([user, m]) => ({ user, minutes: num(Math.round(m * 10) / 10) }));
  return { rows, totals };
}

/**
 * How far the server's clock is ahead of this browser's, ms, from a response's Date header (whole
 * seconds) and the request's round trip: 0 within 2 s (the header's resolution and the trip), so
 * that a countdown does not jitter; a student's laptop a minute off still sees the right time.
 */
export function clockSkew(date, sentMs, gotMs) {
  const server = Date.parse(date ?? '');
  if (!Number.isFinite(server) || !Number.isFinite(sentMs) || !Number.isFinite(gotMs)) return 0;
  const skew = server + 500 - (sentMs + gotMs) / 2;
  return Math.abs(skew) < 2000 ? 0 : Math.round(skew);
}

/** The rig of a page link (`#...&tab=rig&rig=ID`), if it is a valid rig id. */
export function rigFromHash(hash) {
  const id = new URLSearchParams(String(hash || '').replace(/^#/, '')).get('rig');
  return id && /^[A-Za-z0-9_.-]{1,64}$/.test(id) ? id : null;
}

/**
 * The claims of a signed token (`sea1.<base64url JSON>.<signature>`), unverified (the server
 * verifies; the page only reads the scope to know whether to show the admin part), else null.
 */
export function tokenClaims(token) {
  const m = /^sea1\.([A-Za-z0-9_-]+)\.[A-Za-z0-9_-]+$/.exec(String(token || ''));
  if (!m) return null;
  try {
    const b = m[1].replace(/-/g, '+').replace(/_/g, '/');
    const text = decodeURIComponent(
      Array.from(
        atob(b + '='.repeat((4 - (b.length % 4)) % 4)),
        (c) => `%${c.charCodeAt(0).toString(16).padStart(2, '0')}`,
      ).join(''),
    );
    const c = JSON.parse(text);
    return c && typeof c === 'object' ? c : null;
  } catch {
    return null;
  }
}

/** Whether to ask the admin routes with `token`: a signed token says its scope; a static one may be the admin token. */
export function mayBeAdmin(token) {
  if (!token) return false;
  const c = tokenClaims(token);
  return c ? c.scope === 'admin' : !token.startsWith('sea1.');
}
