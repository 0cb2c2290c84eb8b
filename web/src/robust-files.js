// Map files: open a sea-map/1 file, export the map as `sea map --out`'s JSON and `sea map --csv`'s CSV.
// Methods of RobustView (robust.js), mixed into its prototype; `this` is the view.

import { el } from './robust-util.js';

export const filesMethods = {
  /** Opens a sea-map/1 file's text: checked (a bad or cut file is an error message), drawn. */
  openText(text, name = 'map file') {
    if (this.state === 'running') return;
    let job;
    try {
      job = this.api.MapJob.openFile(text);
    } catch (err) {
      this.setState('error', `error: ${name}: ${err.message || err}`);
      return;
    }
    this.setJob(job, JSON.parse(job.experiment()).name || 'map');
    const c = job.opened();
    const nc = this.cols.length;
    const ls = c.lines ? c.lines.split('\n') : [];
    c.indices.forEach((idx, k) => {
      this.values.set(c.values.subarray(k * nc, (k + 1) * nc), idx * nc);
      this.lines[idx] = ls[k];
    });
    c.free();
    this.done = ls.length;
    const info = JSON.parse(job.openedInfo());
    this.opened = { name, ...info };
    const whole = info.shard === null;
    const what = !whole
      ? `shard ${info.shard.index + 1} of ${info.shard.count} (cells ${info.shard.from}..${info.shard.to}), ` +
        (info.complete ? 'complete' : 'INTERRUPTED: partial')
      : info.complete
        ? 'complete'
        : 'INTERRUPTED map: partial';
    this.root.dataset.complete = String(info.complete && whole);
    this.root.dataset.done = String(this.done);
    this.$('r-progress').max = String(this.total);
    this.$('r-progress').value = String(this.done);
    this.fillForm(job, info);
    this.setState(
      'opened',
      `opened ${name}: ${this.done} of ${this.total} ${this.mc ? 'runs' : 'cells'} (${what})` +
        (this.done === this.total
          ? ''
          : this.mc
            ? '; the runs not in the file are left out of the plots and the table'
            : '; grey cells are not in the file'),
    );
    this.draw();
  },

  /** The map file text (sea-map/1, `sea map --out`); partial (`"complete": false`) if cancelled;
   * an opened file's own text. */
  fileText() {
    const lines = this.lines.filter((l) => l !== null);
    return this.job.fileText(lines.join('\n'), lines.length === this.total);
  },

  csvText() {
    return this.job.csvText(this.lines.filter((l) => l !== null).join('\n'));
  },

  download(kind) {
    if (!this.job) return;
    const name = this.name || 'map';
    const [text, type, ext] =
      kind === 'json' ? [this.fileText(), 'application/json', 'json'] : [this.csvText(), 'text/csv', 'csv'];
    const url = URL.createObjectURL(new Blob([text], { type }));
    const a = el('a', { href: url, download: `${name}-${this.mc ? 'mc' : 'map'}.${ext}` });
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
  },
};
