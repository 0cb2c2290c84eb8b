// Issue 24's "Confusing" lines that had no test of their own, checked in the page as a new user
// sees it (real Chromium, the static lab): nothing blank is reserved before there is something to
// show (the identification FRF, the robustness map); the design view's timing is a closed detail,
// not a line of instrumentation under the plots. Every wait is for a condition.
import { test, after } from 'node:test';
import assert from 'node:assert/strict';
import { staticLab, watchProblems } from './browser.js';

const T = 60000; // generous bound for every wait (a busy 2-core machine)

const { url, browser } = await staticLab();
const problems = [];
after(() => assert.deepEqual(problems, [], 'console errors or failed requests'));

test('no blank boxes before anything ran; the design timing is a closed detail', async () => {
  const page = await browser.newPage({ viewport: { width: 1400, height: 900 } });
  watchProblems(page, problems, { requests: true });
  await page.goto(`${url}#s=fig4`);
  await page.waitForSelector('body[data-ready="1"]', { timeout: T });
  await page.waitForSelector('body[data-tools="1"]', { timeout: T });
  await page.waitForFunction(() => window.seaDesign?.data && document.querySelector('#r-cell'), null, {
    timeout: T,
  });
  const box = (sel) =>
    page.evaluate((s) => {
      const e = document.querySelector(s);
      if (!e) return null;
      const r = e.getBoundingClientRect();
      return { w: r.width, h: r.height, hidden: e.closest('[hidden]') !== null };
    }, sel);
  // The map's figure and the FRF canvas take no room until there is a map or a fit.
  for (const sel of ['#r-figure', '#ident-frf']) {
    const b = await box(sel);
    assert.ok(b, `${sel} exists`);
    assert.ok(b.hidden && b.h === 0, `${sel} before anything ran: ${JSON.stringify(b)}`);
  }
  // Instead, a sentence says what will be drawn there.
  assert.match(await page.textContent('#r-cell'), /No map yet\. Compute draws a heat map here/);
  // The design view's redraw time is behind a closed <details>, not a status line.
  const timing = await page.evaluate(() => {
    const d = document.querySelector('#design details.d-timing');
    return d && { open: d.open, summary: d.querySelector('summary').textContent };
  });
  assert.deepEqual(timing, { open: false, summary: 'how fast this view follows a drag' });
  for (const sel of ['#d-stab', '#d-cross', '#d-msg'])
    assert.doesNotMatch(await page.textContent(sel), /\d ms\b|median/, `${sel} carries no timing`);
  await page.close();
});
