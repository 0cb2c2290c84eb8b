// Robustness-view benchmark (not a test): wall time of a 16x16 fig4 map (PRC and DFC, 512 runs)
// computed by the page in navigator.hardwareConcurrency web workers (headless Chromium), from the
// click on "Compute map" to the last cell (worker start and wasm compile included), then the
// same map's time through the CLI in the same run. `node bench/robust.js` in web/ after
// scripts/build-web.sh and `cargo build --release -p sea-cli`; prints JSON lines. `MC=256 node
// bench/robust.js`: a Monte Carlo study instead (256 draws of m2 ~ uniform 0.8..1.2, k ~ normal
// 1, 0.1, seed 1, PRC and DFC: 512 runs), page then `sea map --monte-carlo` the same way.
import { execFileSync } from 'node:child_process';
import { readdirSync, readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { serve } from '../e2e/server.js';
import { launch } from '../e2e/browser.js';

const ROOT = fileURLToPath(new URL('../../', import.meta.url));
const SEA = process.env.SEA_BIN || `${ROOT}target/release/sea`;
const N = Number(process.env.N || 16);
const MC = Number(process.env.MC || 0);
// CPU seconds (user + system) of the descendants of process `root`, from /proc (Linux): on a
// shared machine the wall time depends on the load, the CPU time much less.
function cpuSeconds(root) {
  const stat = new Map();
  for (const d of readdirSync('/proc')) {
    if (!/^\d+$/.test(d)) continue;
    try {
      const f = readFileSync(`/proc/${d}/stat`, 'utf8').split(') ').pop().split(' ');
      stat.set(Number(d), { ppid: Number(f[1]), ticks: Number(f[11]) + Number(f[12]) });
    } catch {
      /* gone */
    }
  }
  const keep = new Set([root]);
  for (let grew = true; grew;) {
    grew = false;
    for (const [pid, s] of stat)
      if (!keep.has(pid) && keep.has(s.ppid)) {
        keep.add(pid);
        grew = true;
      }
  }
  keep.delete(root);
  let t = 0;
  for (const pid of keep) t += stat.get(pid)?.ticks || 0;
  return t / 100;
}
const load = () => readFileSync('/proc/loadavg', 'utf8').split(' ').slice(0, 3).join(' ');

const { server, url } = await serve();
const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  await page.goto(url);
  await page.waitForSelector('body[data-ready="1"]');
  const workers = await page.evaluate(() => navigator.hardwareConcurrency);
  await page.waitForSelector('body[data-tools="1"]', { timeout: 120000 });
  if (MC) {
    await page.selectOption('#r-mode', 'mc');
    await page.fill('#r-mc-n', String(MC));
    await page.fill('#r-mc-seed', '1');
  } else {
    for (const [i, f, a, b] of [
      [0, 'm2', 0.5, 2],
      [1, 'k', 0.6, 1.4],
    ]) {
      await page.selectOption(`#r-f${i}`, f);
      await page.fill(`#r-from${i}`, String(a));
      await page.fill(`#r-to${i}`, String(b));
      await page.fill(`#r-n${i}`, String(N));
    }
  }
  await page.fill('#r-workers', String(workers));
  const pid = process.pid; // the browser is this process's child
  const cpu0 = cpuSeconds(pid);
  await page.click('#r-run');
  await page.waitForSelector('#robust[data-state="done"]', { timeout: 1800000 });
  const cpu = cpuSeconds(pid) - cpu0;
  const s = Number(await page.locator('#robust').getAttribute('data-seconds'));
  const cells = MC ? 2 * MC : 2 * N * N;
  console.log(
    JSON.stringify({
      where: 'chromium (headless), web workers',
      workers,
      cells,
      seconds: +s.toFixed(2),
      cells_per_s: +(cells / s).toFixed(1),
      cpu_s: +cpu.toFixed(2),
      cpu_ms_per_cell: +((cpu * 1000) / cells).toFixed(1),
      load: load(),
    }),
  );
  const study = MC
    ? `--monte-carlo ${MC} --seed 1 --dist m2=uniform:0.8:1.2 --dist k=normal:1:0.1`
    : `--axis m2=0.5:2:${N} --axis k=0.6:1.4:${N}`;
  const out = execFileSync(
    'bash',
    [
      '-c',
      `TIMEFORMAT='%R %U %S'; { time "${SEA}" map fig4 ${study} --out /tmp/sea-bench-map.json >/dev/null 2>&1; } 2>&1`,
    ],
    { encoding: 'utf8' },
  );
  const [c, u, sy] = (out || '').trim().split(' ').map(Number);
  console.log(
    JSON.stringify({
      where: 'sea map (CLI, release), all cores',
      cells,
      seconds: c,
      cells_per_s: +(cells / c).toFixed(1),
      cpu_s: +(u + sy).toFixed(2),
      cpu_ms_per_cell: +(((u + sy) * 1000) / cells).toFixed(1),
      load: load(),
    }),
  );
} finally {
  await browser.close();
  server.close();
}
