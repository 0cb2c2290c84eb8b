// End-to-end tests of the design view's responses and plots (issue 24) in the system Chromium:
// the disturbance response of the designed loop equals `sea run` of the same experiment and
// follows a drag; the root locus carries g labels and a readout (hover, drag, the g slider);
// Bode magnitude and phase are stacked on one frequency axis; the Nyquist plot of the loop broken
// at the plant input has the -1 point, the margins and Ms; the sampled state-feedback markers are
// explained. Every wait is for a condition.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { serve } from './server.js';
import { launch, axeSerious } from './browser.js';

const ROOT = fileURLToPath(new URL('../../', import.meta.url));
const ART = process.env.SEA_ARTIFACTS || `${ROOT}artifacts/`;
mkdirSync(ART, { recursive: true });
const T = 60000;

let server;
let url;
let browser;
const problems = [];
before(async () => {
  ({ server, url } = await serve());
  browser = await launch();
});
after(async () => {
  await browser?.close();
  server?.close();
  assert.deepEqual(problems, [], 'console errors or failed requests');
});

async function open(hash = '#s=fig4', viewport = { width: 1400, height: 1000 }) {
  const page = await browser.newPage({ viewport });
  const probe = (u) => /\/api\/health$/.test(u || '');
  page.on('console', (m) => {
    if ((m.type() === 'error' || m.type() === 'warning') && !probe(m.location()?.url))
      problems.push(`${m.type()}: ${m.text()}`);
  });
  page.on('pageerror', (e) => problems.push(`pageerror: ${e.message}`));
  await page.goto(url + hash);
  await page.waitForSelector('body[data-tools="1"]', { timeout: T });
  await page.waitForFunction(() => window.seaDesign?.data && window.seaDesign.disturbance && window.seaDesign.L, null, {
    timeout: T,
  });
  return page;
}
/** The vertices of an SVG path `M x,y L x,y ...` as [[x, y]]. */
const vertices = (d) =>
  d
    .slice(1)
    .split('L')
    .map((s) => s.split(',').map(Number));

test('disturbance response: the loop under a link torque step equals `sea run` of it, and follows a drag', async () => {
  const page = await open('#s=fig4');
  const { cfg, r } = await page.evaluate(() => ({
    cfg: JSON.parse(window.seaDesign.config()),
    r: window.seaDesign.disturbance,
  }));
  assert.equal(r.torque_nm, 0.004, "fig4's own link push size");
  // The same experiment as a file: the lab keys dropped, a constant zero reference, one link step.
  for (const k of ['compare', 'sweep_twins', 'history_s', 'endless', 'lab']) delete cfg[k];
  const e = {
    ...cfg,
    duration_s: 1.5,
    reference: { kind: 'constant', value: 0 },
    windows: [],
    disturbances: [
      { side: 'link', label: 'step', profile: { kind: 'constant', t0_s: 0.05, t1_s: 3, torque_nm: 0.004, ramp_s: 0 } },
    ],
  };
  delete e.sweep;
  const file = `${ART}design-disturbance.json`;
  writeFileSync(file, JSON.stringify(e));
  for (const law of ['prc', 'dfc']) {
    const csv = `${ART}design-disturbance-${law}.csv`;
    execFileSync(
      'cargo',
      [
        'run',
        '-q',
        '--release',
        '-p',
        'sea-cli',
        '--bin',
        'sea',
        '--',
        'run',
        '--file',
        file,
        '--controller',
        law,
        '--out',
        csv,
      ],
      { cwd: ROOT, stdio: ['ignore', 'ignore', 'inherit'] },
    );
    const lines = readFileSync(csv, 'utf8').trim().split('\n');
    const col = lines[0].split(',').indexOf('q2_true');
    const q2 = lines.slice(1).map((l) => Number(l.split(',')[col]));
    assert.equal(q2.length, r[law].length, `${law}: samples`);
    // The page's wasm Simulation and the native CLI: bit for bit.
    q2.forEach((v, k) => assert.equal(r[law][k], v, `${law} q2[${k}]: page ${r[law][k]}, sea run ${v}`));
  }
  // PRC's DOb rejects the link torque; DFC does not (the response is the comparison).
  assert.ok(Math.abs(r.figures.prc.final) < 0.2 * Math.abs(r.figures.dfc.final), JSON.stringify(r.figures));
  assert.equal(await page.locator('#d-dist path[data-law]').count(), 2);
  assert.match(await page.textContent('#d-dist-nm'), /^4 mN m$/);
  // Updated while dragging: before the pointer is released the response is recomputed for the new pole.
  await page.locator('#d-splane').scrollIntoViewIfNeeded();
  const box = await page.locator('#design [data-pole="3"]').boundingBox();
  const before = await page.evaluate(() => ({
    n: Number(document.querySelector('#d-dist').dataset.updates),
    last: window.seaDesign.disturbance.prc.at(-1),
  }));
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  await page.mouse.down();
  let moved = false;
  for (let k = 1; k <= 60 && !moved; k++) {
    await page.mouse.move(box.x + box.width / 2 - 4 * k, box.y + box.height / 2);
    moved = await page.evaluate(
      (b) =>
        window.seaDesign.dragging &&
        Number(document.querySelector('#d-dist').dataset.updates) > b.n &&
        window.seaDesign.disturbance.prc.at(-1) !== b.last &&
        window.seaDesign.poles[3].re < -100,
      before,
    );
  }
  await page.mouse.up();
  assert.ok(moved, 'the disturbance response was redrawn for the moved pole during the drag');
  await page.close();
});

