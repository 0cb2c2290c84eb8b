// The pool for the Pool e2e tests: one sea-server with the class routes and RIGS sim gateways
// (sea-gateway --sim --name sim-1 ... sim-N) on 127.0.0.1 port 0, signed per-user tokens
// (`sea-server token issue`), the static admin token (SEA_ADMIN_TOKEN), and the page opened from
// the server in the system Chromium. The processes are rig-lab.js's (`start`, killed at exit);
// every wait is bounded.
import { execFileSync } from 'node:child_process';
import { existsSync, mkdtempSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { randomBytes } from 'node:crypto';
import { launch, watchProblems, until } from './browser.js';
import { ROOT, SERVER, GATEWAY, start, waitOutput, stop } from './rig-lab.js';

/**
 * Why the pool tests cannot run with this sea-server, or '' if they can: the binary is missing, or
 * it has no pool (its `--help` lists no `--admin-token`, the pool's admin token: docs/server.md).
 */
export function poolMissing() {
  if (!existsSync(SERVER) || !existsSync(GATEWAY))
    return `${SERVER} or ${GATEWAY} missing: cargo build --release -p sea-cli -p sea-server -p sea-gateway --bins`;
  const help = execFileSync(SERVER, ['--help'], { cwd: ROOT, encoding: 'utf8' });
  return /--admin-token\b/.test(help)
    ? ''
    : 'this sea-server has no pool (no --admin-token): the class routes are not merged';
}

/**
 * Starts the server and `rigs` sim gateways named sim-1 ... (`gatewayArgs` added to each), waits
 * until GET /api/rigs lists them all connected, and the browser. Returns `{url, adminToken,
 * issue(name, role), rigs(), open(hash, expected), close()}`; `problems` collects console errors
 * and warnings, page errors and HTTP errors of every opened page except the URLs its
 * `expected(url)` accepts.
 */
export async function startPool({ rigs = Number(process.env.RIGS) || 3, gatewayArgs = [] } = {}) {
  const gatewayToken = randomBytes(16).toString('hex');
  const adminToken = randomBytes(16).toString('hex');
  const runsDir = mkdtempSync(join(tmpdir(), 'sea-pool-e2e-'));
  const secret = join(runsDir, 'token-secret');
  writeFileSync(secret, randomBytes(32).toString('hex'), { mode: 0o600 });
  // lockstep gateways (see rig-lab.js): a stall of this machine stalls them and the server alike
  const stale = gatewayArgs.includes('--lockstep') ? ['--stale-ms', '30000'] : [];
  const srv = start(
    SERVER,
    [
      '--addr',
      '127.0.0.1:0',
      '--web-dir',
      'web/dist',
      '--runs-dir',
      runsDir,
      '--token-secret-file',
      secret,
      '--quiet',
      ...stale,
    ],
    {
      SEA_OPERATOR_TOKEN: randomBytes(16).toString('hex'),
      SEA_GATEWAY_TOKEN: gatewayToken,
      SEA_ADMIN_TOKEN: adminToken,
    },
  );
  const m = await waitOutput(srv, /listening on (http:\/\/127\.0\.0\.1:\d+)\//, 15000);
  const url = `${m[1]}/`;
  const ids = Array.from({ length: rigs }, (_, i) => `sim-${i + 1}`);
  const gateways = [];
  for (const id of ids)
    gateways.push(
      start(
        GATEWAY,
        [
          '--sim',
          '--experiment',
          'fig4',
          '--name',
          id,
          ...gatewayArgs,
          '--server',
          `${url.replace('http', 'ws')}ws/gateway`,
          '--no-reconnect',
        ],
        { SEA_GATEWAY_TOKEN: gatewayToken },
      ),
    );
  const list = async () => (await fetch(`${url}api/rigs`)).json();
  await until(
    async () => {
      const l = await list();
      return ids.every((id) => l.some((r) => r.id === id && r.state !== 'offline'));
    },
    `${rigs} rigs connected in GET /api/rigs`,
    60000,
    200,
  );
  const browser = await launch();
  const problems = [];
  return {
    url,
    ids,
    adminToken,
    problems,
    browser,
    rigs: list,
    /** A signed token for `name` (`sea-server token issue`). */
    issue(name, role = 'operator') {
      return execFileSync(SERVER, ['token', 'issue', '--secret-file', secret, '--role', role, '--name', name], {
        cwd: ROOT,
        encoding: 'utf8',
        stdio: ['ignore', 'pipe', 'ignore'],
      }).trim();
    },
    async open(hash, expected = () => false) {
      const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
      await page.addInitScript(() =>
        document.addEventListener('securitypolicyviolation', (e) =>
          console.error(`CSP violation: ${e.violatedDirective} blocked ${e.blockedURI || 'inline'}`),
        ),
      );
      watchProblems(page, problems, { http: true, probe: false, expected });
      await page.goto(url + hash);
      await page.waitForSelector('body[data-ready="1"]', { timeout: 60000 });
      return page;
    },
    async close() {
      await browser.close().catch(() => {});
      await Promise.all([srv, ...gateways].map(stop));
      rmSync(runsDir, { recursive: true, force: true });
    },
  };
}

/** Fills the Rig tab's name and token on `page` and connects. */
export async function signIn(page, name, token) {
  await page.waitForSelector('#pool[data-mode="pool"]', { timeout: 30000 });
  await page.fill('#rig-name', name);
  await page.fill('#rig-token', token);
  await page.click('#rig-connect');
  await page.waitForSelector('#rig-conn[data-state="connected"]', { timeout: 30000 });
}
