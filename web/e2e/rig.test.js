// Rig mode end to end: sea-server and sea-gateway --sim on 127.0.0.1 port 0 (binaries from
// `cargo build --release -p sea-server -p sea-gateway`, which scripts/test-web.sh runs first; or
// SEA_SERVER_BIN / SEA_GATEWAY_BIN), the page opened from the server in the system Chromium. Every
// wait is bounded; both processes are killed at the end, also on failure.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { existsSync, mkdirSync, mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { randomBytes } from 'node:crypto';
import { launch } from './browser.js';

const ROOT = fileURLToPath(new URL('../../', import.meta.url));
const ART = process.env.SEA_ARTIFACTS || `${ROOT}artifacts/`;
mkdirSync(ART, { recursive: true });
const SERVER = process.env.SEA_SERVER_BIN || `${ROOT}target/release/sea-server`;
const GATEWAY = process.env.SEA_GATEWAY_BIN || `${ROOT}target/release/sea-gateway`;
const TOKEN = randomBytes(16).toString('hex');
const GATEWAY_TOKEN = randomBytes(16).toString('hex'); // sea-server requires one by default

const procs = [];
let url; let browser; let runsDir;
const problems = [];
const killAll = () => { for (const p of procs) if (p.exitCode === null && p.signalCode === null) { try { p.kill('SIGKILL'); } catch { /* gone */ } } };
process.on('exit', killAll);

function start(bin, args, env = {}) {
  const p = spawn(bin, args, { cwd: ROOT, env: { ...process.env, ...env }, stdio: ['ignore', 'pipe', 'pipe'] });
  procs.push(p);
  p.out = ''; p.err = '';
  p.stdout.on('data', (d) => { p.out += d; });
  p.stderr.on('data', (d) => { p.err += d; });
  return p;
}

/** Resolves with the first match of `re` in the process's stdout, or rejects after `ms`. */
function waitOutput(p, re, ms) {
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => { clearInterval(iv); reject(new Error(`timeout waiting for ${re} (stdout: ${p.out}, stderr: ${p.err})`)); }, ms);
    const iv = setInterval(() => {
      const m = p.out.match(re);
      if (m) { clearTimeout(timer); clearInterval(iv); resolve(m); }
      if (p.exitCode !== null) { clearTimeout(timer); clearInterval(iv); reject(new Error(`exited ${p.exitCode}: ${p.err}`)); }
    }, 20);
  });
}

async function stop(p) {
  if (p.exitCode !== null || p.signalCode !== null) return;
  const gone = new Promise((r) => p.once('exit', r));
  p.kill('SIGTERM');
  await Promise.race([gone, new Promise((r) => setTimeout(r, 3000))]);
  if (p.exitCode === null && p.signalCode === null) p.kill('SIGKILL');
}

