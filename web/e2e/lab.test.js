// End-to-end tests of the browser lab: web/dist served on 127.0.0.1 (port 0), the system Chromium
// through playwright-core, node's built-in test runner. Run `node --test e2e/` in web/ after
// `bash scripts/build-web.sh`. Screenshots go to artifacts/ at the repository root.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { ART, sea } from './server.js';
import { staticLab, watchProblems, waitNoHorizontalScroll, axeSerious } from './browser.js';
import { fmtNum } from '../src/config.js';

// sea-core computes with libm and fixed-size matrices, so the wasm run is bit-identical to the
// native CLI (crates/wasm/tests/web.rs checks every sample): metrics must be exactly equal.
const REL_TOL = 0;

const { url, browser } = await staticLab();
const problems = [];

async function open(hash = '', viewport = { width: 1400, height: 1000 }) {
  const page = await browser.newPage({ viewport, acceptDownloads: true });
  watchProblems(page, problems, { requests: true, http: true });
  await page.goto(url + hash);
  await page.waitForSelector('body[data-ready="1"]', { timeout: 60000 });
  return page;
}
const waitDone = (page, timeout = 120000) => page.waitForSelector('#runstate.done', { timeout });
const q2 = async (page) => Number(await page.locator('#q2-readout').getAttribute('data-value'));

function cli(args) {
  return JSON.parse(sea(args));
}

async function shownMetrics(page) {
  return page.$$eval('#metrics-table td[data-key]', (tds) =>
    tds.map((td) => ({
      twin: td.dataset.twin,
      key: td.dataset.key,
      text: td.textContent,
      value: JSON.parse(td.dataset.value),
      scale: Number(td.dataset.scale),
    })),
  );
}
function pick(obj, key) {
  return key.split('.').reduce((o, k) => o[k], obj);
}
function checkAgainstCli(shown, expected) {
  for (const m of shown) {
    assert.ok(expected[m.twin], `CLI result for ${m.twin}`);
    const want = pick(expected[m.twin], m.key);
    if (typeof want === 'number') {
      const scale = Math.max(Math.abs(want), /error/.test(m.key) ? expected[m.twin].max_abs_error : 0, 1e-300);
      assert.ok(Math.abs(m.value - want) <= REL_TOL * scale, `${m.twin} ${m.key}: page ${m.value}, CLI ${want}`);
      assert.equal(m.text, fmtNum(want * m.scale), `${m.twin} ${m.key} as shown (× ${m.scale}: torques in mN m)`);
    } else {
      assert.deepEqual(m.value, want, `${m.twin} ${m.key}`);
    }
  }
}

test('fig4 runs to the end with the metrics of the CLI', async () => {
  const page = await open('#s=fig4');
  // How fast the first plot came is a measurement (printed), not a test: it depends on the machine.
  const ready = await page.evaluate(() => performance.getEntriesByName('sea-first-plot')[0]?.startTime);
  console.log(`# page ready (first plot drawn) ${ready?.toFixed(0)} ms after navigation start`);
  await page.selectOption('#speed', 'max');
  await page.click('#exp-fig4');
  await waitDone(page);
  await page.screenshot({ path: `${ART}fig4-done.png`, fullPage: true });
  const shown = await shownMetrics(page);
  assert.ok(shown.length >= 20, 'metrics table is shown');
  const expected = { prc: cli(['run', 'fig4', '--json']), dfc: cli(['compare', 'fig4', '--json']).dfc };
  assert.equal(expected.prc.controller, 'prc');
  checkAgainstCli(shown, expected);
  console.log(`# ${shown.length} metric cells equal the CLI's (sea run/compare fig4 --json)`);
  // step-response figures of the 0.32 rad step at 5 s (PRC reaches it; DFC is held off by friction)
  const fig = await page.$$eval('#metrics-table tr', (rs) =>
    rs
      .filter((r) => /rise time|overshoot|settling/.test(r.cells[0].textContent))
      .map((r) => [...r.cells].map((c) => c.textContent)),
  );
  assert.equal(fig.length, 3, JSON.stringify(fig));
  const rise = Number(fig[0][1]);
  assert.ok(rise > 0.05 && rise < 1, `PRC rise time ${rise} s`);
  console.log(`# step figures: ${fig.map((r) => r.join(' | ')).join('; ')}`);
  await page.close();
});

