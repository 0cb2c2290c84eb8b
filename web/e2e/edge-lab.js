// The lab at scale for the edge e2e test (docs/scale.md), on 127.0.0.1 only: a real nats-server
// on a free port, a rig server (`--nats URL --public-url http://127.0.0.1:PORT`) with a
// sea-gateway --sim --lockstep rig, and ONE edge (`sea-server --edge --nats URL --edge-name
// NAME`) that gets the same operator token the same way (SEA_OPERATOR_TOKEN). The page is opened
// from the edge in the system Chromium. Binaries as rig-lab.js (`cargo build --release -p
// sea-server -p sea-gateway --bins`, or SEA_SERVER_BIN / SEA_GATEWAY_BIN); nats-server from
// NATS_SERVER, else PATH, /usr/sbin or /usr/bin (Debian's package). Every wait is bounded; every
// process is killed at the end, also on failure (and at exit, by rig-lab.js's `start`).
import assert from 'node:assert/strict';
import { existsSync, mkdtempSync, rmSync } from 'node:fs';
import { createServer } from 'node:net';
import { tmpdir } from 'node:os';
import { delimiter, join } from 'node:path';
import { randomBytes } from 'node:crypto';
import { launch, watchProblems, until } from './browser.js';
import { start, stop, waitOutput, SERVER, GATEWAY, ROOT, ART } from './rig-lab.js';

export { ROOT, ART, until };

/** The edge's name on the bus (`--edge-name`). */
export const EDGE_NAME = 'e2e-edge';

/** nats-server: NATS_SERVER, else the first on PATH, /usr/sbin, /usr/bin; null if none. */
export function natsServerBin() {
  if (process.env.NATS_SERVER) return process.env.NATS_SERVER;
  const dirs = [...(process.env.PATH || '').split(delimiter), '/usr/sbin', '/usr/bin'];
  for (const d of dirs) if (d && existsSync(join(d, 'nats-server'))) return join(d, 'nats-server');
  return null;
}

/** A port free on 127.0.0.1 now (the OS's pick; a process started on it may still lose a race). */
export function freePort() {
  return new Promise((resolve, reject) => {
    const s = createServer();
    s.once('error', reject);
    s.listen(0, '127.0.0.1', () => {
      const { port } = s.address();
      s.close(() => resolve(port));
    });
  });
}

/** Resolves once `re` matches the process's stderr, rejects when it exits or after `ms`. */
function waitErr(p, re, ms) {
  return until(
    () => {
      if (re.test(p.err)) return true;
      if (p.exitCode !== null || p.signalCode !== null)
        throw new Error(`exited ${p.exitCode ?? p.signalCode}: ${p.err.slice(-2000)}`);
      return false;
    },
    `${re} on stderr`,
    ms,
    20,
  );
}

/** GET `url` as JSON: `{status, body}` (body null if it is not JSON); status 0 if unreachable. */
export async function getJson(url, token) {
  try {
    const r = await fetch(url, {
      redirect: 'manual',
      headers: token ? { authorization: `Bearer ${token}` } : {},
      signal: AbortSignal.timeout(10000),
    });
    const text = await r.text();
    let body = null;
    try {
      body = JSON.parse(text);
    } catch {
      /* not JSON */
    }
    return { status: r.status, body, location: r.headers.get('location') };
  } catch {
    return { status: 0, body: null, location: null };
  }
}

/**
 * Starts NATS, the rig server, the sim gateway, the edge and the browser, and waits (60 s) until
 * the edge's `GET /api/rigs` lists the rig. Returns `{natsUrl, rigUrl, edgeUrl, rigId, token,
 * rigs, browser, problems, procs, open(hash), close()}`; `problems` collects console errors and
 * warnings, page errors and HTTP errors of every page opened (from the edge).
 */
