// System Chromium through playwright-core (never downloads a browser).
import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { after } from 'node:test';
import { chromium } from 'playwright-core';
import { serve } from './server.js';

export const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
export function launch() {
  return chromium.launch({
    executablePath: CHROMIUM,
    args: [
      '--no-sandbox',
      '--disable-gpu',
      '--disable-background-networking',
      '--disable-component-update',
      '--disable-sync',
      '--no-first-run',
      '--disable-dev-shm-usage',
    ],
  });
}

/**
 * One test file's static lab: web/dist served on 127.0.0.1 (a free port) and one Chromium,
 * both closed in node:test's `after` (registered here). Call it once at the top of the file:
 * `const { url, browser } = await staticLab();`.
 */
export async function staticLab() {
  const { server, url } = await serve();
  const browser = await launch();
  after(async () => {
    await browser.close();
    server.close();
  });
  return { server, url, browser };
}

/** The page probes api/health once to learn whether sea-server serves it; from the static server
 * that is a 404 (which Chromium logs): expected, not a problem. */
export const isHealthProbe = (u) => /\/api\/health$/.test(u || '');
/** The Rig tab asks GET /api/rigs for the pool (src/pool.js); a server without the pool answers
 * 404, and the page then says it serves one rig: expected from such a server. */
export const isPoolProbe = (u) => /\/api\/rigs$/.test(u || '');

/**
 * Collects `page`'s console errors and warnings and its page errors into `problems`; with
 * `requests`, also failed requests, with `http`, also responses of status 400 or more. Messages
 * and requests matching `ignore(message)` are left out, and so is the /api/health probe
 * (`isHealthProbe`) unless `probe` is false (a page sea-server serves answers it), and any URL
 * `expected(url)` accepts (a probe whose failure the page expects from this server).
 */
export function watchProblems(
  page,
  problems,
  { requests = false, http = false, probe = true, ignore = () => false, expected = () => false } = {},
) {
  const skip = (u) => (probe && isHealthProbe(u)) || expected(u);
  page.on('console', (m) => {
    if ((m.type() === 'error' || m.type() === 'warning') && !skip(m.location()?.url) && !ignore(m))
      problems.push(`${m.type()}: ${m.text()}`);
  });
  page.on('pageerror', (e) => problems.push(`pageerror: ${e.message}`));
  if (requests)
    page.on('requestfailed', (r) => {
      if (!skip(r.url())) problems.push(`request failed: ${r.url()}`);
    });
  if (http)
    page.on('response', (r) => {
      if (r.status() >= 400 && !skip(r.url())) problems.push(`HTTP ${r.status()}: ${r.url()}`);
    });
  return problems;
}

/**
 * Waits (bounded) until the page has no horizontal scroll at its current viewport. On timeout,
 * fails naming the elements that stick out. Layout may take a while on a busy machine: this waits
 * for the condition, never for a fixed time.
 */
export async function waitNoHorizontalScroll(page, what, timeout = 30000) {
  try {
    await page.waitForFunction(() => document.documentElement.scrollWidth - window.innerWidth <= 1, null, {
      timeout,
      polling: 100,
    });
  } catch {
    const info = await page.evaluate(() => ({
      overflow: document.documentElement.scrollWidth - window.innerWidth,
      wide: [...document.querySelectorAll('body *')]
        .filter((e) => e.getBoundingClientRect().right > window.innerWidth + 1)
        .slice(0, 10)
        .map((e) => `${e.tagName}#${e.id}.${e.className}`)
        .join(' '),
    }));
    throw new Error(`${what}: horizontal scroll of ${info.overflow}px after ${timeout} ms; wide: ${info.wide}`);
  }
}

/** Polls `fn` (in node) until it returns a truthy value, at most `timeout` ms; returns that value. */
export async function until(fn, what, timeout = 30000, every = 50) {
  const t0 = Date.now();
  for (;;) {
    const v = await fn();
    if (v) return v;
    if (Date.now() - t0 > timeout) throw new Error(`timeout (${timeout} ms) waiting for ${what}`);
    await new Promise((r) => setTimeout(r, every));
  }
}

const AXE = fileURLToPath(new URL('../node_modules/axe-core/axe.min.js', import.meta.url));
/**
 * Runs axe-core (npm `axe-core`, injected into the page) and returns the violations of impact
 * critical or serious, as short strings (rule: targets).
 */
export async function axeSerious(page) {
  // Evaluated through the DevTools protocol, not as an inline <script>: the page's CSP
  // (sea-server, e2e/server.js) forbids inline scripts, and the test must not need an exception.
  if (!(await page.evaluate(() => !!window.axe))) await page.evaluate(readFileSync(AXE, 'utf8'));
  const v = await page.evaluate(async () =>
    (await window.axe.run(document, { resultTypes: ['violations'] })).violations
      .filter((x) => x.impact === 'critical' || x.impact === 'serious')
      .map(
        (x) =>
          `${x.impact} ${x.id}: ${x.nodes
            .slice(0, 4)
            .map((n) => n.target.join(' '))
            .join(', ')}`,
      ),
  );
  return v;
}
