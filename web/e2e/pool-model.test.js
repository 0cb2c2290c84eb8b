// The Pool panel's state logic (src/pool-model.js) on the server's shapes (docs/server.md: GET
// /api/rigs, /api/rigs/{id}/health, /api/queue, /api/bookings, the admin routes): plain
// functions, JSON in, view model out. No browser, no server, no clock (`now` is given).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import {
  adminProbe,
  announcement,
  clockSkew,
  bookingRequest,
  bookingRows,
  clock,
  errorText,
  groupFromForm,
  joinBody,
  joinGate,
  kSeries,
  kinds,
  local,
  localInput,
  poolMode,
  queueView,
  rigFromHash,
  rigRows,
  sparkPaths,
  stateView,
  tokenClaims,
  usageView,
  utc,
  waitText,
  watchedRig,
} from '../src/pool-model.js';

const NOW = Date.UTC(2026, 11, 22, 7, 0, 0);
const rigs = [
  {
    id: 'sim-2',
    kind: 'sim',
    state: 'in_session',
    identity: {},
    holder: 'alice',
    session: { user: 'alice', ends_ms: NOW + 599_500 },
    health: { at_ms: NOW - 60_000, verdict: 'healthy', k: { value: 3.1416, half_width: 0.0123 } },
  },
  { id: 'sim-1', kind: 'sim', state: 'unhealthy', identity: {}, holder: null, session: null, health: null },
  { id: 'hw-1', kind: 'hardware', state: 'offline', identity: {}, holder: null, session: null, health: null },
  { id: 'x', kind: 'sim', state: 'rebooting', holder: null, session: null, health: null },
];

test('clock and wait: a countdown rounds up, never negative; hours when needed', () => {
  assert.equal(clock(599.5), '10:00');
  assert.equal(clock(599), '9:59');
  assert.equal(clock(0.2), '0:01');
  assert.equal(clock(-5), '0:00');
  assert.equal(clock(3723), '1:02:03');
  assert.equal(waitText(30), 'under a minute');
  assert.equal(waitText(90), 'about 1:30');
  assert.equal(waitText(undefined), 'unknown');
  assert.equal(waitText(-1), 'unknown');
});

test('times: UTC to the minute, local time and the datetime-local value agree', () => {
  assert.equal(utc(NOW), '2026-12-22 07:00 UTC');
  assert.equal(utc(NaN), '–');
  const l = localInput(NOW);
  assert.match(l, /^\d{4}-\d{2}-\d{2}T\d{2}:\d{2}$/);
  assert.equal(new Date(l).getTime(), NOW, 'the local value reads back as the same instant');
  assert.equal(local(NOW), l.replace('T', ' '));
});

test('poolMode: 404 is a one-rig server, 401 wants a token, 200 a pool', () => {
  assert.equal(poolMode(200).mode, 'pool');
  const one = poolMode(404);
  assert.equal(one.mode, 'single');
  assert.match(one.why, /this server serves one rig/);
  assert.equal(poolMode(401).mode, 'locked');
  assert.equal(poolMode(500).mode, 'error');
  assert.match(poolMode(503).why, /HTTP 503/);
});

test("errorText: the server's reason, else the status", () => {
  assert.equal(
    errorText(409, { error: { code: 'too_far_ahead', message: 'at most 7 days ahead' } }),
    'too_far_ahead: at most 7 days ahead',
  );
  assert.equal(errorText(500, null), 'HTTP 500');
  assert.equal(errorText(400, { error: {} }), 'HTTP 400');
  assert.equal(errorText(400, 'text'), 'HTTP 400');
});

