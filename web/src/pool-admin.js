// The Pool panel's admin part, shown to an admin caller only (the token's scope; the page asks
// GET /api/admin/groups with the token and shows this part when the server answers): the user
// groups and their policy (create, edit), suspend / resume / check now / make the latest check
// the reference per rig (buttons in the rig table), and the usage table. The server checks the
// scope on every call; hiding this part from others is only tidiness.
import * as M from './pool-model.js';
import { api, el, button, scroller } from './pool-net.js';

const ACTIONS = [
  ['suspend', 'Suspend', 'take it out of the pool (a session on it ends)'],
  ['resume', 'Resume', 'back into the pool'],
  ['check', 'Check now', 'run the health check now'],
  ['reference', 'Make reference', 'the latest check becomes the reference the next ones are compared with'],
];
const DAY = 86_400_000;

export class Admin {
  constructor(root, pool) {
    this.root = root;
    this.pool = pool;
    this.token = undefined;
    this.isAdmin = false;
    this.results = new Map(); // rig id -> the last action's result
    this.groups = [];
    this.build();
  }

  build() {
    this.msg = el('span', { id: 'pool-admin-msg', class: 'msg', role: 'status' });
    this.groupTable = el('table', { id: 'pool-groups', class: 'pool-table' });
    this.fields = {};
    const inputs = [['name', 'Name', 'the group a token names (claim "group")', false], ...M.GROUP_FIELDS].map(
      ([key, label, what]) => {
        const input = el('input', {
          id: `pool-group-${key}`,
          size: key === 'name' ? '12' : '8',
          inputmode: key === 'name' ? null : 'decimal',
          title: what,
          autocomplete: 'off',
        });
        const err = el('span', { id: `pool-group-err-${key}`, class: 'err', role: 'status' });
        input.setAttribute('aria-describedby', err.id);
        this.fields[key] = { input, err };
        return el('span', { class: 'pool-field' }, el('label', {}, `${label} `, input), err);
      },
    );
    this.groupErr = el('span', { id: 'pool-group-err', class: 'err', role: 'status' });
    const form = el(
      'div',
      { class: 'pool-row', id: 'pool-group-form' },
      ...inputs,
      button('pool-group-save', 'Save group', () => this.saveGroup()),
      this.groupErr,
    );
    const now = Date.now();
    this.from = el('input', { id: 'pool-usage-from', type: 'date', value: M.localInput(now - 7 * DAY).slice(0, 10) });
    this.to = el('input', { id: 'pool-usage-to', type: 'date', value: M.localInput(now).slice(0, 10) });
    this.usageMsg = el('span', { id: 'pool-usage-msg', class: 'msg', role: 'status' });
    this.usageTable = el('table', { id: 'pool-usage', class: 'pool-table' });
    this.totals = el('p', { id: 'pool-usage-totals', class: 'msg' });
    this.root.append(
      el('h3', {}, 'Admin ', this.msg),
      el('h4', { text: 'Groups' }),
      scroller(this.groupTable, 'Groups'),
      form,
      el('h4', { text: 'Usage' }),
      el(
        'div',
        { class: 'pool-row' },
        el('label', {}, 'From ', this.from),
        el('label', {}, 'to (including) ', this.to),
        button('pool-usage-refresh', 'Show', () => this.usage()),
        this.usageMsg,
      ),
      this.totals,
      scroller(this.usageTable, 'Usage'),
    );
  }

  /** The token may have changed: find out whether it is an admin's (once per token). */
  async tokenChanged(token) {
    if (token === this.token) return;
    this.token = token;
    const was = this.isAdmin;
    this.isAdmin = false;
    if (M.mayBeAdmin(token)) {
      const r = await api('api/admin/groups', { token });
      if (token !== this.token) return;
      this.isAdmin = r.ok;
      if (r.ok) this.showGroups(r.body);
    }
    this.root.hidden = !this.isAdmin;
    this.pool.root.dataset.admin = this.isAdmin ? '1' : '0';
    if (this.isAdmin) this.usage();
    if (was !== this.isAdmin) {
      this.pool.renderRigs();
      this.pool.bookings.refresh();
    }
  }

  /** The admin buttons of rig `id` in the rig table (none for others). */
  rigButtons(id, state) {
    if (!this.isAdmin) return [];
    const out = [];
    for (const [action, label, what] of ACTIONS) {
      if ((action === 'suspend' && state === 'suspended') || (action === 'resume' && state !== 'suspended')) continue;
      out.push(
        button(`pool-${action}-${id}`, label, () => this.rigAction(id, action), {
          title: what,
          'aria-label': `${label} ${id}`,
          'data-action': action,
        }),
      );
    }
    const res = this.results.get(id);
    out.push(
      el('span', {
        id: `pool-act-${id}`,
        class: `err${res?.ok ? ' ok' : ''}`,
        role: 'status',
        text: res?.text ?? '',
      }),
    );
    return out;
  }

