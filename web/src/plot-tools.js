// The bar above the live plots: add a plot of any telemetry column against time or another
// column (XY), the delta cursors, and opened CSVs (this lab's export, `sea run --out`, a server
// run from `GET api/runs/{id}.csv`) overlaid on the plots. Its state outlives a restart: the
// page passes `options()` to every new `Plots`.
import { parseCsv } from './plot-extra.js';

const $ = (id) => document.getElementById(id);

export class PlotTools {
  /** `plots()`: the current Plots (or null); `names`: the telemetry columns; `changed()`: rebuild the plots. */
  constructor({ plots, names, changed }) {
    this.plots = plots;
    this.changed = changed;
    this.custom = [];
    this.overlays = [];
    this.cursors = { on: false, a: null, b: null, next: 'a' };
    const opt = (v, t = v) => {
      const o = document.createElement('option');
      o.value = v;
      o.textContent = t;
      return o;
    };
    $('pt-y').replaceChildren(...names.filter((n) => n !== 't').map((n) => opt(n)));
    $('pt-x').replaceChildren(opt('t', 'time t'), ...names.filter((n) => n !== 't').map((n) => opt(n)));
    $('pt-y').value = 'q1_true';
    $('pt-add').addEventListener('click', () => this.add($('pt-x').value, $('pt-y').value));
    $('pt-cursors').addEventListener('change', (ev) => {
      this.cursors.on = ev.target.checked;
      this.cursorsMoved();
    });
    for (const k of ['a', 'b']) {
      $(`pt-${k}`).addEventListener('change', (ev) => {
        const v = ev.target.value.trim() === '' ? null : Number(ev.target.value);
        if (v !== null && !Number.isFinite(v)) {
          this.msg(`cursor ${k.toUpperCase()}: "${ev.target.value}" is not a time in s`);
          return;
        }
        this.cursors[k] = v;
        if (v !== null && !this.cursors.on) {
          this.cursors.on = true;
          $('pt-cursors').checked = true;
        }
        this.cursorsMoved();
      });
    }
    $('pt-csv').addEventListener('change', async (ev) => {
      const f = ev.target.files[0];
      ev.target.value = '';
      if (f) this.overlayText(await f.text(), f.name);
    });
    $('pt-clear').addEventListener('click', () => {
      this.overlays = [];
      $('pt-clear').hidden = true;
      this.msg('overlays cleared');
      this.changed();
    });
    $('pt-run-overlay').addEventListener('click', () => this.overlayRun($('pt-runs').value));
  }

  /** What a new Plots takes from here. */
  options() {
    return {
      custom: this.custom,
      overlays: this.overlays,
      cursors: this.cursors,
      onCursors: () => this.showCursors(),
      onRemove: (c) => this.remove(c),
    };
  }

  msg(text) {
    $('pt-msg').textContent = text;
  }

  add(x, y) {
    if (x === y) {
      this.msg('pick two different columns for an XY plot');
      return;
    }
    if (this.custom.some((c) => c.x === x && c.y === y)) {
      this.msg(`${y} against ${x} is already plotted`);
      return;
    }
    this.custom.push({ x, y });
    this.msg(`added ${y} against ${x === 't' ? 'time' : x} (the run so far, from the lab's history)`);
    this.changed(true);
  }

  remove(c) {
    this.custom = this.custom.filter((x) => x !== c);
    this.changed(true);
  }

  /** The cursors moved (a click on a plot, the fields, the checkbox): redraw and show the readout. */
  cursorsMoved() {
    this.showCursors();
    this.plots()?.cursorsChanged();
  }
  showCursors() {
    for (const k of ['a', 'b']) {
      const v = this.cursors[k];
      $(`pt-${k}`).value = v == null ? '' : String(v);
    }
    $('pt-cursors').checked = this.cursors.on;
  }

  /** Reads a telemetry CSV and overlays it on the live plots (and on the plots of later runs). */
  overlayText(text, name) {
    let csv;
    try {
      csv = parseCsv(text);
    } catch (err) {
      this.msg(`${name}: ${err.message}`);
      return false;
    }
    const ov = { name, cols: csv.cols };
    this.overlays.push(ov);
    const n = this.plots() ? this.plots().addOverlay(ov) : 0;
    $('pt-clear').hidden = false;
    const t = csv.cols.t;
    const span = csv.rows ? `${t[0]}…${t[csv.rows - 1]} s` : 'no rows';
    this.msg(
      n
        ? `overlaid ${name} (${csv.rows} rows, ${span}) on ${n} series`
        : `${name}: none of its columns is on the plots`,
    );
    $('plots').dataset.overlays = String(this.overlays.length);
    return n > 0;
  }

  /** `?rig=` for the watched rig of a pool server (run ids are unique per rig only), or ''. */
  rigQuery() {
    const rig = this.rig?.() || null;
    return rig ? `?rig=${encodeURIComponent(rig)}` : '';
  }

  /**
   * The server's runs (when it serves the page): listed in the bar, overlaid on demand. `rig`
   * names the watched rig of a pool server (null: the server's default).
   */
  async listRuns(token = () => null, rig = this.rig || (() => null)) {
    this.token = token;
    this.rig = rig;
    try {
      const t = token();
      const r = await fetch(`api/runs${this.rigQuery()}`, {
        cache: 'no-store',
        headers: t ? { Authorization: `Bearer ${t}` } : {},
      });
      if (!r.ok) throw new Error(`HTTP ${r.status}`);
      const runs = await r.json();
      $('pt-runs').replaceChildren(
        ...runs.slice(0, 50).map((run) => {
          const o = document.createElement('option');
          o.value = run.id;
          const at = new Date(run.started_unix_ms).toISOString().slice(0, 19).replace('T', ' ');
          o.textContent = `${run.experiment} ${at} (${run.samples} samples)`;
          return o;
        }),
      );
      $('pt-runs-box').hidden = runs.length === 0;
      $('pt-runs-box').dataset.count = String(runs.length);
    } catch (err) {
      this.msg(`could not list the server's runs: ${err.message || err}`);
    }
  }

  async overlayRun(id) {
    if (!id) return;
    const t = this.token?.();
    this.msg(`reading run ${id}…`);
    try {
      const headers = t ? { Authorization: `Bearer ${t}` } : {};
      const r = await fetch(`api/runs/${encodeURIComponent(id)}.csv${this.rigQuery()}`, { cache: 'no-store', headers });
      if (!r.ok) throw new Error(`HTTP ${r.status}`);
      this.overlayText(await r.text(), `run ${id}`);
    } catch (err) {
      this.msg(`could not read run ${id}: ${err.message || err}`);
    }
  }
}
