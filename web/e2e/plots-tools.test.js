// End-to-end tests of the plot tools (issue 24): a plot of any telemetry column against time or
// against another column (XY), the delta cursors, a saved CSV overlaid on the live plots, and
// the PNG export's axis labels. web/dist on a static server, the system Chromium.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { copyFileSync, mkdtempSync, readFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { staticLab, watchProblems, axeSerious } from './browser.js';

const { url, browser } = await staticLab();
const problems = [];

async function open(hash) {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 }, acceptDownloads: true });
  watchProblems(page, problems);
  await page.goto(url + hash);
  await page.waitForSelector('body[data-ready="1"]', { timeout: 60000 });
  return page;
}
const done = (page) => page.waitForSelector('#runstate.done', { timeout: 180000 });
// The data of plot `id` as uPlot holds it (series labels and values).
const plotData = (page, id) =>
  page.evaluate((id) => {
    const d = window.seaLab.plots().plots.find((p) => p.id === id);
    const copy = (c) => (c ? Array.from(c, (v) => (Array.isArray(v) ? Array.from(v) : v)) : c);
    return { labels: d.u.series.map((s) => s.label), data: d.u.data.map(copy) };
  }, id);

test("a plot of any column against time or another column (XY), kept from the run's start", async () => {
  const page = await open('#s=fig4&speed=max');
  await done(page);
  await page.selectOption('#pt-y', 'q1_true');
  await page.selectOption('#pt-x', 'q2_true');
  await page.click('#pt-add');
  await page.selectOption('#pt-y', 'dq2_true');
  await page.selectOption('#pt-x', 't');
  await page.click('#pt-add');
  await page.waitForSelector('#plot-c1');
  // XY: one line per twin, every point a (q2, q1) pair of the run from t = 0 (refilled from the
  // lab's history), so q2 spans the fig4 step (0 to ~0.32 rad) and q1 leads it through the spring.
  const xy = await plotData(page, 'c0');
  assert.deepEqual(xy.labels.slice(1), ['q1_true PRC', 'q1_true DFC']);
  const [qx, qy] = xy.data[1];
  assert.ok(qx.length > 500, `${qx.length} points`);
  assert.ok(Math.min(...qx) < 0.01 && Math.max(...qx) > 0.3, `q2 from ${Math.min(...qx)} to ${Math.max(...qx)}`);
  assert.ok(qy.every(Number.isFinite));
  assert.match(await page.textContent('#plot-c0 h3'), /q1_true \(rad\) against q2_true \(rad\)/);
  // Against time: the column's own values (SI), from the run's start to its end.
  const tv = await plotData(page, 'c1');
  assert.deepEqual(tv.labels.slice(1), ['dq2 PRC', 'dq2 DFC']);
  assert.ok(tv.data[0][0] < 0.01 && tv.data[0].at(-1) > 24.9, `t ${tv.data[0][0]}..${tv.data[0].at(-1)}`);
  assert.ok(Math.max(...tv.data[1].filter((v) => v != null)) > 0.5, 'the link moves at the step (rad/s)');
  // The plots stay through a restart; Remove takes one away.
  await page.click('#restart');
  await page.waitForSelector('#plot-c1');
  await page.click('#plot-c0 .plot-remove');
  await page.waitForFunction(
    () => document.querySelectorAll('#plots .plot').length === 5 && !!document.querySelector('#plot-c0'),
  );
  assert.match(await page.textContent('#plot-c0 h3'), /dq2_true/);
  assert.deepEqual(await axeSerious(page), []);
  assert.deepEqual(problems, []);
  await page.close();
});

test('delta cursors: A and B on every time plot, readout of Δt and Δy', async () => {
  const page = await open('#s=fig4&speed=max');
  await done(page);
  await page.check('#pt-cursors');
  await page.fill('#pt-a', '4');
  await page.press('#pt-a', 'Enter');
  await page.fill('#pt-b', '7');
  await page.press('#pt-b', 'Enter');
  const dt = Number(await page.getAttribute('#delta-track', 'data-dt'));
  assert.equal(dt, 3);
  // Δ of q2 PRC across the 0.32 rad step at 5 s equals the plot's own values at A and B.
  const span = page.locator('#delta-track span.dy[data-label="q2 PRC"]');
  const [ya, yb, dy] = await Promise.all(
    ['data-ya', 'data-yb', 'data-dy'].map((a) => span.getAttribute(a).then(Number)),
  );
  assert.ok(Math.abs(ya) < 0.01 && Math.abs(yb - 0.32) < 0.02, `q2 ${ya} -> ${yb}`);
  assert.equal(dy, yb - ya);
  const d = await plotData(page, 'track');
  const near = (t) => d.data[0].reduce((b, x, i) => (Math.abs(x - t) < Math.abs(d.data[0][b] - t) ? i : b), 0);
  const k = d.labels.indexOf('q2 PRC');
  assert.equal(ya, d.data[k][near(4)]);
  assert.equal(yb, d.data[k][near(7)]);
  assert.ok(await page.isVisible('#delta-u'), 'every time plot has the readout');
  // A click on a plot (no drag) moves cursor A, the next one B.
  const box = await page.locator('#plot-u .u-over').boundingBox();
  await page.mouse.click(box.x + box.width * 0.5, box.y + box.height / 2);
  const a = Number(await page.inputValue('#pt-a'));
  assert.ok(a > 10 && a < 15, `A at ${a} s after a click at mid-plot (0..25 s)`);
  await page.mouse.click(box.x + box.width * 0.75, box.y + box.height / 2);
  const b = Number(await page.inputValue('#pt-b'));
  assert.ok(b > 16 && b < 21, `B at ${b} s`);
  assert.ok(Math.abs(Number(await page.getAttribute('#delta-u', 'data-dt')) - (b - a)) < 1e-9);
  assert.deepEqual(await axeSerious(page), []);
  await page.close();
});

