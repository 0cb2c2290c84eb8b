// The page served by an edge (issue 27, docs/scale.md): a real nats-server, a rig server with
// `--nats` and `--public-url` and a sim gateway, and one edge (`sea-server --edge`), all on
// 127.0.0.1 (edge-lab.js). The page opened from the EDGE: a viewer gets live telemetry from the
// bus; the operator token takes the lock, arms and runs fig4 through the edge (NATS request/reply
// to the rig server), the run is recorded on the rig server (its GET /api/runs), and the page's
// runs list shows it through the edge, with its downloads and its replay (the edge proxies the
// rig server's /api/runs). Every wait is bounded (60 s); every process is killed at
// the end, also on failure.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { startEdgeLab, getJson, until, EDGE_NAME, ART } from './edge-lab.js';

let lab;
before(async () => {
  lab = await startEdgeLab();
  console.log(`# edge ${lab.edgeUrl} lists rig ${lab.rigId} of ${lab.rigUrl} (NATS ${lab.natsUrl})`);
});
after(async () => {
  await lab?.close();
});

const WAIT = 60000;
// The edge has no class service: its GET /api/queue (asked once with a token) is a 404, which the
// page takes as "a server without the queue", as from a rig server without one (rig-lab.js).
const queueLess = (u) => /\/api\/queue$/.test(u || '');
const count = (page) => page.evaluate(() => Number(document.getElementById('rig-samples').dataset.count));
/** The run this file's operator recorded (test 2), for test 3, and its samples. */
let runId = null;
let runSamples = 0;

test("the edge's GET /api/bus says it is connected to NATS and hears the rig", async () => {
  const b = await getJson(`${lab.edgeUrl}api/bus`);
  assert.equal(b.status, 200);
  assert.equal(b.body.edge, EDGE_NAME);
  assert.equal(b.body.connected, true);
  const rig = b.body.rigs.find((r) => r.id === lab.rigId);
  assert.ok(rig?.online, JSON.stringify(b.body.rigs));
  assert.equal(rig.url, lab.rigUrl.replace(/\/$/, ''));
});

test('Rig tab from an edge: a viewer sees the connection and live telemetry from the bus', async () => {
  const page = await lab.open('#tab=rig', { expected: queueLess });
  await page.waitForSelector('#rig-conn[data-state="connected"]', { timeout: WAIT });
  assert.match(await page.textContent('#rig-role'), /viewer/);
  await page.waitForFunction(() => /^connected/.test(document.getElementById('rig-gateway').textContent), null, {
    timeout: WAIT,
  });
  await page.waitForFunction(() => Number(document.getElementById('rig-samples').dataset.count) > 0, null, {
    timeout: WAIT,
  });
  // Telemetry keeps arriving: 1000 more samples (0.5 s of the 2 kHz rig), however long that takes here.
  const n1 = await count(page);
  await page.waitForFunction((n1) => Number(document.getElementById('rig-samples').dataset.count) > n1 + 1000, n1, {
    timeout: WAIT,
  });
  console.log(`# edge viewer: telemetry keeps arriving (${n1} -> ${await count(page)} samples)`);
  for (const c of ['enable', 'arm', 'acquire', 'start_run', 'stop'])
    assert.ok(await page.isDisabled(`#rig-${c}`), `${c} disabled for a viewer`);
  // A viewer forging a command past the disabled button: the edge refuses it, shown beside it.
  await page.evaluate(() => window.seaRig.command('enable'));
  await page.waitForFunction(() => /forbidden/.test(document.getElementById('rig-err-enable').textContent), null, {
    timeout: WAIT,
  });
  await page.screenshot({ path: `${ART}edge-viewer.png`, fullPage: true });
  await page.close();
  assert.deepEqual(lab.problems, [], 'no console errors or warnings, no HTTP errors');
});

test('Rig tab from an edge: the operator takes the lock, arms and runs fig4; the rig server records it', async () => {
  const page = await lab.open('#tab=rig', { expected: queueLess });
  await page.waitForSelector('#rig-conn[data-state="connected"]', { timeout: WAIT });
  await page.fill('#rig-name', 'edge-e2e');
  await page.fill('#rig-token', lab.token);
  await page.click('#rig-connect');
  await page.waitForFunction(() => /operator/.test(document.getElementById('rig-role').textContent), null, {
    timeout: WAIT,
  });
  const ok = (c) =>
    page.waitForFunction((c) => /^ok/.test(document.getElementById(`rig-err-${c}`).textContent), c, { timeout: WAIT });
  await page.waitForFunction(() => document.getElementById('rig-identity').dataset.session !== '', null, {
    timeout: WAIT,
  });
  for (const c of ['acquire', 'arm', 'enable']) {
    await page.waitForFunction((c) => !document.getElementById(`rig-${c}`).disabled, c, { timeout: WAIT });
    await page.click(`#rig-${c}`);
    await ok(c);
  }
  assert.match(await page.textContent('#rig-holder'), /edge-e2e/);
  await page.selectOption('#rig-exp', 'fig4');
  await page.fill('#rig-dur', '1');
  await page.click('#rig-start_run');
  await ok('start_run');
  await page.waitForFunction(() => /completed/.test(document.getElementById('rig-log').textContent), null, {
    timeout: WAIT,
  });
  await page.screenshot({ path: `${ART}edge-operator.png`, fullPage: true });
  // The run is on the rig server (an edge records nothing): its GET /api/runs?rig=ID lists it.
  const q = `api/runs?rig=${encodeURIComponent(lab.rigId)}`;
  const run = await until(
    async () => {
      const r = await getJson(`${lab.rigUrl}${q}`, lab.token);
      return r.status === 200 && Array.isArray(r.body)
        ? r.body.find((x) => x.experiment === 'fig4' && /edge-e2e/.test(x.operator) && x.end_reason === 'completed')
        : null;
    },
    "the run on the rig server's GET /api/runs",
    WAIT,
    200,
  );
  runId = run.id;
  runSamples = run.samples;
  console.log(`# run ${run.id} (fig4, ${run.samples} samples) recorded on the rig server ${lab.rigUrl}`);
  // The edge's own answer is the rig server's list (proxied: its --public-url is http://; a 307
  // to another origin would be blocked by the page's CSP, connect-src 'self').
  const e = await getJson(`${lab.edgeUrl}${q}`, lab.token);
  assert.equal(e.status, 200, `the edge's GET /${q}: HTTP ${e.status}${e.location ? ` -> ${e.location}` : ''}`);
  assert.ok(
    e.body.some((x) => x.id === run.id),
    `the edge's list has run ${run.id}`,
  );
  await page.click('#rig-stop');
  await ok('stop');
  await page.waitForFunction(() => document.getElementById('rig-drive').textContent === 'disabled', null, {
    timeout: WAIT,
  });
  await page.close();
  assert.deepEqual(lab.problems, [], 'no console errors or warnings, no HTTP errors');
});

