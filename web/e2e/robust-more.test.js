// End-to-end tests of the Robustness view's Monte Carlo mode, third axis, "Open map file" and
// share link, each against `sea map` of the same build (never hard-coded numbers): a small Monte
// Carlo study in the page equals the CLI's --out and --csv byte for byte and shows the summary the
// CLI prints; a tiny 3-axis map equals the CLI's bytes and the slice selector changes the plot; a
// CLI-made file (whole, a shard, dropped on the page) opens and shows its cells, a cut file is an
// error; a link restores the settings. axe on each new state. web/dist on 127.0.0.1 (port 0), the system Chromium.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { mkdtempSync, readFileSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { staticLab, axeSerious } from './browser.js';
import { sea, openPage, downloadText, fmt, runMonteCarlo } from './robust-page.js';

const { url, browser } = await staticLab();
const open = (hash = '') => openPage(browser, url, hash);

test('Monte Carlo in the page equals sea map --monte-carlo byte for byte and shows its summary', async () => {
  const dir = mkdtempSync(join(tmpdir(), 'sea-robust-mc-'));
  const dists = [
    ['m2', 'uniform', '0.8', '1.2'],
    ['k', 'normal', '1', '0.1'],
  ];
  const out = sea([
    'map',
    'fig4',
    '--monte-carlo',
    '4',
    '--seed',
    '7',
    ...dists.flatMap(([f, k, a, b]) => ['--dist', `${f}=${k}:${a}:${b}`]),
    '--out',
    join(dir, 'mc.json'),
    '--csv',
    join(dir, 'mc.csv'),
    '--threads',
    '1',
  ]);
  const { page, problems } = await open();
  await runMonteCarlo(page, { n: 4, seed: 7, dists });
  assert.equal(await page.locator('#robust').getAttribute('data-done'), '8');
  assert.equal(
    await downloadText(page, '#r-json'),
    readFileSync(join(dir, 'mc.json'), 'utf8'),
    'page Monte Carlo JSON differs from `sea map --out`',
  );
  assert.equal(
    await downloadText(page, '#r-csv'),
    readFileSync(join(dir, 'mc.csv'), 'utf8'),
    'page Monte Carlo CSV differs from `sea map --csv`',
  );
  // The summary is the table the CLI printed (same function), and the page's table shows its numbers.
  assert.equal(await page.locator('#r-summary').getAttribute('data-text'), out);
  const rows = out
    .split('\n')
    .filter((l) => /^(prc|dfc) /.test(l))
    .map((l) => l.trim().split(/\s+/));
  assert.equal(rows.length, 2);
  for (const r of rows) {
    const cells = await page.$$eval(`#r-summary-table tr[data-law="${r[0]}"] > *`, (es) =>
      es.map((e) => e.textContent),
    );
    // law, runs, then the cells per verdict (stable, oscillates, large error, lin. unstable,
    // diverged), p5..p95: the CLI's columns in the CLI's order.
    assert.deepEqual([cells[0].toLowerCase(), ...cells.slice(1)], r);
    assert.equal(
      r.slice(2, 7).reduce((a, v) => a + Number(v), 0),
      Number(r[1]),
      'the verdicts cover every run',
    );
  }
  // One ECDF point per run that did not diverge; hovering one names its draw.
  const bounded = rows.reduce((a, r) => a + Number(r[1]) - Number(r[6]), 0);
  assert.equal(await page.locator('#r-map circle.r-cellrect').count(), bounded);
  const first = page.locator('#r-map circle.r-cellrect').first();
  await first.hover();
  await page.waitForFunction(() => /draw \d: m2 × /.test(document.querySelector('#r-cell')?.textContent || ''), null, {
    timeout: 15000,
  });
  // Keyboard: along PRC's CDF, then down to DFC's run at the same level.
  await page.focus('#r-map');
  await page.keyboard.press('ArrowRight');
  await page.waitForFunction(() => /^PRC draw \d/.test(document.querySelector('#r-cell')?.textContent || ''), null, {
    timeout: 15000,
  });
  await page.keyboard.press('ArrowDown');
  await page.waitForFunction(() => /^DFC draw \d/.test(document.querySelector('#r-cell')?.textContent || ''), null, {
    timeout: 15000,
  });
  assert.deepEqual(await axeSerious(page), [], 'axe on the Monte Carlo view');
  // A click runs that draw in the lab.
  await first.click();
  await page.waitForFunction(
    () => /robustness Monte Carlo run/.test(document.querySelector('#file-msg')?.textContent || ''),
    null,
    { timeout: 15000 },
  );
  assert.deepEqual(problems, []);
  await page.close();
});

