// End-to-end test of the identification panel: the user sets a truth plant, the page designs,
// runs and fits the identification experiment in wasm, and shows fitted against true; the fitted
// model then becomes the lab's nominal. web/dist served on 127.0.0.1 (port 0), system Chromium.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { ART } from './server.js';
import { staticLab } from './browser.js';

const { url, browser } = await staticLab();

test('identification: fitted m1, m2, k within 2 % of the truth the user set; the fit becomes the nominal', async () => {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 }, acceptDownloads: true });
  const problems = [];
  page.on('pageerror', (e) => problems.push(`pageerror: ${e.message}`));
  await page.goto(url);
  await page.waitForSelector('body[data-ready="1"]', { timeout: 15000 });
  await page.waitForSelector('body[data-tools="1"]', { timeout: 15000 }); // the tools module (lazy)
  await page.locator('#ident-details summary').click();
  const truth = { m1: 2.0e-6, m2: 5.5e-6, k: 0.16 };
  for (const [k, v] of Object.entries(truth)) await page.fill(`#ident-${k}`, String(v));
  await page.fill('#ident-cpr1', '8192');
  await page.fill('#ident-cpr2', '4096');
  await page.click('#ident-run');
  await page.waitForSelector('#ident[data-state="done"]', { timeout: 120000 });
  for (const [k, v] of Object.entries(truth)) {
    const row = page.locator(`#ident-table tr[data-param="${k}"]`);
    const fit = Number(await row.getAttribute('data-fit'));
    assert.equal(Number(await row.getAttribute('data-truth')), v);
    assert.ok(Math.abs(fit / v - 1) < 0.02, `${k}: fitted ${fit}, truth ${v}`);
  }
  await page.locator('#ident').screenshot({ path: `${ART}ident.png` });
  await page.click('#ident-use');
  await page.waitForFunction(
    () => /identified nominal/.test(document.querySelector('#file-msg')?.textContent || ''),
    null,
    { timeout: 15000 },
  );
  const m2 = Number(await page.locator('#ident-table tr[data-param="m2"]').getAttribute('data-fit'));
  // The lab's experiment, saved, now has the fitted nominal.
  const [dl] = await Promise.all([page.waitForEvent('download'), page.click('#save-json')]);
  const saved = JSON.parse(readFileSync(await dl.path(), 'utf8'));
  // (rounded to the digits the fit warrants: at least 4 significant, ident.js roundedNominal)
  assert.ok(Math.abs(saved.nominal.m2 / m2 - 1) < 5e-4, `saved nominal m2 ${saved.nominal.m2}, fitted ${m2}`);
  // A bad input is an error message, not an exception.
  await page.fill('#ident-m1', '-1');
  await page.click('#ident-run');
  await page.waitForSelector('#ident[data-state="error"]', { timeout: 15000 });
  assert.match(await page.locator('#ident-msg').textContent(), /error/);
  assert.deepEqual(problems, []);
  await page.close();
});
