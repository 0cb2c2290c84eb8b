// The robustness map's summary table (the one `sea map` prints) and the hovered cell's details.
// Methods of RobustView (robust.js), mixed into its prototype; `this` is the view.

import { VERDICT_WORDS, fmt, tick, el } from './robust-util.js';

export const summaryMethods = {
  /** The summary table `sea map` prints (per law: runs, stable, percentiles), for the cells done. */
  drawSummary() {
    // While cells arrive, at most every 0.5 s (it reads every cell done); always at the end.
    const now = performance.now();
    if (this.state === 'running' && now - (this.summaryAt || 0) < 500) return;
    this.summaryAt = now;
    const box = this.$('r-summary');
    const metric = this.$('r-metric').value;
    let sum;
    try {
      sum = JSON.parse(this.job.summary(this.lines.filter((l) => l !== null).join('\n'), metric));
    } catch (err) {
      box.textContent = `summary: ${err.message || err}`;
      return;
    }
    const level = (q) => (this.mc ? `p${q}` : q === 0 ? 'min' : q === 100 ? 'max' : q === 50 ? 'median' : `p${q}`);
    const heads = [
      'law',
      'runs',
      'stable',
      'oscillates',
      'large error',
      'lin. unstable',
      'diverged',
      ...sum.levels.map(level),
    ];
    const spread = this.mc ? ' (percentiles, as sea map prints them)' : ' (spread over the grid, as sea map prints it)';
    const caption =
      `Verdict per cell, worst first: diverged; lin. unstable: bounded, but the linearised mismatched ` +
      `sampled loop has spectral radius ≥ 1; large error: rms error above the reference span ` +
      `(${fmt(this.job.referenceSpan())}); oscillates: steady-state peak to peak above 5 % of it; ` +
      `stable: none of these. ${metric} over the runs that did not diverge${spread}.`;
    const t = el(
      'table',
      { class: 'r-table', id: 'r-summary-table' },
      el('caption', { text: caption }),
      el('thead', {}, el('tr', {}, ...heads.map((h) => el('th', { scope: 'col', text: h })))),
    );
    const body = el('tbody');
    for (const r of sum.rows) {
      body.append(
        el(
          'tr',
          { 'data-law': r.law },
          el('th', { scope: 'row', text: r.law.toUpperCase() }),
          ...[r.runs, ...[...r.verdicts].reverse()].map((v) => el('td', { text: String(v) })),
          ...r.printed.map((v) => el('td', { text: v })),
        ),
      );
    }
    t.append(body);
    box.replaceChildren(t);
    box.dataset.text = sum.text;
  },

  describe(i) {
    const g = this.grid;
    if (this.mc) {
      const n = g.samples;
      const law = g.laws[Math.floor(i / n)];
      const line = this.lines[i];
      const scales = line ? JSON.parse(line).scales : [];
      return {
        law,
        at:
          `draw ${i % n}` +
          (scales.length ? `: ${g.factors.map(([f], k) => `${f} × ${fmt(scales[k])}`).join(', ')}` : ''),
      };
    }
    const law = g.laws[Math.floor(i / this.pts)];
    let rest = i % this.pts;
    const at = new Array(g.axes.length);
    for (let k = g.axes.length - 1; k >= 0; k--) {
      const n = g.axes[k].values.length;
      at[k] = rest % n;
      rest = Math.floor(rest / n);
    }
    return { law, at: g.axes.map((a, k) => `${a.factor} × ${tick(a.values[at[k]])}`).join(', ') };
  },

  show(i) {
    if (!this.job || i < 0 || i >= this.total) return;
    const { law, at } = this.describe(i);
    const metric = this.$('r-metric').value;
    const p = this.root.querySelector('#r-cell');
    if (this.lines[i] === null) {
      p.textContent = `${law.toUpperCase()} ${at}: not computed yet`;
      return;
    }
    const lin = this.value(i, 'linear_stable');
    const linear = lin === 1 ? 'stable' : lin === 0 ? 'unstable' : 'unknown';
    const verdict = VERDICT_WORDS[this.verdicts[this.value(i, 'verdict')]] || 'unknown';
    p.textContent =
      `${law.toUpperCase()} ${at}: ${metric} = ${fmt(this.value(i, metric))}, ` +
      `max |e| = ${fmt(this.value(i, 'max_abs_error'))}, ` +
      `steady-state e = ${fmt(this.value(i, 'steady_state_error'))}, ` +
      `steady-state p2p = ${fmt(this.value(i, 'steady_state_p2p'))}: ` +
      `${verdict} (${this.value(i, 'samples')} samples); ` +
      `linearised loop: spectral radius ${fmt(this.value(i, 'spectral_radius'))} (${linear}). ` +
      'Click to run it in the lab.';
    p.dataset.index = String(i);
  },
};
