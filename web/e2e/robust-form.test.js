// End-to-end tests of two Robustness-view features, each against `sea map` of the same build
// (no number is pinned here): (1) an opened map file fills the study form, so Compute recomputes
// exactly that file (same bytes) and the link equals the one the same settings typed by hand
// give; a shard fills in its whole study and says so; a file of an experiment the page does not
// know opens for viewing and the form says why it cannot recompute it. (2) Above the ECDF's
// point threshold (set to 5 here; 2000 in use) no point is drawn, yet a click anywhere on the
// ECDF runs the nearest draw (checked against the CLI's CSV row) and the arrow keys step
// through the runs in order; the CLI's Monte Carlo file fills the form and recomputes to its bytes.
// web/dist on 127.0.0.1 (port 0), the system Chromium.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { mkdtempSync, readFileSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { staticLab, axeSerious } from './browser.js';
import { ROOT, sea, openPage, downloadText, fmt, runMonteCarlo } from './robust-page.js';

const { url, browser } = await staticLab();
const open = (hash = '') => openPage(browser, url, hash);
const mapParam = async (page) => (await page.evaluate(() => location.hash)).match(/&map=(.*)$/)?.[1];

test('an opened map file fills the form: Compute gives its bytes, the link is the typed one', async () => {
  const dir = mkdtempSync(join(tmpdir(), 'sea-robust-form-'));
  const grid = ['--axis', 'm2=0.5:2:2', '--axis', 'k=0.6:1.4:2', '--law', 'prc', '--threads', '1'];
  sea(['map', 'fig4', ...grid, '--out', join(dir, 'map.json')]);
  sea(['map', 'fig4', ...grid, '--shard', '1/2', '--out', join(dir, 'shard.json')]);
  const custom = JSON.parse(readFileSync(join(ROOT, 'scenarios/fig4.json'), 'utf8'));
  custom.name = 'custom-rig';
  custom.duration_s = 6;
  writeFileSync(join(dir, 'custom-exp.json'), JSON.stringify(custom));
  sea([
    'map',
    '--file',
    join(dir, 'custom-exp.json'),
    '--axis',
    'm2=0.5:2:2',
    '--law',
    'prc',
    '--threads',
    '1',
    '--out',
    join(dir, 'custom.json'),
  ]);
  const text = readFileSync(join(dir, 'map.json'), 'utf8');

  // The hand-typed link of the same study, on a fresh page.
  const { page: typed, problems: pt } = await open();
  await typed.selectOption('#r-mode', 'mc'); // changed and back, as a person may
  await typed.selectOption('#r-mode', 'grid');
  for (const [i, [f, from, to, n]] of [
    ['m2', '0.5', '2', '2'],
    ['k', '0.6', '1.4', '2'],
  ].entries()) {
    await typed.selectOption(`#r-f${i}`, f);
    await typed.fill(`#r-from${i}`, from);
    await typed.fill(`#r-to${i}`, to);
    await typed.fill(`#r-n${i}`, n);
    await typed.locator(`#r-n${i}`).dispatchEvent('change');
  }
  await typed.uncheck('#r-law-dfc');
  const want = await mapParam(typed);
  assert.ok(want, 'the typed settings are in the link');

  const { page, problems } = await open();
  // Start from other settings, so the file has something to change.
  await page.selectOption('#r-mode', 'mc');
  await page.selectOption('#r-scenario', 'fig7');
  await page.setInputFiles('#r-open', join(dir, 'map.json'));
  await page.waitForFunction(
    () => /opened map\.json: 4 of 4 cells \(complete\)/.test(document.querySelector('#r-status')?.textContent || ''),
    null,
    { timeout: 30000 },
  );
  assert.equal(await page.locator('#robust').getAttribute('data-recompute'), 'yes');
  assert.match(
    await page.locator('#r-note').textContent(),
    /holds this file's study \(fig4, 4 cells\): Compute map recomputes it/,
  );
  assert.equal(await page.inputValue('#r-mode'), 'grid');
  assert.equal(await page.inputValue('#r-scenario'), 'fig4');
  assert.ok(await page.locator('#r-grid').isVisible());
  const form = await page.evaluate(() =>
    [0, 1, 2].map((i) => ['f', 'from', 'to', 'n'].map((k) => document.querySelector(`#r-${k}${i}`).value)),
  );
  assert.deepEqual(form.slice(0, 2), [
    ['m2', '0.5', '2', '2'],
    ['k', '0.6', '1.4', '2'],
  ]);
  assert.equal(form[2][0], '', 'no third axis');
  assert.equal(await page.isChecked('#r-law-prc'), true);
  assert.equal(await page.isChecked('#r-law-dfc'), false);
  assert.equal(await mapParam(page), want, 'the link after opening is the link of the same settings typed in');
  assert.deepEqual(await axeSerious(page), [], 'axe with the note');
  // Compute: the same study, the same bytes as the file.
  await page.click('#r-run');
  await page.waitForSelector('#robust[data-state="done"]', { timeout: 300000 });
  assert.equal(await downloadText(page, '#r-json'), text, 'the recomputed map differs from the opened file');
  assert.equal(await page.locator('#r-note').isVisible(), false);

  // A shard: the form holds the whole study, and says so.
  await page.setInputFiles('#r-open', join(dir, 'shard.json'));
  await page.waitForFunction(
    () =>
      /opened shard\.json: 2 of 4 cells \(shard 2 of 2/.test(document.querySelector('#r-status')?.textContent || ''),
    null,
    { timeout: 30000 },
  );
  assert.match(
    await page.locator('#r-note').textContent(),
    /whole study of this shard \(4 cells, not only shard 2 of 2\): Compute map computes all of it/,
  );
  assert.equal(await mapParam(page), want);

  // A custom experiment: opened for viewing, the form says why it cannot recompute it.
  await page.setInputFiles('#r-open', join(dir, 'custom.json'));
  await page.waitForFunction(
    () => /opened custom\.json: 2 of 2 cells \(complete\)/.test(document.querySelector('#r-status')?.textContent || ''),
    null,
    { timeout: 30000 },
  );
  assert.equal(await page.locator('#robust').getAttribute('data-recompute'), 'no');
  assert.match(
    await page.locator('#r-note').textContent(),
    /cannot recompute this file: its experiment "custom-rig" is not one of the page's scenarios/,
  );
  assert.equal(await page.locator('#r-map rect.r-cellrect').count(), 2);
  assert.equal(await page.inputValue('#r-f0'), 'm2');
  assert.equal(await page.inputValue('#r-f1'), '', 'one axis: the second row is none');
  // Changing the form by hand drops the note.
  await page.selectOption('#r-scenario', 'fig7');
  assert.equal(await page.locator('#r-note').isVisible(), false);
  assert.deepEqual([...pt, ...problems], []);
  await Promise.all([typed.close(), page.close()]);
});

test('above the point threshold a click on the ECDF runs the nearest draw; arrows step in order', async () => {
  const dir = mkdtempSync(join(tmpdir(), 'sea-robust-hit-'));
  const dists = [
    ['m2', 'uniform', '0.8', '1.2'],
    ['k', 'normal', '1', '0.1'],
  ];
  sea([
    'map',
    'fig4',
    '--monte-carlo',
    '4',
    '--seed',
    '7',
    ...dists.flatMap(([f, k, a, b]) => ['--dist', `${f}=${k}:${a}:${b}`]),
    '--csv',
    join(dir, 'mc.csv'),
    '--out',
    join(dir, 'mc.json'),
    '--threads',
    '1',
  ]);
  const [head, ...rows] = readFileSync(join(dir, 'mc.csv'), 'utf8')
    .trim()
    .split('\n')
    .map((l) => l.split(','));
  const col = (name) => head.indexOf(name);
  const runs = rows.map((r) => ({
    index: Number(r[col('index')]),
    law: r[col('law')],
    m2: Number(r[col('m2')]),
    k: Number(r[col('k')]),
    stable: r[col('bounded')] === 'true',
    v: Number(r[col('rms_error')]),
  }));
  const { page, problems } = await open();
  await page.evaluate(() => {
    window.seaRobust.maxPoints = 5;
  });
  await runMonteCarlo(page, { n: 4, seed: 7, dists });
  assert.equal(await page.locator('#r-map circle.r-cellrect').count(), 0, 'over the threshold: no point per run');

  // Where the CLI's runs lie on the ECDF (the page's axes: log10 of the metric if all > 0).
  const stable = runs.filter((r) => r.stable && Number.isFinite(r.v));
  assert.ok(stable.length > 5, `${stable.length} stable runs`);
  const hit = page.locator('#r-hit');
  const [x0, y0, pw, ph] = await Promise.all(
    ['x', 'y', 'width', 'height'].map(async (a) => Number(await hit.getAttribute(a))),
  );
  const log = stable.every((r) => r.v > 0);
  const tf = (v) => (log ? Math.log10(v) : v);
  const lo = Math.min(...stable.map((r) => tf(r.v))),
    hi = Math.max(...stable.map((r) => tf(r.v)));
  assert.equal(await hit.getAttribute('data-log'), String(log));
  assert.ok(
    Math.abs(Number(await hit.getAttribute('data-lo')) - lo) < 1e-12 &&
      Math.abs(Number(await hit.getAttribute('data-hi')) - hi) < 1e-12,
    "the page's axis is the CLI values' range",
  );
  const byLaw = {};
  for (const r of stable) (byLaw[r.law] ||= []).push(r);
  for (const list of Object.values(byLaw)) {
    list.sort((a, b) => a.v - b.v);
    list.forEach((r, k) => {
      r.rank = k;
      r.x = x0 + ((tf(r.v) - lo) / (hi - lo)) * pw;
      r.y = y0 + ph - ((k + 1) / list.length) * ph;
    });
  }
  // The most isolated run A; a point 40 % of the way to its nearest neighbour (towards the
  // panel's middle) is nearer to A than to any other run, and far from every run's position.
  const dist = (a, b) => Math.hypot(a.x - b.x, a.y - b.y);
  const gap = (a) => Math.min(...stable.filter((b) => b !== a).map((b) => dist(a, b)));
  const A = stable.reduce((best, r) => (gap(r) > gap(best) ? r : best));
  const d = Math.min(0.4 * gap(A), 40);
  const p = { x: A.x + (A.x < x0 + pw / 2 ? d : -d), y: A.y };
  const nearest = stable.reduce((best, r) => (dist(p, r) < dist(p, best) ? r : best));
  assert.equal(nearest, A, 'the test point is nearest to A');
  assert.ok(d > 4, `the click is ${d} units away from the nearest run`);
  const box = await hit.boundingBox();
  const position = { x: ((p.x - x0) * box.width) / pw, y: ((p.y - y0) * box.height) / ph };
  await hit.hover({ position });
  await page.waitForFunction((i) => document.querySelector('#r-cell')?.dataset.index === String(i), A.index, {
    timeout: 15000,
  });
  const draw = A.index % 4;
  assert.ok(
    (await page.locator('#r-cell').textContent()).startsWith(
      `${A.law.toUpperCase()} draw ${draw}: m2 × ${fmt(A.m2)}, k × ${fmt(A.k)}: rms_error = ${fmt(A.v)},`,
    ),
  );
  assert.equal(
    await page.locator('#r-tip').textContent(),
    `${A.law.toUpperCase()} draw ${draw}: m2 × ${fmt(A.m2)}, k × ${fmt(A.k)}: rms_error ${fmt(A.v)}`,
  );
  assert.equal(await page.locator('#r-tip').getAttribute('visibility'), 'visible');
  // The other law's most isolated run too (hover only).
  const others = stable.filter((r) => r.law !== A.law);
  const B = others.reduce((best, r) => (gap(r) > gap(best) ? r : best));
  const db = Math.min(0.4 * gap(B), 40);
  const q = { x: B.x + (B.x < x0 + pw / 2 ? db : -db), y: B.y };
  assert.equal(
    stable.reduce((best, r) => (dist(q, r) < dist(q, best) ? r : best)),
    B,
  );
  await hit.hover({ position: { x: ((q.x - x0) * box.width) / pw, y: ((q.y - y0) * box.height) / ph } });
  await page.waitForFunction((i) => document.querySelector('#r-cell')?.dataset.index === String(i), B.index, {
    timeout: 15000,
  });
  await hit.hover({ position });
  await page.waitForFunction((i) => document.querySelector('#r-cell')?.dataset.index === String(i), A.index, {
    timeout: 15000,
  });
  assert.deepEqual(await axeSerious(page), [], 'axe on the ECDF above the threshold');
  // The click runs that draw in the lab: its m2 and k are the CLI row's scales of fig4's.
  await hit.click({ position });
  await page.waitForFunction(
    (t) => (document.querySelector('#file-msg')?.textContent || '').includes(t),
    `robustness Monte Carlo run ${A.law.toUpperCase()} draw ${draw}: m2 × ${fmt(A.m2)}`,
    { timeout: 15000 },
  );
  const saved = JSON.parse(await downloadText(page, '#save-json'));
  const base = JSON.parse(await page.evaluate(() => window.seaRobust.api.scenario('fig4')));
  assert.equal(saved.plant.params.m2, base.plant.params.m2 * A.m2);
  assert.equal(saved.plant.params.k, base.plant.params.k * A.k);
  assert.equal(saved.controller.law, A.law);
  // Keyboard: the next run of A's law in value order, then the previous.
  await page.locator('#robust').scrollIntoViewIfNeeded();
  await page.focus('#r-map');
  const list = byLaw[A.law];
  const r1 = Math.min(A.rank + 1, list.length - 1),
    r2 = Math.max(r1 - 2, 0);
  await page.keyboard.press('ArrowRight');
  await page.waitForFunction((i) => document.querySelector('#r-cell')?.dataset.index === String(i), list[r1].index, {
    timeout: 15000,
  });
  await page.keyboard.press('ArrowLeft');
  await page.keyboard.press('ArrowLeft');
  const back = list[r2];
  await page.waitForFunction((i) => document.querySelector('#r-cell')?.dataset.index === String(i), back.index, {
    timeout: 15000,
  });
  // The CLI's Monte Carlo file opened on a page set to a grid fills in its draws, seed and
  // distributions; Compute gives its bytes.
  const { page: p2, problems: pr2 } = await open();
  await p2.setInputFiles('#r-open', join(dir, 'mc.json'));
  await p2.waitForFunction(
    () => /opened mc\.json: 8 of 8 runs \(complete\)/.test(document.querySelector('#r-status')?.textContent || ''),
    null,
    { timeout: 30000 },
  );
  assert.equal(await p2.locator('#robust').getAttribute('data-recompute'), 'yes');
  assert.deepEqual(
    await p2.evaluate(() =>
      [
        'r-mode',
        'r-mc-n',
        'r-mc-seed',
        'r-df0',
        'r-dk0',
        'r-da0',
        'r-db0',
        'r-df1',
        'r-dk1',
        'r-da1',
        'r-db1',
        'r-df2',
      ].map((id) => document.getElementById(id).value),
    ),
    ['mc', '4', '7', ...dists[0], ...dists[1], ''],
  );
  await p2.click('#r-run');
  await p2.waitForSelector('#robust[data-state="done"]', { timeout: 300000 });
  assert.equal(
    await downloadText(p2, '#r-json'),
    readFileSync(join(dir, 'mc.json'), 'utf8'),
    'the recomputed Monte Carlo study differs from the opened file',
  );
  await p2.close();
  assert.deepEqual([...problems, ...pr2], []);
  await page.close();
});
