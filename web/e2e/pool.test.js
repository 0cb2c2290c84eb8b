// The Pool panel end to end (issue 26): sea-server with RIGS=3 sim gateways (pool-lab.js), users
// with their own signed tokens in their own pages. A viewer sees the pool and watches any rig;
// two users each get a rig from the queue and run fig4 at the same time, each run recorded on its
// own rig; a third waits for one of those rigs with a position and gets it when it is freed; a
// booking is listed in local time with UTC and a refused one shows the server's reason; a
// viewer's token may not join; an admin edits a group, suspends and resumes a rig and sees the
// usage; a short session warns at 1 min left (announced) and ends. Every wait is bounded.
// Skipped (with the reason) when this sea-server has no pool yet.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { waitNoHorizontalScroll, axeSerious } from './browser.js';
import { ART } from './rig-lab.js';
import { poolMissing, startPool, signIn } from './pool-lab.js';
import { STATES, localInput, utc } from '../src/pool-model.js';

const MISSING = poolMissing();
const skip = MISSING || false;
const LONG = 180000; // a health check runs before a rig is handed out: on a busy machine, a while
let pool;
before(async () => {
  if (!MISSING) pool = await startPool({ gatewayArgs: ['--lockstep'] });
});
after(async () => {
  await pool?.close();
});

const text = (page, sel) => page.textContent(sel);
const rows = (page) =>
  page.$$eval('#pool-rigs tr[data-rig]', (trs) =>
    trs.map((t) => ({
      id: t.dataset.rig,
      state: t.dataset.state,
      word: t.querySelector('.pool-state').textContent,
      explain: t.querySelector('.pool-explain').textContent.trim(),
    })),
  );
const identityIs = (page, rig) =>
  page.waitForFunction((r) => document.getElementById('rig-identity').textContent.startsWith(`${r} `), rig, {
    timeout: 30000,
  });

