// Robustness view: a map of a tracking metric over truth-plant mismatch (one to three factors; a
// third axis is shown one slice at a time) or a Monte Carlo study (a distribution per factor, N
// draws, a seed), PRC and DFC side by side, computed in navigator.hardwareConcurrency web workers
// (robust-worker.js, one wasm instance each; cells handed out in chunks) with sea-core's
// map::grid_cell / map::monte_carlo_cell, so the numbers are `sea map`'s. The heat map fills in as
// cells arrive (log colour scale with a legend, diverged cells hatched, the stability boundary
// drawn as `sea map --plot` draws it); a Monte Carlo study shows the summary table `sea map` prints
// (same function, sea_experiment::map_file::summary_rows) and a histogram and ECDF of the metric per
// law. Hovering shows a cell, clicking runs it live in the lab with its PRC and DFC twins; the map
// exports as the sea-map/1 JSON of `sea map --out` (same bytes) and the CSV of `sea map --csv`; a
// map file (`sea map --out`, `sea map merge`, a shard, this view's export) opens and draws; the
// settings are in the page's link (`map=`).
//
// One module per job, mixed into RobustView's prototype: robust-form.js (the form and its checks),
// robust-pool.js (the workers), robust-heatmap.js (the heat map), robust-mc.js (the Monte Carlo
// histogram and ECDF), robust-summary.js (the summary table and the hovered cell), robust-files.js
// (map files), robust-url.js (the link's `map=` settings); shared helpers in robust-util.js. Each
// imports only robust-util.js (a leaf), never robust.js.

import { MAX_POINTS } from './robust-util.js';
import { formMethods } from './robust-form.js';
import { urlMethods } from './robust-url.js';
import { poolMethods } from './robust-pool.js';
import { filesMethods } from './robust-files.js';
import { heatmapMethods } from './robust-heatmap.js';
import { mcMethods } from './robust-mc.js';
import { summaryMethods } from './robust-summary.js';

export { colour, userWords, niceTicks, stairNearest } from './robust-util.js';

export class RobustView {
  /**
   * @param root the section to fill
   * @param api {MapJob, scenarios(): string, scenario(name): string, labExperiment(): string,
   *   runCell(experimentJson, what), link(): string (the link's `map` value, '' if none),
   *   linkChanged() (the settings changed: rewrite the page's link)}
   */
  constructor(root, api) {
    this.root = root;
    this.api = api;
    this.job = null;
    this.workers = [];
    this.state = 'idle';
    this.touched = false;
    // Most stable runs drawn as ECDF points (above, the curve only; every run stays reachable
    // through the hit area either way). A setting so a test can use a small threshold.
    this.maxPoints = MAX_POINTS;
    this.build();
    const link = api.link?.();
    if (link) this.restoreLink(link);
  }

  run(i) {
    if (!this.job || i < 0 || i >= this.total) return;
    const { law, at } = this.describe(i);
    let json;
    try {
      json = this.job.cellExperiment(i);
    } catch (err) {
      this.$('r-status').textContent = `error: ${err.message || err}`;
      return;
    }
    this.api.runCell(json, `robustness ${this.mc ? 'Monte Carlo run' : 'map cell'} ${law.toUpperCase()} ${at}`);
  }

  key(ev) {
    if (!this.job) return;
    if (ev.key === 'Enter' || ev.key === ' ') {
      ev.preventDefault();
      this.run(this.focus);
      return;
    }
    if (this.mc) {
      // Along the CDF points: left/right within a law, up/down to the other law.
      const per = this.mcPer || [];
      if (!per.some((p) => p.length)) return;
      let k = this.mcRank?.[this.focus] ?? -1;
      let li = k < 0 ? per.findIndex((p) => p.length) : Math.floor(this.focus / this.grid.samples);
      if (ev.key === 'ArrowRight') k = Math.min(per[li].length - 1, k + 1);
      else if (ev.key === 'ArrowLeft') k = Math.max(0, k - 1);
      else if (ev.key === 'ArrowUp' || ev.key === 'ArrowDown') {
        // The other law's run at the same CDF level.
        const other = per.findIndex((p, j) => j !== li && p.length);
        if (other >= 0) {
          k = Math.min(per[other].length - 1, Math.round(((k + 1) / per[li].length) * per[other].length) - 1);
          k = Math.max(0, k);
          li = other;
        }
      } else return;
      ev.preventDefault();
      this.mark(per[li][k][1]);
      this.show(this.focus);
      return;
    }
    if (!this.rects) return;
    const { nx, ny, pts } = this;
    const laws = this.grid.laws.length;
    let li = Math.floor(this.focus / pts);
    const cell = Math.floor((this.focus % pts) / this.nz);
    let ix = Math.floor(cell / ny),
      iy = cell % ny;
    if (ev.key === 'ArrowRight') {
      if (ix + 1 < nx) ix++;
      else if (li + 1 < laws) {
        ix = 0;
        li++;
      }
    } else if (ev.key === 'ArrowLeft') {
      if (ix > 0) ix--;
      else if (li > 0) {
        ix = nx - 1;
        li--;
      }
    } else if (ev.key === 'ArrowUp') iy = Math.min(ny - 1, iy + 1);
    else if (ev.key === 'ArrowDown') iy = Math.max(0, iy - 1);
    else return;
    ev.preventDefault();
    this.focus = this.idx(li, ix, iy);
    const r = this.rects.get(this.focus);
    for (const k of ['x', 'y', 'width', 'height']) this.focusRect.setAttribute(k, r.getAttribute(k));
    this.focusRect.setAttribute('visibility', 'visible');
    this.show(this.focus);
  }
}

Object.assign(
  RobustView.prototype,
  formMethods,
  urlMethods,
  poolMethods,
  filesMethods,
  heatmapMethods,
  mcMethods,
  summaryMethods,
);
