// Unit test (Node, no browser) of robust.js's stairNearest, the ECDF hit area's search: on random
// staircases (x non-decreasing, y non-increasing; with runs of equal x, as on a steep CDF, and
// of nearly equal y) it returns a point as near to the query as the brute-force nearest is.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { stairNearest } from '../src/robust.js';

function rng(seed) {
  let s = seed >>> 0;
  return () => {
    s = (s * 1664525 + 1013904223) >>> 0;
    return s / 2 ** 32;
  };
}

test('stairNearest equals the brute-force nearest on random staircases', () => {
  const r = rng(12);
  for (let trial = 0; trial < 300; trial++) {
    const n = 1 + Math.floor(r() * 200);
    const xs = new Float64Array(n),
      ys = new Float64Array(n);
    let x = r() * 10,
      y = 300;
    for (let k = 0; k < n; k++) {
      if (r() < 0.6) x += r() < 0.5 ? 0 : r() * 20; // equal x half the time: a vertical step
      y -= r() < 0.3 ? 0 : r() * 3;
      xs[k] = x;
      ys[k] = y;
    }
    for (let q = 0; q < 20; q++) {
      const px = r() * 400 - 50,
        py = r() * 400 - 50;
      const d = (k) => (xs[k] - px) ** 2 + (ys[k] - py) ** 2;
      let want = 0;
      for (let k = 1; k < n; k++) if (d(k) < d(want)) want = k;
      const got = stairNearest(xs, ys, px, py);
      assert.ok(got >= 0 && got < n);
      assert.equal(d(got), d(want), `trial ${trial} query ${q}: index ${got}, brute force ${want}`);
    }
  }
  assert.equal(stairNearest(new Float64Array(0), new Float64Array(0), 1, 1), -1);
});
