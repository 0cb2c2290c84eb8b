// Max-speed benchmark (not a test): simulated seconds per wall-clock second at speed "max", for
// a timed run (`#s=fig4&speed=max`) and for free play of the same settings (`&free=1`), measured
// over WALL_S seconds once the run is going (the clock's data-t against performance.now()), with
// the page's own split of each frame (`window.seaLab.frameStats()`: stepping, plot append, plot
// redraw, drawing). `node bench/max-speed.js` in web/ after scripts/build-web.sh; WALL_S=6,
// RUNS=2 by default. Prints one JSON line per run and the load average.
import { loadavg } from 'node:os';
import { serve } from '../e2e/server.js';
import { launch } from '../e2e/browser.js';

const WALL_S = Number(process.env.WALL_S || 6);
const RUNS = Number(process.env.RUNS || 2);
const CASES = (process.env.CASES || '#s=fig4&speed=max,#s=fig4&speed=max&free=1').split(',');
const { server, url } = await serve();
const browser = await launch();
for (let i = 0; i < RUNS; i++) {
  for (const hash of CASES) {
    const ctx = await browser.newContext({ viewport: { width: 1400, height: 1000 }, serviceWorkers: 'block' });
    const page = await ctx.newPage();
    await page.goto(url + hash);
    // after the tools module's views are mounted (a one-off second of work after the first plot)
    await page.waitForFunction(() => document.body.dataset.tools === '1', null, { timeout: 120000, polling: 50 });
    await page.waitForTimeout(1000);
    const r = await page.evaluate(async (wall) => {
      const simT = () => Number(document.querySelector('#clock').dataset.t);
      window.seaLab.frameStats?.(true);
      const s0 = simT();
      const w0 = performance.now();
      await new Promise((res) => setTimeout(res, wall * 1000));
      const s1 = simT();
      const w1 = performance.now();
      return { sim_s: s1 - s0, wall_s: (w1 - w0) / 1000, stats: window.seaLab.frameStats?.() || {} };
    }, WALL_S);
    const ms = (x) => Math.round(x);
    console.log(
      JSON.stringify({
        hash,
        real_time_factor: +(r.sim_s / r.wall_s).toFixed(2),
        sim_s: +r.sim_s.toFixed(2),
        frames: r.stats.frames,
        step_ms: ms(r.stats.step),
        append_ms: ms(r.stats.append),
        redraw_ms: ms(r.stats.redraw),
        draw_ms: ms(r.stats.draw),
        loadavg: loadavg().map((x) => +x.toFixed(2)),
      }),
    );
    await ctx.close();
  }
}
await browser.close();
server.close();