test('a 3-axis map equals sea map byte for byte; the slice selector changes the plot', async () => {
  const dir = mkdtempSync(join(tmpdir(), 'sea-robust-3ax-'));
  const axes = [
    ['m2', 0.5, 2, 2],
    ['k', 0.8, 1.2, 2],
    ['friction', 0.5, 4, 2],
  ];
  sea([
    'map',
    'fig4',
    ...axes.flatMap(([f, a, b, n]) => ['--axis', `${f}=${a}:${b}:${n}`]),
    '--law',
    'prc',
    '--out',
    join(dir, 'map.json'),
    '--threads',
    '1',
  ]);
  const { page, problems } = await open();
  for (const [i, [f, from, to, n]] of axes.entries()) {
    await page.selectOption(`#r-f${i}`, f);
    await page.fill(`#r-from${i}`, String(from));
    await page.fill(`#r-to${i}`, String(to));
    await page.fill(`#r-n${i}`, String(n));
  }
  await page.uncheck('#r-law-dfc');
  await page.click('#r-run');
  await page.waitForSelector('#robust[data-state="done"]', { timeout: 300000 });
  assert.equal(
    await downloadText(page, '#r-json'),
    readFileSync(join(dir, 'map.json'), 'utf8'),
    'page 3-axis JSON differs from `sea map --out`',
  );
  assert.ok(await page.locator('#r-slicebar').isVisible());
  const shown = () =>
    page.$$eval('#r-map rect.r-cellrect', (rs) => rs.map((r) => [r.dataset.index, r.getAttribute('fill')]));
  const a = await shown();
  assert.deepEqual(
    a.map((x) => x[0]),
    ['0', '2', '4', '6'],
    'slice 0: the cells with friction index 0',
  );
  await page.selectOption('#r-slice', '1');
  const b = await shown();
  assert.deepEqual(
    b.map((x) => x[0]),
    ['1', '3', '5', '7'],
  );
  assert.notDeepEqual(
    b.map((x) => x[1]),
    a.map((x) => x[1]),
    'another slice, other colours',
  );
  assert.match(await page.locator('#r-map').getAttribute('aria-label'), /slice friction × 4/);
  await page.hover('#r-map rect[data-index="7"]');
  await page.waitForFunction(
    () => /PRC m2 × 2, k × 1\.2, friction × 4:/.test(document.querySelector('#r-cell')?.textContent || ''),
    null,
    { timeout: 15000 },
  );
  assert.deepEqual(await axeSerious(page), [], 'axe with the slice selector');
  // The link carries the axes and the slice: the reopened view computes the same map, same slice.
  const { page: p2, problems: pr2 } = await open(await page.evaluate(() => location.hash));
  assert.equal(await p2.inputValue('#r-f2'), 'friction');
  assert.equal(await p2.isChecked('#r-law-dfc'), false);
  await p2.click('#r-run');
  await p2.waitForSelector('#robust[data-state="done"]', { timeout: 300000 });
  assert.equal(await p2.inputValue('#r-slice'), '1');
  assert.deepEqual(
    await p2.$$eval('#r-map rect.r-cellrect', (rs) => rs.map((r) => [r.dataset.index, r.getAttribute('fill')])),
    b,
  );
  assert.deepEqual([...problems, ...pr2], []);
  await Promise.all([page.close(), p2.close()]);
});

