// End-to-end test of the Rig tab's past runs and its Foxglove link, against sea-server +
// sea-gateway --sim (rig-lab.js): the list comes from `GET /api/runs` on connect and again when a
// run ends (no reload), each run with its CSV, MCAP and JSON downloads; the Foxglove link opens
// Foxglove's web app on this server's `/ws/foxglove`, which answers `foxglove.websocket.v1`.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { startLab } from './rig-lab.js';
import { foxgloveLink } from '../src/rig-runs.js';

let lab;
before(async () => {
  lab = await startLab();
});
after(async () => {
  await lab?.close();
});

test("the Foxglove link names the live endpoint in Foxglove's ds / ds.url form", () => {
  const l = foxgloveLink(new URL('http://rig.local:8080/lab/?token=secret#tab=rig'), true);
  assert.equal(l.ws, 'ws://rig.local:8080/lab/ws/foxglove?token=YOUR_VIEWER_TOKEN');
  // The app is a third party's site: its link never carries a token.
  assert.equal(
    l.app,
    'https://app.foxglove.dev/~/view?ds=foxglove-websocket&ds.url=' +
      encodeURIComponent('ws://rig.local:8080/lab/ws/foxglove'),
  );
  assert.ok(!l.app.includes('secret') && !l.app.includes('token'), l.app);
  assert.equal(foxgloveLink(new URL('https://rig.local/')).ws, 'wss://rig.local/ws/foxglove');
});

test('Rig tab: past runs with their downloads, refreshed when a run ends; live in Foxglove', async () => {
  const page = await lab.open('#tab=rig');
  await page.waitForSelector('#rig-runs-box[data-state="done"]', { timeout: 30000 });
  assert.equal(await page.getAttribute('#rig-runs-box', 'data-count'), '0');
  // Foxglove: the link's ds.url is this server's endpoint, and it speaks the Foxglove protocol.
  const href = await page.getAttribute('#rig-foxglove', 'href');
  const ds = new URL(href).searchParams.get('ds.url');
  assert.equal(new URL(href).searchParams.get('ds'), 'foxglove-websocket');
  assert.equal(ds, `${lab.url.replace('http', 'ws')}ws/foxglove`);
  const op = await page.evaluate(
    (u) =>
      new Promise((resolve, reject) => {
        const ws = new WebSocket(u, 'foxglove.websocket.v1');
        ws.onmessage = (ev) => {
          resolve(JSON.parse(ev.data).op);
          ws.close();
        };
        ws.onerror = () => reject(new Error('no connection'));
      }),
    ds,
  );
  assert.equal(op, 'serverInfo');
  // A run: the list gets it when it ends, without a reload or a click.
  const ok = await lab.operate(page, 'runs-e2e');
  await page.selectOption('#rig-exp', 'fig4');
  await page.fill('#rig-dur', '1');
  await page.click('#rig-start_run');
  await ok('start_run');
  await page.waitForSelector('#rig-runs tr[data-run][data-ended="1"]', { timeout: 240000 });
  const row = page.locator('#rig-runs tr[data-run]').first();
  const id = await row.getAttribute('data-run');
  assert.match(await row.textContent(), /fig4/);
  assert.match(await row.textContent(), /completed after/);
  assert.match(await row.textContent(), /runs-e2e/);
  assert.match(await page.textContent('#rig-runs-msg'), /^1 run, [\d.]+ of [\d.]+ MB kept/);
  // Each download is the server's file of that run.
  const files = await page.evaluate(async (sel) => {
    const out = {};
    for (const a of document.querySelectorAll(`${sel} a[data-ext]`)) {
      const r = await fetch(a.href);
      const b = new Uint8Array(await r.arrayBuffer());
      out[a.dataset.ext] = {
        status: r.status,
        head: new TextDecoder().decode(b.slice(0, 400)),
        magic: Array.from(b.slice(0, 8)),
        n: b.length,
        name: a.getAttribute('download'),
      };
    }
    return out;
  }, `#rig-runs tr[data-run="${id}"]`);
  assert.deepEqual(Object.keys(files), ['csv', 'mcap', 'json']);
  for (const [ext, f] of Object.entries(files)) {
    assert.equal(f.status, 200, ext);
    assert.equal(f.name, `${id}.${ext}`);
    assert.ok(f.n > 0);
  }
  assert.match(files.csv.head, /(^|\n)t,r,q1_meas,/);
  assert.deepEqual(files.mcap.magic, [0x89, 0x4d, 0x43, 0x41, 0x50, 0x30, 0x0d, 0x0a]); // MCAP's magic
  assert.match(files.json.head, /^\{/);
  // Refresh by hand gives the same list.
  await page.click('#rig-runs-refresh');
  await page.waitForSelector('#rig-runs-box[data-state="done"]');
  assert.equal(await page.locator('#rig-runs tr[data-run]').count(), 1);
  // The run overlaid on the simulation's plots (GET api/runs/{id}.csv): a rig's file has no
  // q2_true, so the track plot draws its measured q2_meas, at the plot's times.
  await page.click('#tab-sim');
  await page.waitForSelector('#pt-runs-box:not([hidden])', { timeout: 30000 });
  await page.selectOption('#pt-runs', id);
  await page.click('#pt-run-overlay');
  await page.waitForFunction(
    (id) => document.getElementById('pt-msg').textContent.startsWith(`overlaid run ${id}`),
    id,
    { timeout: 30000 },
  );
  const labels = await page.evaluate(() => window.seaLab.plots().plots[0].u.series.map((s) => s.label));
  assert.ok(labels.includes(`q2 (run ${id})`), labels.join(', '));
  assert.deepEqual(lab.problems, []);
  await page.close();
});