export async function startEdgeLab() {
  for (const b of [SERVER, GATEWAY])
    assert.ok(existsSync(b), `${b} missing: cargo build --release -p sea-server -p sea-gateway --bins`);
  const NATS = natsServerBin();
  assert.ok(NATS, 'nats-server not found (apt-get install nats-server, or NATS_SERVER=...)');
  const token = randomBytes(16).toString('hex');
  const gatewayToken = randomBytes(16).toString('hex');
  const runsDir = mkdtempSync(join(tmpdir(), 'sea-edge-e2e-'));
  const procs = [];
  let browser = null;
  const close = async () => {
    await browser?.close().catch(() => {});
    await Promise.all(procs.map(stop));
    rmSync(runsDir, { recursive: true, force: true });
  };
  try {
    // NATS on a free port: a port drawn free may be taken before nats-server binds it (it then
    // exits), so up to five ports; its own name proves the server on the port is this one.
    let natsUrl = null;
    for (let i = 0; i < 5 && !natsUrl; i++) {
      const port = await freePort();
      const name = `sea-e2e-${process.pid}-${i}`;
      const n = start(NATS, ['-a', '127.0.0.1', '-p', String(port), '-n', name]);
      procs.push(n);
      try {
        await waitErr(n, /Server is ready/, 30000);
        natsUrl = `nats://127.0.0.1:${port}`;
      } catch (e) {
        await stop(n);
        if (i === 4) throw e;
      }
    }
    // The rig server on a port chosen before it starts, so that its --public-url names it.
    // Lockstep gateway and --stale-ms 30000 as rig-lab.js (a stall of this machine cannot fault it).
    let rigUrl = null;
    for (let i = 0; i < 5 && !rigUrl; i++) {
      const port = await freePort();
      const srv = start(
        SERVER,
        [
          '--addr',
          `127.0.0.1:${port}`,
          '--web-dir',
          'web/dist',
          '--runs-dir',
          join(runsDir, 'rig'),
          '--quiet',
          '--stale-ms',
          '30000',
          '--nats',
          natsUrl,
          '--public-url',
          `http://127.0.0.1:${port}`,
        ],
        { SEA_OPERATOR_TOKEN: token, SEA_GATEWAY_TOKEN: gatewayToken },
      );
      procs.push(srv);
      try {
        await waitOutput(srv, new RegExp(`listening on http://127\\.0\\.0\\.1:${port}/`), 30000);
        rigUrl = `http://127.0.0.1:${port}/`;
      } catch (e) {
        await stop(srv);
        if (i === 4) throw e;
      }
    }
    procs.push(
      start(
        GATEWAY,
        [
          '--sim',
          '--experiment',
          'fig4',
          '--lockstep',
          '--server',
          `${rigUrl.replace('http', 'ws')}ws/gateway`,
          '--no-reconnect',
        ],
        { SEA_GATEWAY_TOKEN: gatewayToken },
      ),
    );
    // The edge: the same operator token, given the same way (the environment).
    const edge = start(
      SERVER,
      [
        '--addr',
        '127.0.0.1:0',
        '--web-dir',
        'web/dist',
        '--runs-dir',
        join(runsDir, 'edge'),
        '--quiet',
        '--nats',
        natsUrl,
        '--edge',
        '--edge-name',
        EDGE_NAME,
      ],
      { SEA_OPERATOR_TOKEN: token },
    );
    procs.push(edge);
    const m = await waitOutput(edge, /listening on (http:\/\/127\.0\.0\.1:\d+)\//, 30000);
    const edgeUrl = `${m[1]}/`;
    // The rig is listed on the edge once its presence (every 2 s) and status crossed the bus.
    const rigs = await until(
      async () => {
        const r = await getJson(`${edgeUrl}api/rigs`);
        return r.status === 200 && Array.isArray(r.body) && r.body.length > 0 ? r.body : null;
      },
      "the rig on the edge's GET /api/rigs",
      60000,
      200,
    );
    const rigId = rigs[0].id;
    browser = await launch();
    const problems = [];
    return {
      natsUrl,
      rigUrl,
      edgeUrl,
      rigId,
      token,
      rigs,
      browser,
      problems,
      procs,
      /**
       * Opens the edge's page at `hash` (e.g. `#tab=rig`) and waits until it is ready;
       * `expected(url)`: a URL whose HTTP error is expected (browser.js `watchProblems`).
       */
      async open(hash, { expected = () => false } = {}) {
        const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
        await page.addInitScript(() =>
          document.addEventListener('securitypolicyviolation', (e) =>
            console.error(
              `CSP violation: ${e.violatedDirective} blocked ${e.blockedURI || 'inline'} (${e.sourceFile}:${e.lineNumber})`,
            ),
          ),
        );
        watchProblems(page, problems, { http: true, probe: false, expected });
        await page.goto(edgeUrl + hash);
        await page.waitForSelector('body[data-ready="1"]', { timeout: 60000 });
        return page;
      },
      close,
    };
  } catch (e) {
    await close();
    throw e;
  }
}