test('Pool: a viewer sees every rig with its state as a word, watches any, and may not join', { skip }, async () => {
  const page = await pool.open('#tab=rig');
  await page.waitForSelector('#pool[data-mode="pool"]', { timeout: 30000 });
  await page.waitForFunction(
    (n) => document.querySelectorAll('#pool-rigs tr[data-rig]').length === n,
    pool.ids.length,
    {
      timeout: 30000,
    },
  );
  const list = await rows(page);
  assert.deepEqual(
    list.map((r) => r.id),
    pool.ids,
  );
  for (const r of list) {
    assert.ok(STATES[r.state], `${r.id}: a state of the pool API (${r.state})`);
    assert.equal(r.word, STATES[r.state][0]);
    assert.equal(r.explain, STATES[r.state][2]);
  }
  assert.ok(await page.isDisabled('#pool-join'));
  assert.match(await text(page, '#pool-gate'), /enter your token and connect/);
  await page.click('#pool-watch-sim-2');
  await page.waitForFunction(() => /[#&]rig=sim-2(&|$)/.test(location.hash), null, { timeout: 10000 });
  await identityIs(page, 'sim-2');
  await page.waitForSelector('#pool-rigs tr.watching[data-rig="sim-2"]', { timeout: 10000 });
  // the link opens the rig it names
  const p3 = await pool.open('#tab=rig&rig=sim-3');
  await identityIs(p3, 'sim-3');
  await p3.close();
  await page.screenshot({ path: `${ART}pool-viewer.png`, fullPage: true });
  assert.deepEqual(await axeSerious(page), [], 'axe-core: no critical or serious violations on the Pool panel');
  await page.setViewportSize({ width: 390, height: 844 });
  await waitNoHorizontalScroll(page, 'Pool panel on a phone');
  await page.close();
});

test("Pool: a viewer's token may not join the queue, and the page says why", { skip }, async () => {
  // the server has no caller for a viewer's token: GET /api/queue answers 401 (asked once)
  const page = await pool.open('#tab=rig', (u) => /\/api\/queue$/.test(u));
  await signIn(page, 'vic', pool.issue('vic', 'viewer'));
  await page.waitForFunction(() => /viewer’s/.test(document.getElementById('pool-gate').textContent), null, {
    timeout: 30000,
  });
  assert.ok(await page.isDisabled('#pool-join'));
  assert.ok(await page.isHidden('#pool-book'), 'no booking form for a viewer');
  await page.close();
});

let alice;
let bob;
let carol;
let rigA;
let rigB;

/** Joins the queue for any sim rig and waits to be bound; returns the rig from the banner. */
async function bind(page) {
  await page.waitForFunction(() => !document.getElementById('pool-join').disabled, null, { timeout: 30000 });
  await page.selectOption('#pool-target', 'kind:sim');
  await page.click('#pool-join');
  await page.waitForSelector('#pool-queue[data-state="bound"]', { timeout: LONG });
  const banner = await text(page, '#pool-banner');
  const m = banner.match(/^Your session on (sim-\d+): (\d+):(\d\d) left — take control within (\d+) s$/);
  assert.ok(m, `the banner: ${banner}`);
  assert.ok(Number(m[4]) <= 60);
  assert.match(await text(page, '#pool-announce'), new RegExp(`^${m[1]} is yours now: take control within 60`));
  // watching switched to the bound rig, and the link says so
  await identityIs(page, m[1]);
  await page.waitForFunction((r) => new RegExp(`[#&]rig=${r}(&|$)`).test(location.hash), m[1], { timeout: 10000 });
  return m[1];
}

const ok = (page, c) =>
  page.waitForFunction((c) => /^ok/.test(document.getElementById(`rig-err-${c}`).textContent), c, { timeout: 30000 });
async function press(page, c) {
  await page.waitForFunction((c) => !document.getElementById(`rig-${c}`).disabled, c, { timeout: 30000 });
  await page.click(`#rig-${c}`);
  await ok(page, c);
}

test(
  'Pool: two users each get a rig from the queue and run fig4 at the same time, each on its own rig',
  { skip },
  async () => {
    // alice's refused booking (the next tests) answers 4xx: expected
    alice = await pool.open('#tab=rig', (u) => /\/api\/bookings$/.test(u));
    bob = await pool.open('#tab=rig');
    await signIn(alice, 'alice', pool.issue('alice'));
    await signIn(bob, 'bob', pool.issue('bob'));
    rigA = await bind(alice);
    // k over the health checks (a rig is handed out after one): a small plot in the rig's row
    await alice.waitForSelector(`#pool-rigs tr[data-rig="${rigA}"] .pool-spark[data-checks] svg path.line`, {
      state: 'attached', // one check is a flat dash: no height, which playwright calls hidden
      timeout: 30000,
    });
    console.log(
      `# health: ${(await alice.$$eval('.pool-spark-text', (e) => e.map((x) => x.textContent))).join(' | ')}`,
    );
    rigB = await bind(bob);
    assert.notEqual(rigA, rigB, 'two rigs for two users');
    for (const [p, r] of [
      [alice, rigA],
      [bob, rigB],
    ]) {
      await press(p, 'acquire');
      // control taken: the show-up note goes
      await p.waitForFunction(() => !/take control/.test(document.getElementById('pool-banner').textContent), null, {
        timeout: 10000,
      });
      assert.match(await text(p, '#pool-banner'), new RegExp(`^Your session on ${r}: \\d+:\\d\\d left$`));
      await press(p, 'arm');
      await press(p, 'enable');
      await p.selectOption('#rig-exp', 'fig4');
      await p.fill('#rig-dur', '1');
    }
    await Promise.all([alice.click('#rig-start_run'), bob.click('#rig-start_run')]);
    await Promise.all([ok(alice, 'start_run'), ok(bob, 'start_run')]);
    for (const p of [alice, bob])
      await p.waitForFunction(
        () => [...document.querySelectorAll('#rig-log li')].some((l) => / ended: /.test(l.textContent)),
        null,
        {
          timeout: 60000,
        },
      );
    // each rig's recordings are its own: alice's list has her run, not bob's
    for (const [p, who, other] of [
      [alice, 'alice', 'bob'],
      [bob, 'bob', 'alice'],
    ]) {
      await p.waitForSelector('#rig-runs tr[data-run][data-ended="1"]', { timeout: 30000 });
      const ops = await p.$$eval('#rig-runs tr[data-run]', (trs) => trs.map((t) => t.children[4].textContent));
      assert.ok(
        ops.some((o) => o.split('#')[0] === who),
        `${who}'s run on ${who}'s rig: ${ops}`,
      ); // name#client
      assert.ok(!ops.some((o) => o.split('#')[0] === other), `no run of ${other} on ${who}'s rig: ${ops}`);
    }
    // the pool shows who holds what
    await alice.waitForFunction(
      ([a, b]) =>
        /alice/.test(document.querySelector(`#pool-rigs tr[data-rig="${a}"]`)?.children[3].textContent) &&
        /bob/.test(document.querySelector(`#pool-rigs tr[data-rig="${b}"]`)?.children[3].textContent),
      [rigA, rigB],
      { timeout: 30000 },
    );
    await alice.screenshot({ path: `${ART}pool-session.png`, fullPage: true });
  },
);

test('Pool: a third user waits for a taken rig with a position, and gets it when it is freed', { skip }, async () => {
  assert.ok(rigA, 'the previous test bound alice');
  carol = await pool.open('#tab=rig');
  await signIn(carol, 'carol', pool.issue('carol'));
  await carol.click(`#pool-watch-${rigA}`);
  await identityIs(carol, rigA);
  await carol.waitForFunction(() => !document.getElementById('pool-join').disabled, null, { timeout: 30000 });
  await carol.selectOption('#pool-target', `rig:${rigA}`);
  await carol.click('#pool-join');
  await carol.waitForSelector('#pool-queue[data-state="waiting"]', { timeout: 30000 });
  const place = await text(carol, '#pool-place');
  assert.match(
    place,
    new RegExp(
      `^You are number 1 in the queue for rig ${rigA}; estimated wait (about \\d+:\\d\\d|under a minute|unknown)`,
    ),
  );
  assert.match(await text(carol, '#pool-announce'), /^You are number 1/);
  await alice.click('#pool-leave'); // "End my session"
  await alice.waitForSelector('#pool-queue[data-state="none"]', { timeout: 30000 });
  assert.equal(await text(alice, '#pool-announce'), `Your session on ${rigA} ended.`);
  await carol.waitForSelector('#pool-queue[data-state="bound"]', { timeout: LONG });
  assert.match(await text(carol, '#pool-banner'), new RegExp(`^Your session on ${rigA}: `));
});

test(
  'Pool: a booking in local time with UTC, a refused one with the reason beside the field, cancel',
  { skip },
  async () => {
    const slot = Math.ceil((Date.now() + 3_600_000) / 300_000) * 300_000;
    await alice.selectOption('#pool-book-target', 'kind:sim');
    await alice.fill('#pool-book-start', localInput(slot));
    assert.equal(await text(alice, '#pool-book-utc'), `= ${utc(slot)}`);
    await alice.click('#pool-book');
    await alice.waitForSelector('#pool-book-list tr[data-booking][data-state="booked"]', { timeout: 30000 });
    const row = await text(alice, '#pool-book-list tr[data-booking]');
    assert.ok(row.includes(`(${utc(slot)})`), `the slot with UTC: ${row}`);
    assert.equal(await text(alice, '#pool-book-err'), '');
    // far too far ahead: refused with the server's reason, beside the start
    await alice.fill('#pool-book-start', localInput(slot + 400 * 86_400_000));
    await alice.click('#pool-book');
    await alice.waitForFunction(() => /^refused: \S/.test(document.getElementById('pool-book-err').textContent), null, {
      timeout: 30000,
    });
    console.log(`# booking refused: ${await text(alice, '#pool-book-err')}`);
    assert.equal(await alice.getAttribute('#pool-book-start', 'aria-invalid'), 'true');
    await alice.click('#pool-book-list tr[data-booking] button');
    await alice.waitForFunction(
      () =>
        ![...document.querySelectorAll('#pool-book-list tr[data-booking]')].some((t) => t.dataset.state === 'booked'),
      null,
      { timeout: 30000 },
    );
  },
);

let admin;
test('Pool: an admin edits a group, suspends and resumes a rig, and sees the usage', { skip }, async () => {
  admin = await pool.open('#tab=rig');
  await admin.waitForSelector('#pool[data-mode="pool"]', { timeout: 30000 });
  await admin.fill('#rig-token', pool.adminToken);
  // a static token may be the admin's or the operator's: the admin part opens on the user's word
  await admin.waitForSelector('#pool-admin-open', { state: 'visible', timeout: 30000 });
  await admin.click('#pool-admin-open');
  await admin.waitForSelector('#pool[data-admin="1"]', { timeout: 30000 });
  assert.ok(await alice.isHidden('#pool-admin'), 'no admin part for a user');
  await admin.waitForSelector('#pool-groups', { timeout: 10000 });
  // the default group's policy (edited if the server lists it, else created with these values)
  if (await admin.$('#pool-group-edit-default')) await admin.click('#pool-group-edit-default');
  await admin.fill('#pool-group-name', 'default');
  for (const [k, v] of [
    ['bookings_per_day', '4'],
    ['book_ahead_s', '604800'],
    ['total_hours', '100'],
  ])
    if (!(await admin.inputValue(`#pool-group-${k}`))) await admin.fill(`#pool-group-${k}`, v);
  // a value the page refuses is named beside its field
  await admin.fill('#pool-group-session_s', 'ten');
  await admin.click('#pool-group-save');
  assert.match(await text(admin, '#pool-group-err-session_s'), /whole number/);
  // sessions of 75 s for the default group (the last test waits for the 1-min warning)
  await admin.fill('#pool-group-session_s', '75');
  await admin.click('#pool-group-save');
  await admin.waitForFunction(() => document.getElementById('pool-group-err').textContent === 'saved default', null, {
    timeout: 30000,
  });
  assert.equal(await text(admin, '#pool-groups tr[data-group="default"] td'), '75');
  const free = pool.ids.find((id) => id !== rigA && id !== rigB);
  await admin.click(`#pool-suspend-${free}`);
  await admin.waitForSelector(`#pool-rigs tr[data-rig="${free}"][data-state="suspended"]`, { timeout: 30000 });
  await alice.waitForSelector(`#pool-rigs tr[data-rig="${free}"][data-state="suspended"]`, { timeout: 30000 });
  await admin.click(`#pool-resume-${free}`);
  await admin.waitForFunction(
    (id) => document.querySelector(`#pool-rigs tr[data-rig="${id}"]`)?.dataset.state !== 'suspended',
    free,
    { timeout: 30000 },
  );
  await admin.click('#pool-usage-refresh');
  await admin.waitForSelector('#pool-usage tr[data-user="alice"]', { timeout: 30000 });
  assert.match(await text(admin, '#pool-usage-totals'), /alice \d/);
  await admin.screenshot({ path: `${ART}pool-admin.png`, fullPage: true });
});

test(
  'Pool: a short session warns at 1 min left, visibly and announced, and ends with the rig disabled',
  { skip },
  async () => {
    await bob.click('#pool-leave'); // frees bob's rig for dave
    await bob.waitForSelector('#pool-queue[data-state="none"]', { timeout: 30000 });
    const dave = await pool.open('#tab=rig');
    await signIn(dave, 'dave', pool.issue('dave'));
    const r = await bind(dave);
    const m = (await text(dave, '#pool-banner')).match(/: (\d+):(\d\d) left/);
    assert.ok(Number(m[1]) * 60 + Number(m[2]) <= 75, 'the group’s 75 s session');
    for (const c of ['acquire', 'arm', 'enable']) await press(dave, c); // shows up (no no_show)
    await dave.waitForSelector('#pool-banner[data-warn="1"]', { timeout: 120000 });
    assert.match(await text(dave, '#pool-banner'), /less than a minute: the rig stops and is disabled at the end$/);
    assert.match(await text(dave, '#pool-announce'), new RegExp(`^One minute left on ${r}`));
    await dave.screenshot({ path: `${ART}pool-warning.png` });
    await dave.waitForSelector('#pool-queue[data-state="none"]', { timeout: 120000 });
    assert.equal(await text(dave, '#pool-announce'), `Your session on ${r} ended.`);
    await dave.waitForFunction(() => document.getElementById('rig-drive').textContent === 'disabled', null, {
      timeout: 30000,
    });
  },
);

test('Pool: no console errors or warnings, no HTTP errors but the expected ones', { skip }, () => {
  assert.deepEqual(pool.problems, []);
});