test('fig5 as a bandwidth sweep shows the metrics of `sea sweep fig5 --json`', async () => {
  const page = await open('#s=fig5&law=sweep&speed=max');
  await waitDone(page);
  await page.screenshot({ path: `${ART}fig5-sweep.png`, fullPage: true });
  const shown = await shownMetrics(page);
  const expected = Object.fromEntries(cli(['sweep', 'fig5', '--json']).map((m) => [`g${m.dob_bandwidth_rad_s}`, m]));
  assert.deepEqual([...new Set(shown.map((m) => m.twin))], Object.keys(expected));
  checkAgainstCli(shown, expected);
  console.log(`# ${shown.length} metric cells equal the CLI's (sea sweep fig5 --json)`);
  // the point of fig5: error and noise against g; the g field does not pretend to be one value
  assert.ok(await page.isVisible('#plot-sweep'), 'error/noise-vs-g chart');
  assert.ok(await page.isDisabled('#c-g'));
  assert.match(await page.inputValue('#c-g'), /per twin: 50, 100, 200, 400, 700/);
  await page.close();
});

test('dragging the link pushes it and q2 moves', async () => {
  const page = await open('#s=fig4&law=dfc&dur=3600&win=5');
  await page.waitForFunction(() => parseFloat(document.getElementById('clock').textContent.slice(4)) > 0.5);
  const before = await q2(page);
  const box = await page.locator('#sea').boundingBox();
  const tip = await page.$eval('#sea', (c) => ({ x: Number(c.dataset.tipX), y: Number(c.dataset.tipY) }));
  await page.mouse.move(box.x + tip.x, box.y + tip.y);
  await page.mouse.down();
  for (let i = 1; i <= 10; i++) await page.mouse.move(box.x + tip.x + 12 * i, box.y + tip.y + 2 * i);
  // the held pointer keeps pushing: wait until the link has moved (bounded), then look
  await page
    .waitForFunction((b) => Number(document.getElementById('q2-readout').dataset.value) - b > 0.02, before, {
      timeout: 30000,
    })
    .catch(() => {});
  const during = await q2(page);
  await page.screenshot({ path: `${ART}drag.png` });
  await page.mouse.up();
  console.log(`# q2 before drag ${before.toFixed(4)} rad, while dragging ${during.toFixed(4)} rad`);
  assert.ok(during - before > 0.02, `q2 moved by ${during - before} rad`);
  // the keyboard pushes too
  await page.focus('#sea');
  const k0 = await q2(page);
  for (let i = 0; i < 4; i++) await page.keyboard.press('ArrowLeft');
  await page
    .waitForFunction((k0) => Math.abs(Number(document.getElementById('q2-readout').dataset.value) - k0) > 0.005, k0, {
      timeout: 30000,
    })
    .catch(() => {});
  assert.ok(Math.abs((await q2(page)) - k0) > 0.005, `arrow keys push the link (${(await q2(page)) - k0} rad)`);
  await page.close();
});

