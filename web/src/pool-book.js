// The Pool panel's bookings: the caller's booked slots (an admin's: everyone's) from GET
// /api/bookings, a form to book one (any rig of a kind, or one rig; the start in local time,
// shown with UTC; the slot's length is the group's session), the server's refusal beside the
// field it is about, and cancel. Read when the token changes and after every change.
import * as M from './pool-model.js';
import { api, el, button, scroller } from './pool-net.js';

export class Bookings {
  /** `root`: the element to fill; `pool`: the Pool panel (its token and join gate). */
  constructor(root, pool) {
    this.root = root;
    this.pool = pool;
    this.token = undefined; // the token the list was read with
    this.key = undefined;
    this.target = el('select', { id: 'pool-book-target' });
    const soon = Math.ceil((Date.now() + 3_600_000) / 900_000) * 900_000; // the next quarter hour after an hour
    this.start = el('input', { id: 'pool-book-start', type: 'datetime-local', value: M.localInput(soon) });
    this.utc = el('span', { id: 'pool-book-utc', class: 'msg' });
    this.err = el('span', { id: 'pool-book-err', class: 'err', role: 'status' });
    this.book = button('pool-book', 'Book', () => this.submit());
    this.msg = el('span', { id: 'pool-book-msg', class: 'msg', role: 'status' });
    this.table = el('table', { id: 'pool-book-list', class: 'pool-table' });
    this.form = el(
      'div',
      { class: 'pool-row' },
      el('label', {}, 'Book ', this.target),
      el('label', {}, 'starting (your time) ', this.start),
      this.utc,
      this.book,
      this.err,
    );
    root.append(el('h3', {}, 'Bookings ', this.msg), this.form, scroller(this.table, 'Bookings'));
    this.start.addEventListener('input', () => this.showUtc());
    this.target.addEventListener('change', () => this.clearErr());
    this.showUtc();
  }

  clearErr() {
    this.err.textContent = '';
    this.start.removeAttribute('aria-invalid');
    this.target.removeAttribute('aria-invalid');
  }

  /** The start as UTC beside the field (what the server stores). */
  showUtc() {
    const ms = new Date(this.start.value).getTime();
    this.utc.textContent = Number.isFinite(ms) ? `= ${M.utc(ms)}` : '';
    this.clearErr();
  }

  /** The choices: the Pool panel's join choices ([value, text]). */
  targets(opts) {
    const cur = this.target.value;
    this.target.replaceChildren(...opts.map(([v, t]) => el('option', { value: v, text: t })));
    if (opts.some(([v]) => v === cur)) this.target.value = cur;
  }

  /** The token may have changed: read the list again if it did. */
  tokenChanged(token) {
    const key = `${token}|${this.pool.queueStatus}`; // a token and whether the server has a caller for it
    if (key === this.key) return;
    this.key = key;
    this.token = token;
    this.refresh();
  }

  gate() {
    const p = this.pool;
    return M.joinGate({ token: this.token, role: p.rig.role, queueStatus: p.queueStatus });
  }

  async refresh() {
    const g = this.gate();
    this.book.disabled = !g.may;
    this.book.title = g.why;
    this.form.hidden = !g.may;
    if (!g.may || !this.token) {
      this.table.replaceChildren();
      this.msg.textContent = g.why ? 'to book, enter your token' : '';
      return;
    }
    const token = this.token;
    const r = await api('api/bookings', { token });
    if (token !== this.token) return;
    if (!r.ok) {
      this.msg.textContent = r.status === 401 ? '' : `could not read the bookings: ${M.errorText(r.status, r.body)}`;
      if (r.status === 401) {
        this.form.hidden = true;
        this.table.replaceChildren();
      }
      return;
    }
    this.show(r.body);
  }

  show(list) {
    const rows = M.bookingRows(list, Date.now());
    const admin = this.pool.admin?.isAdmin;
    this.msg.textContent = rows.length
      ? `${rows.length} booking${rows.length === 1 ? '' : 's'}${admin ? ' (everyone’s: you are an admin)' : ''}`
      : 'no bookings';
    this.root.dataset.count = String(rows.length);
    this.table.replaceChildren(
      el(
        'tr',
        {},
        ...[...(admin ? ['user'] : []), 'rig', 'slot', 'state', ''].map((h) => el('th', { scope: 'col', text: h })),
      ),
    );
    for (const b of rows) {
      const cell = el('td', {});
      if (b.cancellable)
        cell.append(
          button(`pool-cancel-${b.id}`, 'Cancel', () => this.cancel(b.id), { 'aria-label': `Cancel booking ${b.id}` }),
        );
      this.table.append(
        el(
          'tr',
          { 'data-booking': String(b.id), 'data-state': b.state },
          ...(admin ? [el('td', { text: b.user })] : []),
          el('td', { text: b.what }),
          el('td', { text: b.when }),
          el('td', { text: b.state }),
          cell,
        ),
      );
    }
  }

  /** Books the slot; a refusal lands beside the field it names (the start, else the rig). */
  async submit() {
    this.clearErr();
    const req = M.bookingRequest(this.target.value, this.start.value);
    if (req.error) return this.refused(req.error, req.field);
    const r = await api('api/bookings', { token: this.token, method: 'POST', body: req.body });
    if (!r.ok) {
      const code = r.body?.error?.code ?? '';
      return this.refused(M.errorText(r.status, r.body), /rig|kind|target/.test(code) ? 'target' : 'start');
    }
    this.msg.textContent = `booked: ${M.slotText(r.body?.start_ms)}`;
    this.refresh();
  }

  refused(text, field) {
    const f = field === 'target' ? this.target : this.start;
    f.setAttribute('aria-invalid', 'true');
    f.setAttribute('aria-describedby', 'pool-book-err');
    this.err.textContent = `refused: ${text}`;
    this.err.dataset.field = field;
  }

  async cancel(id) {
    const r = await api(`api/bookings/${encodeURIComponent(id)}`, { token: this.token, method: 'DELETE' });
    this.msg.textContent = r.ok ? `booking ${id} cancelled` : `could not cancel: ${M.errorText(r.status, r.body)}`;
    this.refresh();
  }
}
