// Benchmark (not a test): the Robustness view's time estimate against the time the default 16 x 16 map
// takes on 2 workers. `cd web && node bench/robust-estimate.mjs` (web/dist built).
import { serve } from '../e2e/server.js';
import { launch } from '../e2e/browser.js';
import { openPage } from '../e2e/robust-page.js';
const { server, url } = await serve();
const browser = await launch();
const { page } = await openPage(browser, url);
await page.waitForSelector('#r-estimate:not([hidden])');
console.log(await page.textContent('#r-estimate'));
await page.fill('#r-workers', '2');
await page.waitForTimeout(50);
const est = Number(await page.getAttribute('#robust', 'data-estimate-s'));
await page.click('#r-run');
await page.waitForSelector('#robust[data-state="done"]', { timeout: 300000 });
console.log(
  'estimate',
  est.toFixed(2),
  's; computed in',
  Number(await page.getAttribute('#robust', 'data-seconds')).toFixed(2),
  's;',
  await page.textContent('#r-status'),
);
await browser.close();
server.close();
