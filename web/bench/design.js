// Design-view benchmark (not a test): how long the page's design view takes per update in headless
// Chromium: one designView call (gain, both sampled loops, their eigenvalues, 5 responses x 2 laws
// at 200 frequencies), one designLocus call (60 values of g) and one full redraw through the view
// (compute + SVG), full and during a drag. `node bench/design.js` in web/ after scripts/build-web.sh; prints one JSON line.
import { serve } from '../e2e/server.js';
import { launch } from '../e2e/browser.js';

const { server, url } = await serve();
const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  await page.goto(url + '#s=fig4');
  await page.waitForFunction(() => window.seaDesign?.data && document.body.dataset.tools === '1', null, {
    timeout: 120000,
  });
  const res = await page.evaluate(async () => {
    const m = await import('./pkg-tools/sea_wasm.js'); // the tools module, already initialised by the page
    const d = window.seaDesign;
    const cfg = d.config();
    const med = (f, n) => {
      const v = [];
      for (let i = 0; i < n; i++) {
        const t0 = performance.now();
        f(i);
        v.push(performance.now() - t0);
      }
      v.sort((a, b) => a - b);
      return +v[Math.floor(n / 2)].toFixed(2);
    };
    return {
      scenario: 'fig4',
      points: 200,
      design_view_ms_median: med(() => m.designView(cfg, 200), 30),
      design_locus_60_ms_median: med(() => m.designLocus(cfg, 1, 5000, 60), 5),
      // every plot redrawn (as on a drop or a key press: step and disturbance responses, margins, Nyquist)
      drag_step_ms_median: med((i) => {
        d.movePole(3, -100 - i, 0);
        d.recompute();
        d.drawAll();
      }, 30),
      // during a pointer drag (d.dragging set): the time responses and loop figures at most every 250 ms
      drag_move_ms_median: (() => {
        d.dragging = { kind: 'pole', i: 3 };
        try {
          return med((i) => {
            d.movePole(3, -130 - i, 0);
            d.recompute();
            d.drawAll();
          }, 30);
        } finally {
          d.dragging = null;
        }
      })(),
    };
  });
  console.log(JSON.stringify(res));
} finally {
  await browser.close();
  server.close();
}