test('a shared URL brings the same settings and the same run back', async () => {
  const page = await open('#s=fig6-1hz&speed=max');
  await page.fill('#c-g', '500');
  await page.press('#c-g', 'Enter');
  await page.fill('#c-poles', '-80, -80, -90, -90');
  await page.press('#c-poles', 'Enter');
  await page.fill('#c-amp', '0.1');
  await page.press('#c-amp', 'Enter');
  await page.fill('#c-freq', '2');
  await page.press('#c-freq', 'Enter');
  await page.selectOption('#c-law', 'prc');
  await page.fill('#c-dur', '10');
  await page.press('#c-dur', 'Enter');
  await page.fill('#c-m2x', '1.3');
  await page.press('#c-m2x', 'Enter');
  await page.click('#restart');
  await waitDone(page);
  const shared = page.url();
  for (const s of ['g=500', 'poles=', 'amp=0.1', 'freq=2', 'law=prc', 'dur=10', 'm2x=1.3', 'speed=max'])
    assert.ok(shared.includes(s), `${s} in ${shared}`);
  const metricsA = await page.textContent('#metrics-json');
  await page.close();

  const b = await open(shared.slice(url.length));
  const val = (id) => b.inputValue(id);
  assert.equal(await val('#c-g'), '500');
  assert.equal(await val('#c-poles'), '-80, -80, -90, -90');
  assert.equal(await val('#c-amp'), '0.1');
  assert.equal(await val('#c-freq'), '2');
  assert.equal(await val('#c-law'), 'prc');
  assert.equal(await val('#c-dur'), '10');
  assert.equal(await val('#c-m2x'), '1.3');
  assert.equal(await val('#speed'), 'max');
  assert.equal(await val('#c-obs'), 'digital');
  await waitDone(b);
  assert.equal(await b.textContent('#metrics-json'), metricsA, 'the shared link reproduces the run exactly');
  await b.screenshot({ path: `${ART}shared-url.png`, fullPage: true });
  await b.close();
});

test('CSV download has the telemetry header and one row per sample', async () => {
  const page = await open('#s=fig4&dur=2&speed=max');
  await waitDone(page);
  // sea_core::telemetry::COLUMNS, as the wasm module exports it
  const FIELDS = await page.evaluate(async () => (await import('./pkg/sea_wasm.js')).fields());
  assert.equal(FIELDS.length, 29);
  assert.deepEqual(FIELDS.slice(0, 5), ['t', 'r', 'q1_meas', 'q2_meas', 'dq1_est']);
  for (const f of ['q2_true', 'error', 'error_true', 'seq', 'q2_counts']) assert.ok(FIELDS.includes(f), f);
  for (const twin of ['prc', 'dfc']) {
    const [dl] = await Promise.all([page.waitForEvent('download'), page.click(`#csv-${twin}`)]);
    assert.equal(dl.suggestedFilename(), `fig4-${twin}.csv`);
    const text = readFileSync(await dl.path(), 'utf8');
    const lines = text.trimEnd().split('\n');
    assert.equal(lines[0], FIELDS.join(','));
    assert.equal(lines.length - 1, 4000, 'rows = 2 s / 0.5 ms');
    assert.equal(lines[4000].split(',').length, FIELDS.length);
    // the rig's raw columns are empty cells in a simulation; the true ones are filled
    const last = lines[4000].split(',');
    assert.equal(last[FIELDS.indexOf('q2_counts')], '');
    assert.ok(Number.isFinite(Number(last[FIELDS.indexOf('q2_true')])) && last[FIELDS.indexOf('q2_true')] !== '');
    assert.equal(Number(lines[4000].split(',')[0]), 3999 * 0.0005);
  }
  // saving the experiment gives a file the loader reads back
  const [dl] = await Promise.all([page.waitForEvent('download'), page.click('#save-json')]);
  const saved = JSON.parse(readFileSync(await dl.path(), 'utf8'));
  assert.equal(saved.name, 'fig4');
  assert.equal(saved.duration_s, 2);
  saved.name = 'mine';
  saved.controller.dob_bandwidth_rad_s = 321;
  await page.setInputFiles('#load-json', {
    name: 'mine.json',
    mimeType: 'application/json',
    buffer: Buffer.from(JSON.stringify(saved)),
  });
  await page.waitForFunction(() => document.getElementById('c-g').value === '321');
  assert.match(await page.textContent('#file-msg'), /loaded mine\.json/);
  // a loaded file travels inline in the link
  const link = page.url();
  assert.ok(link.includes('#x='), link);
  const p2 = await open(link.slice(url.length));
  assert.equal(await p2.inputValue('#c-g'), '321');
  assert.match(await p2.textContent('#caption'), /mine/);
  await p2.close();
  const bad = { ...saved, controller: { ...saved.controller, poles: [-1, -2, 50, -3] } };
  await page.setInputFiles('#load-json', {
    name: 'bad.json',
    mimeType: 'application/json',
    buffer: Buffer.from(JSON.stringify(bad)),
  });
  await page.waitForFunction(() => document.getElementById('file-msg').classList.contains('error'));
  assert.match(await page.textContent('#file-msg'), /controller\.poles\[2\]/);
  await page.close();
});

