// Benchmark (not a test): the Robustness view's ECDF with many runs. Opens a Monte Carlo map file
// (argv[2], e.g. 10^5 runs from `sea map --monte-carlo`) in the page and prints how long opening
// it takes (parse + first draw), one redraw of the histogram/ECDF, one nearest-run look-up under
// the pointer (mean of 2000 at random points) and one arrow-key step; saves a screenshot
// (argv[3], optional). Run from web/ after `bash scripts/build-web.sh`:
//   node bench/robust-ecdf.mjs /tmp/mc100k.json /tmp/ecdf.png
import { serve } from '../e2e/server.js';
import { launch } from '../e2e/browser.js';

const [file, png] = process.argv.slice(2);
if (!file) {
  console.error('usage: node bench/robust-ecdf.mjs MAP.json [SHOT.png]');
  process.exit(2);
}
const { server, url } = await serve();
const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  await page.goto(url);
  await page.waitForSelector('body[data-tools="1"]', { timeout: 60000 });
  const t0 = Date.now();
  await page.setInputFiles('#r-open', file);
  await page.waitForSelector('#robust[data-state="opened"]', { timeout: 600000 });
  await page.evaluate(() => new Promise(requestAnimationFrame));
  const openMs = Date.now() - t0;
  const r = await page.evaluate(() => {
    const v = window.seaRobust;
    const runs = v.mcPer.reduce((a, p) => a + p.length, 0);
    let t = performance.now();
    v.draw();
    const drawMs = performance.now() - t;
    t = performance.now();
    v.drawMc();
    const plotMs = performance.now() - t;
    const box = document.querySelector('#r-hit').getBoundingClientRect();
    const n = 2000;
    let sink = 0;
    t = performance.now();
    for (let k = 0; k < n; k++)
      sink += v.nearestRun(box.left + Math.random() * box.width, box.top + Math.random() * box.height);
    const nearestUs = ((performance.now() - t) / n) * 1000;
    v.focus = v.mcPer[0][0][1];
    t = performance.now();
    for (let k = 0; k < 200; k++) v.key({ key: 'ArrowRight', preventDefault() {} });
    const keyUs = ((performance.now() - t) / 200) * 1000;
    return {
      plotMs,
      runs,
      points: document.querySelectorAll('#r-map circle.r-cellrect').length,
      drawMs,
      nearestUs,
      keyUs,
      sink: sink > 0,
    };
  });
  console.log(
    `runs ${r.runs} (bounded), points drawn ${r.points}; open + first draw ${openMs} ms; ` +
      `redraw ${r.drawMs.toFixed(1)} ms (of which histogram + ECDF ${r.plotMs.toFixed(1)} ms, the rest the summary ` +
      `table); nearest run ${r.nearestUs.toFixed(2)} us; arrow step (incl. the values line) ${r.keyUs.toFixed(1)} us`,
  );
  if (png) await page.locator('#robust').screenshot({ path: png });
} finally {
  await browser.close();
  server.close();
}