test('rigRows: sorted by id, state as a word and a colour class, holder, session, health', () => {
  const rows = rigRows(rigs, { now: NOW, watching: 'sim-2', me: 'alice' });
  assert.deepEqual(
    rows.map((r) => r.id),
    ['hw-1', 'sim-1', 'sim-2', 'x'],
  );
  const s2 = rows[2];
  assert.equal(s2.word, 'in session');
  assert.equal(s2.cls, 'busy');
  assert.equal(s2.holder, 'alice (you)');
  assert.equal(s2.session, 'alice (you), 10:00 left (ends 07:09 UTC)');
  assert.equal(s2.health, 'healthy, k = 3.142 ± 0.0123 N m/rad (2026-12-22 06:59 UTC)');
  assert.equal(s2.watching, true);
  assert.equal(rows[1].word, 'unhealthy');
  assert.equal(rows[1].cls, 'bad');
  assert.match(rows[1].explain, /quarantined/);
  assert.equal(rows[1].health, 'not checked yet');
  assert.equal(rows[1].holder, 'nobody');
  assert.equal(rows[1].watching, false);
  assert.equal(rows[0].kind, 'hardware');
  assert.equal(rows[0].word, 'offline');
  // a state this page does not know is shown as it is
  assert.equal(rows[3].word, 'rebooting');
  assert.equal(rigRows(null, { now: NOW }).length, 0);
  assert.equal(rigRows([{ kind: 'sim' }], { now: NOW }).length, 0, 'a rig without an id is dropped');
  for (const s of ['offline', 'suspended', 'in_session', 'unhealthy', 'degraded', 'healthy', 'unknown'])
    assert.notEqual(stateView(s).explain, 'a state this page does not know', s);
});

test('kinds and watchedRig', () => {
  assert.deepEqual(kinds(rigs), ['sim', 'hardware']);
  assert.deepEqual(kinds(undefined), []);
  assert.equal(watchedRig('sim-3', { gateway: { rig: { name: 'sim-1' } } }), 'sim-3');
  assert.equal(watchedRig(null, { gateway: { rig: { name: 'sim-1' } } }), 'sim-1');
  assert.equal(watchedRig(null, null), null);
});

const rec = (at, k, hw) => ({
  id: at,
  rig: 'sim-1',
  at_ms: at,
  verdict: 'healthy',
  reason: '',
  fit: { k: { value: k, half_width: hw } },
});

test('kSeries and sparkPaths: k over time with its band; records without k are skipped', () => {
  const s = kSeries([rec(1, 3, 0.1), { at_ms: 2, fit: {} }, rec(3, 2.4, 0.2), rec(4, NaN, 1)]);
  assert.deepEqual(s.t, [1, 3]);
  assert.deepEqual(s.v, [3, 2.4]);
  assert.deepEqual(s.hw, [0.1, 0.2]);
  assert.equal(s.summary, 'k over 2 checks: last 2.4 ± 0.2 N m/rad, range 2.4 to 3');
  assert.equal(kSeries([]).summary, 'no health check with a fitted k yet');
  const p = sparkPaths(s, 100, 20, 0);
  assert.ok(Math.abs(p.lo - 2.2) < 1e-12 && Math.abs(p.hi - 3.1) < 1e-12);
  // the first point (k = 3) near the top, the second (2.4, lower) further down
  const pts = p.line
    .slice(1)
    .split('L')
    .map((q) => q.split(',').map(Number));
  assert.equal(pts.length, 2);
  assert.deepEqual(
    pts.map((q) => q[0]),
    [0, 100],
  );
  assert.ok(pts[0][1] < pts[1][1], 'a softer spring is drawn lower');
  assert.ok(Math.abs(pts[0][1] - (20 * 0.1) / 0.9) < 0.06);
  assert.match(p.band, /^M.*Z$/);
  assert.equal(sparkPaths(kSeries([]), 100, 20), null);
  const one = sparkPaths(kSeries([rec(1, 3, 0)]), 100, 20);
  assert.match(one.line, /^M47\.0,\d+\.\dH53\.0$/, 'one check is a short dash in the middle');
});

test("joinGate: no token, a viewer's token, a token the server has no caller for; an operator may", () => {
  assert.match(joinGate({ token: null, role: 'viewer' }).why, /enter your token/);
  const v = joinGate({ token: 't', role: 'viewer' });
  assert.equal(v.may, false);
  assert.match(v.why, /viewer’s: it may watch every rig but not join/);
  assert.equal(joinGate({ token: 't', role: 'operator', queueStatus: 401 }).may, false);
  assert.deepEqual(joinGate({ token: 't', role: 'operator', queueStatus: 200 }), { may: true, why: '' });
  assert.equal(joinGate({ token: 't', role: 'viewer', queueStatus: 200 }).may, true, 'the server has a caller for it');
  assert.equal(joinGate({ token: 't', role: null }).may, true, 'not asked yet: the server decides');
  assert.match(joinGate({ token: 't', role: 'operator', queueStatus: 404 }).why, /has no queue/);
  assert.deepEqual(joinBody('kind:sim'), { kind: 'sim' });
  assert.deepEqual(joinBody('rig:sim-1'), { rig: 'sim-1' });
  assert.equal(joinBody(''), null);
});

