// First-moving-plot benchmark (not a test): how long a fresh page (no HTTP cache, no service
// worker) takes from navigation start to the first plot with samples on it (performance mark
// `sea-first-moving-plot`, set by app.js in the frame that draws them), with the first paint,
// DOMContentLoaded, load and the lab's first (empty) plot for context. `node bench/first-plot.js`
// in web/ after scripts/build-web.sh; RUNS=10 by default, HASH='#s=fig4' by default. Prints one
// JSON line per run and a summary (median, min, max in ms) plus the load average.
import { loadavg } from 'node:os';
import { serve } from '../e2e/server.js';
import { launch } from '../e2e/browser.js';

const RUNS = Number(process.env.RUNS || 10);
const HASH = process.env.HASH || '#s=fig4';
const { server, url } = await serve();
const browser = await launch();
const rows = [];
const load0 = loadavg();
for (let i = 0; i < RUNS; i++) {
  const ctx = await browser.newContext({ viewport: { width: 1400, height: 1000 }, serviceWorkers: 'block' });
  const page = await ctx.newPage();
  await page.goto(url + HASH);
  await page.waitForFunction(() => performance.getEntriesByName('sea-first-moving-plot').length > 0, null, {
    timeout: 120000,
    polling: 50,
  });
  const r = await page.evaluate(() => {
    const m = (n) => performance.getEntriesByName(n)[0]?.startTime;
    const nav = performance.getEntriesByType('navigation')[0];
    return {
      first_paint: m('first-paint'),
      dom_content_loaded: nav.domContentLoadedEventEnd,
      load: nav.loadEventEnd,
      main: m('sea-main'),
      wasm_ready: m('sea-wasm-ready'),
      url_read: m('sea-url-read'),
      lab_built: m('sea-lab-built'),
      first_plot: m('sea-first-plot'),
      first_moving_plot: m('sea-first-moving-plot'),
    };
  });
  rows.push(r);
  console.log(JSON.stringify(Object.fromEntries(Object.entries(r).map(([k, v]) => [k, Math.round(v)]))));
  await ctx.close();
}
const stat = (k) => {
  const v = rows.map((r) => r[k]).sort((a, b) => a - b);
  return { median: Math.round(v[v.length >> 1]), min: Math.round(v[0]), max: Math.round(v[v.length - 1]) };
};
console.log(
  JSON.stringify({
    runs: RUNS,
    hash: HASH,
    first_moving_plot_ms: stat('first_moving_plot'),
    first_plot_ms: stat('first_plot'),
    load_ms: stat('load'),
    first_paint_ms: stat('first_paint'),
    loadavg_before: load0.map((x) => +x.toFixed(2)),
    loadavg_after: loadavg().map((x) => +x.toFixed(2)),
  }),
);
await browser.close();
server.close();
