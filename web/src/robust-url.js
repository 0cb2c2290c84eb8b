// The view's settings in the page's link (`map=`) and back, and an opened file's study put in the form.
// Methods of RobustView (robust.js), mixed into its prototype; `this` is the view.

import { N_AXES, N_DISTS } from './robust-util.js';

export const urlMethods = {
  /** Every map setting as typed (strings), for the page's link. */
  settings() {
    const $ = this.$;
    const v = (id) => $(id).value;
    const s = {
      mode: v('r-mode'),
      scenario: v('r-scenario'),
      laws: ['prc', 'dfc'].filter((l) => $(`r-law-${l}`).checked),
      metric: v('r-metric'),
    };
    if (s.mode === 'mc') {
      s.n = v('r-mc-n');
      s.seed = v('r-mc-seed');
      s.dists = [];
      for (let i = 0; i < N_DISTS; i++)
        if (v(`r-df${i}`)) s.dists.push([v(`r-df${i}`), v(`r-dk${i}`), v(`r-da${i}`), v(`r-db${i}`)]);
    } else {
      s.axes = [];
      for (let i = 0; i < N_AXES; i++)
        if (v(`r-f${i}`)) s.axes.push([v(`r-f${i}`), v(`r-from${i}`), v(`r-to${i}`), v(`r-n${i}`)]);
      if (this.grid?.axes?.length === 3 && this.iz) s.slice = this.iz;
    }
    return s;
  },

  /** The `map` value of the page's link ('' until a map setting is changed or came in a link). */
  linkParam() {
    return this.touched ? encodeURIComponent(JSON.stringify(this.settings())) : '';
  },

  changed() {
    this.touched = true;
    this.api.linkChanged?.();
  },

  /**
   * Puts the settings of a link's `map` value (URI-encoded JSON of `settings()`) into the form;
   * nothing is computed (the Compute button runs them). Values that do not fit are refused and
   * named in the status line.
   */
  restoreLink(param) {
    let s;
    const top = (text, bad) => {
      const t = this.$('r-link');
      t.textContent = text;
      t.hidden = false;
      t.classList.toggle('bad', bad);
    };
    try {
      s = JSON.parse(decodeURIComponent(param));
    } catch {
      s = null;
    }
    if (!s || typeof s !== 'object' || Array.isArray(s)) {
      const msg = "The link's map settings could not be read; the form shows the defaults.";
      top(msg, true);
      this.setState('idle', msg);
      return;
    }
    this.note('');
    const refused = this.applySettings(s);
    const why = refused.length ? ` (refused: ${refused.join(', ')})` : '';
    const msg = `settings from the link${why}; press ${this.$('r-run').textContent} to compute`;
    top(
      refused.length
        ? `The link's map settings were partly refused: ${refused.join(', ')} (the form keeps its value there).`
        : `The form holds the link's map settings; ${this.$('r-run').textContent} computes them.`,
      refused.length > 0,
    );
    this.setState('idle', msg);
    this.check();
  },

  /**
   * Puts settings in the shape of `settings()` (from a link, or from an opened file through
   * `MapJob.formSettings`) into the form, each value checked as it goes in; returns the values
   * refused (by name). Nothing is computed.
   */
  applySettings(s) {
    const $ = this.$;
    const refused = [];
    const str = (x) => typeof x === 'string' && x.length <= 40;
    const put = (id, value, what) => {
      const e = $(id);
      if (!str(value)) {
        refused.push(what);
        return;
      }
      if (e.tagName === 'SELECT' && ![...e.options].some((o) => o.value === value)) {
        refused.push(`${what}=${value}`);
        return;
      }
      if (e.tagName === 'INPUT' && !Number.isFinite(Number(value))) {
        refused.push(`${what}=${value}`);
        return;
      }
      e.value = value;
    };
    if (s.mode !== undefined) put('r-mode', s.mode, 'mode');
    if (s.scenario !== undefined) put('r-scenario', s.scenario, 'scenario');
    if (Array.isArray(s.laws)) for (const l of ['prc', 'dfc']) $(`r-law-${l}`).checked = s.laws.includes(l);
    const rows = (list, n, ids, what) => {
      if (!Array.isArray(list)) return;
      if (list.length > n) refused.push(`${what}s beyond ${n}`);
      for (let i = 0; i < n; i++) {
        const row = list[i];
        if (!row) {
          if (i) $(`${ids[0]}${i}`).value = '';
          continue;
        }
        if (!Array.isArray(row) || row.length !== ids.length) {
          refused.push(`${what} ${i + 1}`);
          continue;
        }
        ids.forEach((id, k) => put(`${id}${i}`, row[k], `${what} ${i + 1}`));
      }
    };
    rows(s.axes, N_AXES, ['r-f', 'r-from', 'r-to', 'r-n'], 'axis');
    rows(s.dists, N_DISTS, ['r-df', 'r-dk', 'r-da', 'r-db'], 'factor');
    if (s.n !== undefined) put('r-mc-n', s.n, 'n');
    if (s.seed !== undefined) put('r-mc-seed', s.seed, 'seed');
    for (let i = 0; i < N_DISTS; i++) $(`r-dk${i}`).dispatchEvent(new Event('change'));
    this.refreshMetrics();
    if (str(s.metric)) {
      if ([...$('r-metric').options].some((o) => o.value === s.metric)) $('r-metric').value = s.metric;
      else refused.push(`metric=${s.metric}`);
    }
    this.wantSlice = Number.isInteger(s.slice) ? s.slice : 0;
    this.enableRows();
    this.showMode();
    this.touched = true;
    return refused;
  },

  /**
   * After opening a map file: its study in the form (`MapJob.formSettings`, through the link's
   * checks, `applySettings`), so Compute recomputes it and the link carries it; the note says
   * what Compute does (the whole study for a shard) or why it cannot recompute the file.
   */
  fillForm(job, info) {
    let f;
    try {
      f = JSON.parse(job.formSettings());
    } catch (err) {
      this.note(`the form was not changed: ${err.message || err}`);
      return;
    }
    const why = [...f.why];
    const s = { mode: f.mode, laws: f.laws, metric: this.$('r-metric').value };
    if (f.scenario) s.scenario = f.scenario;
    else if (this.isLab(job.experiment())) s.scenario = 'lab';
    else why.unshift(f.experiment_why);
    if (f.mode === 'grid') s.axes = f.axes.map((a) => [a.factor, String(a.from), String(a.to), String(a.n)]);
    else {
      s.n = String(f.samples);
      s.seed = String(f.seed);
      s.dists = f.dists.map((d) => [d.factor, d.kind, String(d.a), String(d.b)]);
    }
    const refused = this.applySettings(s);
    this.refreshMetrics(this.cols); // the shown map's columns (the file's experiment)
    if (refused.length) why.push(`the form refused ${refused.join(', ')}`);
    this.changed();
    this.root.dataset.recompute = why.length ? 'no' : 'yes';
    const cells = `${this.total} ${this.mc ? 'runs' : 'cells'}`;
    this.note(
      why.length
        ? `The form cannot recompute this file: ${why.join('; ')}. It opened for viewing; ` +
            `${this.$('r-run').textContent} computes the form's settings` +
            `${s.scenario ? '' : ' on the experiment chosen above'}, not the file's.`
        : info.shard
          ? `The form holds the whole study of this shard (${cells}, not only shard ${info.shard.index + 1} of ` +
            `${info.shard.count}): ${this.$('r-run').textContent} computes all of it.`
          : `The form holds this file's study (${f.scenario ? f.scenario : 'the current lab settings'}, ${cells}): ` +
            `${this.$('r-run').textContent} recomputes it.`,
    );
  },

  /** Whether `experimentJson` (canonical, from a MapJob) is the lab's current experiment. */
  isLab(experimentJson) {
    try {
      const j = new this.api.MapJob(
        this.api.labExperiment(),
        JSON.stringify({ axes: [{ factor: 'm2', from: 1, to: 1, n: 1 }], laws: ['prc'] }),
      );
      const same = j.experiment() === experimentJson;
      j.free();
      return same;
    } catch {
      return false;
    }
  },
};
