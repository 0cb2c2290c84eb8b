// The new-user review of issue 24, item by item: each test failed before its fix. The Rig tab is
// driven by a mock of sea-server's /ws/ui in the test (playwright's routeWebSocket and a routed
// api/health), so that close codes, `lagged`, a refused token and a taken-over control slot can
// be produced on demand; the real server is tested in rig.test.js. Every wait is for a condition.
import { test, after } from 'node:test';
import assert from 'node:assert/strict';
import { staticLab, watchProblems, until, isPoolProbe } from './browser.js';

const T = 60000; // bound for every wait (a busy 2-core machine)
const { url, browser } = await staticLab();
const problems = [];
after(() => assert.deepEqual(problems, [], 'console errors or failed requests'));

/** Opens the page; `rig` (a mock from mockRig) makes it believe sea-server serves it. */
async function open(hash = '', { viewport = { width: 1400, height: 1000 }, rig = null, tools = false } = {}) {
  const ctx = await browser.newContext({ viewport, serviceWorkers: 'block' });
  const page = await ctx.newPage();
  // serviceWorkers: 'block' above
  const blockedSw = (m) => /Service Worker registration blocked by Playwright/.test(m.text());
  // The mock rig is a one-rig server without the pool: the Rig tab's GET /api/rigs is a 404 there
  // (the page then says it serves one rig).
  watchProblems(page, problems, { ignore: blockedSw, expected: isPoolProbe });
  if (rig) await rig.attach(page);
  await page.goto(url + hash);
  await page.waitForSelector('body[data-ready="1"]', { timeout: T });
  if (tools) await page.waitForSelector('body[data-tools="1"]', { timeout: T });
  return page;
}
const clock = (page) => page.evaluate(() => Number(document.querySelector('#clock').dataset.t));

/**
 * A mock of sea-server's /ws/ui (docs/protocol.md, "Browser protocol"): hello -> welcome (token
 * "good" -> operator, null -> viewer, anything else -> `unauthorized` and a close), `acquire`
 * -> ack and the control slot. `conns` are the connections in order, `hellos` and `commands` what
 * the page sent; `holder` who holds control.
 */
function mockRig() {
  const m = { conns: [], hellos: [], commands: [], holder: null };
  const status = () => ({
    type: 'status',
    drive: 'disabled',
    fault: null,
    gateway: { connected: false },
    control: { holder: m.holder, requests: [] },
    run: null,
    viewers: m.conns.length,
  });
  m.status = status;
  m.broadcast = () => {
    for (const c of m.conns) if (c.open) c.ws.send(JSON.stringify(status()));
  };
  m.last = () => m.conns[m.conns.length - 1];
  /** Closes the latest connection as the server would: optional messages first, then the close frame. */
  m.drop = (code, reason, before = []) => {
    const c = m.last();
    for (const x of before) c.ws.send(JSON.stringify(x));
    if (m.holder?.id === c.id) m.holder = null; // a disconnecting holder releases control
    c.open = false;
    c.ws.close({ code, reason });
  };
  m.attach = async (page) => {
    await page.route('**/api/health', (r) =>
      r.fulfill({ status: 200, contentType: 'application/json', body: JSON.stringify({ ok: true, protocol: 1 }) }),
    );
    // The Rig tab lists the server's recorded runs (rig-runs.js): none on this mock.
    await page.route('**/api/runs', (r) => r.fulfill({ status: 200, contentType: 'application/json', body: '[]' }));
    await page.routeWebSocket(/\/ws\/ui$/, (ws) => {
      const c = { ws, id: 10 + m.conns.length, open: true, name: '' };
      m.conns.push(c);
      ws.onMessage((text) => {
        const x = JSON.parse(text);
        if (x.type === 'hello') {
          m.hellos.push(x);
          c.name = x.name;
          if (x.token != null && x.token !== 'good') {
            ws.send(JSON.stringify({ type: 'error', code: 'unauthorized', message: 'wrong token' }));
            c.open = false;
            ws.close({ code: 1008, reason: 'Unauthorized: wrong token' });
            return;
          }
          c.role = x.token ? 'operator' : 'viewer';
          ws.send(
            JSON.stringify({
              type: 'welcome',
              protocol: 1,
              client_id: c.id,
              role: c.role,
              name: x.name,
              experiments: ['fig4'],
              batch_len: 50,
              columns: ['t', 'r', 'q1_meas', 'q2_meas', 'u', 'y', 'error', 'spring_force_meas'],
              status: status(),
            }),
          );
          return;
        }
        m.commands.push({ conn: c.id, ...x });
        if (x.type === 'acquire') {
          if (m.holder) {
            ws.send(
              JSON.stringify({ type: 'error', id: x.id, code: 'forbidden', message: `held by ${m.holder.name}` }),
            );
            return;
          }
          m.holder = { id: c.id, name: c.name };
          ws.send(JSON.stringify({ type: 'ack', id: x.id, cmd: 'acquire', message: 'granted' }));
          m.broadcast();
        } else ws.send(JSON.stringify({ type: 'ack', id: x.id, cmd: x.type, message: '' }));
      });
    });
  };
  return m;
}