test('invalid input is refused next to the field; an unstable bandwidth needs "run anyway"', async () => {
  const page = await open('#s=fig4');
  await page.fill('#c-poles', '-100, -100, 50, -100');
  await page.press('#c-poles', 'Enter');
  assert.match(await page.textContent('#e-poles'), /negative/);
  assert.equal(await page.getAttribute('#c-poles', 'aria-invalid'), 'true');
  await page.fill('#c-g', 'abc');
  await page.press('#c-g', 'Enter');
  assert.match(await page.textContent('#e-g'), /number/);
  await page.fill('#c-g', 'NaN');
  await page.press('#c-g', 'Enter');
  assert.match(await page.textContent('#e-g'), /finite|number/);
  await page.fill('#c-dur', '-3');
  await page.press('#c-dur', 'Enter');
  assert.match(await page.textContent('#e-dur'), /positive/);
  assert.ok(!page.url().includes('dur=-3'), 'refused values do not reach the URL');
  // Mid-run (issue 24): an unstable value is refused, the run goes on; "run anyway" applies it live.
  await page.waitForFunction(() => Number(document.querySelector('#clock').dataset.t) > 0.05, null, { timeout: 60000 });
  const runs = await page.getAttribute('body', 'data-runs');
  await page.selectOption('#c-obs', 'paper');
  await page.fill('#c-g', '1500');
  await page.press('#c-g', 'Enter');
  assert.match(await page.textContent('#e-g'), /refused 1500: the sampled loop would be unstable/);
  assert.ok(await page.isVisible('#anyway-box'));
  assert.doesNotMatch(await page.textContent('#runstate'), /blocked/);
  assert.equal(await page.getAttribute('body', 'data-runs'), runs, 'the run goes on');
  await page.screenshot({ path: `${ART}unstable-warning.png`, fullPage: true });
  await page.check('#c-anyway');
  await page.waitForSelector('#live-log li[data-key="g"]', { timeout: 60000 });
  await page.selectOption('#speed', 'max');
  await page.waitForFunction(() => /diverged|done/.test(document.getElementById('runstate').textContent), null, {
    timeout: 60000,
  });
  await page.screenshot({ path: `${ART}unstable-run.png`, fullPage: true });
  await page.close();
});