  async rigAction(id, action) {
    this.results.set(id, { ok: true, text: `${action}…` });
    this.pool.renderRigs();
    const r = await api(`api/admin/rigs/${encodeURIComponent(id)}/${action}`, { token: this.token, method: 'POST' });
    this.results.set(id, { ok: r.ok, text: r.ok ? `${action}: ok` : `${action}: ${M.errorText(r.status, r.body)}` });
    this.pool.poll();
  }

  showGroups(list) {
    this.groups = Array.isArray(list) ? list : [];
    this.groupTable.replaceChildren(
      el(
        'tr',
        {},
        ...['group', ...M.GROUP_FIELDS.map((f) => f[1]), ''].map((h) => el('th', { scope: 'col', text: h })),
      ),
    );
    for (const g of this.groups)
      this.groupTable.append(
        el(
          'tr',
          { 'data-group': g.name },
          el('th', { scope: 'row', text: g.name }),
          ...M.GROUP_FIELDS.map(([k]) => el('td', { text: M.num(g[k]) })),
          el(
            'td',
            {},
            button(`pool-group-edit-${g.name}`, 'Edit', () => this.edit(g), { 'aria-label': `Edit group ${g.name}` }),
          ),
        ),
      );
    this.msg.textContent = `${this.groups.length} group${this.groups.length === 1 ? '' : 's'}`;
  }

  edit(g) {
    for (const [k, f] of Object.entries(this.fields)) f.input.value = g[k] == null ? '' : String(g[k]);
    this.fields.session_s.input.focus();
  }

  async saveGroup() {
    for (const f of Object.values(this.fields)) {
      f.err.textContent = '';
      f.input.removeAttribute('aria-invalid');
    }
    this.groupErr.textContent = '';
    const raw = Object.fromEntries(Object.entries(this.fields).map(([k, f]) => [k, f.input.value]));
    const { group, errors } = M.groupFromForm(raw);
    if (errors) {
      for (const [k, m] of Object.entries(errors)) {
        this.fields[k].err.textContent = m;
        this.fields[k].input.setAttribute('aria-invalid', 'true');
      }
      return;
    }
    const r = await api('api/admin/groups', { token: this.token, method: 'POST', body: group });
    if (!r.ok) {
      // beside the field the server names, else beside the button
      const text = M.errorText(r.status, r.body);
      const key = Object.keys(this.fields).find((k) => text.includes(k));
      (key ? this.fields[key].err : this.groupErr).textContent = `refused: ${text}`;
      return;
    }
    this.groupErr.textContent = `saved ${group.name}`;
    this.groupErr.classList.add('ok');
    const g = await api('api/admin/groups', { token: this.token });
    if (g.ok) this.showGroups(g.body);
  }

  async usage() {
    const from = new Date(`${this.from.value}T00:00`).getTime();
    const to = new Date(`${this.to.value}T00:00`).getTime() + DAY;
    if (!Number.isFinite(from) || !Number.isFinite(to) || to <= from) {
      this.usageMsg.textContent = 'choose the first and the last day';
      return;
    }
    this.usageMsg.textContent = 'reading…';
    const r = await api(`api/admin/usage?from_ms=${from}&to_ms=${to}`, { token: this.token });
    if (!r.ok) {
      this.usageMsg.textContent = `could not read the usage: ${M.errorText(r.status, r.body)}`;
      return;
    }
    const list = Array.isArray(r.body) ? r.body : (r.body?.sessions ?? []);
    const u = M.usageView(list);
    this.usageMsg.textContent = `${u.rows.length} session${u.rows.length === 1 ? '' : 's'} (${M.utc(from)} to ${M.utc(to)})`;
    this.usageTable.dataset.count = String(u.rows.length);
    this.usageTable.replaceChildren(
      el(
        'tr',
        {},
        ...['user', 'group', 'rig', 'start', 'minutes', 'ended'].map((h) => el('th', { scope: 'col', text: h })),
      ),
      ...u.rows.map((x) =>
        el(
          'tr',
          { 'data-user': x.user },
          ...[x.user, x.group, x.rig, x.start, x.minutes, x.ended].map((t) => el('td', { text: t })),
        ),
      ),
    );
    this.totals.textContent = u.totals.length
      ? `minutes per user: ${u.totals.map((t) => `${t.user} ${t.minutes}`).join(', ')}`
      : '';
  }
}
