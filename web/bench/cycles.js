// The page's static import graph and its cycles: `node bench/cycles.js [dir]` (default web/src).
// Reads every .js file's `import ... from './x.js'` and `export ... from './x.js'` (static, relative;
// `import('./x.js')`, the lazy tools module, is listed apart: it is not a load-time edge), prints
// each cycle once (as the shortest path back to its smallest module) and exits 1 if there is one.
// With ALLOW="a.js>b.js,..." the listed edges are not counted (a cycle kept on purpose, named).
import { readFileSync, readdirSync } from 'node:fs';
import { join, dirname, relative, basename, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
const root = process.argv[2] ? resolve(process.argv[2]) : join(here, '..', 'src');
const allowed = new Set((process.env.ALLOW || '').split(',').filter(Boolean));

const files = readdirSync(root).filter((f) => f.endsWith('.js'));
const graph = new Map();
const lazy = [];
for (const f of files) {
  const text = readFileSync(join(root, f), 'utf8');
  const deps = new Set();
  const staticRe = /^\s*(?:import|export)\s[^'"`;]*?from\s+['"](\.\/[^'"]+\.js)['"]/gm;
  const bare = /^\s*import\s+['"](\.\/[^'"]+\.js)['"]/gm;
  for (const re of [staticRe, bare])
    for (const m of text.matchAll(re)) {
      const to = relative(root, join(root, m[1]));
      if (!allowed.has(`${f}>${to}`)) deps.add(to);
    }
  for (const m of text.matchAll(/import\(\s*['"](\.\/[^'"]+\.js)['"]\s*\)/g)) lazy.push(`${f} -> ${basename(m[1])}`);
  graph.set(f, [...deps].filter((d) => files.includes(d)).sort());
}

// Every cycle through each module, by breadth-first search back to it; printed once per module set.
const seen = new Set();
const cycles = [];
for (const start of [...graph.keys()].sort()) {
  const prev = new Map([[start, null]]);
  const queue = [...graph.get(start).map((d) => [d, start])];
  for (const [n, from] of queue) if (!prev.has(n)) prev.set(n, from);
  let found = null;
  for (let i = 0; i < queue.length && !found; i++) {
    const [n] = queue[i];
    for (const d of graph.get(n) || []) {
      if (d === start) {
        found = n;
        break;
      }
      if (!prev.has(d)) {
        prev.set(d, n);
        queue.push([d, n]);
      }
    }
  }
  if (!found) continue;
  const path = [start];
  for (let n = found; n && n !== start; n = prev.get(n)) path.splice(1, 0, n);
  const key = [...path].sort().join(' ');
  if (seen.has(key)) continue;
  seen.add(key);
  cycles.push([...path, start].join(' -> '));
}
const edges = [...graph.values()].reduce((a, d) => a + d.length, 0);
console.log(`${files.length} modules, ${edges} static imports in ${relative(process.cwd(), root) || '.'}`);
if (lazy.length) console.log(`lazy imports (not load-time edges): ${lazy.join(', ')}`);
if (allowed.size) console.log(`edges left out (ALLOW): ${[...allowed].join(', ')}`);
for (const c of cycles) console.log(`cycle: ${c}`);
console.log(cycles.length ? `${cycles.length} cycle(s)` : 'no cycles');
process.exit(cycles.length ? 1 : 0);
