// The Pool panel at the top of the Rig tab (issue 26, the server's pool: docs/server.md): the
// rigs of this server (GET /api/rigs) with their state, holder, session and last health check
// and a small plot of k over the checks (GET /api/rigs/{id}/health, a user's route: for signed-in
// users); "Watch" on any rig (the Rig
// tab below then shows it: rig.js `watch`); the queue (join for any rig of a kind or this rig,
// the place and the estimated wait refreshed every 2 s, leave); the session banner with its
// countdown, the 1-min warning announced; bookings (pool-book.js) and, for an admin, the admin
// part (pool-admin.js). A server without the pool's routes (404) serves one rig: the panel says
// so and the Rig tab works as before. The state logic is pool-model.js (unit-tested in node).
import * as M from './pool-model.js';
import { api, el, svg, button, scroller } from './pool-net.js';
import { Bookings } from './pool-book.js';
import { Admin } from './pool-admin.js';

const POLL_MS = 2000; // the brief's "refreshed every 2 s"
const SPARK = [90, 22]; // the k plot's size, px

export class Pool {
  /** `root`: the panel's element; `rig`: the Rig tab (rig.js), `token()`: the token field (null if empty). */
  constructor(root, rig, token) {
    this.root = root;
    this.rig = rig;
    this.token = token;
    this.mode = null;
    this.rigs = [];
    this.health = new Map(); // rig id -> {at, series} of the last health history read
    this.queue = null; // last GET /api/queue body
    this.queueStatus = null;
    this.view = M.queueView(null, Date.now());
    this.switched = null; // the session key the view already switched the watching for
    this.skew = 0; // the server's clock minus this browser's, ms (pool-model clockSkew)
    this.timer = 0;
    this.busy = false;
    this.build();
    this.bookings = new Bookings(this.bookBox, this);
    this.admin = new Admin(this.adminBox, this);
    this.body.append(this.admin.opener);
    this.clock = setInterval(() => this.renderBanner(), 1000);
  }

  build() {
    this.msg = el('span', { id: 'pool-msg', class: 'msg', role: 'status' });
    this.table = el('table', { id: 'pool-rigs', class: 'pool-rigs' });
    this.banner = el('p', { id: 'pool-banner', class: 'pool-banner', hidden: true });
    // Announced once per change (a countdown that spoke every second would drown the page).
    this.announce = el('p', { id: 'pool-announce', class: 'sr-only', 'aria-live': 'assertive' });
    this.place = el('p', { id: 'pool-place', class: 'msg' });
    this.target = el('select', { id: 'pool-target' });
    this.joinBtn = button('pool-join', 'Join queue', () => this.join());
    this.leaveBtn = button('pool-leave', 'Leave', () => this.leave());
    this.joinErr = el('span', { id: 'pool-err-join', class: 'err', role: 'status' });
    this.gate = el('p', { id: 'pool-gate', class: 'msg' });
    this.queueBox = el(
      'div',
      { class: 'pool-queue', id: 'pool-queue' },
      el('h3', { text: 'Queue' }),
      this.place,
      el('div', { class: 'pool-row' }, el('label', {}, 'For ', this.target), this.joinBtn, this.leaveBtn, this.joinErr),
      this.gate,
    );
    this.bookBox = el('div', { class: 'pool-bookings', id: 'pool-bookings' });
    this.adminBox = el('div', { class: 'pool-admin', id: 'pool-admin', hidden: true });
    this.body = el(
      'div',
      { class: 'pool-body', hidden: true },
      scroller(this.table, 'The rigs'),
      this.queueBox,
      this.bookBox,
      this.adminBox,
    );
    this.root.append(el('h2', {}, 'Pool ', this.msg), this.banner, this.announce, this.body);
  }

  /** The Rig tab is shown: read the pool now and every 2 s. */
  start() {
    if (this.mode === 'single') return;
    if (!this.timer) this.poll();
  }

  /** Reads the rigs (and the caller's place), renders, and polls again in 2 s (not on a one-rig server). */
  async poll() {
    if (this.mode === 'single') return; // a one-rig server: asked once
    clearTimeout(this.timer);
    this.timer = 0;
    if (!this.busy) {
      this.busy = true;
      try {
        await this.refresh();
      } finally {
        this.busy = false;
      }
    }
    // not while the Simulation tab is shown (rig.js show() starts again)
    if (this.mode !== 'single' && !this.root.closest('[hidden]')) this.timer = setTimeout(() => this.poll(), POLL_MS);
  }

