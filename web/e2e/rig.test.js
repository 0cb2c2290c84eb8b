// Rig mode end to end: sea-server and sea-gateway --sim on 127.0.0.1 port 0 (rig-lab.js), the
// page opened from the server in the system Chromium. Every wait is bounded; both processes are
// killed at the end, also on failure.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { startLab, ART } from './rig-lab.js';

let lab; let problems;
before(async () => { lab = await startLab(); problems = lab.problems; });
after(async () => { await lab?.close(); });
const open = (hash) => lab.open(hash);
const count = (page) => page.evaluate(() => Number(document.getElementById('rig-samples').dataset.count));

test('Rig tab from sea-server: a viewer sees the connection and live telemetry but cannot enable', async () => {
  const page = await open('');
  await page.waitForSelector('#tab-rig', { state: 'visible', timeout: 10000 });
  await page.click('#tab-rig');
  await page.waitForSelector('#rig-conn[data-state="connected"]', { timeout: 10000 });
  assert.match(await page.textContent('#rig-role'), /viewer/);
  await page.waitForFunction(() => /^connected/.test(document.getElementById('rig-gateway').textContent), null, { timeout: 10000 });
  await page.waitForFunction(() => Number(document.getElementById('rig-samples').dataset.count) > 0, null, { timeout: 10000 });
  const n1 = await count(page);
  await page.waitForTimeout(1000);
  const n2 = await count(page);
  console.log(`# viewer: ${n2 - n1} q2 samples in 1 s (${n1} -> ${n2})`);
  assert.ok(n2 - n1 > 500, `telemetry keeps arriving: ${n1} -> ${n2}`);
  for (const c of ['enable', 'arm', 'acquire', 'start_run', 'stop']) assert.ok(await page.isDisabled(`#rig-${c}`), `${c} disabled for a viewer`);
  // Past the disabled button (a viewer forging the command): the server refuses, shown beside it.
  await page.evaluate(() => window.seaRig.command('enable'));
  await page.waitForFunction(() => /forbidden/.test(document.getElementById('rig-err-enable').textContent), null, { timeout: 5000 });
  assert.equal(await page.textContent('#rig-drive'), 'disabled');
  await page.screenshot({ path: `${ART}rig-viewer.png`, fullPage: true });
  await page.setViewportSize({ width: 390, height: 844 });
  await page.waitForTimeout(300);
  const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
  await page.screenshot({ path: `${ART}rig-phone.png`, fullPage: true });
  if (overflow > 1) console.log("# wide:", await page.evaluate(() => [...document.querySelectorAll("body *")].filter((e) => e.getBoundingClientRect().right > window.innerWidth + 1).slice(0, 8).map((e) => `${e.tagName}#${e.id}`).join(" ")));
  assert.ok(overflow <= 1, `no horizontal scroll on a phone (${overflow}px)`);
  await page.close();
});

test('Rig tab: an operator takes control, runs fig4 and sees the prediction on top', async () => {
  const page = await open('#tab=rig');
  const ok = await lab.operate(page, 'e2e');
  assert.match(await page.textContent('#rig-holder'), /e2e/);
  await page.selectOption('#rig-exp', 'fig4');
  await page.fill('#rig-dur', '6');
  await page.click('#rig-start_run');
  await ok('start_run');
  await page.waitForFunction(() => /wasm simulation of fig4/.test(document.getElementById('rig-prediction').textContent), null, { timeout: 5000 });
  // through the step at 5 s
  await page.waitForFunction(() => /completed/.test(document.getElementById('rig-log').textContent), null, { timeout: 20000 });
  const err = await page.evaluate(() => Number(document.getElementById('rig-model-error').dataset.value));
  console.log(`# rig vs wasm prediction, fig4 6 s: q2 rms difference ${err.toExponential(3)} rad (${await page.textContent('#rig-model-error')})`);
  assert.ok(Number.isFinite(err) && err < 0.02, `model error ${err} rad`);
  await page.screenshot({ path: `${ART}rig-operator.png`, fullPage: true });
  await page.click('#rig-stop');
  await ok('stop');
  await page.waitForFunction(() => document.getElementById('rig-drive').textContent === 'disabled', null, { timeout: 5000 });
  await page.close();
  assert.deepEqual(problems, [], 'no console errors or warnings, no HTTP errors');
});