test('queueView: none, waiting with position and wait, bound with the countdown and the show-up time', () => {
  assert.equal(queueView(null, NOW).state, 'none');
  assert.equal(queueView({ state: 'none', queue_len: 4 }, NOW).text, 'You are not in the queue; 4 waiting in all.');
  const w = queueView(
    {
      state: 'waiting',
      ticket: { id: 7, user: 'carol', group: 'default', kind: 'sim', rig: null, joined_ms: NOW },
      position: 2,
      wait_s: 95,
      queue_len: 3,
    },
    NOW,
  );
  assert.equal(w.text, 'You are number 2 in the queue for any sim rig; estimated wait about 1:35; 3 waiting in all.');
  assert.equal(w.banner, '');
  assert.equal(w.key, 'waiting:7');
  const q = {
    state: 'bound',
    rig: 'sim-2',
    session: { id: 5, user: 'alice', group: 'default', rig: 'sim-2', start_ms: NOW - 1000, end_ms: NOW + 599_000 },
    show_up_by_ms: NOW + 59_000,
    queue_len: 0,
  };
  const b = queueView(q, NOW);
  assert.equal(b.banner, 'Your session on sim-2: 9:59 left — take control within 59 s');
  assert.equal(b.watch, 'sim-2');
  assert.equal(b.warn, false);
  assert.equal(queueView(q, NOW, { holding: true }).banner, 'Your session on sim-2: 9:59 left');
  assert.equal(queueView(q, NOW + 60_000).banner, 'Your session on sim-2: 8:59 left', 'show-up time over');
  const late = queueView(q, NOW + 540_000, { holding: true });
  assert.equal(late.warn, true);
  assert.equal(
    late.banner,
    'Your session on sim-2: 0:59 left — less than a minute: the rig stops and is disabled at the end',
  );
  assert.equal(queueView(q, NOW + 538_000).warn, false);
});

test('announcement: once when bound, once at the last minute, once at the end', () => {
  const none = queueView({ state: 'none' }, NOW);
  const wait = queueView({ state: 'waiting', ticket: { id: 1, kind: 'sim' }, position: 1, wait_s: 10 }, NOW);
  const q = { state: 'bound', rig: 'sim-1', session: { id: 9, rig: 'sim-1', end_ms: NOW + 600_000 } };
  const b1 = queueView(q, NOW);
  const b2 = queueView(q, NOW + 1000);
  const warn = queueView(q, NOW + 545_000);
  assert.equal(announcement(none, wait), wait.text);
  assert.equal(announcement(wait, wait), '');
  assert.match(announcement(wait, b1), /^sim-1 is yours now: take control within 60 seconds/);
  assert.equal(announcement(b1, b2), '');
  assert.match(announcement(b2, warn), /^One minute left on sim-1/);
  assert.equal(announcement(warn, warn), '');
  assert.equal(announcement(warn, none), 'Your session on sim-1 ended.');
});

test('bookingRequest: a local start becomes ms; a missing field is named', () => {
  const start = localInput(NOW + 3_600_000);
  assert.deepEqual(bookingRequest('kind:sim', start), { body: { kind: 'sim', start_ms: NOW + 3_600_000 } });
  assert.deepEqual(bookingRequest('rig:sim-1', start).body, { rig: 'sim-1', start_ms: NOW + 3_600_000 });
  assert.equal(bookingRequest('', start).field, 'target');
  assert.equal(bookingRequest('kind:sim', '').field, 'start');
  assert.equal(bookingRequest('kind:sim', '2026-13-45T99:99').field, 'start');
});

