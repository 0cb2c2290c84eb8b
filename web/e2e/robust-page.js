// Helpers shared by the Robustness view's e2e tests (robust-more.test.js, robust-form.test.js):
// the CLI of this build, a page with the tools module loaded and its problems collected, a
// download's text, and the page's number format.
import { execFileSync } from 'node:child_process';
import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';

export const ROOT = fileURLToPath(new URL('../../', import.meta.url));

/** `sea ARGS` of this build (release); returns its stdout. */
export function sea(args) {
  return execFileSync('cargo', ['run', '-q', '--release', '-p', 'sea-cli', '--bin', 'sea', '--', ...args], {
    cwd: ROOT, stdio: ['ignore', 'pipe', 'inherit'], encoding: 'utf8',
  });
}

/** A 1400x1000 page of `url + hash`, the tools module loaded, scrolled to the Robustness view;
 * `problems` collects console errors and warnings (but the /api/health probe) and page errors. */
export async function openPage(browser, url, hash = '') {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 }, acceptDownloads: true });
  const problems = [];
  const probe = (u) => /\/api\/health$/.test(u || '');
  page.on('console', (m) => { if ((m.type() === 'error' || m.type() === 'warning') && !probe(m.location()?.url)) problems.push(`${m.type()}: ${m.text()}`); });
  page.on('pageerror', (e) => problems.push(`pageerror: ${e.message}`));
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
export const fmt = (v) => (!Number.isFinite(v) ? String(v) : v === 0 ? '0' : Math.abs(v) >= 1e-2 && Math.abs(v) < 1e3 ? v.toPrecision(4) : v.toExponential(3));

/** Types a Monte Carlo study into the form (`dists`: [factor, kind, a, b] rows, the rest none),
 * computes it and waits until it is done. */
export async function runMonteCarlo(page, { n, seed, dists, workers = '2' }) {
  await page.selectOption('#r-mode', 'mc');
  await page.fill('#r-mc-n', String(n)); await page.fill('#r-mc-seed', String(seed));
  for (let i = 0; i < 3; i++) {
    const d = dists[i];
    if (!d) { await page.selectOption(`#r-df${i}`, ''); continue; }
    const [f, k, a, b] = d;
    await page.selectOption(`#r-df${i}`, f); await page.selectOption(`#r-dk${i}`, k);
    await page.fill(`#r-da${i}`, a); await page.fill(`#r-db${i}`, b);
  }
  await page.fill('#r-workers', workers);
  await page.click('#r-run');
  await page.waitForSelector('#robust[data-state="done"]', { timeout: 300000 });
}
