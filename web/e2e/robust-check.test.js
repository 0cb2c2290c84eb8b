// End-to-end tests of the Robustness view's form before Compute: each field is checked as it is
// typed, in the form's words next to its row (a reversed axis is refused there, Compute waits);
// a bad `map=` link is reported at the top of the view; a time estimate from a per-sample cost
// measured in this browser. Plus a unit test of the wording of MapJob's errors. web/dist on
// 127.0.0.1 (port 0), the system Chromium.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { staticLab } from './browser.js';
import { openPage } from './robust-page.js';
import { userWords } from '../src/robust.js';

const { url, browser } = await staticLab();

const shown = (page, id) => page.locator(id).isVisible();

test("map errors in the form's words: axis 1, factor 2, one Monte Carlo prefix", () => {
  assert.equal(userWords('axes[0].factor: unknown factor "mass"'), 'axis 1.factor: unknown factor "mass"');
  assert.equal(userWords('dists[1]: uniform hi must be at least lo'), 'factor 2: uniform hi must be at least lo');
  assert.equal(
    userWords('monte carlo: monte carlo: needs at least one sample and one factor, got 0'),
    'Monte Carlo: needs at least one sample and one factor, got 0',
  );
});

test('fields are checked as typed, next to their row; a reversed axis is refused; Compute waits', async () => {
  const { page, problems } = await openPage(browser, url);
  assert.equal(await page.locator('#robust').getAttribute('data-valid'), 'yes');
  assert.equal(await page.isDisabled('#r-run'), false);
  await page.fill('#r-from0', '2');
  await page.fill('#r-to0', '0.5');
  await page.waitForSelector('#r-err-g0:not([hidden])');
  assert.match(await page.locator('#r-err-g0').textContent(), /from must be below to \(swap them\)/);
  assert.equal(await page.getAttribute('#r-to0', 'aria-invalid'), 'true');
  assert.equal(await page.isDisabled('#r-run'), true);
  // The reason sits in the axis's own row, before the Compute button.
  assert.equal(
    await page.evaluate(() =>
      document.querySelector('#r-err-g0').parentElement.contains(document.querySelector('#r-to0')),
    ),
    true,
  );
  await page.fill('#r-n1', '0');
  await page.waitForFunction(() =>
    /points must be a whole number from 1 to 1000/.test(document.querySelector('#r-err-g1').textContent),
  );
  await page.fill('#r-to0', '3');
  await page.fill('#r-n1', '4');
  await page.waitForSelector('#r-err-g0[hidden]', { state: 'attached' });
  await page.waitForSelector('#r-err-g1[hidden]', { state: 'attached' });
  assert.equal(await page.isDisabled('#r-run'), false);
  assert.equal(await page.getAttribute('#r-to0', 'aria-invalid'), null);
  // Monte Carlo: N = 0 and a reversed uniform, in words, no "monte carlo: monte carlo".
  await page.selectOption('#r-mode', 'mc');
  await page.fill('#r-mc-n', '0');
  await page.fill('#r-da0', '1.2');
  await page.fill('#r-db0', '0.8');
  await page.waitForSelector('#r-err-mc:not([hidden])');
  assert.match(await page.locator('#r-err-mc').textContent(), /draws N must be a whole number from 1 to 500000/);
  assert.match(await page.locator('#r-err-d0').textContent(), /hi must be at least lo \(swap them\)/);
  assert.equal(await page.isDisabled('#r-run'), true);
  assert.ok(!/monte carlo: monte carlo|axes\[|dists\[/i.test(await page.locator('#robust').textContent()));
  assert.deepEqual(problems, []);
  await page.close();
});

test('a bad map= link is reported at the top of the view', async () => {
  for (const [hash, want] of [
    ['#map=%7Bnot-json', /could not be read/],
    [
      `#map=${encodeURIComponent(JSON.stringify({ mode: 'grid', axes: [['mass', '0.5', '2', '4']] }))}`,
      /partly refused: axis 1=mass/,
    ],
  ]) {
    const { page } = await openPage(browser, url, hash);
    await page.waitForSelector('#r-link:not([hidden])');
    assert.match(await page.locator('#r-link').textContent(), want);
    const [link, form, top] = await page.evaluate(() =>
      ['#r-link', '.r-form', '#robust h2'].map((s) => document.querySelector(s).getBoundingClientRect().top),
    );
    assert.ok(
      link < form && link > top,
      `the link's note (y ${link}) sits between the heading (${top}) and the form (${form})`,
    );
    assert.ok(await shown(page, '#r-link'));
    await page.close();
  }
});

test('a time estimate before Compute: runs x simulated time at a measured per-sample cost', async () => {
  const { page } = await openPage(browser, url);
  await page.waitForSelector('#r-estimate:not([hidden])');
  const text = await page.locator('#r-estimate').textContent();
  const m = text.match(
    new RegExp(
      String.raw`^Estimate: about .+ \(512 runs × 25 s simulated, ([\d.]+) µs per sample and ([\d.]+) ms per run ` +
        String.raw`measured in this browser, on (\d+) workers?\)\.$`,
    ),
  );
  assert.ok(m, text);
  console.log(`# ${text}`);
  const d = await page.evaluate(() => ({ ...document.querySelector('#robust').dataset }));
  const us = Number(d.usPerSample),
    ms = Number(d.msPerRun),
    secs = Number(d.estimateS);
  assert.ok(us > 0 && ms >= 0);
  assert.ok(
    Math.abs(secs - (512 * (50000 * us * 1e-6 + ms * 1e-3)) / Number(m[3])) / secs < 1e-9,
    `estimate ${secs} s`,
  );
  // Fewer runs, a smaller estimate (the measured cost is kept).
  await page.fill('#r-n0', '2');
  await page.fill('#r-n1', '2');
  await page.waitForFunction(() => /\(8 runs × 25 s/.test(document.querySelector('#r-estimate').textContent));
  assert.ok(Number(await page.locator('#robust').getAttribute('data-estimate-s')) < secs);
  await page.close();
});

/** The tick labels of `sel` in the map's SVG, in document order, with their positions. */
const ticks = (page, sel) =>
  page.evaluate(
    (s) =>
      [...document.querySelectorAll(`#r-map ${s}`)].map((t) => ({
        label: t.textContent,
        x: Number(t.getAttribute('x')),
        y: Number(t.getAttribute('y')),
      })),
    sel,
  );
/** Even in value and place, and one format (the same decimals or all exponents). */
function assertEven(list, what, pos) {
  assert.ok(list.length >= 2, `${what}: ${JSON.stringify(list)}`);
  const v = list.map((t) => Number(t.label));
  const d = v.slice(1).map((x, i) => x - v[i]);
  assert.ok(
    d.every((x) => Math.abs(x - d[0]) <= 1e-9 * Math.abs(d[0]) + 1e-12),
    `${what}: uneven values ${list.map((t) => t.label)}`,
  );
  const p = list.map((t) => t[pos]);
  const dp = p.slice(1).map((x, i) => x - p[i]);
  assert.ok(
    dp.every((x) => Math.abs(x - dp[0]) < 0.2),
    `${what}: uneven places ${p}`,
  );
  const dec = list.map((t) => (/e/.test(t.label) ? 'exp' : (t.label.split('.')[1] || '').length));
  assert.ok(
    dec.every((x) => x === dec[0]),
    `${what}: mixed formats ${list.map((t) => t.label)}`,
  );
}

test('even ticks in one format per axis: the heat map, the histogram and the ECDF', async () => {
  const { page, problems } = await openPage(browser, url);
  // The defaults (m2 0.5..2, k 0.6..1.4, 16 points): the layout is drawn at Compute.
  await page.fill('#r-workers', '1');
  await page.click('#r-run');
  await page.waitForFunction(() => document.querySelectorAll('#r-map .r-xtick').length > 0);
  await page.click('#r-cancel');
  const xs = await ticks(page, '.r-xtick'),
    ys = await ticks(page, '.r-ytick');
  const half = (l) => l.slice(0, l.length / 2); // two panels (PRC, DFC), the same ticks each
  assertEven(half(xs), 'm2 axis', 'x');
  assertEven(half(ys), 'k axis', 'y');
  assert.deepEqual(
    half(xs).map((t) => t.label),
    ['0.5', '1.0', '1.5', '2.0'],
  );
  assert.deepEqual(
    half(ys).map((t) => t.label),
    ['0.6', '0.8', '1.0', '1.2', '1.4'],
  );
  // Monte Carlo on a short experiment: histogram counts and the shared metric axis.
  await page.selectOption('#r-mode', 'mc');
  await page.fill('#r-mc-n', '30');
  await page.click('#r-run');
  await page.waitForSelector('#robust[data-state="done"]', { timeout: 300000 });
  const mx = await ticks(page, '.r-xtick'),
    my = await ticks(page, '.r-ytick');
  const hx = mx.slice(0, mx.length / 2),
    hy = my.filter((t) => t.x < 300),
    cy = my.filter((t) => t.x >= 300);
  const logAxis = await page.evaluate(() =>
    [...document.querySelectorAll('#r-map text')].some((t) => /\(log scale\)/.test(t.textContent)),
  );
  assert.ok(hx.length >= 2, `metric axis ticks ${hx.map((t) => t.label)}`);
  if (!logAxis) assertEven(hx, 'metric axis', 'x');
  else {
    // A log axis: decades, or 1, 2, 5 of each decade, increasing left to right.
    const v = hx.map((t) => Number(t.label));
    assert.ok(
      v.every((x) => [1, 2, 5].includes(Number((x / 10 ** Math.floor(Math.log10(x) + 1e-9)).toPrecision(3)))),
      `1-2-5 ticks ${hx.map((t) => t.label)}`,
    );
    assert.ok(
      v.every((x, i) => !i || (x > v[i - 1] && hx[i].x > hx[i - 1].x)),
      'increasing',
    );
  }
  const hv = hx.map((t) => t.label);
  assert.equal(
    new Set(hv.map((l) => (/e/.test(l) ? 'exp' : (l.split('.')[1] || '').length))).size,
    1,
    `one format: ${hv}`,
  );
  assertEven(hy, 'histogram counts', 'y');
  assert.ok(
    hy.every((t) => Number.isInteger(Number(t.label))),
    `whole counts ${hy.map((t) => t.label)}`,
  );
  assert.deepEqual(
    cy.map((t) => t.label),
    ['0.0', '0.5', '1.0'],
  );
  assert.deepEqual(problems, []);
  await page.close();
});