test("Rig tab from an edge: the page's runs list shows the run; its downloads and replay through the edge", async () => {
  assert.ok(runId, 'the operator test recorded a run');
  const mine = [];
  const page = await lab.open('#tab=rig', { expected: queueLess });
  // this test's problems only (a failing list here says nothing of the tests above)
  page.on('console', (m) => {
    if (m.type() === 'error' || m.type() === 'warning') mine.push(`${m.type()}: ${m.text()}`);
  });
  await page.waitForSelector('#rig-conn[data-state="connected"]', { timeout: WAIT });
  try {
    await page.waitForSelector('#rig-runs-box[data-state="done"]', { timeout: WAIT });
  } catch (err) {
    const msg = await page.textContent('#rig-runs-msg').catch(() => '?');
    const state = await page.getAttribute('#rig-runs-box', 'data-state').catch(() => '?');
    throw new Error(
      `the runs list did not load from the edge (state ${state}: "${msg}"; console: ${mine.join(' | ')})`,
      {
        cause: err,
      },
    );
  }
  const row = page.locator(`#rig-runs tr[data-run="${runId}"]`);
  await row.waitFor({ timeout: WAIT });
  assert.equal(await row.getAttribute('data-ended'), '1');
  assert.match(await row.textContent(), /fig4/);
  assert.match(await row.textContent(), /completed after/);
  assert.match(await row.textContent(), /edge-e2e/);
  // Each download link, fetched by the page from the edge, is the rig server's file of the run.
  const files = await page.evaluate(async (sel) => {
    const out = {};
    for (const a of document.querySelectorAll(`${sel} a[data-ext]`)) {
      try {
        const r = await fetch(a.href);
        const b = new Uint8Array(await r.arrayBuffer());
        out[a.dataset.ext] = { status: r.status, n: b.length, head: new TextDecoder().decode(b.slice(0, 200)) };
      } catch (e) {
        out[a.dataset.ext] = { status: 0, n: 0, head: String(e) };
      }
    }
    return out;
  }, `#rig-runs tr[data-run="${runId}"]`);
  assert.deepEqual(Object.keys(files), ['csv', 'mcap', 'json']);
  for (const [ext, f] of Object.entries(files)) {
    assert.equal(f.status, 200, `${ext}: ${f.head}`);
    assert.ok(f.n > 0, ext);
  }
  assert.match(files.csv.head, /(^|\n)t,r,q1_meas,/);
  await page.screenshot({ path: `${ART}edge-runs.png`, fullPage: true });
  // Replayed from the list (the run's .json and .csv read through the edge): all its samples.
  await page.click(`#rig-runs tr[data-run="${runId}"] .rig-run-replay`);
  await page.waitForSelector('#replay[data-state="ready"]', { timeout: WAIT });
  await page.waitForSelector('#rp-pred[data-state="done"]', { timeout: WAIT });
  assert.equal(await page.evaluate(() => window.seaReplay.rec.rows), runSamples);
  await page.screenshot({ path: `${ART}edge-replay.png`, fullPage: true });
  // Not built on an edge (docs/scale.md): a Foxglove endpoint. Said, not checked.
  const ds = new URL(await page.getAttribute('#rig-foxglove', 'href')).searchParams.get('ds.url');
  const fox = await getJson(ds.replace(/^ws/, 'http'));
  console.log(`# the page's Foxglove link names ${ds}: the edge answers its GET with HTTP ${fox.status}`);
  await page.close();
  // A direct link to the replay, as a viewer of the edge.
  const viewer = await lab.open(`#replay=${runId}`, { expected: queueLess });
  await viewer.waitForSelector('#replay[data-state="ready"]', { timeout: WAIT });
  assert.equal(await viewer.evaluate(() => window.seaReplay.rec.rows), runSamples);
  await viewer.close();
  assert.deepEqual(lab.problems, [], 'no console errors or warnings, no HTTP errors');
});