test('changing the bandwidth mid-run applies live: the run goes on, no restart', async () => {
  const page = await open('#s=fig4&speed=5');
  const t = async () => Number(await page.locator('#clock').getAttribute('data-t'));
  await page.waitForFunction(() => Number(document.querySelector('#clock').dataset.t) > 5.5, null, { timeout: 60000 });
  const runs = await page.evaluate(() => document.body.dataset.runs);
  const t1 = await t();
  await page.fill('#c-g', '300');
  await page.press('#c-g', 'Enter');
  await page.waitForSelector('#live-log li[data-key="g"]', { timeout: 30000 });
  const at = Number(await page.locator('#live-log li').first().getAttribute('data-t'));
  assert.ok(at >= t1, `change applied at ${at} s, after ${t1} s (not at a restart)`);
  await page
    .waitForFunction((at) => Number(document.querySelector('#clock').dataset.t) > at + 0.5, at, { timeout: 60000 })
    .catch(() => {});
  const t2 = await t();
  assert.ok(t2 > at + 0.5, `t keeps increasing after the change: ${at} -> ${t2}`);
  assert.equal(await page.evaluate(() => document.body.dataset.runs), runs, 'the run was not restarted');
  assert.match(page.url(), /g=300/, 'the new setting is in the URL');
  assert.match(await page.textContent('#analysis'), /g for these poles/);
  // a structural change still restarts
  await page.fill('#c-m2x', '1.2');
  await page.press('#c-m2x', 'Enter');
  await page.waitForFunction((r) => document.body.dataset.runs !== r, runs, { timeout: 30000 });
  assert.equal(await page.locator('#live-log li').count(), 0);
  // live again after the restart, then look at the marks on the plots
  await page.waitForFunction(() => Number(document.querySelector('#clock').dataset.t) > 6, null, { timeout: 60000 });
  await page.fill('#c-poles', '-60, -60, -70, -70');
  await page.press('#c-poles', 'Enter');
  await page.waitForSelector('#live-log li[data-key="poles"]', { timeout: 30000 });
  await page.waitForFunction(() => Number(document.querySelector('#clock').dataset.t) > 8, null, { timeout: 60000 });
  await page.fill('#c-amp', '0.5');
  await page.press('#c-amp', 'Enter');
  await page.waitForSelector('#live-log li[data-key="amp"]', { timeout: 30000 });
  await page.waitForFunction(() => Number(document.querySelector('#clock').dataset.t) > 11, null, { timeout: 60000 });
  assert.equal(await page.locator('#live-log li').count(), 2);
  await page.screenshot({ path: `${ART}live-settings.png`, fullPage: true });
  await page.close();
});

test('works offline once loaded (service worker)', async () => {
  const ctx = await browser.newContext({ viewport: { width: 1200, height: 900 } });
  const page = await ctx.newPage();
  page.on('pageerror', (e) => problems.push(`pageerror: ${e.message}`));
  await page.goto(url + '#s=fig5');
  await page.waitForSelector('body[data-ready="1"]');
  await page.evaluate(() => navigator.serviceWorker.ready);
  // wait until the worker has cached every core file (its install step), not for a fixed time
  await page.waitForFunction(
    async () => {
      const keys = await caches.keys();
      if (!keys.length) return false;
      const c = await caches.open(keys[0]);
      return (
        await Promise.all(
          ['index.html', 'app.js', 'pkg/sea_wasm_bg.wasm', 'pkg-tools/sea_wasm_bg.wasm'].map((f) => c.match(f)),
        )
      ).every(Boolean);
    },
    null,
    { timeout: 30000, polling: 100 },
  );
  await ctx.setOffline(true);
  await page.reload();
  await page.waitForSelector('body[data-ready="1"]', { timeout: 60000 });
  await page.waitForSelector('body[data-tools="1"]', { timeout: 60000 }); // the tools module, offline too
  assert.equal(await page.inputValue('#c-poles'), '-50, -50, -50, -50');
  await ctx.close();
});

test('bad values in a shared link are named on the page and beside their fields, and stay shown', async () => {
  const page = await open('#s=fig4&poles=50,1,x&g=abc');
  // wait until the run has gone on (frames, restarts): the message must still be there
  await page.waitForFunction(() => Number(document.querySelector('#clock').dataset.t) > 0.3, null, { timeout: 60000 });
  assert.ok(await page.isVisible('#link-msg'), 'a message about the link is shown');
  const msg = await page.textContent('#link-msg');
  assert.match(msg, /poles=50,1,x/);
  assert.match(msg, /g=abc/);
  assert.match(await page.textContent('#e-poles'), /link.*refused/);
  assert.match(await page.textContent('#e-g'), /link.*refused/);
  await page.screenshot({ path: `${ART}bad-link.png` });
  // the user sets g: its note goes, the other stays; dismissing removes the message
  await page.fill('#c-g', '200');
  await page.press('#c-g', 'Enter');
  await page.waitForFunction(() => !/refused/.test(document.getElementById('e-g').textContent), null, {
    timeout: 30000,
  });
  assert.match(await page.textContent('#e-poles'), /refused/);
  await page.click('#link-msg-close');
  assert.ok(!(await page.isVisible('#link-msg')));
  await page.close();
});

