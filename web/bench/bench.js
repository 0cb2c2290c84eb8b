// Browser lab benchmark (not a test): per-sample cost of the wasm Lab in headless Chromium, and
// whether the page keeps real time at 2 kHz with PRC and DFC and the plots updating.
// `node bench/bench.js` in web/ after scripts/build-web.sh; prints JSON lines.
import { serve } from '../e2e/server.js';
import { launch } from '../e2e/browser.js';

const { server, url } = await serve();
const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  await page.goto(url + '#s=fig4&speed=1');
  await page.waitForSelector('body[data-ready="1"]');
  const step = await page.evaluate(async () => {
    const m = await import('./pkg/sea_wasm.js');
    const fig4 = JSON.parse(m.scenario('fig4'));
    const res = { target: 'wasm (headless Chromium, profile wasm: opt-level z, lto)', scenario: 'fig4' };
    for (const compare of [false, true]) {
      let best = Infinity;
      for (let r = 0; r < 3; r++) {
        const lab = new m.Lab(JSON.stringify({ ...fig4, compare }));
        const t0 = performance.now();
        while (lab.step(1000) > 0) {
          for (const t of lab.twins()) lab.batch(t);
        }
        best = Math.min(best, ((performance.now() - t0) * 1e3) / lab.totalSamples());
        lab.free();
      }
      res[compare ? 'prc_and_dfc_us_per_sample' : 'prc_us_per_sample'] = +best.toFixed(3);
    }
    let t0 = performance.now();
    m.analyze(JSON.stringify(fig4));
    res.analysis_ms = +(performance.now() - t0).toFixed(1);
    return res;
  });
  console.log(JSON.stringify(step));
  // Real time: free play at 1x with PRC and DFC for 5 s of wall time.
  await page.goto(url + '#s=fig4&dur=3600&win=10&speed=1');
  await page.waitForSelector('body[data-ready="1"]');
  await page.waitForTimeout(500);
  const rt = await page.evaluate(
    () =>
      new Promise((resolve) => {
        const sim = () => parseFloat(document.getElementById('clock').textContent.slice(4));
        const s0 = sim();
        const w0 = performance.now();
        let frames = 0;
        let worst = 0;
        let last = w0;
        const f = (now) => {
          frames++;
          worst = Math.max(worst, now - last);
          last = now;
          if (now - w0 < 5000) requestAnimationFrame(f);
          else
            resolve({
              wall_s: (now - w0) / 1e3,
              sim_s: sim() - s0,
              fps: frames / ((now - w0) / 1e3),
              worst_frame_ms: worst,
            });
        };
        requestAnimationFrame(f);
      }),
  );
  rt.realtime_ratio = rt.sim_s / rt.wall_s;
  for (const k of Object.keys(rt)) rt[k] = +rt[k].toFixed(3);
  console.log(JSON.stringify({ page: 'free play fig4, PRC+DFC, 1x, 10 s window, 5 plots', ...rt }));
} finally {
  await browser.close();
  server.close();
}
