// The page's modules (issue 25): one-way imports (no cycle in the static import graph, checked by
// bench/cycles.js), the plot and robustness-drawing modules under 400 lines, and the service worker's CORE
// list holding every module the page imports at load (a module missing there broke the page
// offline once). Plain node, no browser: reads web/src.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { readFileSync, readdirSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const WEB = join(dirname(fileURLToPath(import.meta.url)), '..');
const SRC = join(WEB, 'src');
const read = (f) => readFileSync(join(SRC, f), 'utf8');

test('no import cycle among the page modules (bench/cycles.js)', () => {
  const out = execFileSync('node', [join(WEB, 'bench', 'cycles.js')], { encoding: 'utf8' });
  assert.match(out, /\nno cycles\n$/, out);
});

test('the plot and robustness drawing modules stay under 400 lines', () => {
  const files = readdirSync(SRC).filter((f) => /^(plots|plot-.*|robust-(heatmap|mc|summary))\.js$/.test(f));
  assert.ok(files.includes('plots.js') && files.includes('robust-heatmap.js'), files.join(' '));
  for (const f of files) {
    const n = read(f).split('\n').length - 1;
    assert.ok(n < 400, `${f}: ${n} lines`);
  }
});

test('the service worker caches every module the page imports at load', () => {
  const core = [...read('sw.js').matchAll(/^\s+'([^']+)',$/gm)].map((m) => m[1]);
  const seen = new Set();
  const walk = (f) => {
    if (seen.has(f)) return;
    seen.add(f);
    for (const m of read(f).matchAll(/^\s*(?:import|export)\s[^'"`;]*?from\s+'\.\/([^']+\.js)'/gm))
      if (!m[1].startsWith('pkg') && !m[1].startsWith('vendor/')) walk(m[1]);
  };
  walk('app.js');
  assert.ok(seen.size > 20, `${seen.size} modules reached from app.js`);
  const missing = [...seen].filter((f) => !core.includes(f));
  assert.deepEqual(missing, [], `imported at load but not in sw.js CORE: ${missing.join(', ')}`);
});