test('free play has no end: it runs past the experiment duration', async () => {
  const page = await open('#s=fig4&dur=2&free=1&speed=max&win=2');
  await page.waitForFunction(() => Number(document.querySelector('#clock').dataset.t) > 5, null, { timeout: 120000 });
  assert.match(await page.textContent('#runstate'), /free play/);
  assert.equal(await page.locator('#runstate.done').count(), 0, 'not done');
  // the Play button starts free play from the current settings
  await page.click('#exp-fig4');
  await page.click('#free-play');
  await page.waitForFunction(() => /free=1/.test(location.hash), null, { timeout: 30000 });
  assert.match(await page.textContent('#caption h2'), /Free play/);
  await page.close();
});

test('overlay: the previous run stays on the track plot, grey, under the next one', async () => {
  const page = await open('#s=fig4&dur=6&speed=max');
  await waitDone(page);
  await page.check('#overlay');
  await page.fill('#c-g', '100');
  await page.press('#c-g', 'Enter'); // a finished run: restarts
  await waitDone(page);
  assert.match(await page.textContent('#plot-track .u-legend'), /previous run \(q2 PRC\)/);
  await page.screenshot({ path: `${ART}overlay.png` });
  // a plot saved as PNG
  const [dl] = await Promise.all([
    page.waitForEvent('download', { timeout: 30000 }),
    page.click('#plot-track .plot-png'),
  ]);
  assert.equal(dl.suggestedFilename(), 'sea-lab-track.png');
  const png = readFileSync(await dl.path());
  assert.deepEqual([...png.subarray(1, 4)].map((c) => String.fromCharCode(c)).join(''), 'PNG');
  assert.ok(png.length > 2000, `${png.length} bytes`);
  await page.close();
});

// docs/browser.md states this bound: the page's wasm memory stays under it whatever the use.
const WASM_BOUND = 64 * 2 ** 20;
test('wasm memory stays under the stated bound: fig4 then free play at max speed, a CSV export, switching experiments', async () => {
  // fig4 first (its 25 s history), then free play at max speed (issue 24: the free-play history
  // did not fit in the hole fig4's left, and the memory grew to 68.9 MiB)
  const page = await open('#s=fig4&speed=max');
  const bytes = () => page.evaluate(() => window.seaLab.wasmBytes());
  await page.waitForFunction(() => Number(document.querySelector('#clock').dataset.t) > 1, null, {
    timeout: 60000,
    polling: 100,
  });
  const at = [['fig4', await bytes()]];
  await page.click('#free-play');
  await page.waitForFunction(
    () => /free=1/.test(location.hash) && document.getElementById('runstate').textContent === 'free play',
    null,
    { timeout: 60000 },
  );
  assert.equal(await page.inputValue('#speed'), 'max');
  // 150 s of free play of two twins: far more than the history holds (it is a bounded ring)
  await page.waitForFunction(() => Number(document.querySelector('#clock').dataset.t) > 150, null, {
    timeout: 300000,
    polling: 500,
  });
  at.push(['150 s free play', await bytes()]);
  const [dl] = await Promise.all([page.waitForEvent('download', { timeout: 120000 }), page.click('#csv-prc')]);
  const text = readFileSync(await dl.path(), 'utf8');
  const rows = text.trimEnd().split('\n').length - 1;
  at.push([`CSV (${(text.length / 2 ** 20).toFixed(1)} MiB, ${rows} rows)`, await bytes()]);
  assert.ok(rows > 100000, `the CSV has the history (${rows} rows)`);
  for (const name of ['fig5', 'fig7', 'fig4']) {
    await page.click(`#exp-${name}`);
    await page.waitForFunction(() => Number(document.querySelector('#clock').dataset.t) > 0.5, null, {
      timeout: 60000,
    });
    at.push([name, await bytes()]);
  }
  await page.goto(url + '#s=fig5&law=sweep&speed=max');
  await page.waitForSelector('body[data-ready="1"]', { timeout: 60000 });
  await waitDone(page);
  const [dl2] = await Promise.all([page.waitForEvent('download', { timeout: 120000 }), page.click('#csv-g700')]);
  assert.equal(
    readFileSync(await dl2.path(), 'utf8')
      .trimEnd()
      .split('\n').length - 1,
    50000,
    'a sweep twin keeps its whole 25 s run',
  );
  at.push(['fig5 sweep + CSV', await bytes()]);
  console.log(
    `# wasm memory: ${at.map(([k, v]) => `${k} ${(v / 2 ** 20).toFixed(1)} MiB`).join(', ')} (bound ${WASM_BOUND / 2 ** 20} MiB)`,
  );
  for (const [k, v] of at) assert.ok(v <= WASM_BOUND, `${k}: ${v} bytes > ${WASM_BOUND}`);
  await page.close();
});