test('root locus: g labels on the branches; pointer, drag and g slider read out g and the pole', async () => {
  const page = await open('#s=fig4');
  await page.locator('#d-zplane').scrollIntoViewIfNeeded();
  const labels = await page.$$eval('#d-zplane .d-glabel', (ts) =>
    ts.map((t) => ({ g: Number(t.dataset.g), text: t.textContent })),
  );
  assert.ok(new Set(labels.map((l) => l.g)).size >= 2, `at least two g values labelled: ${JSON.stringify(labels)}`);
  // Each mark sits on an eigenvalue of the locus at its g that moves with g (a branch).
  const marks = await page.evaluate(() => {
    const d = window.seaDesign;
    const A = d.z;
    return [...document.querySelectorAll('#d-zplane .d-gmark')].map((c) => {
      const g = Number(c.dataset.g);
      const p = d.locus.points.find((q) => q.g_rad_s === g);
      const near = Math.min(
        ...p.z.map(([re, im]) =>
          Math.hypot(A.X(re) - Number(c.getAttribute('cx')), A.Y(im) - Number(c.getAttribute('cy'))),
        ),
      );
      return { g, near, found: !!p };
    });
  });
  assert.ok(marks.length >= 2 && marks.every((m) => m.found && m.near < 1e-6), JSON.stringify(marks));
  // Hover: the pointer near a branch point shows its g and z; g itself does not change.
  const g0 = await page.evaluate(() => window.seaDesign.g);
  const target = await page.evaluate(() => {
    const d = window.seaDesign;
    const A = d.z;
    const r = A.svg.getBoundingClientRect();
    const c = document.querySelector('#d-zplane .d-gmark');
    const g = Number(c.dataset.g);
    const cx = Number(c.getAttribute('cx'));
    const cy = Number(c.getAttribute('cy'));
    const z = d.locus.points
      .find((q) => q.g_rad_s === g)
      .z.find(([re, im]) => Math.hypot(A.X(re) - cx, A.Y(im) - cy) < 1e-6);
    return { g, z, x: r.left + (cx / A.w) * r.width + 3, y: r.top + (cy / A.h) * r.height + 2 };
  });
  // The readout is the locus point nearest the pointer (in screen px), within the 14 px of a hover.
  const nearest = (x, y) =>
    page.evaluate(
      ([px, py]) => {
        const d = window.seaDesign;
        const A = d.z;
        const r = A.svg.getBoundingClientRect();
        let best = null;
        let dist = Infinity;
        for (const p of d.locus.points)
          for (const z of p.z) {
            const dd = Math.hypot(r.left + (A.X(z[0]) / A.w) * r.width - px, r.top + (A.Y(z[1]) / A.h) * r.height - py);
            if (dd < dist) {
              dist = dd;
              best = { g: p.g_rad_s, z };
            }
          }
        return { ...best, dist };
      },
      [x, y],
    );
  await page.mouse.move(target.x, target.y);
  await page.waitForFunction(() => document.querySelector('#d-zread').dataset.g, null, { timeout: T });
  const want = await nearest(target.x, target.y);
  assert.ok(want.dist < 14, `the pointer is ${want.dist} px from the locus`);
  const read = await page.evaluate(() => ({
    text: document.querySelector('#d-zread').textContent,
    g: Number(document.querySelector('#d-zread').dataset.g),
    z: JSON.parse(document.querySelector('#d-zread').dataset.z),
  }));
  assert.equal(read.g, want.g);
  assert.deepEqual(read.z, want.z);
  assert.match(read.text, /^g = \S+ rad\/s: z = .*s = ln z \/ Ts = .* rad\/s$/);
  assert.equal(await page.evaluate(() => window.seaDesign.g), g0, 'hover does not change g');
  assert.equal(await page.locator('#d-zplane .d-zring').count(), 1);
  // Keyboard: the g slider moves g along the locus; the readout shows that g and one of the loop's eigenvalues at it.
  await page.focus('#d-g');
  await page.keyboard.press('ArrowRight');
  await page.waitForFunction(
    (g) => window.seaDesign.g !== g && Number(document.querySelector('#d-zread').dataset.g) === window.seaDesign.g,
    g0,
    { timeout: T },
  );
  const k = await page.evaluate(() => ({
    z: JSON.parse(document.querySelector('#d-zread').dataset.z),
    eig: window.seaDesign.data.sampled.prc.z,
  }));
  assert.ok(
    k.eig.some(([re, im]) => re === k.z[0] && im === k.z[1]),
    'the readout is an eigenvalue of the loop at this g',
  );
  // Touch: a tap on the locus sets g to the point there and reads it out.
  await page.mouse.move(target.x, target.y);
  await page.mouse.down();
  await page.mouse.up();
  await page.waitForFunction(
    (g) => window.seaDesign.g === Math.round(g) && Number(document.querySelector('#d-zread').dataset.g) === g,
    want.g,
    { timeout: T },
  );
  assert.deepEqual(await axeSerious(page), []);
  await page.close();
});