before(async () => {
  for (const b of [SERVER, GATEWAY]) assert.ok(existsSync(b), `${b} missing: cargo build --release -p sea-server -p sea-gateway`);
  runsDir = mkdtempSync(join(tmpdir(), 'sea-rig-e2e-'));
  const srv = start(SERVER, ['--addr', '127.0.0.1:0', '--web-dir', 'web/dist', '--runs-dir', runsDir, '--quiet'], { SEA_OPERATOR_TOKEN: TOKEN, SEA_GATEWAY_TOKEN: GATEWAY_TOKEN });
  const m = await waitOutput(srv, /listening on (http:\/\/127\.0\.0\.1:\d+)\//, 15000);
  url = `${m[1]}/`;
  start(GATEWAY, ['--sim', '--experiment', 'fig4', '--server', `${url.replace('http', 'ws')}ws/gateway`, '--no-reconnect'], { SEA_GATEWAY_TOKEN: GATEWAY_TOKEN });
  browser = await launch();
});
after(async () => {
  await browser?.close().catch(() => {});
  await Promise.all(procs.map(stop));
  killAll();
  if (runsDir) rmSync(runsDir, { recursive: true, force: true });
});

async function open(hash) {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  page.on('console', (m) => { if (m.type() === 'error' || m.type() === 'warning') problems.push(`${m.type()}: ${m.text()}`); });
  page.on('pageerror', (e) => problems.push(`pageerror: ${e.message}`));
  page.on('response', (r) => { if (r.status() >= 400) problems.push(`HTTP ${r.status()}: ${r.url()}`); });
  await page.goto(url + hash);
  await page.waitForSelector('body[data-ready="1"]', { timeout: 15000 });
  return page;
}
const count = (page) => page.evaluate(() => Number(document.getElementById('rig-samples').dataset.count));

test('Rig tab from sea-server: a viewer sees the connection and live telemetry but cannot enable', async () => {
  const page = await open('');
  await page.waitForSelector('#tab-rig', { state: 'visible', timeout: 10000 });
  await page.click('#tab-rig');
  await page.waitForSelector('#rig-conn[data-state="connected"]', { timeout: 10000 });
  assert.match(await page.textContent('#rig-role'), /viewer/);
  await page.waitForFunction(() => /^connected/.test(document.getElementById('rig-gateway').textContent), null, { timeout: 10000 });
  await page.waitForFunction(() => Number(document.getElementById('rig-samples').dataset.count) > 0, null, { timeout: 10000 });
  const n1 = await count(page);
  await page.waitForTimeout(1000);
  const n2 = await count(page);
  console.log(`# viewer: ${n2 - n1} q2 samples in 1 s (${n1} -> ${n2})`);
  assert.ok(n2 - n1 > 500, `telemetry keeps arriving: ${n1} -> ${n2}`);
  for (const c of ['enable', 'arm', 'acquire', 'start_run', 'stop']) assert.ok(await page.isDisabled(`#rig-${c}`), `${c} disabled for a viewer`);
  // Past the disabled button (a viewer forging the command): the server refuses, shown beside it.
  await page.evaluate(() => window.seaRig.command('enable'));
  await page.waitForFunction(() => /forbidden/.test(document.getElementById('rig-err-enable').textContent), null, { timeout: 5000 });
  assert.equal(await page.textContent('#rig-drive'), 'disabled');
  await page.screenshot({ path: `${ART}rig-viewer.png`, fullPage: true });
  await page.setViewportSize({ width: 390, height: 844 });
  await page.waitForTimeout(300);
  const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
  await page.screenshot({ path: `${ART}rig-phone.png`, fullPage: true });
  if (overflow > 1) console.log("# wide:", await page.evaluate(() => [...document.querySelectorAll("body *")].filter((e) => e.getBoundingClientRect().right > window.innerWidth + 1).slice(0, 8).map((e) => `${e.tagName}#${e.id}`).join(" ")));
  assert.ok(overflow <= 1, `no horizontal scroll on a phone (${overflow}px)`);
  await page.close();
});

test('Rig tab: an operator takes control, runs fig4 and sees the prediction on top', async () => {
  const page = await open('#tab=rig');
  await page.waitForSelector('#rig-conn[data-state="connected"]', { timeout: 10000 });
  await page.fill('#rig-name', 'e2e');
  await page.fill('#rig-token', TOKEN);
  await page.click('#rig-connect');
  await page.waitForFunction(() => /operator/.test(document.getElementById('rig-role').textContent), null, { timeout: 5000 });
  const ok = (c) => page.waitForFunction((c) => /^ok/.test(document.getElementById(`rig-err-${c}`).textContent), c, { timeout: 5000 });
  for (const c of ['acquire', 'arm', 'enable']) {
    await page.waitForFunction((c) => !document.getElementById(`rig-${c}`).disabled, c, { timeout: 5000 });
    await page.click(`#rig-${c}`);
    await ok(c);
  }
  assert.match(await page.textContent('#rig-holder'), /e2e/);
  await page.selectOption('#rig-exp', 'fig4');
  await page.fill('#rig-dur', '6');
  await page.click('#rig-start_run');
  await ok('start_run');
  await page.waitForFunction(() => /wasm simulation of fig4/.test(document.getElementById('rig-prediction').textContent), null, { timeout: 5000 });
  // through the step at 5 s
  await page.waitForFunction(() => /completed/.test(document.getElementById('rig-log').textContent), null, { timeout: 20000 });
  const err = await page.evaluate(() => Number(document.getElementById('rig-model-error').dataset.value));
  console.log(`# rig vs wasm prediction, fig4 6 s: q2 rms difference ${err.toExponential(3)} rad (${await page.textContent('#rig-model-error')})`);
  assert.ok(Number.isFinite(err) && err < 0.02, `model error ${err} rad`);
  await page.screenshot({ path: `${ART}rig-operator.png`, fullPage: true });
  await page.click('#rig-stop');
  await ok('stop');
  await page.waitForFunction(() => document.getElementById('rig-drive').textContent === 'disabled', null, { timeout: 5000 });
  await page.close();
  assert.deepEqual(problems, [], 'no console errors or warnings, no HTTP errors');
});