async function operator(page, rig, name = 'alice') {
  await page.waitForSelector('#rig-conn[data-state="connected"]', { timeout: T });
  await page.fill('#rig-name', name);
  await page.fill('#rig-token', 'good');
  await page.click('#rig-connect');
  await page.waitForFunction(() => /operator/.test(document.getElementById('rig-role').textContent), null, {
    timeout: T,
  });
  await page.click('#rig-acquire');
  await page.waitForFunction(() => /you hold control/.test(document.getElementById('rig-role').textContent), null, {
    timeout: T,
  });
}

test('item 1: the Rig tab hides the design and robustness views; #tab=rig stays in the link', async () => {
  const rig = mockRig();
  const page = await open('#s=fig4&tab=rig', { rig, tools: true });
  await page.waitForSelector('#rig-conn[data-state="connected"]', { timeout: T });
  for (const id of ['#sim', '#design', '#robust']) assert.ok(await page.isHidden(id), `${id} hidden on the Rig tab`);
  assert.ok(await page.isVisible('#rig'));
  // The rig panel is the first thing under the header, on the first screen.
  assert.ok(
    await page.evaluate(() => document.getElementById('rig').getBoundingClientRect().top < window.innerHeight / 2),
  );
  assert.match(await page.evaluate(() => location.hash), /(^#|&)tab=rig(&|$)/, 'the link keeps the Rig tab');
  await page.click('#tab-sim');
  for (const id of ['#sim', '#design', '#robust'])
    assert.ok(await page.isVisible(id), `${id} shown again with the simulation`);
  assert.doesNotMatch(await page.evaluate(() => location.hash), /tab=rig/);
  await page.context().close();
});

test('item 2: the browser\'s "ResizeObserver loop" notice is not shown as an error', async () => {
  const page = await open('#s=fig4');
  // Error events are handled synchronously: the message after both is final.
  const shown = await page.evaluate(() => {
    window.dispatchEvent(new ErrorEvent('error', { message: 'a real error' }));
    window.dispatchEvent(
      new ErrorEvent('error', { message: 'ResizeObserver loop completed with undelivered notifications.' }),
    );
    return document.getElementById('form-msg').textContent;
  });
  assert.equal(shown, 'error: a real error');
  await page.context().close();
});

test('item 3: one pole drag is one live change (one log line, one mark), however many commits it made', async () => {
  const page = await open('#s=fig4', { tools: true });
  await page.waitForFunction(() => window.seaDesign?.data && document.querySelector('#design [data-pole]'), null, {
    timeout: T,
  });
  await page.waitForFunction(() => Number(document.querySelector('#clock').dataset.t) > 0.2, null, { timeout: T });
  const dot = page.locator('#design [data-pole="3"]');
  await page.locator('#d-splane').scrollIntoViewIfNeeded();
  const box = await dot.boundingBox();
  const x0 = box.x + box.width / 2;
  const y0 = box.y + box.height / 2;
  await page.mouse.move(x0, y0);
  await page.mouse.down();
  const commits = () => page.evaluate(() => Number(document.querySelector('#design').dataset.commits || 0));
  // Move in steps, each time until the run has taken a new setting (the drag commits at most every 200 ms).
  for (let k = 1; k <= 5; k++) {
    const c = await commits();
    await page.mouse.move(x0 - 12 * k, y0);
    await page.waitForFunction((c) => Number(document.querySelector('#design').dataset.commits || 0) > c, c, {
      timeout: T,
    });
  }
  await page.mouse.up();
  await page.waitForFunction(() => document.querySelectorAll('#live-log li').length > 0, null, { timeout: T });
  assert.ok((await commits()) >= 6, 'the drag made several live changes');
  const lines = await page.$$eval('#live-log li', (ls) => ls.map((l) => l.textContent));
  assert.equal(lines.length, 1, lines.join('\n'));
  assert.match(lines[0], /poles -100, -100, -100, -100 → .* \(dragged, live/);
  assert.equal(await page.getAttribute('#plots', 'data-marks'), '1');
  // A keyboard step afterwards is a change of its own.
  await page.focus('#design [data-pole="2"]');
  await page.keyboard.press('ArrowLeft');
  await page.waitForFunction(() => document.querySelectorAll('#live-log li').length === 2, null, { timeout: T });
  assert.equal(await page.getAttribute('#plots', 'data-marks'), '2');
  await page.context().close();
});

test('item 8: an unstable g mid-run is refused and the run goes on; a stable g is then taken live', async () => {
  const page = await open('#s=fig4');
  await page.waitForFunction(() => Number(document.querySelector('#clock').dataset.t) > 0.3, null, { timeout: T });
  const runs = await page.getAttribute('body', 'data-runs');
  const g0 = await page.inputValue('#c-g');
  await page.fill('#c-g', '100000');
  await page.press('#c-g', 'Enter');
  await page.waitForFunction(
    () => /refused 100000: the sampled loop would be unstable/.test(document.getElementById('e-g').textContent),
    null,
    { timeout: T },
  );
  assert.equal(await page.inputValue('#c-g'), g0, 'the field shows the g in use');
  assert.equal(await page.getAttribute('body', 'data-runs'), runs, 'no restart');
  assert.doesNotMatch(await page.textContent('#runstate'), /blocked/);
  const t1 = await clock(page);
  await page.waitForFunction((t) => Number(document.querySelector('#clock').dataset.t) > t + 0.2, t1, { timeout: T });
  await page.fill('#c-g', '200');
  await page.press('#c-g', 'Enter');
  await page.waitForSelector('#live-log li[data-key="g"]', { timeout: T });
  assert.match(await page.textContent('#live-log'), new RegExp(`g ${g0} → 200 \\(live`));
  assert.equal(await page.getAttribute('body', 'data-runs'), runs);
  assert.equal(await page.textContent('#e-g'), '');
  await page.context().close();
});

test('item 5: every plot has at least two distinct y tick labels (fig5 sweep), as wide as the axis', async () => {
  const page = await open('#s=fig5&law=sweep&speed=max');
  await page.waitForFunction(() => Number(document.querySelector('#clock').dataset.t) > 8, null, { timeout: T });
  await page
    .waitForFunction(
      () =>
        [...document.querySelectorAll('#plots .plot')].every((d) => {
          const l = JSON.parse(d.dataset.yticks || '[]').filter(Boolean);
          return l.length >= 2 && new Set(l).size === l.length;
        }),
      null,
      { timeout: T },
    )
    .catch(async (e) => {
      throw new Error(
        `${e.message}: ` +
          (await page.$$eval('#plots .plot', (ds) => ds.map((d) => `${d.id} ${d.dataset.yticks}`).join('; '))),
      );
    });
  // Each y axis is wider than its widest label (measured by the page in the axis font).
  const axes = await page.$$eval('#plots .plot', (ds) =>
    ds.map((d) => [d.id, Number(d.dataset.yaxis), Number(d.dataset.ylabel)]),
  );
  for (const [id, size, label] of axes) assert.ok(size > label, `${id}: axis ${size} px, label ${label} px`);
  await page.context().close();
});

test('item 5 (Rig): small negative y labels keep their sign and fit; log numbers stay out of the margin', async () => {
  const rig = mockRig();
  const page = await open('#tab=rig', { rig });
  await page.waitForSelector('#rig-conn[data-state="connected"]', { timeout: T });
  const n = 50;
  const q = Array.from({ length: n }, (_, i) => -0.00025 + 1e-5 * Math.sin(i));
  const c = rig.last();
  c.ws.send(
    JSON.stringify({
      type: 'telemetry',
      run: null,
      n,
      seq: q.map((_, i) => i),
      t: q.map((_, i) => i * 5e-4),
      r: q.map(() => 0),
      q1_meas: q,
      q2_meas: q,
      u: q.map(() => 0),
      y: q.map(() => 0),
      error: q.map(() => 0),
      spring_force_meas: q.map(() => 0),
    }),
  );
  await page.waitForFunction(
    () =>
      JSON.parse(document.querySelector('#rig-plots #plot-track')?.dataset.yticks || '[]').some((l) =>
        l.startsWith('-'),
      ),
    null,
    { timeout: T },
  );
  const [size, label] = await page.$eval('#rig-plots #plot-track', (d) => [
    Number(d.dataset.yaxis),
    Number(d.dataset.ylabel),
  ]);
  assert.ok(size > label, `axis ${size} px, label ${label} px`);
  assert.equal(await page.$eval('#rig-log', (o) => getComputedStyle(o).listStylePosition), 'inside');
  await page.context().close();
});

test('item 4: a dropped Rig connection says why (code, reason, lagged), reconnects, takes control back', async () => {
  const rig = mockRig();
  const page = await open('#tab=rig', { rig });
  await operator(page, rig);
  assert.ok(await page.isDisabled('#rig-stop_run'), 'Stop run needs a run');
  assert.ok(await page.isEnabled('#rig-start_run'));
  const acquires = () => rig.commands.filter((x) => x.type === 'acquire').length;
  assert.equal(acquires(), 1);
  // lagged, then the server's close: the reason is shown, the page reconnects with its token and takes control back
  rig.drop(1013, 'lagged: 12 telemetry batches behind', [{ type: 'lagged', skipped: 12 }]);
  await page.waitForFunction(
    () =>
      /disconnected: lagged: 12 telemetry batches behind.*close code 1013.*reconnecting in/.test(
        document.getElementById('rig-conn').textContent,
      ) || /reconnected/.test(document.getElementById('rig-conn').textContent),
    null,
    { timeout: T },
  );
  const lagged = new RegExp(
    /disconnected: lagged: 12 telemetry batches behind; lagged: this view fell 12 messages behind .*/.source +
      /\(close code 1013\); reconnecting in 0\.5 s \(and taking control back/.source,
  );
  assert.match(await page.textContent('#rig-log'), lagged);
  await until(() => acquires() === 2, 'the page taking control back after the reconnect', T);
  assert.equal(rig.hellos[rig.hellos.length - 1].token, 'good');
  await page.waitForFunction(() => /you hold control/.test(document.getElementById('rig-role').textContent), null, {
    timeout: T,
  });
  assert.match(await page.textContent('#rig-log'), /reconnected: taking control back/);
  // Dropped again while someone else takes control meanwhile: the page reconnects but leaves it.
  const hellos = rig.hellos.length;
  rig.drop(1013, 'evicted: the server is at its connection limit');
  rig.holder = { id: 99, name: 'bob' };
  await page.waitForFunction(
    () => /control not taken back: bob#99 holds it now/.test(document.getElementById('rig-log').textContent),
    null,
    { timeout: T },
  );
  assert.equal(rig.hellos.length, hellos + 1);
  assert.equal(acquires(), 2);
  assert.match(
    await page.textContent('#rig-log'),
    /disconnected: evicted: the server is at its connection limit \(close code 1013\)/,
  );
  // A log line's time is UTC (as the gateway identity's "since ... UTC").
  const [text, t] = await page.$eval('#rig-log li', (li) => [li.textContent, Number(li.dataset.t)]);
  assert.ok(text.startsWith(new Date(t).toISOString().slice(11, 19)), text);
  await page.context().close();
});

test('item 4: a bad operator token falls back to a viewer; a refused hello does not reconnect', async () => {
  const rig = mockRig();
  const page = await open('#tab=rig', { rig });
  await operator(page, rig);
  rig.drop(1008, 'signed token expired', [{ type: 'error', code: 'unauthorized', message: 'signed token expired' }]);
  await page.waitForFunction(() => /viewer/.test(document.getElementById('rig-role').textContent), null, {
    timeout: T,
  });
  assert.equal(rig.hellos[rig.hellos.length - 1].token, null, 'reconnected without the refused token');
  const refused = new RegExp(
    /disconnected: signed token expired; unauthorized: signed token expired \(close code 1008\); /.source +
      /the operator token was refused: reconnecting as a viewer/.source,
  );
  assert.match(await page.textContent('#rig-log'), refused);
  assert.match(await page.textContent('#rig-conn'), /viewer: the operator token was refused/);
  assert.equal(
    await page.textContent('#rig-holder'),
    'nobody',
    "the panel shows the server's state, not the old operator",
  );
  // A wrong token typed by the user: a viewer, told why.
  await page.fill('#rig-token', 'bad');
  await page.click('#rig-connect');
  await page.waitForFunction(
    () => /viewer: the operator token was refused/.test(document.getElementById('rig-conn').textContent),
    null,
    { timeout: T },
  );
  assert.equal(rig.hellos[rig.hellos.length - 1].token, null);
  // The page's own hello refused (a version mismatch): said, and no reconnect (the same hello
  // would be refused again).
  rig.drop(1008, 'Version: protocol 2 expected');
  await page.waitForFunction(
    () =>
      /Version: protocol 2 expected \(close code 1008\); not reconnecting/.test(
        document.getElementById('rig-conn').textContent,
      ),
    null,
    { timeout: T },
  );
  await page.context().close();
});

test('links: a cut experiment, speed=warp and win=-1 are named; a 5000-digit value is not echoed whole', async () => {
  let page = await open('#x=eyJuYW1lIjoi&speed=warp&win=-1');
  const msg = await page.textContent('#link-msg');
  assert.match(msg, /not complete JSON: was the link cut\?/);
  assert.doesNotMatch(msg, /atob|unknown experiment/);
  assert.match(msg, /speed=warp: must be one of/);
  assert.match(msg, /win=-1: must be one of/);
  await page.context().close();
  page = await open('#x=%%%');
  assert.match(await page.textContent('#link-msg'), /not valid base64url/);
  await page.context().close();
  page = await open(`#s=fig4&g=${'9'.repeat(5000)}`);
  const m2 = await page.textContent('#link-msg');
  assert.match(m2, /g=9{40}… \(5000 characters\)/);
  assert.ok(m2.length < 1000, `message of ${m2.length} characters`);
  await page.context().close();
});

test('item 7: phone: 24 px tap targets, SVG labels keep their size, the identification table scrolls', async () => {
  const page = await open('#s=fig4', { viewport: { width: 390, height: 844 }, tools: true });
  await page.waitForFunction(() => window.seaDesign?.data && document.querySelector('#design [data-pole]'), null, {
    timeout: T,
  });
  const small = await page.evaluate(() => {
    const out = [];
    for (const e of document.querySelectorAll('button, select, input, a[href], [tabindex="0"], [data-pole], summary')) {
      const r = e.getBoundingClientRect();
      // not shown, or visually hidden (the file input inside its label)
      if (r.width <= 2 || r.height <= 2 || e.closest('[hidden]')) continue;
      if (r.width < 24 || r.height < 24)
        out.push(
          `${e.tagName}#${e.id}.${e.className?.baseVal ?? e.className} ${r.width.toFixed(1)}x${r.height.toFixed(1)}`,
        );
    }
    return out;
  });
  assert.deepEqual(small, [], 'controls under 24 x 24 px');
  // Every SVG label on screen at least 9 px, whatever its viewBox (the Bode plot's is 860 units wide).
  const fonts = await page.evaluate(() =>
    [...document.querySelectorAll('svg[viewBox]')]
      .filter((s) => s.querySelector('text') && s.getBoundingClientRect().width > 0)
      .map((s) => {
        const k = s.getBoundingClientRect().width / s.viewBox.baseVal.width;
        return [
          s.id,
          Math.min(...[...s.querySelectorAll('text')].map((t) => parseFloat(getComputedStyle(t).fontSize) * k)),
        ];
      }),
  );
  assert.ok(fonts.length >= 3, JSON.stringify(fonts));
  for (const [id, px] of fonts) assert.ok(px >= 9, `${id}: smallest label ${px.toFixed(1)} px on screen`);
  const [overflow, wrap] = await page.$eval('#ident-table', (t) => [
    getComputedStyle(t.parentElement).overflowX,
    t.parentElement.className,
  ]);
  assert.equal(wrap, 'ident-table-wrap');
  assert.equal(overflow, 'auto');
  await page.context().close();
});

test("design view: step response, margins, Ms, bandwidth; undo and back to the paper's poles", async () => {
  const page = await open('#s=fig4', { tools: true });
  await page.waitForFunction(
    () => window.seaDesign?.figures && document.querySelectorAll('#d-margins tr').length === 7,
    null,
    { timeout: T },
  );
  const f = await page.evaluate(() => window.seaDesign.figures);
  for (const law of ['prc', 'dfc']) {
    assert.ok(f[law].ms > 1 && Number.isFinite(f[law].ms), `${law} Ms ${f[law].ms}`);
    assert.ok(
      f[law].phase_margin_deg > 0 && f[law].phase_margin_deg < 90,
      `${law} phase margin ${f[law].phase_margin_deg}`,
    );
    assert.ok(f[law].bandwidth_rad_s > 0, `${law} bandwidth ${f[law].bandwidth_rad_s}`);
    assert.ok(Number.isFinite(f[law].overshoot_pct));
  }
  // The loop opened at the torque agrees with sea-core's closed loop: 1 - (motor disturbance -> torque) = 1/(1+L).
  const worst = await page.evaluate(async () => {
    const m = await import('./design-margins.js');
    const d = window.seaDesign;
    const loop = JSON.parse(d.api.designLoop(d.config()));
    const w = d.data.frequencies_rad_s;
    let e = 0;
    for (const law of ['prc', 'dfc']) {
      const L = m.loopGain(loop[law], loop.ts_s, w);
      const H = m.motorDisturbanceToTorque(loop[law], loop.ts_s, w);
      L.forEach((l, k) => {
        const s = 1 / Math.hypot(1 + l.re, l.im);
        const s2 = Math.hypot(1 - H[k].re, -H[k].im);
        e = Math.max(e, Math.abs(s - s2) / s);
      });
    }
    return e;
  });
  assert.ok(worst < 1e-6, `input sensitivity from the opened loop vs the closed loop: relative difference ${worst}`);
  assert.ok(
    (await page.$eval('#d-step', (s) => s.querySelectorAll('path').length)) >= 3,
    'step response drawn (reference, PRC, DFC)',
  );
  // Undo and the paper's poles.
  assert.ok(await page.isDisabled('#d-undo'));
  await page.focus('#design [data-pole="2"]');
  await page.keyboard.press('ArrowLeft');
  await page.waitForFunction(() => /poles=/.test(location.hash), null, { timeout: T });
  assert.notEqual(await page.evaluate(() => window.seaDesign.root.dataset.poles), '-100, -100, -100, -100');
  await page.click('#d-undo');
  await page.waitForFunction(
    () => window.seaDesign.root.dataset.poles === '-100, -100, -100, -100' && !/poles=/.test(location.hash),
    null,
    { timeout: T },
  );
  assert.ok(await page.isDisabled('#d-undo'));
  await page.fill('#c-g', '400');
  await page.press('#c-g', 'Enter');
  await page.focus('#design [data-pole="0"]');
  await page.keyboard.press('ArrowRight');
  await page.waitForFunction(() => /poles=/.test(location.hash) && /g=400/.test(location.hash), null, { timeout: T });
  await page.click('#d-paper');
  await page
    .waitForFunction(
      () =>
        window.seaDesign.root.dataset.poles === '-100, -100, -100, -100' &&
        window.seaDesign.g === 700 &&
        !/(^#|&)(poles|g)=/.test(location.hash),
      null,
      { timeout: T },
    )
    .catch(async (e) => {
      throw new Error(
        `${e.message}: ` +
          (await page.evaluate(() => {
            const d = window.seaDesign;
            const text = (id) => document.getElementById(id).textContent;
            return `${location.hash} ${d.root.dataset.poles} g ${d.g} log ${text('live-log')} e-g ${text('e-g')}`;
          })),
      );
    });
  await page.click('#d-undo'); // back to before "the paper's": the moved pole and g = 400
  await page.waitForFunction(() => /poles=/.test(location.hash) && window.seaDesign.g === 400, null, { timeout: T });
  await page.context().close();
});

test('files: a wrong-type field is said in plain words, not serde\'s "expected f64 at line 1 column N"', async () => {
  const page = await open('#s=fig4');
  const text = await page.evaluate(async () => {
    const m = await import('./pkg/sea_wasm.js');
    const e = JSON.parse(m.scenario('fig4'));
    e.duration_s = 'abc';
    return JSON.stringify(e);
  });
  await page.setInputFiles('#load-json', { name: 'bad.json', mimeType: 'application/json', buffer: Buffer.from(text) });
  await page.waitForFunction(() => /bad\.json/.test(document.getElementById('file-msg').textContent), null, {
    timeout: T,
  });
  const msg = await page.textContent('#file-msg');
  assert.equal(msg, 'bad.json: duration_s: must be a number, got the text "abc"');
  await page.context().close();
});
