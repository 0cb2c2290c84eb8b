// Helpers shared by the Robustness view's e2e tests (robust-more.test.js, robust-form.test.js):
// the CLI of this build, a page with the tools module loaded and its problems collected, a
// download's text, and the page's number format.
import { readFileSync } from 'node:fs';
import { watchProblems } from './browser.js';

export { ROOT, sea } from './server.js';

/** A 1400x1000 page of `url + hash`, the tools module loaded, scrolled to the Robustness view;
 * `problems` collects console errors and warnings (but the /api/health probe) and page errors. */
export async function openPage(browser, url, hash = '') {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 }, acceptDownloads: true });
  const problems = [];
  watchProblems(page, problems);
  await page.goto(url + hash);
  await page.waitForSelector('body[data-ready="1"]', { timeout: 60000 });
  await page.waitForSelector('body[data-tools="1"]', { timeout: 60000 });
  await page.locator('#robust').scrollIntoViewIfNeeded();
  return { page, problems };
}

/** The text of the download a click on `id` starts. */
export async function downloadText(page, id) {
  const [dl] = await Promise.all([page.waitForEvent('download', { timeout: 30000 }), page.click(id)]);
  return readFileSync(await dl.path(), 'utf8');
}

/** robust.js's number format (the values line and the tooltips). */
export const fmt = (v) =>
  !Number.isFinite(v)
    ? String(v)
    : v === 0
      ? '0'
      : Math.abs(v) >= 1e-2 && Math.abs(v) < 1e3
        ? v.toPrecision(4)
        : v.toExponential(3);

/** Types a Monte Carlo study into the form (`dists`: [factor, kind, a, b] rows, the rest none),
 * computes it and waits until it is done. */
export async function runMonteCarlo(page, { n, seed, dists, workers = '2' }) {
  await page.selectOption('#r-mode', 'mc');
  await page.fill('#r-mc-n', String(n));
  await page.fill('#r-mc-seed', String(seed));
  for (let i = 0; i < 3; i++) {
    const d = dists[i];
    if (!d) {
      await page.selectOption(`#r-df${i}`, '');
      continue;
    }
    const [f, k, a, b] = d;
    await page.selectOption(`#r-df${i}`, f);
    await page.selectOption(`#r-dk${i}`, k);
    await page.fill(`#r-da${i}`, a);
    await page.fill(`#r-db${i}`, b);
  }
  await page.fill('#r-workers', workers);
  await page.click('#r-run');
  await page.waitForSelector('#robust[data-state="done"]', { timeout: 300000 });
}