  async refresh() {
    const token = this.token();
    const r = await api('api/rigs', { token });
    const { mode, why } = M.poolMode(r.status);
    this.mode = mode;
    this.root.dataset.mode = mode;
    this.body.hidden = mode !== 'pool';
    if (mode !== 'pool') {
      this.msg.textContent = r.status === 0 ? `could not reach the server: ${M.errorText(0, r.body)}` : why;
      this.banner.hidden = true;
      return;
    }
    this.rigs = Array.isArray(r.body) ? r.body : [];
    this.msg.textContent = `${this.rigs.length} rig${this.rigs.length === 1 ? '' : 's'}`;
    await this.readQueue(token);
    this.renderRigs();
    this.renderQueue();
    this.bookings.tokenChanged(token);
    this.admin.tokenChanged(token);
    this.readHealth(token);
  }

  /** The caller's place (not asked without a token or for a viewer's: the server has no caller). */
  async readQueue(token) {
    if (token !== this.queueToken) {
      this.queueToken = token;
      this.queueStatus = null;
      this.queue = null;
    }
    // asked once per token when the answer is 401 (no caller) or 404 (a server without the queue)
    if (!token || this.queueStatus === 401 || this.queueStatus === 404) return;
    const q = await api('api/queue', { token });
    this.skew = M.clockSkew(q.date, q.sent, Date.now());
    this.queueStatus = q.status;
    this.queue = q.ok ? q.body : null;
    if (!q.ok && q.status !== 401 && q.status !== 404)
      this.joinErr.textContent = `could not read the queue: ${M.errorText(q.status, q.body)}`;
  }

  /** The health history of each rig whose last check changed since it was read (a user's route:
   * read only with a token the server has a caller for; others see the last check's line). */
  async readHealth(token) {
    if (this.queueStatus !== 200) return;
    for (const r of this.rigs) {
      const at = r.health?.at_ms ?? null;
      if (at == null || this.health.get(r.id)?.at === at) continue;
      this.health.set(r.id, { at, series: null });
      const h = await api(`api/rigs/${encodeURIComponent(r.id)}/health`, { token });
      if (h.ok) {
        this.health.set(r.id, { at, series: M.kSeries(h.body) });
        this.renderRigs();
      } else this.health.delete(r.id);
    }
  }

  /** Who the caller is, for "(you)": the token's name if signed, else the name this page connected with. */
  me() {
    const c = M.tokenClaims(this.token());
    return c?.name ?? null;
  }

  /** The server's time now, ms (the countdowns are of its clock). */
  now() {
    return Date.now() + this.skew;
  }

  watching() {
    return M.watchedRig(this.rig.rigId, this.rig.status);
  }

  renderRigs() {
    const rows = M.rigRows(this.rigs, { now: this.now(), watching: this.watching(), me: this.me() });
    const head = ['Rig', 'Kind', 'State', 'Holder', 'Session', 'Last health check', ''];
    this.table.replaceChildren(
      el('caption', { text: 'The rigs of this server: watching any of them is open to everyone' }),
      el('tr', {}, ...head.map((h) => el('th', { scope: 'col', text: h }))),
    );
    for (const r of rows) {
      const watch = button(`pool-watch-${r.id}`, r.watching ? 'Watching' : 'Watch', () => this.watch(r.id), {
        'data-rig': r.id,
        'aria-pressed': String(r.watching),
        'aria-label': `${r.watching ? 'Watching' : 'Watch'} ${r.id}`, // the visible word first (axe)
      });
      const acts = el('td', { class: 'pool-acts' }, watch, ...this.admin.rigButtons(r.id, r.state));
      this.table.append(
        el(
          'tr',
          { 'data-rig': r.id, 'data-state': r.state, class: r.watching ? 'watching' : null },
          el('th', { scope: 'row', text: r.id }),
          el('td', { text: r.kind }),
          el(
            'td',
            {},
            el('span', { class: `pool-state ${r.cls}`, 'data-state': r.state, title: r.explain, text: r.word }),
            el('span', { class: 'pool-explain', text: ` ${r.explain}` }),
          ),
          el('td', { text: r.holder }),
          el('td', { text: r.session }),
          this.healthCell(r),
          acts,
        ),
      );
    }
    // the join choices follow the pool: any rig of each kind, or the watched rig
    const cur = this.target.value;
    const opts = M.kinds(this.rigs).map((k) => [`kind:${k}`, `any ${k} rig`]);
    const w = this.watching();
    if (w && this.rigs.some((x) => x.id === w)) opts.push([`rig:${w}`, `this rig (${w})`]);
    this.target.replaceChildren(...opts.map(([v, t]) => el('option', { value: v, text: t })));
    if (opts.some(([v]) => v === cur)) this.target.value = cur;
    this.bookings.targets(opts);
  }

