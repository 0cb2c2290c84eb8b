// Rig mode end to end: sea-server and sea-gateway --sim on 127.0.0.1 port 0 (rig-lab.js), the
// page opened from the server in the system Chromium. Every wait is bounded; both processes are
// killed at the end, also on failure.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { waitNoHorizontalScroll, axeSerious } from './browser.js';
import { startLab, ART } from './rig-lab.js';

let lab;
let TOKEN;
let problems;
// Lockstep (`sea-gateway --sim --lockstep`): the simulated rig advances one sample per command
// it received, so a stall of this machine cannot perturb the rig against the page's prediction
// (the real-time sim gateway skipped ticks under load and the model error check then failed);
// real-time behaviour is what `loop-bench` measures.
before(async () => {
  lab = await startLab(['--lockstep']);
  TOKEN = lab.token;
  problems = lab.problems;
});
after(async () => {
  await lab?.close();
});
const open = (hash) => lab.open(hash);
const count = (page) => page.evaluate(() => Number(document.getElementById('rig-samples').dataset.count));

test('Rig tab from sea-server: a viewer sees the connection and live telemetry but cannot enable', async () => {
  const page = await open('');
  await page.waitForSelector('#tab-rig', { state: 'visible', timeout: 30000 });
  await page.click('#tab-rig');
  await page.waitForSelector('#rig-conn[data-state="connected"]', { timeout: 30000 });
  assert.match(await page.textContent('#rig-role'), /viewer/);
  await page.waitForFunction(() => /^connected/.test(document.getElementById('rig-gateway').textContent), null, {
    timeout: 30000,
  });
  await page.waitForFunction(() => Number(document.getElementById('rig-samples').dataset.count) > 0, null, {
    timeout: 30000,
  });
  // Telemetry keeps arriving: 1000 more samples (0.5 s of the 2 kHz rig), however long that takes here.
  const n1 = await count(page);
  await page.waitForFunction((n1) => Number(document.getElementById('rig-samples').dataset.count) > n1 + 1000, n1, {
    timeout: 30000,
  });
  console.log(`# viewer: telemetry keeps arriving (${n1} -> ${await count(page)} samples)`);
  // The sim rig offers host-in-the-loop runs only: its mode is shown, no mode selector.
  await page.waitForFunction(() => document.getElementById('rig-mode').dataset.mode === 'host_in_the_loop', null, {
    timeout: 30000,
  });
  assert.match(await page.textContent('#rig-mode'), /host in the loop by default/);
  assert.ok(await page.isHidden('#rig-run-mode-box'), 'no mode selector for a rig with one mode');
  for (const c of ['enable', 'arm', 'acquire', 'start_run', 'stop'])
    assert.ok(await page.isDisabled(`#rig-${c}`), `${c} disabled for a viewer`);
  // A viewer sees who the gateway is: the sim gateway's hello, its session and address, its token.
  await page.waitForFunction(() => document.getElementById('rig-identity').dataset.session !== '', null, {
    timeout: 30000,
  });
  const ident = await page.evaluate(() => ({
    ...document.getElementById('rig-identity').dataset,
    text: document.getElementById('rig-identity').textContent,
  }));
  console.log(`# gateway identity shown to a viewer: ${ident.text}`);
  assert.equal(ident.kind, 'sim');
  assert.equal(ident.authenticated, 'true');
  // The sim gateway reports its own crate version as the rig's firmware (docs/protocol.md, rig.firmware).
  assert.match(ident.firmware, /^sea-gateway \d+\.\d+\.\d+/);
  assert.match(ident.text, new RegExp(`\\(simulated, firmware ${ident.firmware.replace(/\./g, '\\.')}\\)`));
  assert.match(ident.text, new RegExp(`session ${ident.session}.*from 127\\.0\\.0\\.1:\\d+.*gateway token ok`));
  // Past the disabled button (a viewer forging the command): the server refuses, shown beside it.
  await page.evaluate(() => window.seaRig.command('enable'));
  await page.waitForFunction(() => /forbidden/.test(document.getElementById('rig-err-enable').textContent), null, {
    timeout: 30000,
  });
  assert.equal(await page.textContent('#rig-drive'), 'disabled');
  await page.screenshot({ path: `${ART}rig-viewer.png`, fullPage: true });
  assert.deepEqual(await axeSerious(page), [], 'axe-core: no critical or serious violations on the Rig tab');
  await page.setViewportSize({ width: 390, height: 844 });
  // The layout follows the viewport (CSS that cannot overflow); the plots refit to their container.
  await waitNoHorizontalScroll(page, 'Rig tab on a phone');
  await page.waitForFunction(
    () =>
      [...document.querySelectorAll('#rig-plots .uplot')].every(
        (u) => u.getBoundingClientRect().right <= window.innerWidth,
      ),
    null,
    { timeout: 30000 },
  );
  await page.screenshot({ path: `${ART}rig-phone.png`, fullPage: true });
  await page.close();
});

