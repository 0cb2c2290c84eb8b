// End-to-end test of the identification panel on a 390 px phone: the FRF canvas is sized to its
// box in device pixels (its 12 px labels stay 12 px), its legend names only what is drawn; "Use
// the fitted model as nominal" leaves the truth fields at 4 digits and a short link
// (`s=fig4&nom=...`, not the experiment in base64) that opens the same experiment.
// web/dist on 127.0.0.1 (port 0), the system Chromium.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { staticLab } from './browser.js';

const { url, browser } = await staticLab();

async function open(hash = '') {
  const page = await browser.newPage({
    viewport: { width: 390, height: 844 },
    deviceScaleFactor: 2,
    acceptDownloads: true,
  });
  const problems = [];
  page.on('pageerror', (e) => problems.push(`pageerror: ${e.message}`));
  page.on('console', (m) => {
    if (m.type() === 'error' && !/\/api\/health/.test(m.location()?.url || '')) problems.push(m.text());
  });
  await page.goto(url + hash);
  await page.waitForSelector('body[data-ready="1"]', { timeout: 30000 });
  await page.waitForSelector('body[data-tools="1"]', { timeout: 30000 });
  return { page, problems };
}
const saved = async (page) => {
  const [dl] = await Promise.all([page.waitForEvent('download'), page.click('#save-json')]);
  const { readFileSync } = await import('node:fs');
  return JSON.parse(readFileSync(await dl.path(), 'utf8'));
};

test('identification on a phone: legible FRF, a true legend, 4-digit fields, a short link after use', async () => {
  const { page, problems } = await open();
  await page.locator('#ident-details summary').click();
  await page.fill('#ident-m1', '2e-6');
  await page.fill('#ident-k', '0.16');
  await page.fill('#ident-cpr1', '8192');
  await page.fill('#ident-cpr2', '4096');
  await page.click('#ident-run');
  await page.waitForSelector('#ident[data-state="done"]', { timeout: 120000 });
  const c = await page.evaluate(() => {
    const e = document.querySelector('#ident-frf');
    return {
      w: e.width,
      cw: e.clientWidth,
      h: e.height,
      ch: e.clientHeight,
      legend: e.dataset.legend,
      truth: Number(e.dataset.trueLine),
      vw: document.documentElement.clientWidth,
    };
  });
  assert.ok(c.cw <= c.vw, `canvas ${c.cw} px in a ${c.vw} px page`);
  // One canvas pixel per device pixel: the labels are drawn at their CSS size, not shrunk.
  assert.equal(c.w, Math.round(c.cw * 2));
  assert.equal(c.h, Math.round(c.ch * 2));
  assert.ok(c.truth > 0);
  for (const panel of c.legend.split(' | ')) {
    assert.match(panel, /measured \(blue/);
    assert.match(panel, /true plant \(grey, dashed\)/);
    // The ± 2σ is promised only as bars at the points where they show, else "within the dot".
    assert.match(panel, /bars ± 2σ at \d+ of \d+ points|its ± 2σ within the dot/);
  }
  const fitM1 = Number(await page.locator('#ident-table tr[data-param="m1"]').getAttribute('data-fit'));
  await page.click('#ident-use');
  await page.waitForFunction(
    () => /identified nominal/.test(document.querySelector('#file-msg')?.textContent || ''),
    null,
    { timeout: 15000 },
  );
  for (const id of ['#c-m1x', '#c-m2x', '#c-kx']) {
    const v = await page.inputValue(id);
    assert.ok(v.replace(/^0\.0*|[.-]/g, '').replace(/e.*$/, '').length <= 4, `${id} = ${v}`);
  }
  const hash = await page.evaluate(() => location.hash);
  assert.match(hash, /^#s=fig4&nom=m1%3A[^&]+/);
  assert.ok(!/[#&]x=/.test(hash), hash);
  assert.ok(hash.length < 200, `${hash.length} characters: ${hash}`);
  const exp = await saved(page);
  assert.ok(Math.abs(exp.nominal.m1 / fitM1 - 1) < 5e-4, `nominal m1 ${exp.nominal.m1}, fitted ${fitM1}`);
  assert.deepEqual(problems, []);
  // The link opens the same experiment (nominal and truth), and links the same way.
  const { page: p2, problems: q2 } = await open(hash);
  assert.deepEqual(await saved(p2), exp);
  assert.equal(await p2.evaluate(() => location.hash), hash);
  assert.deepEqual(q2, []);
  // A bad nom= is named, and the scenario's own nominal is used.
  const { page: p3 } = await open('#s=fig4&nom=m1:abc');
  await p3.waitForFunction(() =>
    /nominal model in the link \(nom=\) has a part "m1:abc"/.test(document.body.textContent),
  );
  await page.close();
  await p2.close();
  await p3.close();
});