test('bookingRows: soonest first, local with UTC, the state and whether it can be cancelled', () => {
  const b = (id, start, end, cancelled = false) => ({
    id,
    user: 'alice',
    group: 'default',
    kind: 'sim',
    rig: null,
    start_ms: start,
    end_ms: end,
    cancelled,
  });
  const rows = bookingRows(
    [
      b(2, NOW + 7_200_000, NOW + 7_800_000),
      b(1, NOW - 60_000, NOW + 540_000),
      b(3, NOW - 9e6, NOW - 8e6),
      b(4, NOW + 1e6, NOW + 2e6, true),
    ],
    NOW,
  );
  assert.deepEqual(
    rows.map((r) => [r.id, r.state, r.cancellable]),
    [
      [3, 'over', false],
      [1, 'now', true],
      [4, 'cancelled', false],
      [2, 'booked', true],
    ],
  );
  assert.match(rows[3].when, /your time \(2026-12-22 09:00 UTC\), 10:00 long$/);
  assert.equal(rows[3].what, 'any sim rig');
});

test("groupFromForm: a valid group, and each field's reason", () => {
  assert.deepEqual(
    groupFromForm({
      name: 'lab-a',
      session_s: '600',
      bookings_per_day: '2',
      book_ahead_s: '604800',
      total_hours: '10.5',
    }),
    { group: { name: 'lab-a', session_s: 600, bookings_per_day: 2, book_ahead_s: 604800, total_hours: 10.5 } },
  );
  const bad = groupFromForm({
    name: 'a b',
    session_s: '0',
    bookings_per_day: '1.5',
    book_ahead_s: '',
    total_hours: '-1',
  });
  assert.deepEqual(Object.keys(bad.errors).sort(), [
    'book_ahead_s',
    'bookings_per_day',
    'name',
    'session_s',
    'total_hours',
  ]);
  assert.equal(bad.errors.session_s, 'at least 1 s');
});

test('usageView: rows and minutes per user, most first', () => {
  const u = usageView([
    { user: 'bob', group: 'default', rig: 'sim-1', start_ms: NOW, minutes: 10 },
    { user: 'alice', group: 'default', rig: 'sim-2', start_ms: NOW, end_ms: NOW + 90_000, ended: 'time_up' },
    { user: 'bob', group: 'default', rig: 'sim-2', start_ms: NOW, minutes: 2.25 },
    { nobody: true },
  ]);
  assert.equal(u.rows.length, 3);
  assert.equal(u.rows[1].minutes, '1.5');
  assert.equal(u.rows[1].ended, 'time_up');
  assert.deepEqual(u.totals, [
    { user: 'bob', minutes: '12.3' },
    { user: 'alice', minutes: '1.5' },
  ]);
});

test("clockSkew: the server's Date header against the round trip; small offsets are none", () => {
  const t = Date.UTC(2026, 11, 22, 7, 0, 0);
  const date = new Date(t).toUTCString();
  assert.equal(clockSkew(date, t + 100, t + 300), 0, 'same clock');
  assert.equal(clockSkew(date, t - 60_000, t - 59_800), 60_400, 'this browser a minute behind');
  assert.equal(clockSkew(date, t + 90_000, t + 90_200), -89_600, 'this browser 90 s ahead');
  assert.equal(clockSkew(null, t, t), 0);
  assert.equal(clockSkew('not a date', t, t), 0);
});

test('rigFromHash and the token claims', () => {
  assert.equal(rigFromHash('#s=fig4&tab=rig&rig=sim-2'), 'sim-2');
  assert.equal(rigFromHash('#tab=rig&rig=..%2Fetc'), null);
  assert.equal(rigFromHash(''), null);
  const claims = { role: 'operator', name: 'Zoë', nbf: 0, exp: 1, jti: 'a', scope: 'admin' };
  const b64 = Buffer.from(JSON.stringify(claims)).toString('base64url');
  assert.deepEqual(tokenClaims(`sea1.${b64}.c2ln`), claims);
  assert.equal(tokenClaims('static-token'), null);
  assert.equal(tokenClaims('sea1.!!.x'), null);
  assert.equal(adminProbe(`sea1.${b64}.c2ln`), 'auto');
  const plain = Buffer.from(JSON.stringify({ ...claims, scope: undefined })).toString('base64url');
  assert.equal(adminProbe(`sea1.${plain}.c2ln`), 'no');
  assert.equal(adminProbe('0123abcd'), 'ask', "a static token may be the admin token: asked on the user's word");
  assert.equal(adminProbe('sea1.broken'), 'no');
  assert.equal(adminProbe(null), 'no');
});