test('Rig tab: an operator takes control, runs fig4 and sees the prediction on top', async () => {
  const page = await open('#tab=rig');
  await page.waitForSelector('#rig-conn[data-state="connected"]', { timeout: 30000 });
  await page.fill('#rig-name', 'e2e');
  await page.fill('#rig-token', TOKEN);
  await page.click('#rig-connect');
  await page.waitForFunction(() => /operator/.test(document.getElementById('rig-role').textContent), null, {
    timeout: 30000,
  });
  const ok = (c) =>
    page.waitForFunction((c) => /^ok/.test(document.getElementById(`rig-err-${c}`).textContent), c, { timeout: 30000 });
  // The identity is there before arm, and Arm names its session: an arm naming another session
  // (a gateway that took the slot since the operator looked) is refused.
  await page.waitForFunction(() => document.getElementById('rig-identity').dataset.session !== '', null, {
    timeout: 30000,
  });
  assert.match(await page.textContent('#rig-identity'), /session \S+ · from 127\.0\.0\.1/);
  await page.click('#rig-acquire');
  await ok('acquire');
  await page.evaluate(() => window.seaRig.command('arm', { session: 'not-the-shown-one' }));
  await page.waitForFunction(
    () => /not not-the-shown-one: check it/.test(document.getElementById('rig-err-arm').textContent),
    null,
    { timeout: 30000 },
  );
  for (const c of ['arm', 'enable']) {
    await page.waitForFunction((c) => !document.getElementById(`rig-${c}`).disabled, c, { timeout: 30000 });
    await page.click(`#rig-${c}`);
    await ok(c);
  }
  assert.match(await page.textContent('#rig-holder'), /e2e/);
  await page.selectOption('#rig-exp', 'fig4');
  await page.fill('#rig-dur', '6');
  await page.click('#rig-start_run');
  await ok('start_run');
  await page.waitForFunction(
    () => /wasm simulation of fig4/.test(document.getElementById('rig-prediction').textContent),
    null,
    { timeout: 30000 },
  );
  // The page shows which mode runs (from the status's run, and in the log from run_started).
  await page.waitForFunction(
    () => /host in the loop \(this run\)/.test(document.getElementById('rig-mode').textContent),
    null,
    { timeout: 30000 },
  );
  assert.match(await page.textContent('#rig-log'), /started \(fig4\), host in the loop/);
  // through the step at 5 s
  await page.waitForFunction(() => /completed/.test(document.getElementById('rig-log').textContent), null, {
    timeout: 240000,
  });
  const err = await page.evaluate(() => Number(document.getElementById('rig-model-error').dataset.value));
  const w1 = await page.evaluate(() => ({ ...document.getElementById('rig-model-error').dataset }));
  console.log(
    `# rig vs wasm prediction, fig4 6 s: q2 rms difference ${err.toExponential(3)} rad (${await page.textContent('#rig-model-error')}); first 0.1 s ${Number(w1.first).toExponential(2)}, later ${Number(w1.later).toExponential(2)} rad`,
  );
  assert.ok(Number.isFinite(err) && err < 0.02, `model error ${err} rad`);
  await page.screenshot({ path: `${ART}rig-operator.png`, fullPage: true });
  assert.ok(await page.isVisible('#rig-steps'), 'the operator sees the guided sequence');
  assert.equal(await page.locator('#rig-steps li.done').count(), 3, 'control, armed, enabled: done');

  // The run left the link near 0.3 rad. A second run starts where the link is: no snap back to 0,
  // and the prediction starts from the same state.
  const q2Now = Number(await page.getAttribute('#rig-samples', 'data-q2'));
  assert.ok(q2Now > 0.1, `the first run left the link at ${q2Now} rad`);
  await page.uncheck('#rig-from-here');
  await page.fill('#rig-dur', '2');
  await page.click('#rig-start_run');
  await page.waitForFunction(
    () => /refused: the link is at/.test(document.getElementById('rig-err-start_run').textContent),
    null,
    { timeout: 30000 },
  );
  await page.check('#rig-from-here');
  const logN = await page.locator('#rig-log li').count();
  await page.click('#rig-start_run');
  await ok('start_run');
  await page.waitForFunction(
    (n) =>
      document.querySelectorAll('#rig-log li').length > n + 1 &&
      /completed/.test(document.getElementById('rig-log').firstElementChild.textContent),
    logN,
    { timeout: 240000 },
  );
  const r = await page.evaluate(() => ({ ...document.getElementById('rig-samples').dataset }));
  const stray = Math.max(
    Math.abs(Number(r.runQ2Max) - Number(r.runQ2Start)),
    Math.abs(Number(r.runQ2Min) - Number(r.runQ2Start)),
  );
  const err2 = await page.evaluate(() => Number(document.getElementById('rig-model-error').dataset.value));
  const w2 = await page.evaluate(() => ({ ...document.getElementById('rig-model-error').dataset }));
  const [first, later] = [Number(w2.first), Number(w2.later)];
  console.log(
    `# second run from q2 = ${Number(r.runQ2Start).toFixed(4)} rad: the link strayed ${stray.toExponential(2)} rad; model error ${err2.toExponential(3)} rad, first 0.1 s ${first.toExponential(2)} rad, later ${later.toExponential(2)} rad`,
  );
  // No snap back to 0 (a stray of the whole start position, ~0.3 rad), and no dip at the start:
  // the run's controller continues from the hold controller (a fresh one dipped ~0.05 rad). What
  // is left is the hold's friction limit cycle (~0.01 rad).
  assert.ok(
    stray < 0.03,
    `the link stayed where it was (strayed ${stray} rad; a snap to 0 would be ${r.runQ2Start} rad)`,
  );
  assert.ok(
    Number.isFinite(err2) && err2 < 0.02,
    `the prediction started from the same state (model error ${err2} rad)`,
  );
  // The twin started from the rig's state (run_started.start): the first 0.1 s is predicted as
  // well as the rest (a twin from rest dipped away from the rig: ~3e-2 rad in the first 0.1 s,
  // see sea-wasm's a_twin_started_from_the_rigs_state_predicts_the_first_samples). Two link
  // counts (3e-3 rad) of slack: the rig's plant state inside its encoder counts is unknown.
  assert.equal(await page.getAttribute('#rig-prediction', 'data-from'), 'rig-state');
  assert.ok(
    Number.isFinite(first) && first <= Math.max(2 * later, 3e-3),
    `first 0.1 s ${first} rad vs later ${later} rad`,
  );
  assert.match(await page.textContent('#rig-prediction'), /fig4/);
  await page.screenshot({ path: `${ART}rig-from-here.png`, fullPage: true });
  await page.click('#rig-stop');
  await ok('stop');
  await page.waitForFunction(() => document.getElementById('rig-drive').textContent === 'disabled', null, {
    timeout: 30000,
  });
  await page.close();
  assert.deepEqual(problems, [], 'no console errors or warnings, no HTTP errors');
});