test('Bode: magnitude above phase on one frequency axis, both laws, the selected response', async () => {
  const page = await open('#s=fig6-1hz&g=500');
  await page.selectOption('#d-resp', 'reference_to_output');
  await page.waitForFunction(() => document.querySelector('#d-bode path[data-phase-law="prc"]'), null, { timeout: T });
  const got = await page.evaluate(() => {
    const d = window.seaDesign;
    const M = d.b;
    const P = d.bp;
    const v = (sel) =>
      document
        .querySelector(sel)
        .getAttribute('d')
        .slice(1)
        .split('L')
        .map((s) => s.split(',').map(Number));
    return {
      mag: v('#d-bode path[data-law="prc"]'),
      ph: v('#d-bode path[data-phase-law="prc"]'),
      phd: v('#d-bode path[data-phase-law="dfc"]'),
      P: { y0: P.y0, y1: P.y1, t: P.pad.t, b: P.pad.b, h: P.h },
      magBottom: M.h - M.pad.b,
      phaseTop: P.pad.t,
      want: d.data.responses.reference_to_output.prc.phase_deg,
      checkbox: !!document.querySelector('#d-phase'),
    };
  });
  assert.equal(got.checkbox, false, 'no phase toggle: both are shown');
  assert.equal(got.mag.length, 200);
  assert.equal(got.ph.length, 200);
  assert.equal(got.phd.length, 200);
  assert.ok(got.phaseTop > got.magBottom, 'the phase axes are below the magnitude axes');
  got.mag.forEach(([x], i) => assert.equal(x, got.ph[i][0], `frequency ${i}: the same x in both panels`));
  // The drawn phase is the response's phase (unwrapped: equal modulo 360 degrees).
  const Y = (v) => got.P.t + (1 - (v - got.P.y0) / (got.P.y1 - got.P.y0)) * (got.P.h - got.P.t - got.P.b);
  const invY = (y) => got.P.y0 + (1 - (y - got.P.t) / (got.P.h - got.P.t - got.P.b)) * (got.P.y1 - got.P.y0);
  for (const i of [0, 50, 120, 199]) {
    const drawn = invY(got.ph[i][1]);
    const k = Math.round((drawn - got.want[i]) / 360);
    assert.ok(
      Math.abs(drawn - (got.want[i] + 360 * k)) < 0.05,
      `phase[${i}] drawn ${drawn} vs ${got.want[i]} (mod 360)`,
    );
    assert.ok(Math.abs(Y(drawn) - got.ph[i][1]) < 1e-9);
  }
  await page.close();
});

