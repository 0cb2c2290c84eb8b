// Identification on the rig end to end: sea-server and sea-gateway --sim --lockstep (the fig4
// plant: 8192/4096 encoders, Stribeck friction) on 127.0.0.1 port 0 (rig-lab.js); the operator
// runs the identification experiment from the Rig tab, the page fits the recorded run, and starts
// fig4 with the identified nominal. Lockstep: the simulated world waits for every command, so a
// stall of this machine does not change the applied torques. Every wait is bounded.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { startLab, ART } from './rig-lab.js';

let lab;
let problems;
before(async () => {
  lab = await startLab(['--lockstep']);
  problems = lab.problems;
});
after(async () => {
  await lab?.close();
});
const open = (hash) => lab.open(hash);

// The sim gateway's truth: the fig4 scenario's plant.
const TRUTH = { m1: 2.2e-6, m2: 4.4e-6, k: 0.133, b1: 1.12e-4, b2: 1.0e-4, coulomb1_nm: 1.0e-3, coulomb2_nm: 1.5e-3 };
// The bounds of docs/identification.md: m1, m2, k 2 %, b1, b2 15 %, Coulomb 10 %.
const BOUND = { m1: 0.02, m2: 0.02, k: 0.02, b1: 0.15, b2: 0.15, coulomb1_nm: 0.1, coulomb2_nm: 0.1 };

test('Rig tab: the operator identifies the sim rig and starts fig4 with the identified nominal', async () => {
  const page = await open('#tab=rig');
  const ok = await lab.operate(page, 'ident-e2e');
  await page.click('#rig-ident-run');
  await ok('start_run');
  // 10 s of run plus the fit; generous for a loaded machine.
  await page.waitForFunction(
    () => ['done', 'error'].includes(document.getElementById('rig-ident').dataset.state),
    null,
    { timeout: 120000 },
  );
  assert.equal(await page.getAttribute('#rig-ident', 'data-state'), 'done', await page.textContent('#rig-ident-msg'));
  for (const [k, truth] of Object.entries(TRUTH)) {
    const row = page.locator(`#rig-ident-table tr[data-param="${k}"]`);
    const fit = Number(await row.getAttribute('data-fit'));
    const error = (100 * (fit / truth - 1)).toFixed(3);
    console.log(
      `# rig identification ${k}: fitted ${fit.toExponential(4)}, truth ${truth.toExponential(4)}, error ${error} %`,
    );
    assert.ok(Math.abs(fit / truth - 1) < BOUND[k], `${k}: fitted ${fit}, truth ${truth}`);
  }
  await page.screenshot({ path: `${ART}rig-ident.png`, fullPage: true });
  await page.selectOption('#rig-exp', 'fig4');
  await page.click('#rig-ident-next');
  await ok('start_run');
  await page.waitForFunction(
    () => /run \S+ started \(fig4\)/.test(document.getElementById('rig-log').textContent),
    null,
    { timeout: 10000 },
  );
  await page.click('#rig-stop');
  await ok('stop');
  await page.close();
  assert.deepEqual(problems, [], 'no console errors or warnings, no HTTP errors');
});
