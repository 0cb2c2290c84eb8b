// A tiny static file server for web/dist (tests and local use): `node e2e/server.js [port]`;
// and the paths and CLI of this checkout the e2e tests share (ROOT, ART, sea).
import http from 'node:http';
import { execFileSync } from 'node:child_process';
import { existsSync, mkdirSync } from 'node:fs';
import { readFile } from 'node:fs/promises';
import { extname, join, normalize, sep } from 'node:path';
import { fileURLToPath } from 'node:url';

const TYPES = {
  '.html': 'text/html; charset=utf-8',
  '.js': 'text/javascript; charset=utf-8',
  '.css': 'text/css; charset=utf-8',
  '.wasm': 'application/wasm',
  '.json': 'application/json',
  '.svg': 'image/svg+xml',
  '.webmanifest': 'application/manifest+json',
};
// The page's Content-Security-Policy and security headers, as sea-server sends them
// (crates/server/src/guard.rs `CSP`; a Rust test checks this line is the same string).
const CSP =
  "default-src 'self'; script-src 'self' 'wasm-unsafe-eval'; style-src 'self'; img-src 'self' data: blob:; connect-src 'self'; worker-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";
const SECURITY = {
  'content-security-policy': CSP,
  'x-content-type-options': 'nosniff',
  'x-frame-options': 'DENY',
  'referrer-policy': 'no-referrer',
};
export const DIST = fileURLToPath(new URL('../dist/', import.meta.url));
/** The repository's root (with a trailing slash). */
export const ROOT = fileURLToPath(new URL('../../', import.meta.url));
/** Where tests leave screenshots and downloads for a human to look at (created on import). */
export const ART = process.env.SEA_ARTIFACTS || `${ROOT}artifacts/`;
mkdirSync(ART, { recursive: true });

/** The release binaries' one build command (scripts/test.sh and test-web.sh run the same): one
 * feature resolution of their dependencies, so no other set is compiled. */
export const RELEASE_BUILD = ['build', '--release', '-p', 'sea-cli', '-p', 'sea-server', '-p', 'sea-gateway', '--bins'];
/** The CLI these tests compare the page with (or SEA_CLI_BIN, used as it is). */
export const SEA_BIN = process.env.SEA_CLI_BIN || `${ROOT}target/release/sea`;
let built = !!process.env.SEA_CLI_BIN;

/** `sea ARGS` (SEA_BIN, brought up to date by RELEASE_BUILD on the first call); returns its stdout. */
export function sea(args) {
  if (!built) {
    execFileSync('cargo', [...RELEASE_BUILD, '--quiet'], { cwd: ROOT, stdio: ['ignore', 'inherit', 'inherit'] });
    built = true;
  }
  if (!existsSync(SEA_BIN)) throw new Error(`${SEA_BIN} missing: cargo ${RELEASE_BUILD.join(' ')}`);
  return execFileSync(SEA_BIN, args, {
    cwd: ROOT,
    stdio: ['ignore', 'pipe', 'inherit'],
    encoding: 'utf8',
    maxBuffer: 1 << 28,
  });
}

/** Serves `root` on 127.0.0.1:`port` (0 = any free port); resolves to {server, url}. */
export function serve(root = DIST, port = 0) {
  const server = http.createServer(async (req, res) => {
    try {
      const path = decodeURIComponent(new URL(req.url, 'http://x').pathname);
      const file = normalize(join(root, path.endsWith('/') ? path + 'index.html' : path));
      if (!file.startsWith(normalize(root + sep)) && file !== normalize(root))
        throw Object.assign(new Error('outside'), { code: 'ENOENT' });
      const body = await readFile(file);
      res.writeHead(200, {
        'content-type': TYPES[extname(file)] || 'application/octet-stream',
        'cache-control': 'no-cache',
        ...SECURITY,
      });
      res.end(body);
    } catch (e) {
      res.writeHead(e.code === 'ENOENT' || e.code === 'EISDIR' ? 404 : 500, { 'content-type': 'text/plain' });
      res.end('not found');
    }
  });
  return new Promise((resolve) =>
    server.listen(port, '127.0.0.1', () => resolve({ server, url: `http://127.0.0.1:${server.address().port}/` })),
  );
}

if (process.argv[1] === fileURLToPath(import.meta.url)) {
  const { url } = await serve(DIST, Number(process.argv[2] || 8080));
  console.log(`serving ${DIST} at ${url}`);
}
