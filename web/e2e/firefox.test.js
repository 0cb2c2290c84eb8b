// The page in Firefox (the Debian firefox-esr package, driven over WebDriver BiDi by puppeteer-core;
// nothing is downloaded). Skipped when Firefox is not installed. The same wasm run must give the
// same metrics in Firefox as in Chromium, to the last bit (wasm arithmetic is deterministic).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync } from 'node:fs';
import puppeteer from 'puppeteer-core';
import { serve, ART } from './server.js';
import { launch } from './browser.js';

const FIREFOX = process.env.FIREFOX || '/usr/bin/firefox-esr';
const HASH = '#s=fig6-5hz&dur=6&speed=max';

test(
  'Firefox: the page runs, gives the metrics of Chromium bit for bit, no console errors',
  { skip: !existsSync(FIREFOX) && `no ${FIREFOX}` },
  async () => {
    const { server, url } = await serve();
    const problems = [];
    let ff;
    let cr;
    try {
      ff = await puppeteer.launch({ browser: 'firefox', executablePath: FIREFOX, headless: true });
      const page = await ff.newPage();
      page.on('console', (m) => {
        if (
          (m.type() === 'error' || m.type() === 'warn' || m.type() === 'warning') &&
          !/api\/health/.test(`${m.text()} ${m.location()?.url ?? ''}`)
        )
          problems.push(`${m.type()}: ${m.text()}`);
      });
      page.on('pageerror', (e) => problems.push(`pageerror: ${e.message}`));
      await page.setViewport({ width: 1300, height: 900 });
      await page.goto(url + HASH);
      await page.waitForSelector('body[data-ready="1"]', { timeout: 60000 });
      await page.waitForSelector('#runstate.done', { timeout: 120000 });
      const fromFirefox = await page.$eval('#metrics-json', (e) => e.textContent);
      // a push from the keyboard works too
      await page.goto(url + '#s=fig4&law=dfc&dur=3600&win=5');
      await page.waitForSelector('body[data-ready="1"]', { timeout: 60000 });
      await page.focus('#sea');
      const q0 = Number(await page.$eval('#q2-readout', (e) => e.dataset.value));
      for (let i = 0; i < 4; i++) await page.keyboard.press('ArrowRight');
      await page
        .waitForFunction(
          (q0) => Number(document.getElementById('q2-readout').dataset.value) - q0 > 0.005,
          { timeout: 30000 },
          q0,
        )
        .catch(() => {});
      const q1 = Number(await page.$eval('#q2-readout', (e) => e.dataset.value));
      assert.ok(q1 - q0 > 0.005, `q2 moved ${q1 - q0} rad in Firefox`);
      await page.screenshot({ path: `${ART}firefox.png` });

      cr = await launch();
      const cp = await cr.newPage();
      await cp.goto(url + HASH);
      await cp.waitForSelector('#runstate.done', { timeout: 120000 });
      const fromChromium = await cp.textContent('#metrics-json');
      assert.equal(fromFirefox, fromChromium, 'same metrics in Firefox and Chromium');
      assert.deepEqual(problems, [], 'no console errors or warnings in Firefox');
    } finally {
      await ff?.close();
      await cr?.close();
      server.close();
    }
  },
);