test('every view fits a phone: simulation (fig4), sweep (fig5) with its table', async () => {
  const page = await open('#s=fig4&speed=max', { width: 390, height: 844 });
  await waitNoHorizontalScroll(page, 'fig4 on a phone');
  await page.goto(url + '#s=fig5&law=sweep&speed=max');
  await page.waitForSelector('body[data-ready="1"]', { timeout: 60000 });
  await waitDone(page);
  await waitNoHorizontalScroll(page, 'fig5 sweep with its metrics table on a phone');
  // the whole table can be reached: its box scrolls (or it fits)
  const t = await page.evaluate(() => {
    const w = document.querySelector('#metrics .table-wrap');
    const last = [...document.querySelectorAll('#metrics-table th')].pop();
    return {
      wrap: w.clientWidth,
      scroll: w.scrollWidth,
      overflowX: getComputedStyle(w).overflowX,
      last: last.textContent,
    };
  });
  assert.equal(t.last, 'G700');
  assert.ok(t.scroll <= t.wrap + 1 || t.overflowX === 'auto', `table reachable: ${JSON.stringify(t)}`);
  await page.screenshot({ path: `${ART}phone-fig5-sweep.png`, fullPage: true });
  await page.close();
});

test('accessibility (axe-core): no critical or serious violations, desktop and phone, sweep, help', async () => {
  for (const [hash, vp] of [
    ['#s=fig4&speed=max', undefined],
    ['#s=fig5&law=sweep&speed=max', { width: 390, height: 844 }],
  ]) {
    const page = await open(hash, vp);
    await waitDone(page);
    const v = await axeSerious(page);
    assert.deepEqual(v, [], `${hash} ${vp ? 'phone' : 'desktop'}`);
    await page.click('#help-open');
    assert.deepEqual(await axeSerious(page), [], `${hash} with the help dialog open`);
    await page.close();
  }
});

test('phone-sized layout, help panel, force mode, no console errors', async () => {
  const page = await open('#s=fig7', { width: 390, height: 844 });
  await waitNoHorizontalScroll(page, 'fig7 on a phone');
  await page.screenshot({ path: `${ART}phone-fig7.png`, fullPage: true });
  await page.click('#help-open');
  assert.ok(await page.isVisible('#help'));
  await page.click('#help-next');
  await page.screenshot({ path: `${ART}help.png` });
  await page.keyboard.press('Escape');
  assert.ok(!(await page.isVisible('#help')));
  await page.close();
  assert.deepEqual(problems, [], 'no console errors or warnings, no failed requests');
});
