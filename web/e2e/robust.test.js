// End-to-end test of the Robustness view: a 3x3 fig4 map (PRC and DFC, 18 runs) computed in the
// page's web workers equals `sea map` of the same build for the same grid, byte for byte (JSON and
// CSV); a clicked cell runs in the lab; cancel leaves a partial map; axe finds nothing serious.
// web/dist served on 127.0.0.1 (port 0), the system Chromium, the CLI through cargo (release).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { mkdtempSync, readFileSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { ART, sea } from './server.js';
import { staticLab, watchProblems, axeSerious, waitNoHorizontalScroll } from './browser.js';

const { url, browser } = await staticLab();

async function open(viewport = { width: 1400, height: 1000 }) {
  const page = await browser.newPage({ viewport, acceptDownloads: true });
  const problems = [];
  watchProblems(page, problems);
  await page.goto(url);
  await page.waitForSelector('body[data-ready="1"]', { timeout: 60000 });
  await page.waitForSelector('body[data-tools="1"]', { timeout: 60000 }); // the tools module (lazy)
  return { page, problems };
}

async function setGrid(page, { scenario = 'fig4', a0, a1, workers = '2' }) {
  await page.selectOption('#r-scenario', scenario);
  for (const [i, [f, from, to, n]] of [a0, a1].entries()) {
    await page.selectOption(`#r-f${i}`, f);
    await page.fill(`#r-from${i}`, String(from));
    await page.fill(`#r-to${i}`, String(to));
    await page.fill(`#r-n${i}`, String(n));
  }
  await page.fill('#r-workers', workers);
}

async function downloadText(page, id) {
  const [dl] = await Promise.all([page.waitForEvent('download', { timeout: 30000 }), page.click(id)]);
  return readFileSync(await dl.path(), 'utf8');
}