test("a saved CSV (the lab's own export) overlaid on the live plots, kept across runs; a bad one named", async () => {
  const page = await open('#s=fig4&speed=max');
  await done(page);
  const [dl] = await Promise.all([page.waitForEvent('download'), page.click('#csv-prc')]);
  const csv = await dl.path();
  // Another run (g = 300) to compare with the saved one (g = 700).
  await page.fill('#c-g', '300');
  await page.press('#c-g', 'Enter');
  await done(page);
  // by path (a 20 MB buffer through the DevTools protocol takes longer than the test's wait)
  const named = join(mkdtempSync(join(tmpdir(), 'sea-plots-')), 'fig4-g700.csv');
  copyFileSync(csv, named);
  await page.setInputFiles('#pt-csv', named);
  await page.waitForFunction(() => /overlaid fig4-g700.csv/.test(document.getElementById('pt-msg').textContent));
  const d = await plotData(page, 'track');
  const k = d.labels.indexOf('q2 (fig4-g700.csv)');
  assert.ok(k > 0, d.labels.join(', '));
  // The overlay is the file's q2_true at the plot's times (linear between the file's samples).
  const text = readFileSync(named, 'utf8').trim().split('\n');
  const head = text[0].split(',');
  const iq = head.indexOf('q2_true');
  const rows = text.slice(1).map((l) => l.split(','));
  const ts = rows.map((r) => Number(r[0]));
  for (const i of [10, Math.floor(d.data[0].length / 2), d.data[0].length - 5]) {
    const t = d.data[0][i];
    let j = 0;
    while (j + 1 < ts.length && ts[j + 1] < t) j++;
    const want =
      Number(rows[j][iq]) + ((Number(rows[j + 1][iq]) - Number(rows[j][iq])) * (t - ts[j])) / (ts[j + 1] - ts[j]);
    assert.ok(Math.abs(d.data[k][i] - want) < 1e-12, `at t = ${t}: ${d.data[k][i]} vs the file's ${want}`);
  }
  const u = await plotData(page, 'u');
  assert.ok(u.labels.includes('u (fig4-g700.csv)'), u.labels.join(', '));
  await page.click('#restart');
  await page.waitForFunction(() =>
    window.seaLab.plots().plots[0].u.series.some((s) => s.label === 'q2 (fig4-g700.csv)'),
  );
  await page.click('#pt-clear');
  await page.waitForFunction(() => !window.seaLab.plots().plots[0].u.series.some((s) => /csv/.test(s.label)));
  await page.setInputFiles('#pt-csv', {
    name: 'bad.csv',
    mimeType: 'text/csv',
    buffer: Buffer.from('t,q2_true\n0,1\n0.5\n'),
  });
  await page.waitForFunction(() =>
    /bad.csv: line 3: 1 cells, the header has 2/.test(document.getElementById('pt-msg').textContent),
  );
  await page.close();
});

test('PNG export: title, the y axis label left of the plot and the x axis label under it', async () => {
  const page = await open('#s=fig4&speed=max');
  await done(page);
  const [dl] = await Promise.all([page.waitForEvent('download'), page.click('#plot-u .plot-png')]);
  const png = readFileSync(await dl.path());
  const r = await page.evaluate(async (bytes) => {
    const img = await createImageBitmap(new Blob([new Uint8Array(bytes)], { type: 'image/png' }));
    const c = new OffscreenCanvas(img.width, img.height);
    const x = c.getContext('2d');
    x.drawImage(img, 0, 0);
    const meta = window.seaLab.plots().lastPng;
    const src = meta.canvas;
    // dark pixels in a box of the image
    const ink = (x0, y0, w, h) => {
      const d = x.getImageData(x0, y0, w, h).data;
      let n = 0;
      for (let i = 0; i < d.length; i += 4) if (d[i] < 128) n++;
      return n;
    };
    return {
      w: img.width,
      h: img.height,
      meta,
      yLabel: ink(0, src.y, src.x, src.height),
      xLabel: ink(src.x, src.y + src.height, src.width, 18),
      title: ink(0, 0, img.width, src.y),
    };
  }, Array.from(png));
  assert.equal(r.meta.yLabel, 'u (mN m)');
  assert.equal(r.meta.xLabel, 't (s)');
  assert.equal(r.w, r.meta.canvas.x + r.meta.canvas.width, 'a margin left of the plot for the y label');
  assert.ok(r.yLabel > 20, `y label drawn (${r.yLabel} dark pixels)`);
  assert.ok(r.xLabel > 20, `x label drawn (${r.xLabel} dark pixels)`);
  assert.ok(r.title > 20, `title drawn (${r.title} dark pixels)`);
  await page.close();
});