test('open a map file: a CLI map and a shard show their cells; a cut file is an error', async () => {
  const dir = mkdtempSync(join(tmpdir(), 'sea-robust-open-'));
  const grid = ['--axis', 'm2=0.5:2:2', '--axis', 'k=0.8:1.2:2', '--threads', '1'];
  sea(['map', 'fig4', ...grid, '--out', join(dir, 'map.json')]);
  sea(['map', 'fig4', ...grid, '--shard', '1/2', '--out', join(dir, 'shard.json')]);
  const text = readFileSync(join(dir, 'map.json'), 'utf8');
  writeFileSync(join(dir, 'cut.json'), text.slice(0, text.length - 200));
  const cells = text
    .split('\n')
    .filter((l) => l.startsWith('{"index"'))
    .map((l) => JSON.parse(l.replace(/,$/, '')));
  const { page, problems } = await open();
  await page.setInputFiles('#r-open', join(dir, 'map.json'));
  await page.waitForSelector('#robust[data-state="opened"]', { timeout: 30000 });
  assert.equal(await page.locator('#robust').getAttribute('data-done'), String(cells.length));
  assert.equal(await page.locator('#robust').getAttribute('data-complete'), 'true');
  assert.match(await page.locator('#r-status').textContent(), /opened map\.json: 8 of 8 cells \(complete\)/);
  assert.equal(await page.locator('#r-map rect.r-cellrect').count(), 8);
  // A value on hover is the file's.
  await page.hover('#r-map rect[data-index="5"]');
  await page.waitForFunction(() => document.querySelector('#r-cell')?.dataset.index === '5', null, { timeout: 15000 });
  assert.ok((await page.locator('#r-cell').textContent()).includes(`rms_error = ${fmt(cells[5].metrics.rms_error)},`));
  assert.equal(await downloadText(page, '#r-json'), text, 'an opened file exports as itself');
  assert.deepEqual(await axeSerious(page), [], 'axe on an opened map');
  // A click runs the cell in the lab.
  await page.click('#r-map rect[data-index="5"]');
  await page.waitForFunction(
    () => /robustness map cell DFC m2 × 0\.5, k × 1\.2/.test(document.querySelector('#file-msg')?.textContent || ''),
    null,
    { timeout: 15000 },
  );
  // A shard is shown as partial and says so.
  await page.locator('#robust').scrollIntoViewIfNeeded();
  await page.setInputFiles('#r-open', join(dir, 'shard.json'));
  await page.waitForFunction(
    () =>
      /opened shard\.json: 4 of 8 cells \(shard 2 of 2/.test(document.querySelector('#r-status')?.textContent || ''),
    null,
    { timeout: 30000 },
  );
  assert.equal(await page.locator('#robust').getAttribute('data-complete'), 'false');
  const fills = await page.$$eval('#r-map rect.r-cellrect', (rs) => rs.map((r) => r.getAttribute('fill')));
  assert.equal(fills.filter((f) => f === '#eef0f3').length, 4, "the other shard's cells are grey");
  // Dropped anywhere on the page, a map file opens here too (not in the lab).
  const dt = await page.evaluateHandle((t) => {
    const d = new DataTransfer();
    d.items.add(new File([t], 'dropped.json', { type: 'application/json' }));
    return d;
  }, text);
  await page.dispatchEvent('#sim', 'drop', { dataTransfer: dt });
  await page.waitForFunction(
    () =>
      /opened dropped\.json: 8 of 8 cells \(complete\)/.test(document.querySelector('#r-status')?.textContent || ''),
    null,
    { timeout: 30000 },
  );
  // A cut file: an error naming it, nothing drawn from it.
  await page.setInputFiles('#r-open', join(dir, 'cut.json'));
  await page.waitForSelector('#robust[data-state="error"]', { timeout: 30000 });
  assert.match(await page.locator('#r-status').textContent(), /error: cut\.json: not a sea-map\/1 file \(truncated\)/);
  assert.deepEqual(problems, []);
  await page.close();
});

test('the share link restores the Robustness view settings', async () => {
  const { page, problems } = await open();
  await page.selectOption('#r-mode', 'mc');
  await page.selectOption('#r-scenario', 'fig7');
  await page.fill('#r-mc-n', '37');
  await page.fill('#r-mc-seed', '12345');
  await page.selectOption('#r-df1', 'friction');
  await page.selectOption('#r-dk1', 'lognormal');
  await page.fill('#r-da1', '1.5');
  await page.fill('#r-db1', '0.3');
  await page.selectOption('#r-metric', 'u_noise');
  await page.uncheck('#r-law-prc');
  const hash = await page.evaluate(() => location.hash);
  assert.match(hash, /&map=/);
  const want = await page.evaluate(() => window.seaRobust.settings());
  const { page: p2, problems: pr2 } = await open(hash);
  await p2.waitForFunction(
    () => /settings from the link/.test(document.querySelector('#r-status')?.textContent || ''),
    null,
    { timeout: 15000 },
  );
  assert.deepEqual(await p2.evaluate(() => window.seaRobust.settings()), want);
  assert.equal(await p2.inputValue('#r-mc-seed'), '12345');
  assert.equal(await p2.inputValue('#r-dk1'), 'lognormal');
  assert.ok(await p2.locator('#r-mc').isVisible());
  assert.equal(await p2.isChecked('#r-law-prc'), false);
  // A bad value in the link is refused and said so; the rest applies.
  const bad = hash.replace(
    /&map=.*/,
    `&map=${encodeURIComponent(
      JSON.stringify({
        mode: 'grid',
        axes: [
          ['m2', '0.5', '2', '3'],
          ['mass', '1', '2', '2'],
        ],
      }),
    )}`,
  );
  const { page: p3, problems: pr3 } = await open(bad);
  await p3.waitForFunction(
    () => /refused: axis 2=mass/.test(document.querySelector('#r-status')?.textContent || ''),
    null,
    { timeout: 15000 },
  );
  assert.equal(await p3.inputValue('#r-n0'), '3');
  assert.deepEqual([...problems, ...pr2, ...pr3], []);
  await Promise.all([page.close(), p2.close(), p3.close()]);
});
