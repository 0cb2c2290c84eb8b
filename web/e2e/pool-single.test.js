// The Pool panel on a server with one gateway (rig-lab.js): a server without the pool's routes
// (GET /api/rigs 404) is said to serve one rig and the Rig tab works as before; a pool server
// lists its one rig, the one the tab watches. Which of the two this sea-server is, node asks it
// first; the page must then show that case.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { startLab, ART } from './rig-lab.js';

let lab;
before(async () => {
  lab = await startLab(['--lockstep']);
});
after(async () => {
  await lab?.close();
});

test('Pool panel: one rig, said so; the Rig tab below still watches it', async () => {
  const status = (await fetch(`${lab.url}api/rigs`)).status;
  const page = await lab.open('#tab=rig');
  await page.waitForSelector('#rig-conn[data-state="connected"]', { timeout: 30000 });
  if (status === 404) {
    await page.waitForSelector('#pool[data-mode="single"]', { timeout: 30000 });
    assert.match(await page.textContent('#pool-msg'), /^this server serves one rig/);
    assert.ok(await page.isHidden('#pool-join'), 'no queue on a one-rig server');
    assert.ok(await page.isHidden('#pool-rigs'));
  } else {
    assert.equal(status, 200, 'GET /api/rigs: 200 (a pool) or 404 (none)');
    await page.waitForSelector('#pool[data-mode="pool"] #pool-rigs tr[data-rig]', { timeout: 30000 });
    const rows = await page.$$eval('#pool-rigs tr[data-rig]', (trs) => trs.map((t) => t.dataset.rig));
    assert.equal(rows.length, 1, `one rig listed: ${rows}`);
    await page.waitForSelector(`#pool-rigs tr.watching[data-rig="${rows[0]}"]`, { timeout: 30000 });
  }
  // the tab works as before: telemetry arrives
  await page.waitForFunction(() => Number(document.getElementById('rig-samples').dataset.count) > 0, null, {
    timeout: 30000,
  });
  await page.screenshot({ path: `${ART}pool-single.png` });
  assert.deepEqual(lab.problems, [], 'no console errors or warnings, no HTTP errors');
});
