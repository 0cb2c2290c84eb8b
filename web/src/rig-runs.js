// The Rig tab's list of past runs (the server's recordings, `GET /api/runs`, newest first:
// docs/server.md) with their downloads (CSV and MCAP of the samples, JSON of the settings), and
// a link that opens the live rig in Foxglove (`/ws/foxglove`, docs/telemetry.md). Refreshed on
// connect, when a run ends and on demand; a run's Replay button sends a `sea-replay` event
// (replay.js opens the replay beside its prediction). Nothing here talks to the drive.

const MAX_ROWS = 50;

function el(tag, attrs = {}, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs))
    if (k === 'text') e.textContent = v;
    else e.setAttribute(k, v);
  e.append(...kids);
  return e;
}

/**
 * Foxglove's web app on this server's live endpoint (its documented `ds` / `ds.url` link). The
 * link never carries a token: it is opened on a third party's site, whose server sees the whole
 * address. `ws` is the endpoint as shown to the user (`?token=` with a placeholder when the lab
 * wants a token: they add their viewer token in Foxglove's connection dialog).
 */
export function foxgloveLink(loc, withToken = false) {
  const ws = new URL('ws/foxglove', loc.href);
  ws.protocol = loc.protocol === 'https:' ? 'wss:' : 'ws:';
  ws.hash = '';
  ws.search = '';
  const app = new URL('https://app.foxglove.dev/~/view');
  app.searchParams.set('ds', 'foxglove-websocket');
  app.searchParams.set('ds.url', ws.href);
  return { app: app.href, ws: withToken ? `${ws.href}?token=YOUR_VIEWER_TOKEN` : ws.href };
}

const utc = (ms) => (Number.isFinite(ms) ? `${new Date(ms).toISOString().slice(0, 19).replace('T', ' ')}` : '–');

export class RunList {
  /** `root`: the element to fill; `token()`: the token field's value (null if empty); `rig()`: the
   * watched rig of a pool server (null: the server's default). */
  constructor(root, token, rig = () => null) {
    this.root = root;
    this.token = token;
    this.rig = rig;
    this.seq = 0;
    const fox = el('a', {
      id: 'rig-foxglove',
      target: '_blank',
      rel: 'noopener',
      text: 'Open the live rig in Foxglove',
    });
    const wsUrl = el('code', { id: 'rig-foxglove-ws' });
    this.refreshBtn = el('button', { type: 'button', id: 'rig-runs-refresh', text: 'Refresh' });
    this.msg = el('span', { id: 'rig-runs-msg', class: 'msg', role: 'status' });
    this.table = el('table', { id: 'rig-runs', class: 'rig-runs' });
    root.append(
      el('h3', { text: 'Live in Foxglove' }),
      el(
        'p',
        { class: 'msg' },
        fox,
        " (Foxglove's web app, read-only: it cannot command the rig). Or in Foxglove or PlotJuggler: Open connection → Foxglove WebSocket → ",
        wsUrl,
        '; the layout is docs/foxglove-layout.json.',
      ),
      el('h3', {}, 'Past runs ', this.refreshBtn, ' ', this.msg),
      el(
        'div',
        {
          class: 'rig-runs-wrap',
          role: 'region',
          'aria-label': 'Past runs (the table scrolls sideways on a narrow screen)',
          tabindex: '0',
        },
        this.table,
      ),
    );
    this.fox = fox;
    this.wsUrl = wsUrl;
    this.refreshBtn.addEventListener('click', () => this.refresh());
    this.link();
  }

  /** The Foxglove link, and the endpoint with a token placeholder if a token is entered. */
  link() {
    const l = foxgloveLink(location, Boolean(this.token()));
    this.fox.href = l.app;
    this.wsUrl.textContent = l.ws;
  }

