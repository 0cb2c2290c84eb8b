// The remote lab for the Rig e2e tests: sea-server and sea-gateway --sim on 127.0.0.1 port 0
// (binaries from `cargo build --release -p sea-cli -p sea-server -p sea-gateway --bins`, which
// scripts/test-web.sh runs first; or SEA_SERVER_BIN / SEA_GATEWAY_BIN), and the page opened from the server in the
// system Chromium. Every wait is bounded; both processes are killed at the end, also on failure.
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { existsSync, mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { randomBytes } from 'node:crypto';
import { launch, watchProblems, isPoolProbe } from './browser.js';
import { ROOT, ART } from './server.js';

export { ROOT, ART };
export const SERVER = process.env.SEA_SERVER_BIN || `${ROOT}target/release/sea-server`;
export const GATEWAY = process.env.SEA_GATEWAY_BIN || `${ROOT}target/release/sea-gateway`;

const procs = [];
const killAll = () => {
  for (const p of procs)
    if (p.exitCode === null && p.signalCode === null) {
      try {
        p.kill('SIGKILL');
      } catch {
        /* gone */
      }
    }
};
process.on('exit', killAll);

/** Spawns `bin ARGS` (killed at exit); its output collects in `p.out` and `p.err`. */
export function start(bin, args, env = {}) {
  const p = spawn(bin, args, { cwd: ROOT, env: { ...process.env, ...env }, stdio: ['ignore', 'pipe', 'pipe'] });
  procs.push(p);
  p.out = '';
  p.err = '';
  p.stdout.on('data', (d) => {
    p.out += d;
  });
  p.stderr.on('data', (d) => {
    p.err += d;
  });
  return p;
}

/** Resolves with the first match of `re` in the process's stdout, or rejects after `ms`. */
export function waitOutput(p, re, ms) {
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => {
      clearInterval(iv);
      reject(new Error(`timeout waiting for ${re} (stdout: ${p.out}, stderr: ${p.err})`));
    }, ms);
    const iv = setInterval(() => {
      const m = p.out.match(re);
      if (m) {
        clearTimeout(timer);
        clearInterval(iv);
        resolve(m);
      }
      if (p.exitCode !== null) {
        clearTimeout(timer);
        clearInterval(iv);
        reject(new Error(`exited ${p.exitCode}: ${p.err}`));
      }
    }, 20);
  });
}

/** SIGTERM, then SIGKILL after 3 s. */
export async function stop(p) {
  if (p.exitCode !== null || p.signalCode !== null) return;
  const gone = new Promise((r) => p.once('exit', r));
  p.kill('SIGTERM');
  await Promise.race([gone, new Promise((r) => setTimeout(r, 3000))]);
  if (p.exitCode === null && p.signalCode === null) p.kill('SIGKILL');
}

/**
 * Starts the server, the sim gateway (`gatewayArgs` added after `--sim --experiment fig4`) and
 * the browser. Returns `{url, token, browser, problems, open(hash), operate(page, name), close()}`; `problems`
 * collects console errors and warnings, page errors and HTTP errors of every opened page.
 */
export async function startLab(gatewayArgs = []) {
  for (const b of [SERVER, GATEWAY])
    assert.ok(existsSync(b), `${b} missing: cargo build --release -p sea-cli -p sea-server -p sea-gateway --bins`);
  const token = randomBytes(16).toString('hex');
  const gatewayToken = randomBytes(16).toString('hex'); // sea-server requires one by default
  const runsDir = mkdtempSync(join(tmpdir(), 'sea-rig-e2e-'));
  // A lockstep gateway (the simulated world advances one sample per command it received, so a
  // stall of this machine cannot perturb the run) waits up to 1 s for a command; a stall of the
  // machine then stalls the gateway and the server's supervisor alike, and with the 250 ms
  // default the supervisor may wake first and fault `stale_measurement` although nothing was
  // lost. A lost gateway is still seen at once (its connection closes).
  const stale = gatewayArgs.includes('--lockstep') ? ['--stale-ms', '30000'] : [];
  const srv = start(
    SERVER,
    ['--addr', '127.0.0.1:0', '--web-dir', 'web/dist', '--runs-dir', runsDir, '--quiet', ...stale],
    { SEA_OPERATOR_TOKEN: token, SEA_GATEWAY_TOKEN: gatewayToken },
  );
  const m = await waitOutput(srv, /listening on (http:\/\/127\.0\.0\.1:\d+)\//, 15000);
  const url = `${m[1]}/`;
  // A server without the pool's routes answers the page's GET /api/rigs with 404 (the Rig tab then
  // works as for one rig), one without the class routes GET /api/queue: expected there, and only there.
  const poolLess = (await fetch(`${url}api/rigs`)).status === 404;
  const queueLess = (await fetch(`${url}api/queue`)).status === 404;
  start(
    GATEWAY,
    [
      '--sim',
      '--experiment',
      'fig4',
      ...gatewayArgs,
      '--server',
      `${url.replace('http', 'ws')}ws/gateway`,
      '--no-reconnect',
    ],
    { SEA_GATEWAY_TOKEN: gatewayToken },
  );
  const browser = await launch();
  const problems = [];
  return {
    url,
    token,
    browser,
    problems,
    async open(hash) {
      const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
      // A Content-Security-Policy violation (sea-server sends a CSP) is a failure, reported as a console error.
      await page.addInitScript(() =>
        document.addEventListener('securitypolicyviolation', (e) =>
          console.error(
            `CSP violation: ${e.violatedDirective} blocked ${e.blockedURI || 'inline'} (${e.sourceFile}:${e.lineNumber})`,
          ),
        ),
      );
      watchProblems(page, problems, {
        http: true,
        probe: false,
        expected: (u) => (poolLess && isPoolProbe(u)) || (queueLess && /\/api\/queue$/.test(u)),
      });
      await page.goto(url + hash);
      await page.waitForSelector('body[data-ready="1"]', { timeout: 60000 });
      return page;
    },
    /**
     * Connects `page` (Rig tab) as the operator `name`, takes control, arms and enables the
     * drive. Returns `ok(cmd)`: waits until the reply beside the command's button says ok.
     */
    async operate(page, name) {
      // Bounds, not measurements: with four busy loops on two cores the viewer's first connect
      // took over 10 s once (the page, the server and the gateway share the cores).
      await page.waitForSelector('#rig-conn[data-state="connected"]', { timeout: 60000 });
      await page.fill('#rig-name', name);
      await page.fill('#rig-token', token);
      await page.click('#rig-connect');
      await page.waitForFunction(() => /operator/.test(document.getElementById('rig-role').textContent), null, {
        timeout: 60000,
      });
      const ok = (c) =>
        page.waitForFunction((c) => /^ok/.test(document.getElementById(`rig-err-${c}`).textContent), c, {
          timeout: 60000,
        });
      for (const c of ['acquire', 'arm', 'enable']) {
        await page.waitForFunction((c) => !document.getElementById(`rig-${c}`).disabled, c, { timeout: 60000 });
        await page.click(`#rig-${c}`);
        await ok(c);
      }
      return ok;
    },
    async close() {
      await browser.close().catch(() => {});
      await Promise.all(procs.map(stop));
      killAll();
      rmSync(runsDir, { recursive: true, force: true });
    },
  };
}
