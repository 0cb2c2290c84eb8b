// End-to-end tests of the design view (web/src/design.js) in the system Chromium: drag a design
// pole -> K equals `sea gains` for the new poles, the running simulation takes it live and the
// URL carries it; the Bode curve equals `sea bode --json` at sampled frequencies (numbers and the
// drawn path); g dragged along the root locus; the exported python-control script run with
// python3 reproduces `sea gains` and `sea bode`. Every wait is for a condition.
import { test, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { readFileSync, writeFileSync } from 'node:fs';
import { ART, sea } from './server.js';
import { staticLab, watchProblems } from './browser.js';

const T = 60000; // generous bound for every wait (a busy 2-core machine)

const { url, browser } = await staticLab();
const problems = [];
after(() => assert.deepEqual(problems, [], 'console errors or failed requests'));

async function open(hash = '', viewport = { width: 1400, height: 1000 }) {
  const page = await browser.newPage({ viewport, acceptDownloads: true });
  watchProblems(page, problems, { requests: true });
  await page.goto(url + hash);
  await page.waitForSelector('body[data-ready="1"]', { timeout: T });
  await page.waitForSelector('body[data-tools="1"]', { timeout: T }); // the tools module (lazy)
  await page.waitForFunction(() => window.seaDesign?.data && document.querySelector('#design [data-pole]'), null, {
    timeout: T,
  });
  return page;
}

function cli(args) {
  return JSON.parse(sea(args));
}
const urlParam = (page, key) => page.evaluate((k) => new URLSearchParams(location.hash.slice(1)).get(k), key);
const rel = (a, b) => Math.abs(a - b) / Math.max(Math.abs(b), 1e-300);

/** Client coordinates of the s-plane point (re, im). */
function sPoint(page, re, im) {
  return page.evaluate(
    ([x, y]) => {
      const A = window.seaDesign.s;
      const r = A.svg.getBoundingClientRect();
      return { x: r.left + (A.X(x) / A.w) * r.width, y: r.top + (A.Y(y) / A.h) * r.height };
    },
    [re, im],
  );
}

test('dragging a design pole: K equals `sea gains`, the run takes it live, the URL carries it', async () => {
  const page = await open('#s=fig4');
  // fig4's poles are -100 x4 (all real, on top of each other): drag the top one left.
  const dot = page.locator('#design [data-pole="3"]');
  await page.locator('#d-splane').scrollIntoViewIfNeeded();
  const box = await dot.boundingBox();
  const from = { x: box.x + box.width / 2, y: box.y + box.height / 2 };
  const to = await sPoint(page, -160, 0);
  await page.mouse.move(from.x, from.y);
  await page.mouse.down();
  for (let k = 1; k <= 12; k++)
    await page.mouse.move(from.x + ((to.x - from.x) * k) / 12, from.y + ((to.y - from.y) * k) / 12 - 20 * k);
  await page.mouse.up();
  // A real pole stays real however the pointer moved; the pair below it did not move.
  const poles = await page.evaluate(() => window.seaDesign.poles);
  assert.equal(poles.filter((p) => p.re === -100 && p.im === 0).length, 3, JSON.stringify(poles));
  const moved = poles[3];
  assert.equal(moved.im, 0);
  assert.ok(moved.re < -140 && moved.re > -180, `pole moved to ${moved.re}`);
  // The URL carries the new poles (condition, not a sleep).
  await page.waitForFunction(
    (re) => (new URLSearchParams(location.hash.slice(1)).get('poles') || '').includes(String(re)),
    moved.re,
    { timeout: T },
  );
  const inUrl = await urlParam(page, 'poles');
  // K shown equals `sea gains` for exactly these poles (both are sea-core: bit for bit).
  const want = cli(['gains', `--poles=${inUrl.replace(/\s+/g, '')}`, '--json']);
  const shown = JSON.parse(await page.locator('#d-K').getAttribute('data-k'));
  assert.deepEqual(shown, want.K, `page K ${shown} vs sea gains ${want.K}`);
  // The running simulation took the new gains live (the live-settings log), and the form shows them.
  await page.waitForSelector('#live-log li[data-key="poles"]', { timeout: T });
  const formPoles = await page.locator('#c-poles').inputValue();
  assert.equal(formPoles, inUrl);
  const analysisK = await page.evaluate(() => JSON.parse(window.seaDesign.api.getConfig()).controller.poles);
  assert.equal(analysisK.length, 4);
  const ms = await page.evaluate(() => document.querySelector('#design').dataset.medianMs);
  console.log(`# design view update during the drag: median ${ms} ms per pointer move (this machine, this load)`);
  // A reload of the URL gives the same poles and K.
  const again = await open(new URL(page.url()).hash);
  const k2 = JSON.parse(await again.locator('#d-K').getAttribute('data-k'));
  assert.deepEqual(k2, want.K);
  await page.screenshot({ path: `${ART}design-drag.png`, fullPage: true });
  await again.close();
  await page.close();
});

test('keyboard: a real pole becomes a conjugate pair and moves as a pair; K still equals `sea gains`', async () => {
  const page = await open('#s=fig4');
  const dot = page.locator('#design [data-pole="0"]');
  await dot.focus();
  await page.keyboard.press('c'); // join with the nearest real pole into a complex pair
  await page.waitForFunction(() => window.seaDesign.poles.filter((p) => p.im !== 0).length === 2, null, { timeout: T });
  await page.locator('#design [data-pole="0"]').focus();
  await page.keyboard.press('ArrowUp');
  await page.keyboard.press('ArrowLeft');
  const poles = await page.evaluate(() => window.seaDesign.poles);
  const cx = poles.filter((p) => p.im !== 0);
  assert.equal(cx.length, 2);
  assert.equal(cx[0].re, cx[1].re);
  assert.equal(cx[0].im, -cx[1].im);
  await page.waitForFunction(
    (im) => (new URLSearchParams(location.hash.slice(1)).get('poles') || '').includes(`${Math.abs(im)}j`),
    cx[0].im,
    { timeout: T },
  );
  const inUrl = await urlParam(page, 'poles');
  const want = cli(['gains', `--poles=${inUrl.replace(/\s+/g, '')}`, '--json']);
  assert.deepEqual(JSON.parse(await page.locator('#d-K').getAttribute('data-k')), want.K);
  await page.keyboard.press('r'); // and back to two real poles
  await page.waitForFunction(() => window.seaDesign.poles.every((p) => p.im === 0), null, { timeout: T });
  // The same with the mouse: the buttons act on the selected pole.
  await page.click('#d-pair');
  await page.waitForFunction(() => window.seaDesign.poles.filter((p) => p.im !== 0).length === 2, null, { timeout: T });
  await page.click('#d-real');
  await page.waitForFunction(() => window.seaDesign.poles.every((p) => p.im === 0), null, { timeout: T });
  await page.close();
});

test('Bode curves equal `sea bode --json` bit for bit at every frequency, and the drawn path; g dragged along the locus', async () => {
  const page = await open('#s=fig6-1hz&g=500');
  const data = await page.evaluate(() => window.seaDesign.data);
  const poles = await page.locator('#c-poles').inputValue();
  const cliJ = cli([
    'bode',
    'fig6-1hz',
    '--dob-bandwidth',
    '500',
    `--poles=${poles.replace(/\s+/g, '')}`,
    '--points',
    '200',
    '--json',
  ]);
  assert.deepEqual(data.frequencies_rad_s, cliJ.frequencies_rad_s, 'the same frequency grid');
  for (const name of Object.keys(cliJ.responses)) {
    for (const law of ['prc', 'dfc']) {
      for (let i = 0; i < 200; i++) {
        for (const q of ['magnitude', 'phase_deg']) {
          // sea-core's fixed-order solve and libm: the wasm page and the native CLI agree bit for bit.
          const a = data.responses[name][law][q][i];
          const b = cliJ.responses[name][law][q][i];
          assert.equal(a, b, `${name} ${law} ${q}[${i}]: page ${a}, CLI ${b}`);
        }
      }
    }
  }
  // The drawn PRC curve goes through the CLI's magnitudes (20 log10 |H|) at those frequencies.
  const ys = await page.evaluate(() => {
    const p = document.querySelector('#d-bode path[data-law="prc"]').getAttribute('d');
    return p
      .slice(1)
      .split('L')
      .map((s) => Number(s.split(',')[1]));
  });
  const A = await page.evaluate(() => {
    const b = window.seaDesign.b;
    return { y0: b.y0, y1: b.y1, t: b.pad.t, bt: b.pad.b, h: b.h };
  });
  const Y = (v) => A.t + (1 - (v - A.y0) / (A.y1 - A.y0)) * (A.h - A.t - A.bt);
  assert.equal(ys.length, 200);
  for (const i of [0, 99, 199]) {
    const want = Y(20 * Math.log10(cliJ.responses.link_disturbance_to_error.prc.magnitude[i]));
    assert.ok(Math.abs(ys[i] - want) < 0.01, `path y[${i}] ${ys[i]} vs ${want}`);
  }
  // Drag on the z-plane along the locus: g follows and reaches the URL; the Bode data is recomputed.
  await page.locator('#d-zplane').scrollIntoViewIfNeeded();
  const z = await page.locator('#d-zplane').boundingBox();
  await page.mouse.move(z.x + z.width * 0.8, z.y + z.height * 0.5);
  await page.mouse.down();
  await page.mouse.move(z.x + z.width * 0.7, z.y + z.height * 0.4, { steps: 5 });
  await page.mouse.up();
  const g = await page.evaluate(() => window.seaDesign.g);
  assert.notEqual(g, 500);
  await page.waitForFunction((gg) => new URLSearchParams(location.hash.slice(1)).get('g') === String(gg), g, {
    timeout: T,
  });
  const locusG = await page.evaluate(() => window.seaDesign.locus.points.map((p) => Math.round(p.g_rad_s)));
  assert.ok(locusG.includes(g), `g = ${g} is a point of the locus`);
  const d2 = await page.evaluate(() => window.seaDesign.data.dob_bandwidth_rad_s);
  assert.equal(d2, g);
  // The locus crossing shown equals `sea locus` on the same grid.
  const loc = cli([
    'locus',
    'fig6-1hz',
    `--poles=${poles.replace(/\s+/g, '')}`,
    '--law',
    'prc',
    '--from',
    '1',
    '--to',
    '5000',
    '--points',
    '60',
    '--json',
  ]);
  const shownCross = await page.evaluate(() => window.seaDesign.locus.crossings);
  assert.deepEqual(shownCross, loc.prc.crossings);
  await page.close();
});

test('the exported python-control script reproduces `sea gains` and `sea bode`', async () => {
  const page = await open('#s=fig4&poles=-90%2C+-90%2C+-120%2B30j%2C+-120-30j&g=600');
  const [dl] = await Promise.all([page.waitForEvent('download', { timeout: T }), page.click('#d-export')]);
  const path = `${ART}sea_design.py`;
  await dl.saveAs(path);
  const out = JSON.parse(execFileSync('python3', [path], { encoding: 'utf8', maxBuffer: 1 << 26 }));
  const gains = cli(['gains', '--poles=-90,-90,-120+30j,-120-30j', '--json']);
  const kmax = Math.max(...gains.K.map(Math.abs));
  for (let i = 0; i < 4; i++)
    assert.ok(Math.abs(out.K[i] - gains.K[i]) <= 1e-6 * kmax, `K[${i}] python ${out.K[i]} vs sea ${gains.K[i]}`);
  const bode = cli([
    'bode',
    'fig4',
    '--poles=-90,-90,-120+30j,-120-30j',
    '--dob-bandwidth',
    '600',
    '--points',
    '200',
    '--json',
    '--responses',
    'link_disturbance_to_error',
  ]);
  assert.deepEqual(out.frequencies_rad_s, bode.frequencies_rad_s);
  for (const law of ['prc', 'dfc']) {
    const py = out.link_disturbance_to_error[law];
    const rs = bode.responses.link_disturbance_to_error[law];
    for (let i = 0; i < 200; i++) {
      assert.ok(
        rel(py.magnitude[i], rs.magnitude[i]) < 1e-9,
        `${law} |H|[${i}] python ${py.magnitude[i]} vs sea ${rs.magnitude[i]}`,
      );
      assert.ok(
        Math.abs(py.phase_deg[i] - rs.phase_deg[i]) < 1e-9 * Math.max(1, Math.abs(rs.phase_deg[i])),
        `${law} phase[${i}]`,
      );
    }
  }
  writeFileSync(`${ART}sea_design.out.json`, JSON.stringify(out));
  // The script builds the loop from the design (issue 24: it carried one g's matrices) and checks
  // itself against the page at the page's g.
  assert.deepEqual(out.checked, ['K', 'spectral_radius.prc', 'spectral_radius.dfc']);
  const script1 = readFileSync(path, 'utf8');
  assert.match(script1, /^g = 600 /m);
  assert.doesNotMatch(script1, /np\.array\(\[\n\s+\[/, 'no loop matrices in the script');
  // Another g, set at the top of the script: the core's numbers for that g (`sea locus` at one g,
  // `sea bode --dob-bandwidth`), PRC and DFC.
  const path350 = `${ART}sea_design_g350.py`;
  writeFileSync(path350, script1.replace(/^g = 600 /m, 'g = 350.0 '));
  const out350 = JSON.parse(execFileSync('python3', [path350], { encoding: 'utf8', maxBuffer: 1 << 26 }));
  assert.equal(out350.dob_bandwidth_rad_s, 350);
  assert.deepEqual(out350.checked, ['K'], 'the page check is for the page g only');
  const bode350 = cli([
    'bode',
    'fig4',
    '--poles=-90,-90,-120+30j,-120-30j',
    '--dob-bandwidth',
    '350',
    '--points',
    '200',
    '--json',
    '--responses',
    'link_disturbance_to_error',
  ]);
  for (const law of ['prc', 'dfc']) {
    const at350 = ['--law', law, '--from', '350', '--to', '351', '--points', '2', '--json'];
    const loc = cli(['locus', 'fig4', '--poles=-90,-90,-120+30j,-120-30j', ...at350]);
    const core = loc[law].points[0];
    assert.equal(core.g_rad_s, 350);
    assert.ok(
      rel(out350.spectral_radius[law], core.spectral_radius) < 1e-9,
      `${law} g = 350: python spectral radius ${out350.spectral_radius[law]} vs sea ${core.spectral_radius}`,
    );
    const py = out350.link_disturbance_to_error[law];
    // PRC's is another loop than g = 600's (the spectral radius, set by the design poles, barely
    // moves; DFC leaves the estimates out, so its disturbance response does not depend on g).
    const moved = py.magnitude.map((m, i) => rel(m, out.link_disturbance_to_error[law].magnitude[i]));
    if (law === 'prc') assert.ok(Math.max(...moved) > 0.1, `|H| at g = 350 is not g = 600's (${Math.max(...moved)})`);
    const rs = bode350.responses.link_disturbance_to_error[law];
    for (let i = 0; i < 200; i++)
      assert.ok(
        rel(py.magnitude[i], rs.magnitude[i]) < 1e-8,
        `${law} g = 350 |H|[${i}] python ${py.magnitude[i]} vs sea ${rs.magnitude[i]}`,
      );
  }
  // The response selected in the page is the one exported (issue 24: it was always link
  // disturbance -> error); the design is data, not literals compared in Python.
  await page.selectOption('#d-resp', 'reference_to_output');
  const [dl2] = await Promise.all([page.waitForEvent('download', { timeout: T }), page.click('#d-export')]);
  const path2 = `${ART}sea_design_reference.py`;
  await dl2.saveAs(path2);
  const script = readFileSync(path2, 'utf8');
  assert.doesNotMatch(script, /if "(continuous|discrete)" ==/);
  assert.match(script, /"dob_bandwidth_rad_s": 600/);
  const out2 = JSON.parse(execFileSync('python3', [path2], { encoding: 'utf8', maxBuffer: 1 << 26 }));
  assert.equal(out2.response, 'reference_to_output');
  const bode2 = cli([
    'bode',
    'fig4',
    '--poles=-90,-90,-120+30j,-120-30j',
    '--dob-bandwidth',
    '600',
    '--points',
    '200',
    '--json',
    '--responses',
    'reference_to_output',
  ]);
  for (const law of ['prc', 'dfc']) {
    const py = out2.reference_to_output[law];
    const rs = bode2.responses.reference_to_output[law];
    for (let i = 0; i < 200; i++)
      assert.ok(
        rel(py.magnitude[i], rs.magnitude[i]) < 1e-7,
        `${law} reference |H|[${i}] python ${py.magnitude[i]} vs sea ${rs.magnitude[i]}`,
      );
  }
  await page.close();
});

test('the design view fits a phone (no horizontal scroll)', async () => {
  const page = await open('#s=fig4', { width: 390, height: 844 });
  // Only this view's own box is checked: the rest of the page has its own layout tests.
  await page.waitForFunction(
    () => {
      const d = document.querySelector('#design');
      return (
        d.scrollWidth <= d.clientWidth &&
        d.getBoundingClientRect().right <= window.innerWidth &&
        [...d.querySelectorAll('svg')].every((s) => s.getBoundingClientRect().right <= window.innerWidth)
      );
    },
    null,
    { timeout: T },
  );
  await page.screenshot({ path: `${ART}design-phone.png`, fullPage: true });
  await page.close();
});