  healthCell(r) {
    const td = el('td', { class: 'pool-health', 'data-verdict': r.verdict }, el('span', { text: r.health }));
    const s = this.health.get(r.id)?.series;
    if (!s) return td;
    const p = M.sparkPaths(s, SPARK[0], SPARK[1]);
    const fig = el('span', { class: 'pool-spark', 'data-checks': String(s.v.length) });
    if (p)
      fig.append(
        svg(
          'svg',
          {
            width: String(SPARK[0]),
            height: String(SPARK[1]),
            viewBox: `0 0 ${SPARK[0]} ${SPARK[1]}`,
            role: 'img',
            'aria-label': `${r.id}: ${s.summary}`,
          },
          svg('title', {}, s.summary),
          ...(p.band ? [svg('path', { d: p.band, class: 'band' })] : []),
          svg('path', { d: p.line, class: 'line' }),
        ),
      );
    fig.append(el('span', { class: 'pool-spark-text', text: s.summary }));
    td.append(fig);
    return td;
  }

  /** Watch `id` in the Rig tab below (the URL follows). */
  watch(id) {
    this.rig.watch(id);
    this.renderRigs();
  }

  /** Whether this page holds the operator lock of rig `id`. */
  holding(id) {
    const s = this.rig.status;
    const h = s?.control?.holder;
    return this.rig.role === 'operator' && !!h && h.id === this.rig.clientId && this.watching() === id;
  }

  renderQueue() {
    const token = this.token();
    const gate = M.joinGate({ token, role: this.rig.role, queueStatus: this.queueStatus });
    const prev = this.view;
    const v = M.queueView(this.queue, this.now(), { holding: this.holding(this.queue?.rig) });
    this.view = v;
    this.queueBox.dataset.state = v.state;
    this.place.textContent = gate.may ? v.text : '';
    this.gate.textContent = gate.why;
    this.gate.hidden = gate.may;
    this.joinBtn.disabled = !gate.may || v.state !== 'none' || !this.target.value;
    this.joinBtn.title = !gate.may ? gate.why : v.state !== 'none' ? 'you have a place already' : '';
    this.leaveBtn.disabled = !gate.may || v.state === 'none';
    this.leaveBtn.textContent = v.state === 'bound' ? 'End my session' : 'Leave';
    const say = M.announcement(prev, v);
    if (say) this.announce.textContent = say;
    // bound: watch the bound rig, with this token (once per session: the user may look elsewhere)
    if (v.state === 'bound' && this.switched !== v.key) {
      this.switched = v.key;
      this.rig.watch(v.watch); // names it in the link; reconnects only if another rig was shown
    }
    this.renderBanner();
  }

  renderBanner() {
    if (this.view.state !== 'bound') {
      this.banner.hidden = true;
      this.banner.textContent = '';
      return;
    }
    const v = M.queueView(this.queue, this.now(), { holding: this.holding(this.queue?.rig) });
    if (v.warn && !this.view.warn) {
      this.announce.textContent = M.announcement(this.view, v);
      this.view = v;
    }
    this.banner.hidden = false;
    this.banner.textContent = v.banner;
    this.banner.classList.toggle('warn', v.warn);
    this.banner.dataset.warn = v.warn ? '1' : '0';
  }

  async join() {
    this.joinErr.textContent = '';
    const body = M.joinBody(this.target.value);
    if (!body) return;
    const r = await api('api/queue', { token: this.token(), method: 'POST', body });
    if (!r.ok) {
      this.joinErr.textContent = M.errorText(r.status, r.body);
      return;
    }
    this.queue = { state: 'waiting', ...r.body, queue_len: this.queue?.queue_len };
    this.renderQueue();
    this.poll();
  }

  async leave() {
    this.joinErr.textContent = '';
    const r = await api('api/queue', { token: this.token(), method: 'DELETE' });
    if (!r.ok) this.joinErr.textContent = M.errorText(r.status, r.body);
    this.poll();
  }
}
