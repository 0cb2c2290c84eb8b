// Replay of a recorded run beside its wasm prediction (web/src/replay*.js). First the data module
// in node: the streamed CSV reader (chunks cut anywhere, bad files named by line, the byte and
// row bounds), the drawn envelope and the error figures. Then end to end against sea-server +
// sea-gateway --sim --lockstep (rig-lab.js): a 6 s fig4 run is recorded, replayed from the run
// list (keyboard only), the recording shown is the server's CSV sample for sample, the prediction
// is `sea run --file` of the run's experiment bit for bit, before and after the poles change
// (the recording does not), seek and play move the clock, a bad setting is refused beside its
// field, a direct link `#replay=<id>` opens it and one to a missing run shows the 404 there.
import { describe, test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { readFileSync, writeFileSync } from 'node:fs';
import { startLab, ART } from './rig-lab.js';
import { axeSerious } from './browser.js';
import { ROOT, SEA_BIN } from './server.js';
import {
  REPLAY_COLUMNS,
  ReplayError,
  envelope,
  envelopeX,
  errorFigures,
  indexAt,
  readRunCsv,
} from '../src/replay-data.js';

const enc = new TextEncoder();
/** `text` as chunks of `size` bytes (cut through lines, cells and multi-byte characters). */
function* chunks(text, size) {
  const b = enc.encode(text);
  for (let i = 0; i < b.length; i += size) yield b.subarray(i, i + size);
}
const HEAD = 't,r,q2_meas,spring_force_meas,u,error,q1_counts';
const csvOf = (rows) => `${HEAD}\n${rows.map((r) => r.join(',')).join('\n')}\n`;
const rowAt = (k) => [k * 0.0005, 0.1, 0.1 * Math.sin(k), '', (k % 7) * 1e-3, '', k];

async function refused(text, opts, kind, re) {
  await assert.rejects(readRunCsv(chunks(text, 7), opts), (e) => {
    assert.ok(e instanceof ReplayError, String(e));
    assert.equal(e.kind, kind, e.message);
    assert.match(e.message, re);
    return true;
  });
}

test('the CSV reader keeps the replay columns of every row, whatever the chunks', async () => {
  const rows = Array.from({ length: 300 }, (_, k) => rowAt(k));
  const text = csvOf(rows).replace(/\n/g, '\r\n'); // CRLF too
  for (const size of [1, 5, 64, 1 << 20]) {
    const d = await readRunCsv(chunks(text, size), { expectRows: 10 });
    assert.equal(d.rows, 300);
    assert.deepEqual(Object.keys(d.cols), REPLAY_COLUMNS);
    for (const k of [0, 1, 150, 299]) {
      assert.equal(d.cols.t[k], rows[k][0]);
      assert.equal(d.cols.q2_meas[k], rows[k][2]);
      assert.equal(d.cols.u[k], rows[k][4]);
      assert.ok(Number.isNaN(d.cols.error[k]), 'an empty cell is NaN');
    }
    assert.ok(d.cols.t instanceof Float64Array);
  }
  // no newline at the end, and a UTF-8 character in a header cut in the middle
  const d = await readRunCsv(chunks(`${HEAD},é\n0,0,1,2,3,4,5,6\n0.5,0,1,2,3,4,5,6`, 3));
  assert.equal(d.rows, 2);
  assert.equal(d.cols.t[1], 0.5);
});

test('a bad or too big file is refused, naming the line or the bound', async () => {
  const ok = csvOf([rowAt(0), rowAt(1), rowAt(2)]);
  await refused('', {}, 'bad_csv', /empty/);
  await refused(`${HEAD}\n`, {}, 'bad_csv', /no samples/);
  await refused('a,b,c\n1,2,3\n', {}, 'bad_csv', /no "t" column/);
  await refused(ok.replace('\n0.0005,', '\n0.0005,0,'), {}, 'bad_csv', /^line 3: 8 cells, the header has 7/);
  await refused(ok.replace('\n0.001,0.1,', '\n0.001,abc,'), {}, 'bad_csv', /^line 4, column r: "abc" is not a number/);
  await refused(ok.replace('\n0.001,', '\n0.0005,'), {}, 'bad_csv', /^line 4: t = 0.0005 s does not follow/);
  await refused(ok, { maxRows: 2 }, 'too_big', /more than 2 rows/);
  await refused(ok, { maxBytes: 40 }, 'too_big', /more than 40 bytes/);
  assert.equal((await readRunCsv(chunks(ok, 9), { maxRows: 3, maxBytes: ok.length })).rows, 3);
});

test('a 60 s run at 2 kHz: typed arrays, and an envelope of 2000 points that keeps every extreme', async () => {
  const n = 120000;
  const lines = [HEAD];
  for (let k = 0; k < n; k++) lines.push(`${k * 0.0005},0.32,${k === 77777 ? 5 : Math.sin(k / 1000)},,${k % 3},,${k}`);
  const text = lines.join('\n') + '\n';
  const d = await readRunCsv(chunks(text, 65536), { expectRows: n });
  assert.equal(d.rows, n);
  const span = d.cols.t[n - 1];
  const env = envelope(d.cols.t, d.cols.q2_meas, span, 1000);
  assert.equal(env.length, 2000);
  assert.equal(envelopeX(span, 1000).length, 2000);
  assert.equal(Math.max(...env), 5, 'a one-sample spike survives the decimation');
  assert.equal(Math.min(...env), Math.min(...d.cols.q2_meas));
  assert.equal(indexAt(d.cols.t, 30), 60000);
  assert.equal(indexAt(d.cols.t, 30.0004), 60000);
  assert.equal(indexAt(d.cols.t, -1), 0);
  assert.equal(indexAt(d.cols.t, 1e9), n - 1);
});

test('error figures match recorded rows to the prediction by sample index', () => {
  const cols = (o) => Object.fromEntries(REPLAY_COLUMNS.map((c) => [c, Float64Array.from(o[c] || [])]));
  // the recording skipped sample 2; its error column is empty (output - reference is used)
  const rec = { rows: 3, cols: cols({ t: [0, 0.001, 0.003], r: [1, 1, 1], q2_meas: [1, 2, 4], u: [0.1, -0.3, 0.2] }) };
  rec.cols.error.fill(NaN);
  const pred = {
    rows: 4,
    cols: cols({
      t: [0, 0.001, 0.002, 0.003],
      r: [1, 1, 1, 1],
      q2_meas: [1, 1, 9, 1],
      u: [0, 0, 7, 0.5],
      error: [0, 0, 8, 0],
    }),
  };
  const f = errorFigures(rec, pred, 0.001, 'position');
  assert.equal(f.matched, 3);
  assert.equal(f.recording.rms, Math.sqrt((0 + 1 + 9) / 3));
  assert.equal(f.recording.peakU, 0.3);
  assert.equal(f.prediction.rms, 0, 'sample 2 of the prediction is not compared');
  assert.equal(f.prediction.peakU, 0.5);
  assert.equal(f.modelRms, Math.sqrt((0 + 1 + 9) / 3));
});

// ---- end to end ------------------------------------------------------------------------------

let lab;

/** `sea run --file` of `experiment`: its q2_meas and u columns. */
function seaRun(experiment, name) {
  const file = `${ART}replay-${name}.json`;
  const out = `${ART}replay-${name}.csv`;
  writeFileSync(file, JSON.stringify(experiment));
  execFileSync(SEA_BIN, ['run', '--file', file, '--out', out], { cwd: ROOT, stdio: ['ignore', 'ignore', 'inherit'] });
  const lines = readFileSync(out, 'utf8').trim().split('\n');
  const head = lines[0].split(',');
  const col = (n) => lines.slice(1).map((l) => Number(l.split(',')[head.indexOf(n)]));
  return { q2_meas: col('q2_meas'), u: col('u') };
}

const predicted = (page) =>
  page.evaluate(() => {
    const p = window.seaReplay.pred;
    return { q2_meas: Array.from(p.cols.q2_meas), u: Array.from(p.cols.u), version: window.seaReplay.predSeq };
  });
const samePrefix = (page, cli, what) => {
  assert.ok(page.q2_meas.length > 10000 && page.q2_meas.length <= cli.q2_meas.length, what);
  for (const c of ['q2_meas', 'u'])
    page[c].forEach((v, k) => assert.equal(v, cli[c][k], `${what}: ${c}[${k}] page ${v}, sea run ${cli[c][k]}`));
};

describe('replay against sea-server and the sim gateway', () => {
  before(async () => {
    lab = await startLab(['--lockstep']);
  });
  after(async () => {
    await lab?.close();
  });
  test('a recorded run replays beside its prediction; the poles change the prediction only; seek, play, links', async () => {
    const page = await lab.open('#tab=rig');
    const ok = await lab.operate(page, 'replay-e2e');
    await page.selectOption('#rig-exp', 'fig4');
    await page.fill('#rig-dur', '6'); // through fig4's step at 5 s
    await page.click('#rig-start_run');
    await ok('start_run');
    await page.waitForSelector('#rig-runs tr[data-run][data-ended="1"]', { timeout: 240000 });
    const id = await page.locator('#rig-runs tr[data-run]').first().getAttribute('data-run');

    // From the run list, with the keyboard only.
    await page.focus(`#rig-runs tr[data-run="${id}"] .rig-run-replay`);
    await page.keyboard.press('Enter');
    await page.waitForSelector('#replay[data-state="ready"]', { timeout: 60000 });
    await page.waitForSelector('#rp-pred[data-state="done"]', { timeout: 60000 });
    assert.match(page.url(), new RegExp(`replay=${id}`));
    assert.match(await page.textContent('#rp-pred'), /wasm simulation of fig4 \(PRC, poles -100, -100, -100, -100/);

    // The recording shown is the server's file, sample for sample.
    const meta = await (await fetch(`${lab.url}api/runs/${id}.json`)).json();
    const csv = await fetch(`${lab.url}api/runs/${id}.csv`);
    const rec = await readRunCsv(csv.body, { expectRows: meta.samples });
    assert.equal(rec.rows, meta.samples);
    const recShown = await page.evaluate(() => ({
      rows: window.seaReplay.rec.rows,
      q2: Array.from(window.seaReplay.rec.cols.q2_meas),
    }));
    assert.equal(recShown.rows, rec.rows);
    assert.deepEqual(recShown.q2, Array.from(rec.cols.q2_meas));

    // The prediction is the lab module's run of the run's experiment: `sea run --file` bit for bit.
    const p1 = await predicted(page);
    samePrefix(p1, seaRun(meta.experiment_json, 'run'), 'as recorded');
    const fig = (page, row) =>
      page.evaluate((row) => Number(document.querySelector(`#rp-errors tr[data-row="${row}"]`).dataset.rms), row);
    const recRms = await fig(page, 'recording');
    const predRms = await fig(page, 'prediction');
    assert.ok(recRms > 1e-4 && predRms > 1e-4, `the step is in the run: rms ${recRms}, ${predRms} rad`);
    const model = Number(await page.getAttribute('#rp-errors', 'data-model-rms'));
    assert.ok(model < 0.02, `the sim rig and its prediction agree: ${model} rad`);

    // Seek (the slider, by keyboard and by value): the clock and the values at the recorded sample.
    await page.focus('#rp-seek');
    await page.keyboard.press('End');
    assert.equal(Number(await page.getAttribute('#rp-time', 'data-t')), rec.cols.t[rec.rows - 1]);
    await page.keyboard.press('Home');
    assert.equal(Number(await page.getAttribute('#rp-time', 'data-t')), 0);
    await page.$eval('#rp-seek', (s) => {
      s.value = '5.5';
      s.dispatchEvent(new Event('input'));
    });
    const i = indexAt(rec.cols.t, Number(await page.getAttribute('#rp-time', 'data-t')));
    const now = await page.evaluate(() => ({ ...document.getElementById('rp-now').dataset }));
    assert.equal(Number(now.sample), i);
    assert.ok(Math.abs(Number(now.tRec) - 5.5) < 0.05, now.tRec);
    assert.equal(Number(now.rec), rec.cols.q2_meas[i]);
    assert.equal(Number(now.pred), p1.q2_meas[Math.round(rec.cols.t[i] / meta.ts_s)]);

    // Play (the keyboard again) from the start at 0.25x, then at 8x to the end, where it stops.
    await page.focus('#rp-seek');
    await page.keyboard.press('Home');
    await page.selectOption('#rp-speed', '0.25');
    await page.focus('#rp-play');
    await page.keyboard.press('Space');
    await page.waitForFunction(() => Number(document.getElementById('rp-time').dataset.t) > 0, null, {
      timeout: 30000,
    });
    assert.equal(await page.getAttribute('#rp-play', 'aria-pressed'), 'true');
    await page.selectOption('#rp-speed', '8');
    await page.waitForSelector('#rp-play[aria-pressed="false"]', { timeout: 60000 });
    assert.equal(Number(await page.getAttribute('#rp-time', 'data-t')), rec.cols.t[rec.rows - 1]);

    // Other poles and DFC: a new prediction (again `sea run`'s), the recording as it was.
    await page.fill('#rp-poles', '-60, -60, -70, -70');
    await page.focus('#rp-g');
    await page.waitForFunction((v) => window.seaReplay.predSeq > v, p1.version, { timeout: 30000 });
    await page.waitForSelector('#rp-pred[data-state="done"]', { timeout: 60000 });
    assert.match(await page.textContent('#rp-pred'), /poles -60, -60, -70, -70/);
    const p2 = await predicted(page);
    const e2 = structuredClone(meta.experiment_json);
    e2.controller.poles = [-60, -60, -70, -70];
    samePrefix(p2, seaRun(e2, 'poles'), 'other poles');
    assert.ok(
      p2.q2_meas.some((v, k) => v !== p1.q2_meas[k]),
      'the prediction changed',
    );
    assert.equal(await fig(page, 'recording'), recRms, 'the recording did not change');
    assert.notEqual(await fig(page, 'prediction'), predRms);
    assert.deepEqual(await page.evaluate(() => Array.from(window.seaReplay.rec.cols.q2_meas)), recShown.q2);
    await page.selectOption('#rp-law', 'dfc');
    await page.waitForFunction((v) => window.seaReplay.predSeq > v, p2.version, { timeout: 30000 });
    await page.waitForSelector('#rp-pred[data-state="done"]', { timeout: 60000 });
    e2.controller.law = 'dfc';
    samePrefix(await predicted(page), seaRun(e2, 'dfc'), 'DFC');

    // A setting the lab refuses is named beside its field; the prediction stays.
    const v3 = await page.evaluate(() => window.seaReplay.predSeq);
    await page.fill('#rp-poles', '-60, 50, -70, -70');
    await page.focus('#rp-g');
    await page.waitForFunction(() => document.getElementById('rp-err-poles').textContent !== '', null, {
      timeout: 30000,
    });
    assert.match(await page.textContent('#rp-err-poles'), /negative/);
    assert.equal(await page.getAttribute('#rp-pred', 'data-state'), 'refused');
    assert.equal(await page.evaluate(() => window.seaReplay.predSeq), v3);
    await page.click('#rp-reset');
    await page.waitForFunction((v) => window.seaReplay.predSeq > v, v3, { timeout: 30000 });
    await page.waitForSelector('#rp-pred[data-state="done"]', { timeout: 60000 });
    assert.equal(await page.textContent('#rp-err-poles'), '');
    assert.equal(await fig(page, 'prediction'), predRms, "back to the run's settings: the first prediction");

    assert.deepEqual(await axeSerious(page), []);
    await page.screenshot({ path: `${ART}replay.png`, fullPage: true });

    // A direct link, as a viewer (no token, nothing connected by hand).
    const viewer = await lab.open(`#replay=${id}`);
    await viewer.waitForSelector('#replay[data-state="ready"]', { timeout: 60000 });
    await viewer.waitForSelector('#rp-pred[data-state="done"]', { timeout: 60000 });
    assert.equal(await fig(viewer, 'recording'), recRms);
    assert.ok(await viewer.isVisible('#rp-play'));
    await viewer.close();

    // A link to a run the server does not have: the error beside the replay controls.
    const missing = await lab.open('#replay=20990101-000000-nothing');
    await missing.waitForSelector('#replay[data-state="error"]', { timeout: 60000 });
    assert.equal(await missing.getAttribute('#replay', 'data-error'), 'not_found');
    assert.match(await missing.textContent('.replay-bar #rp-msg'), /HTTP 404/);
    await missing.close();
    // The 404 asked for, as the response and as Chromium's console line about it; nothing else.
    const asked = (p) =>
      /HTTP 404: .*api\/runs\/20990101-000000-nothing\.json$/.test(p) ||
      /^error: Failed to load resource: .*404/.test(p);
    assert.deepEqual(
      lab.problems.filter((p) => !asked(p)),
      [],
    );
    assert.equal(lab.problems.filter(asked).length, 2, lab.problems.join('; '));
    await page.close();
  });
});