test('Nyquist of L (broken at the plant input): its closest approach to -1 is 1/Ms, margins marked', async () => {
  const page = await open('#s=fig4');
  await page.locator('#d-nyq').scrollIntoViewIfNeeded();
  const r = await page.evaluate(async () => {
    const m = await import('./design-margins.js');
    const d = window.seaDesign;
    const A = d.ny;
    const loop = JSON.parse(d.api.designLoop(d.config()));
    const out = {};
    for (const law of ['prc', 'dfc']) {
      const L = m.loopGain(loop[law], loop.ts_s, d.data.frequencies_rad_s);
      const v = document
        .querySelector(`#d-nyq path[data-law="${law}"]`)
        .getAttribute('d')
        .slice(1)
        .split('L')
        .map((s) => s.split(',').map(Number));
      const pts = v.map(([x, y]) => [A.invX(x), A.invY(y)]);
      const inView = pts
        .map((p, i) => [p, L[i]])
        .filter(([p]) => p[0] > A.x0 && p[0] < A.x1 && p[1] > A.y0 && p[1] < A.y1);
      const err = Math.max(...inView.map(([p, l]) => Math.hypot(p[0] - l.re, p[1] - l.im)));
      const closest = Math.min(...pts.map(([x, y]) => Math.hypot(x + 1, y)));
      const pm = document.querySelector(`#d-nyq [data-pm-law="${law}"]`);
      const pmAt = pm && [A.invX(Number(pm.getAttribute('cx'))), A.invY(Number(pm.getAttribute('cy')))];
      const ms = document.querySelector(`#d-nyq [data-ms-law="${law}"]`);
      out[law] = {
        n: v.length,
        inView: inView.length,
        err,
        closest,
        pmAt,
        f: d.figures[law],
        msRx: ms && Number(ms.getAttribute('rx')) / (A.X(1) - A.X(0)),
      };
    }
    const m1 = document.querySelector('#d-nyq [data-point="-1"] path').getAttribute('d');
    return { out, m1, X: A.X(-1), Y: A.Y(0), label: document.querySelector('#d-nyq').getAttribute('aria-label') };
  });
  assert.match(r.m1, new RegExp(`^M${r.X - 6},${r.Y}H${r.X + 6}`), 'the -1 point is marked at (-1, 0)');
  for (const law of ['prc', 'dfc']) {
    const o = r.out[law];
    assert.equal(o.n, 200);
    assert.ok(o.inView > 20 && o.err < 1e-3, `${law}: ${o.inView} points in view, drawn vs L ${o.err}`);
    assert.ok(
      Math.abs(o.closest - 1 / o.f.ms) < 1e-3 / o.f.ms,
      `${law}: closest approach ${o.closest} vs 1/Ms ${1 / o.f.ms}`,
    );
    assert.ok(Math.abs(o.msRx - 1 / o.f.ms) < 1e-9, `${law}: Ms circle radius`);
    // The phase margin point: on the unit circle at -180 + PM degrees.
    const a = ((-180 + o.f.phase_margin_deg) * Math.PI) / 180;
    assert.ok(
      Math.hypot(o.pmAt[0] - Math.cos(a), o.pmAt[1] - Math.sin(a)) < 1e-9,
      `${law}: phase margin marker ${o.pmAt}`,
    );
  }
  assert.match(r.label, /PRC: PM \S+°.*Ms/);
  await page.click('#d-nyq-wide');
  assert.equal(await page.getAttribute('#d-nyq-wide', 'aria-pressed'), 'true');
  assert.ok((await page.evaluate(() => window.seaDesign.ny.x1 - window.seaDesign.ny.x0)) > 10);
  await page.locator('#design').screenshot({ path: `${ART}design-views.png` });
  await page.close();
});

test('the sampled state-feedback markers are explained, and follow the gain design', async () => {
  const page = await open('#s=fig4');
  const note = await page.textContent('#d-sf-note');
  const sf = await page.evaluate(() => window.seaDesign.data.state_feedback_poles.map((p) => p.re));
  // fig4's -100 x4 with the continuous design: the markers spread to -61...-246 rad/s, and the note says so and why.
  assert.match(await page.getAttribute('#d-sf-note', 'data-range'), /^-60\.8…-246 rad\/s$/, JSON.stringify(sf));
  assert.match(note, /continuous/);
  assert.match(note, /half a sample/);
  assert.match(note, /Gain design "discrete"/);
  await page.selectOption('#c-design', 'discrete');
  await page.waitForFunction(
    () => /sit on the design poles/.test(document.querySelector('#d-sf-note').textContent),
    null,
    { timeout: T },
  );
  const sf2 = await page.evaluate(() => window.seaDesign.data.state_feedback_poles.map((p) => p.re));
  assert.ok(
    sf2.every((re) => Math.abs(re + 100) < 1),
    `discrete design: sampled state feedback at the design poles ${sf2}`,
  );
  await page.close();
});