  /** `path` with the watched rig (`rig=`) and the non-empty `extra` parameters. */
  url(path, extra = {}) {
    const p = new URLSearchParams();
    if (this.rig()) p.set('rig', this.rig());
    for (const [k, v] of Object.entries(extra)) if (v) p.set(k, v);
    const s = p.toString();
    return s ? `${path}?${s}` : path;
  }

  /** Reads `api/runs` and fills the table (a newer refresh wins over a slower older one). */
  async refresh() {
    const seq = ++this.seq;
    this.link();
    this.msg.textContent = 'reading the runs…';
    this.root.dataset.state = 'loading';
    const t = this.token();
    try {
      const r = await fetch(this.url('api/runs'), {
        cache: 'no-store',
        headers: t ? { Authorization: `Bearer ${t}` } : {},
      });
      if (!r.ok)
        throw new Error(
          r.status === 401 ? 'the server wants the viewer token (enter it above and connect)' : `HTTP ${r.status}`,
        );
      const runs = await r.json();
      if (seq !== this.seq) return;
      this.show(runs, r.headers.get('x-sea-runs-used-bytes'), r.headers.get('x-sea-runs-budget-bytes'));
    } catch (err) {
      if (seq !== this.seq) return;
      this.msg.textContent = `could not read the runs: ${err.message || err}`;
      this.root.dataset.state = 'error';
    }
  }

  /** After a run ends: refresh until the server's list has that run's end (its recorder writes
   * the summary a moment after `run_ended`), at most five tries, 400 ms apart. */
  async refreshUntilEnded(runId, tries = 5) {
    await this.refresh();
    const row = this.table.querySelector(`tr[data-run="${CSS.escape(runId)}"]`);
    if ((!row || row.dataset.ended !== '1') && tries > 1)
      setTimeout(() => this.refreshUntilEnded(runId, tries - 1), 400);
  }

  show(runs, used, budget) {
    const t = this.token();
    this.table.replaceChildren(
      el(
        'tr',
        {},
        ...['started (UTC)', 'experiment', 'ended', 'samples', 'operator', 'files'].map((h) => el('th', { text: h })),
      ),
    );
    for (const run of runs.slice(0, MAX_ROWS)) {
      const base = `api/runs/${encodeURIComponent(run.id)}`;
      const files = el('td', {});
      const replay = el('button', { type: 'button', class: 'rig-run-replay', text: 'Replay' });
      replay.addEventListener('click', () =>
        replay.dispatchEvent(new CustomEvent('sea-replay', { bubbles: true, detail: { id: run.id } })),
      );
      files.append(replay, ' ');
      for (const ext of ['csv', 'mcap', 'json'])
        files.append(
          el('a', {
            href: this.url(`${base}.${ext}`, { token: t }),
            download: `${run.id}.${ext}`,
            'data-ext': ext,
            text: ext.toUpperCase(),
          }),
          ' ',
        );
      const secs =
        run.ended_unix_ms && run.started_unix_ms
          ? ` after ${((run.ended_unix_ms - run.started_unix_ms) / 1000).toFixed(1)} s`
          : '';
      this.table.append(
        el(
          'tr',
          { 'data-run': run.id, 'data-ended': run.end_reason ? '1' : '0' },
          el('td', { text: utc(run.started_unix_ms) }),
          el('td', { text: run.experiment, title: run.description || '' }),
          el('td', { text: run.end_reason ? `${run.end_reason}${secs}` : 'running (or the server stopped)' }),
          el('td', { text: String(run.samples) }),
          el('td', { text: run.operator }),
          files,
        ),
      );
    }
    const mb = (b) => (Number(b) / 1048576).toFixed(1);
    this.msg.textContent = `${runs.length} run${runs.length === 1 ? '' : 's'}${runs.length > MAX_ROWS ? ` (the newest ${MAX_ROWS} shown)` : ''}${used != null && budget != null ? `, ${mb(used)} of ${mb(budget)} MB kept (the oldest are deleted past it)` : ''}`;
    this.root.dataset.state = 'done';
    this.root.dataset.count = String(runs.length);
  }
}
