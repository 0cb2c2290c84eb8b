// Design-view benchmark (not a test): how long the page's design view takes per update in headless
// Chromium: one designView call (gain, both sampled loops, their eigenvalues, 5 responses x 2 laws
// at 200 frequencies), one designLocus call (60 values of g) and one full redraw through the view
// (compute + SVG). `node bench/design.js` in web/ after scripts/build-web.sh; prints one JSON line.
import { serve } from '../e2e/server.js';
import { launch } from '../e2e/browser.js';

const { server, url } = await serve();
const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  await page.goto(url + '#s=fig4');
  await page.waitForFunction(() => window.seaDesign?.data);
  const res = await page.evaluate(async () => {
    const m = await import('./pkg/sea_wasm.js');
    const d = window.seaDesign;
    const cfg = d.config();
    const med = (f, n) => {
      const v = [];
      for (let i = 0; i < n; i++) { const t0 = performance.now(); f(i); v.push(performance.now() - t0); }
      v.sort((a, b) => a - b);
      return +v[Math.floor(n / 2)].toFixed(2);
    };
    return {
      scenario: 'fig4', points: 200,
      design_view_ms_median: med(() => m.designView(cfg, 200), 30),
      design_locus_60_ms_median: med(() => m.designLocus(cfg, 1, 5000, 60), 5),
      drag_step_ms_median: med((i) => { d.movePole(3, -100 - i, 0); d.recompute(); d.drawAll(); }, 30),
    };
  });
  console.log(JSON.stringify(res));
} finally {
  await browser.close();
  server.close();
}