test('robustness map in web workers equals sea map byte for byte; a clicked cell runs in the lab', async () => {
  const dir = mkdtempSync(join(tmpdir(), 'sea-robust-e2e-'));
  const axes = [
    ['m2', 0.5, 2, 3],
    ['k', 0.6, 1.4, 3],
  ];
  sea([
    'map',
    'fig4',
    ...axes.flatMap(([f, a, b, n]) => ['--axis', `${f}=${a}:${b}:${n}`]),
    '--out',
    join(dir, 'map.json'),
    '--csv',
    join(dir, 'map.csv'),
    '--plot',
    join(dir, 'map.svg'),
    '--threads',
    '1',
  ]);
  const want = readFileSync(join(dir, 'map.json'), 'utf8');
  const wantCsv = readFileSync(join(dir, 'map.csv'), 'utf8');

  const { page, problems } = await open();
  await page.locator('#robust').scrollIntoViewIfNeeded();
  // Before anything runs no empty box is reserved: the figure is hidden, a line says what will appear.
  assert.equal(await page.locator('#r-figure').isHidden(), true, 'no blank map box before a map exists');
  assert.match(await page.locator('#r-cell').textContent(), /^No map yet\. Compute draws a heat map here/);
  await setGrid(page, { a0: axes[0], a1: axes[1] });
  await page.click('#r-run');
  await page.waitForSelector('#robust[data-state="done"]', { timeout: 300000 });
  assert.equal(await page.locator('#robust').getAttribute('data-done'), '18');
  assert.equal(Number(await page.locator('#r-progress').getAttribute('value')), 18);
  const got = await downloadText(page, '#r-json');
  assert.equal(got, want, 'the page map JSON differs from `sea map --out`');
  // The CLI draws the page's map file: the same SVG as its own --plot.
  writeFileSync(join(dir, 'page.json'), got);
  sea(['map', 'plot', join(dir, 'page.json'), '--plot', join(dir, 'page.svg')]);
  assert.equal(readFileSync(join(dir, 'page.svg'), 'utf8'), readFileSync(join(dir, 'map.svg'), 'utf8'));
  assert.equal(await downloadText(page, '#r-csv'), wantCsv, 'the page map CSV differs from `sea map --csv`');
  // Every cell is coloured or hatched; the legend has its ends.
  const fills = await page.$$eval('#r-map rect.r-cellrect', (rs) => rs.map((r) => r.getAttribute('fill')));
  assert.equal(fills.length, 18);
  assert.ok(
    fills.every((f) => /^#[0-9a-f]{6}$/.test(f) || f === 'url(#r-hatch)'),
    fills.join(' '),
  );
  await page.locator('#robust').screenshot({ path: `${ART}robust.png` });
  assert.deepEqual(await axeSerious(page), [], 'axe on the Robustness view');

  // Hover shows the cell; a click runs that cell (PRC, m2 x 2, k x 1.4 is index 8) in the lab.
  await page.hover('#r-map rect[data-index="8"]');
  await page.waitForFunction(() => document.querySelector('#r-cell')?.dataset.index === '8', null, { timeout: 15000 });
  assert.match(await page.locator('#r-cell').textContent(), /PRC m2 × 2, k × 1\.4: rms_error = /);
  // The cell's verdict is the CLI's (the CSV's verdict column).
  const [head, ...csvRows] = wantCsv
    .trim()
    .split('\n')
    .map((l) => l.split(','));
  const verdict = csvRows.find((r) => r[0] === '8')[head.indexOf('verdict')];
  const words = { stable: 'stable', oscillates: 'OSCILLATES', large_error: 'LARGE ERROR' };
  Object.assign(words, { linear_unstable: 'LINEARISED LOOP UNSTABLE', diverged: 'DIVERGED' });
  assert.ok((await page.locator('#r-cell').textContent()).includes(`: ${words[verdict]}`), verdict);
  const cellExp = JSON.parse(await page.evaluate(() => window.seaRobust.job.cellExperiment(8)));
  await page.click('#r-map rect[data-index="8"]');
  await page.waitForFunction(
    () => /robustness map cell PRC m2 × 2, k × 1.4/.test(document.querySelector('#file-msg')?.textContent || ''),
    null,
    { timeout: 15000 },
  );
  const saved = JSON.parse(await downloadText(page, '#save-json'));
  assert.equal(saved.plant.params.m2, cellExp.plant.params.m2);
  assert.equal(saved.plant.params.k, cellExp.plant.params.k);
  const base = JSON.parse(await page.evaluate(() => window.seaRobust.api.scenario('fig4')));
  assert.equal(saved.plant.params.m2, 2 * base.plant.params.m2);
  assert.deepEqual(problems, []);
  await page.close();
});

test('robustness map: cancel leaves a partial map that says so; bad input is a message; phone layout', async () => {
  const { page, problems } = await open({ width: 390, height: 844 });
  await waitNoHorizontalScroll(page, 'phone with the Robustness view');
  await setGrid(page, { a0: ['m2', 0.5, 2, 16], a1: ['k', 0.6, 1.4, 16], workers: '1' });
  await page.click('#r-run');
  await page.waitForFunction(() => Number(document.querySelector('#robust')?.dataset.done) >= 1, null, {
    timeout: 120000,
  });
  await page.click('#r-cancel');
  await page.waitForSelector('#robust[data-state="cancelled"]', { timeout: 30000 });
  const text = await downloadText(page, '#r-json');
  const done = Number(await page.locator('#robust').getAttribute('data-done'));
  assert.ok(done >= 1 && done < 512, `done ${done}`);
  assert.match(text, new RegExp(`"complete": false, "cells_done": ${done},`));
  // A bad field is refused next to its row before Compute (robust-check.test.js has the rest).
  await page.fill('#r-n0', '0');
  await page.waitForSelector('#r-err-g0:not([hidden])', { timeout: 15000 });
  assert.match(await page.locator('#r-err-g0').textContent(), /points must be a whole number/);
  assert.equal(await page.isDisabled('#r-run'), true);
  assert.deepEqual(await axeSerious(page), [], 'axe on a phone');
  assert.deepEqual(problems, []);
  await page.close();
});
