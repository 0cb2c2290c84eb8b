// End-to-end test of the identification panel's truth plant (issue 24): the view says which truth
// plant it identifies (sea-ident's default, not the lab's) and why; "Use the lab's truth plant"
// takes the lab's plant, and the fit still finds it (m1, m2, k within 2 %); nothing blank is
// reserved before Identify; "Use the fitted model as nominal" says what it did.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { mkdirSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { serve } from './server.js';
import { launch } from './browser.js';

const ROOT = fileURLToPath(new URL('../../', import.meta.url));
const ART = process.env.SEA_ARTIFACTS || `${ROOT}artifacts/`;
mkdirSync(ART, { recursive: true });
const T = 60000;

let server;
let url;
let browser;
before(async () => {
  ({ server, url } = await serve());
  browser = await launch();
});
after(async () => {
  await browser?.close();
  server?.close();
});

test("identification: the truth plant explained; the lab's plant fitted within 2 %; the restart said", async () => {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  const problems = [];
  page.on('pageerror', (e) => problems.push(`pageerror: ${e.message}`));
  await page.goto(url + '#s=fig4');
  await page.waitForSelector('body[data-tools="1"]', { timeout: T });
  await page.locator('#ident-details summary').click();
  // Before Identify: the note names both plants; no empty FRF box, a line says what will appear.
  const note = await page.textContent('#ident-plant-note');
  assert.match(
    note,
    /sea-ident's default .*m1 2\.400e-6.*2048\/1024 counts\/rev.*not the lab's \(m1 2\.200e-6.*8192\/4096 counts\/rev\)/,
  );
  assert.match(note, /so the fit has something to find/);
  assert.equal(await page.isVisible('#ident-frf'), false, 'no blank FRF canvas before a fit');
  assert.match(await page.textContent('#ident-after'), /After Identify/);
  // The lab's truth plant, identified.
  await page.click('#ident-lab-plant');
  assert.equal(await page.getAttribute('#ident', 'data-plant'), 'lab');
  const lab = await page.evaluate(() => JSON.parse(window.seaDesign.api.getConfig()).plant);
  assert.equal(Number(await page.inputValue('#ident-m1')), lab.params.m1);
  assert.equal(Number(await page.inputValue('#ident-cpr1')), lab.motor_counts_per_rev);
  await page.click('#ident-run');
  await page.waitForSelector('#ident[data-state="done"]', { timeout: 180000 });
  for (const k of ['m1', 'm2', 'k']) {
    const row = page.locator(`#ident-table tr[data-param="${k}"]`);
    const fit = Number(await row.getAttribute('data-fit'));
    const truth = Number(await row.getAttribute('data-truth'));
    assert.equal(truth, lab.params[k]);
    assert.ok(Math.abs(fit / truth - 1) < 0.02, `${k}: fitted ${fit}, the lab's truth ${truth}`);
  }
  assert.equal(await page.isVisible('#ident-frf'), true);
  assert.equal(await page.isVisible('#ident-after'), false);
  // Use the fitted model: the lab restarts, and the panel says so (not only off-screen).
  const runs = await page.evaluate(() => Number(document.body.dataset.runs));
  await page.click('#ident-use');
  await page.waitForFunction((n) => Number(document.body.dataset.runs) > n, runs, { timeout: T });
  assert.match(
    await page.textContent('#ident-msg'),
    /the lab restarted from t = 0 with the fitted nominal \(m1 .*\); its truth plant is unchanged/,
  );
  const nominal = await page.evaluate(() => JSON.parse(window.seaDesign.api.getConfig()).nominal);
  const m2 = Number(await page.locator('#ident-table tr[data-param="m2"]').getAttribute('data-fit'));
  assert.ok(Math.abs(nominal.m2 / m2 - 1) < 5e-4, `lab nominal m2 ${nominal.m2}, fitted ${m2}`);
  // Back to the default truth plant.
  await page.click('#ident-default-plant');
  assert.equal(Number(await page.inputValue('#ident-m1')), 2.4e-6);
  await page.locator('#ident').screenshot({ path: `${ART}ident-plant.png` });
  assert.deepEqual(problems, []);
  await page.close();
});
