// Rig mode: when the page is served by sea-server, a "Rig" tab connects to /ws/ui (docs/protocol.md,
// "Browser protocol"), shows the connection, the drive state and who operates, plots the rig's
// telemetry live, and draws the wasm simulation of the same run (the experiment of `run_started`)
// on top as a prediction, so that the model error is seen. Operators (token) can take control and
// send the documented commands; viewers see everything, their control buttons are disabled.
import { Plots } from './plots.js';
import { fmtNum } from './config.js';
import { RunList } from './rig-runs.js';
import { Pool } from './pool.js';

const $ = (id) => document.getElementById(id);
const PROTOCOL = 1;
const TWINS = ['rig', 'sim'];
const START_TOL = 0.01; // rad: a link further than this from 0 is "not at the start"
// Commands with a button: [type, label, who may press it]. 'any' = any operator, 'holder' = the
// operator holding control.
const COMMANDS = [
  ['acquire', 'Take control', 'any'],
  ['release', 'Release', 'holder'],
  ['arm', 'Arm', 'holder'],
  ['enable', 'Enable', 'holder'],
  ['disable', 'Disable', 'holder'],
  ['reset', 'Reset fault', 'holder'],
  ['stop', 'STOP', 'any'],
];

/**
 * Who the connected gateway is, from its hello and the server's view of it (status.gateway): rig
 * name, kind and firmware version (absent from an older gateway's hello), session, peer address, whether it presented the gateway token, since when, and
 * the limits it enforces. Shown to everyone, before the operator arms.
 */
function renderIdentity(g) {
  const e = $('rig-identity');
  if (!e) return;
  const r = g?.connected ? g.rig : null;
  e.dataset.session = g?.connected ? (g.session ?? '') : '';
  e.dataset.kind = r?.kind ?? '';
  e.dataset.authenticated = g?.connected ? String(!!g.authenticated) : '';
  e.dataset.firmware = r?.firmware ?? '';
  if (!g?.connected) {
    e.textContent = '–';
    e.className = '';
    return;
  }
  const since = g.connected_unix_ms ? new Date(g.connected_unix_ms).toISOString().slice(11, 19) + ' UTC' : '?';
  const parts = [
    r
      ? `${r.name} (${r.kind === 'hardware' ? 'hardware' : 'simulated'}, ${r.firmware ? `firmware ${r.firmware}` : 'firmware not reported'})`
      : 'no hello yet',
    `session ${g.session ?? '?'}`,
    `from ${g.peer ?? '?'}`,
    g.authenticated ? 'gateway token ok' : 'NO gateway token',
    `since ${since}`,
  ];
  if (r)
    parts.push(
      `encoders ${r.motor_counts_per_rev}/${r.link_counts_per_rev} counts/rev, torque limit ${fmtNum(r.torque_limit_nm)} N m, watchdog ${fmtNum(r.watchdog_s * 1000)} ms`,
    );
  e.textContent = parts.join(' · ');
  e.className = g.authenticated ? '' : 'bad';
}

// Who steps a run's controller (docs/protocol.md, `start_run`'s `run_mode`).
const RUN_MODES = { on_device: 'controller on the device', host_in_the_loop: 'host in the loop' };
const modeLabel = (m) => RUN_MODES[m] ?? String(m ?? '–');

/**
 * The run mode (its own element, #rig-mode): the running run's mode, else the rig's default and
 * what it offers; the per-run selector (#rig-run-mode) is shown only when the rig offers more
 * than one mode.
 */
function renderRunMode(s) {
  const el = $('rig-mode');
  if (!el) return;
  const g = s?.gateway;
  const modes = g?.connected ? (g.run_modes ?? []) : [];
  const running = s?.run?.run_mode;
  el.textContent = running
    ? `${modeLabel(running)} (this run)`
    : modes.length
      ? `${modeLabel(g.default_run_mode)} by default${
          modes.length > 1
            ? `; the rig also offers ${modes
                .filter((m) => m !== g.default_run_mode)
                .map(modeLabel)
                .join(', ')}`
            : ''
        }`
      : '–';
  el.dataset.mode = running ?? g?.default_run_mode ?? '';
  const box = $('rig-run-mode-box');
  const sel = $('rig-run-mode');
  if (!box || !sel) return;
  box.hidden = modes.length < 2;
  for (const o of sel.options) {
    o.disabled = o.value !== '' && !modes.includes(o.value);
    if (o.value === '') o.textContent = `rig default (${modeLabel(g?.default_run_mode)})`;
  }
}

/** The mode the operator picked for the next run, or undefined (the rig's default). */
function chosenRunMode() {
  const box = $('rig-run-mode-box');
  const v = $('rig-run-mode')?.value;
  return box && !box.hidden && v ? v : undefined;
}

/** Milliseconds before reconnect attempt `n` (0, 1, ...): 0.5 s doubling up to 10 s. */
export function backoff(n) {
  return Math.min(10000, 500 * 2 ** n);
}

/**
 * What to do after a close the user did not ask for, from the close code and the reason (the
 * close frame's and the last `error` before it), per protocol.md's table of close codes:
 * 'viewer' (1008 `Unauthorized: ...`, `signed token expired` / `revoked`: connect again without
 * the operator token), 'none' (1008 `Version:`, `HelloRequired:`, `Malformed:`: the page's own
 * hello was refused, the same hello would be again) or 'retry' (1013 `lagged: ...`, `Busy: ...`,
 * `evicted: ...`, `RateLimited: ...`, a rate or size limit, the server restarting, the network:
 * reconnect with backoff).
 */
export function closePlan(code, reason, hadToken) {
  const r = String(reason || '').toLowerCase();
  if (/^\s*(version|hellorequired|malformed):/.test(r) || /\b(version|hello_required|malformed):/.test(r))
    return 'none';
  if (/unauthori[sz]ed|signed token|token (expired|revoked)/.test(r)) return hadToken ? 'viewer' : 'none';
  if (code === 1000 && !r.trim()) return 'none';
  return 'retry';
}

/** True if the page is served by sea-server (GET api/health answers {ok: true}). */
export async function detectServer() {
  try {
    const ctl = new AbortController();
    const timer = setTimeout(() => ctl.abort(), 2000);
    const r = await fetch('api/health', { cache: 'no-store', signal: ctl.signal });
    clearTimeout(timer);
    if (!r.ok) return false;
    const h = await r.json();
    return h && h.ok === true && h.protocol === PROTOCOL;
  } catch {
    return false;
  }
}

// A rig id (docs/server.md, the pool): what may go into `?rig=` and the page's link.
const RIG_ID = /^[A-Za-z0-9_.-]{1,64}$/;

/**
 * The Rig tab. `Lab` is the wasm class (for the prediction), `FIELDS` maps sea-core's sample
 * field names to indices, `NF` their number. `rigId` the rig to watch (the link's `rig=`; null:
 * the server's default), `changed()` is called when the watched rig changes (the link follows).
 */
export class Rig {
  constructor({ Lab, FIELDS, NF, scenario = null, rigId = null, changed = () => {} }) {
    this.rigId = RIG_ID.test(rigId ?? '') ? rigId : null;
    this.changed = changed;
    this.Lab = Lab;
    this.FIELDS = FIELDS;
    this.NF = NF;
    this.scenario = scenario;
    this.q1 = null;
    this.q2 = null; // the rig's last measured positions
    this.run = null; // {id, q2Start, min, max} of the run being plotted
    this.ws = null;
    this.role = null;
    this.clientId = null;
    this.status = null;
    this.columns = [];
    this.pending = new Map();
    this.nextId = 1;
    this.plots = null;
    this.epoch = undefined;
    this.frozen = false;
    this.sim = null;
    this.simRun = null;
    this.simErr = '';
    this.samples = 0;
    this.errSum = 0;
    this.errN = 0;
    this.ts = 5e-4;
    this.buildControls();
    // Reconnection after a drop the user did not ask for: backoff, and control taken back if
    // this view held it and nobody else took it meanwhile (rig.js `retry`, `reacquire`).
    this.retries = 0;
    this.retryTimer = 0;
    this.heldControl = false;
    this.lastError = '';
    $('rig-connect').addEventListener('click', () => {
      this.retries = 0;
      this.heldControl = false;
      this.connect();
    });
    $('rig-disconnect').addEventListener('click', () => {
      this.heldControl = false;
      this.close('closed by you');
    });
    $('rig-token').addEventListener('keydown', (ev) => {
      if (ev.key === 'Enter') {
        ev.preventDefault();
        this.retries = 0;
        this.heldControl = false;
        this.connect();
      }
    });
    $('rig-live').addEventListener('click', () => this.newPlots(null, null));
    const token = () => $('rig-token').value.trim() || null;
    this.runs = new RunList($('rig-runs-box'), token, () => this.rigId);
    // the pool of a server with several rigs (pool.js): above the rest of the tab
    this.pool = $('pool') ? new Pool($('pool'), this, token) : null;
    this.render();
  }

  /**
   * Watch rig `id` (a pool server's; null: the server's default): /ws/ui?rig=ID again with the
   * same token, the panel and plots emptied of the previous rig's data, the link updated.
   */
  watch(id) {
    const next = RIG_ID.test(id ?? '') ? id : null;
    if (next === this.rigId && this.ws) return;
    if (next && !this.rigId && this.ws && this.status?.gateway?.rig?.name === next) {
      this.rigId = next; // shown already as the server's default: only named now (the link follows)
      this.changed();
      return;
    }
    this.rigId = next;
    this.retries = 0;
    this.heldControl = false;
    this.status = null;
    this.q1 = this.q2 = null;
    this.run = null;
    if (this.sim) this.sim.free();
    this.sim = null;
    this.simRun = null;
    this.simExp = null;
    if (this.plots) this.plots.destroy();
    this.plots = null;
    this.epoch = undefined;
    this.samples = 0;
    $('rig-log').replaceChildren();
    this.log(`watching ${next ?? "the server's default rig"}`);
    this.connect();
    this.changed();
  }

  buildControls() {
    const box = $('rig-cmds');
    for (const [type, label] of COMMANDS) {
      const wrap = document.createElement('span');
      wrap.className = 'cmd';
      const b = document.createElement('button');
      b.type = 'button';
      b.id = `rig-${type}`;
      b.textContent = label;
      b.dataset.cmd = type;
      if (type === 'stop') b.classList.add('stop');
      // Arm names the gateway session the operator sees (rig-identity): the server refuses the
      // arm if another gateway took the slot since.
      b.addEventListener('click', () =>
        this.command(
          type,
          type === 'arm' && this.status?.gateway?.session ? { session: this.status.gateway.session } : {},
        ),
      );
      const e = document.createElement('span');
      e.className = 'err';
      e.id = `rig-err-${type}`;
      e.setAttribute('role', 'status');
      wrap.append(b, e);
      box.append(wrap);
    }
    $('rig-start_run').addEventListener('click', () => {
      const overrides = {};
      const law = $('rig-law').value;
      if (law) overrides.law = law;
      const g = $('rig-g').value.trim();
      if (g !== '') {
        const v = Number(g);
        if (!(Number.isFinite(v) && v > 0)) {
          this.showErr('start_run', 'g must be a positive number');
          return;
        }
        overrides.dob_bandwidth_rad_s = v;
      }
      const dur = $('rig-dur').value.trim();
      if (dur !== '') {
        const v = Number(dur);
        if (!(Number.isFinite(v) && v > 0)) {
          this.showErr('start_run', 'duration must be a positive number');
          return;
        }
        overrides.duration_s = v;
      }
      const experiment = this.startExperiment($('rig-exp').value);
      if (experiment === null) return;
      const early = this.endsEarly($('rig-exp').value, overrides.duration_s);
      const runMode = chosenRunMode();
      this.command('start_run', {
        experiment,
        ...(Object.keys(overrides).length ? { overrides } : {}),
        ...(runMode ? { run_mode: runMode } : {}),
      });
      $('rig-note-start_run').textContent = early;
    });
    $('rig-stop_run').addEventListener('click', () => this.command('stop_run'));
  }

  /**
   * What to send as the run's experiment. A paper experiment starts at rest at q2 = 0; if the link
   * is elsewhere (a previous run left it at 0.3 rad), the controller would step it back at once.
   * "Start where the link is" (default) sends the experiment with its reference offset by the
   * measured q2 (a sum of a constant and the original) and the plant's initial state set to the
   * measured positions, so the run and its wasm prediction both start from where the link is.
   * Unticked, a start away from 0 is refused here with the reason. Returns null when refused.
   */
  startExperiment(name) {
    const q2 = this.q2;
    const q1 = this.q1 ?? q2;
    if (q2 == null || !this.scenario || Math.abs(q2) <= START_TOL) return name;
    let e;
    try {
      e = JSON.parse(this.scenario(name));
    } catch {
      return name;
    }
    if (e.controller?.mode === 'force') return name; // a force reference does not depend on where the link is
    if (!$('rig-from-here').checked) {
      this.showErr(
        'start_run',
        `refused: the link is at ${q2.toFixed(3)} rad and ${name} starts at rest at 0 rad: the controller would step it by ${q2.toFixed(3)} rad at once. Tick "start where the link is", or bring the link to 0 first.`,
      );
      return null;
    }
    e.reference = { kind: 'sum', parts: [{ kind: 'constant', value: q2 }, e.reference] };
    e.plant.initial_state = [q1, 0, q2, 0];
    e.description = `${e.description} (started where the link was: q2 = ${q2.toFixed(4)} rad, reference offset by it)`;
    return e;
  }

  /** A note when a run of `name` cut to `dur` s ends before its reference steps (a 4 s fig4 run never sees the step at 5 s). */
  endsEarly(name, dur) {
    if (!(dur > 0) || !this.scenario) return '';
    let e;
    try {
      e = JSON.parse(this.scenario(name));
    } catch {
      return '';
    }
    const t0 = e.reference?.t0_s;
    return Number.isFinite(t0) && dur <= t0
      ? `note: this ${fmtNum(dur)} s run ends before ${name}'s ${e.reference.kind} at ${fmtNum(t0)} s`
      : '';
  }

  /** Shown: connect as a viewer unless already connected. */
  show() {
    if (!this.ws) this.connect();
    this.pool?.start();
  }

  setConn(state, text) {
    const c = $('rig-conn');
    c.dataset.state = state;
    c.textContent = text;
  }

  /**
   * Opens /ws/ui. `token` (default: the token field) null connects as a viewer. A close the user
   * did not ask for says why (the server's close code and reason, a `lagged` message or the
   * error sent before the close) and, where it still makes sense, reconnects with backoff
   * (`retry`); a view that held control takes it back if nobody else did (`reacquire`).
   */
  connect(token = $('rig-token').value.trim() || null) {
    clearTimeout(this.retryTimer);
    this.retryTimer = 0;
    this.close(null);
    $('rig-err-connect').textContent = '';
    const name = $('rig-name').value.trim().slice(0, 64) || 'browser';
    const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
    const base = location.pathname.replace(/[^/]*$/, '');
    let ws;
    try {
      const q = this.rigId ? `?rig=${encodeURIComponent(this.rigId)}` : '';
      ws = new WebSocket(`${proto}//${location.host}${base}ws/ui${q}`);
    } catch (err) {
      this.setConn('closed', `cannot connect: ${err.message}`);
      return;
    }
    this.ws = ws;
    this.token = token;
    this.closeWhy = '';
    this.lastError = '';
    this.setConn('connecting', this.retries ? `reconnecting (attempt ${this.retries})…` : 'connecting…');
    ws.onopen = () => ws.send(JSON.stringify({ type: 'hello', protocol: PROTOCOL, token, name }));
    ws.onmessage = (ev) => {
      if (this.ws === ws) this.onMessage(JSON.parse(ev.data));
    };
    ws.onclose = (ev) => {
      if (this.ws === ws) this.dropped(ev);
    };
    ws.onerror = () => {};
  }

  /** The connection closed without the user asking: say why, then reconnect if it may. */
  dropped(ev) {
    this.ws = null;
    this.role = null;
    this.status = null; // nothing stale on the panel (holder, drive)
    for (const p of this.pending.values()) this.showErr(p.type, 'connection closed');
    this.pending.clear();
    const reason = [ev.reason, this.closeWhy, this.lastError].filter(Boolean).join('; ');
    const why = `${reason || 'no reason given'} (close code ${ev.code})`;
    const plan = closePlan(ev.code, `${ev.reason} ${this.lastError}`, this.token != null);
    let next = '';
    if (plan === 'viewer') {
      next = 'the operator token was refused: reconnecting as a viewer';
      this.heldControl = false;
      this.retries = 0;
      this.retry(null, 0);
    } else if (plan === 'retry') {
      const delay = backoff(this.retries);
      next = `reconnecting in ${fmtNum(delay / 1000)} s${this.heldControl ? ' (and taking control back if it is still free)' : ''}`;
      this.retry(this.token, delay);
    } else next = 'not reconnecting';
    this.setConn('closed', `disconnected: ${why}; ${next}`);
    $('rig-conn').dataset.code = String(ev.code);
    $('rig-conn').dataset.reason = ev.reason || '';
    this.log(`disconnected: ${why}; ${next}`);
    this.render();
  }

  retry(token, delay) {
    this.retries++;
    clearTimeout(this.retryTimer);
    this.retryTimer = setTimeout(() => {
      this.retryTimer = 0;
      if (!this.ws) this.connect(token);
    }, delay);
  }

  close(why) {
    clearTimeout(this.retryTimer);
    this.retryTimer = 0;
    if (!this.ws) {
      if (why) this.setConn('closed', why);
      return;
    }
    const ws = this.ws;
    this.ws = null;
    this.role = null;
    try {
      ws.close(1000, 'closed by the page');
    } catch {
      /* already closed */
    }
    if (why) this.setConn('closed', why);
    this.render();
  }

  /** After a reconnect: take control back if this view held it and it is still free. */
  reacquire() {
    if (this.role !== 'operator') return;
    const holder = this.status?.control?.holder;
    if (holder) {
      this.heldControl = false;
      this.log(`control not taken back: ${holder.name}#${holder.id} holds it now`);
      return;
    }
    this.log('reconnected: taking control back');
    this.command('acquire');
  }

  /** Sends a command; its ack or error lands next to its button. */
  command(type, fields = {}) {
    const ws = this.ws;
    this.showErr(type, '');
    if (!ws || ws.readyState !== WebSocket.OPEN) {
      this.showErr(type, 'not connected');
      return;
    }
    const id = this.nextId++;
    this.pending.set(id, { type });
    ws.send(JSON.stringify({ type, id, ...fields }));
  }

  showErr(type, msg, ok = false) {
    const e = $(`rig-err-${type}`);
    if (!e) return;
    e.textContent = msg;
    e.classList.toggle('ok', ok);
  }

  onMessage(m) {
    switch (m.type) {
      case 'welcome': {
        this.role = m.role;
        this.clientId = m.client_id;
        this.columns = m.columns;
        const again = this.retries > 0;
        this.retries = 0;
        const takeBack = again && this.heldControl; // before the status below says who holds it now
        this.setConn(
          'connected',
          `${again ? 're' : ''}connected as ${m.name} (#${m.client_id})${m.role === 'viewer' && $('rig-token').value.trim() && this.token == null ? ', viewer: the operator token was refused' : ''}`,
        );
        const sel = $('rig-exp');
        const cur = sel.value;
        sel.replaceChildren();
        for (const n of m.experiments) {
          const o = document.createElement('option');
          o.value = n;
          o.textContent = n;
          sel.append(o);
        }
        if (m.experiments.includes(cur)) sel.value = cur;
        else if (m.experiments.includes('fig4')) sel.value = 'fig4';
        this.onStatus(m.status);
        if (takeBack) this.reacquire();
        this.runs.refresh();
        this.pool?.renderRigs(); // which rig this is (the server's default, if none was chosen)
        break;
      }
      case 'status':
        this.onStatus(m);
        break;
      case 'telemetry':
        this.onTelemetry(m);
        break;
      case 'run_started':
        this.startPrediction(m.run_id, m.experiment, m.start);
        this.log(`run ${m.run_id} started (${m.experiment?.name ?? ''}), ${modeLabel(m.run_mode)}`);
        break;
      case 'run_ended':
        this.log(
          `run ${m.run_id} ended: ${m.reason}, ${m.samples} samples`,
          `api/runs/${encodeURIComponent(m.run_id)}`,
        );
        if (this.epoch === m.run_id) {
          this.frozen = true;
          this.plots?.finish();
        }
        this.runs.refreshUntilEnded(m.run_id);
        break;
      case 'ack': {
        const p = this.pending.get(m.id);
        this.pending.delete(m.id);
        if (p) this.showErr(p.type, m.message ? `ok: ${m.message}` : 'ok', true);
        break;
      }
      case 'error': {
        const p = m.id != null ? this.pending.get(m.id) : null;
        if (p) {
          this.pending.delete(m.id);
          this.showErr(p.type, `${m.code}: ${m.message}`);
        } else if (!this.role) {
          $('rig-err-connect').textContent = `${m.code}: ${m.message}`;
          this.lastError = `${m.code}: ${m.message}`;
        } else if (m.code === 'unauthorized') {
          this.lastError = `${m.code}: ${m.message}`;
          this.log(`server error ${m.code}: ${m.message}`);
        } else this.log(`server error ${m.code}: ${m.message}`);
        break;
      }
      case 'control_request':
        this.log(`${m.from.name}#${m.from.id} asks for control`);
        break;
      case 'log':
        this.log(`${m.who} ${m.cmd}${m.detail ? `: ${m.detail}` : ''}`, null, m.t_unix_ms);
        break;
      case 'lagged':
        this.closeWhy = `lagged: this view fell ${m.skipped} messages behind and the server dropped it`;
        this.log(this.closeWhy);
        break;
      default:
        break;
    }
  }

  onStatus(s) {
    // A fault makes the earlier "ok" replies history: clear them (errors stay). Not on other
    // transitions: the reply to the command that caused one arrives just before its status.
    if (this.status && s.drive === 'fault' && this.status.drive !== 'fault')
      for (const e of document.querySelectorAll('#rig-cmds .err.ok, #rig .rig-runbox .err.ok')) {
        e.textContent = '';
        e.classList.remove('ok');
      }
    this.status = s;
    if (s.gateway?.rig?.ts_s) this.ts = s.gateway.rig.ts_s;
    this.render();
  }

  /** Status panel and which buttons are enabled. */
  render() {
    const s = this.status;
    const set = (id, text, cls = '') => {
      const e = $(id);
      e.textContent = text;
      e.className = cls;
    };
    const op = this.role === 'operator';
    const holder = s?.control?.holder;
    const mine = op && holder && holder.id === this.clientId;
    if (this.ws && this.role && s) this.heldControl = !!mine;
    $('rig-role').textContent = this.role ? `role: ${this.role}${mine ? ', you hold control' : ''}` : '';
    $('rig-status').dataset.drive = s?.drive ?? '';
    set('rig-drive', s ? s.drive : '–', s ? `drive-${s.drive}` : '');
    set('rig-fault', s?.fault ? `${s.fault.code}: ${s.fault.message}` : 'none', s?.fault ? 'bad' : '');
    const g = s?.gateway;
    set(
      'rig-gateway',
      !g
        ? '–'
        : g.connected
          ? `connected (${g.rig?.name ?? g.session ?? 'rig'}), ${g.samples} samples; missed: ${g.server_missed} refused by the server, ${g.gateway_missed} ticks the gateway missed`
          : 'not connected',
      g && !g.connected ? 'bad' : '',
    );
    renderIdentity(g);
    const req = s?.control?.requests?.length
      ? `; waiting: ${s.control.requests.map((r) => `${r.name}#${r.id}`).join(', ')}`
      : '';
    set('rig-holder', !s ? '–' : holder ? `${holder.name}#${holder.id}${req}` : `nobody${req}`);
    set(
      'rig-run',
      !s
        ? '–'
        : s.run
          ? `${s.run.id} (${s.run.experiment}) t = ${fmtNum(s.run.t_s)} / ${fmtNum(s.run.duration_s)} s`
          : 'none',
    );
    set('rig-viewers', s ? String(s.viewers) : '–');
    renderRunMode(s);
    const connected = !!this.ws && !!this.role;
    for (const [type, , who] of COMMANDS) {
      const b = $(`rig-${type}`);
      const allowed = connected && op && (who === 'any' ? type !== 'acquire' || !mine : mine);
      b.disabled = !allowed;
      b.title = !connected
        ? 'not connected'
        : !op
          ? 'viewers cannot control the rig (enter the operator token)'
          : !allowed
            ? type === 'acquire'
              ? 'you hold control'
              : 'take control first'
            : '';
    }
    for (const id of ['rig-start_run', 'rig-stop_run']) {
      const noRun = id === 'rig-stop_run' && !s?.run;
      const b = $(id);
      b.disabled = !(connected && mine) || noRun;
      b.title = !(connected && mine)
        ? !op
          ? 'viewers cannot control the rig'
          : 'take control first'
        : noRun
          ? 'no run is going'
          : '';
    }
    $('rig-disconnect').disabled = !this.ws;
    this.renderSteps(connected && op, mine, s);
  }

  /** The operator's order as a guided sequence: done steps ticked, the next one marked. */
  renderSteps(op, mine, s) {
    const ol = $('rig-steps');
    if (!ol) return;
    const drive = s?.drive;
    const done = [
      mine,
      mine && (drive === 'ready' || drive === 'enabled'),
      mine && drive === 'enabled',
      mine && !!s?.run,
    ];
    const next = op ? done.indexOf(false) : -1;
    ol.hidden = !op;
    [...ol.children].forEach((li, i) => {
      li.classList.toggle('done', done[i]);
      if (i === next) li.setAttribute('aria-current', 'step');
      else li.removeAttribute('aria-current');
    });
    if (drive === 'fault' && mine)
      $('rig-steps-note').textContent = 'Fault: press "Reset fault", then Arm and Enable again.';
    else $('rig-steps-note').textContent = '';
  }

  log(text, href = null, tms = Date.now()) {
    const ol = $('rig-log');
    const li = document.createElement('li');
    // UTC, 24 h, like the gateway identity ("since ... UTC")
    li.textContent = `${new Date(tms).toISOString().slice(11, 19)} ${text}`;
    li.dataset.t = String(tms);
    // a run's recording: CSV and MCAP (the same samples; MCAP opens in Foxglove, docs/telemetry.md)
    if (href)
      for (const ext of ['csv', 'mcap']) {
        const a = document.createElement('a');
        a.href = `${href}.${ext}`;
        a.textContent = ` ${ext.toUpperCase()}`;
        a.download = '';
        li.append(a);
      }
    ol.prepend(li);
    while (ol.children.length > 40) ol.lastChild.remove();
  }

  /**
   * The run's twin: the wasm simulation of the experiment as run. `start` (run_started.start, a
   * host-in-the-loop run) is where the rig's controller began: the twin's plant starts at the
   * first sample's measured positions with the controller's velocity estimates, and its
   * controller imports the rig's controller state (held torque, observer, velocity filters), so
   * that the prediction does not start from rest while the rig carries on (docs/protocol.md).
   */
  startPrediction(runId, experiment, start) {
    if (this.sim) {
      this.sim.free();
      this.sim = null;
    }
    this.simRun = runId;
    this.simExp = experiment;
    this.simErr = '';
    this.errSum = 0;
    this.errN = 0;
    this.simFrom = '';
    this.errFirst = [0, 0];
    this.errLater = [0, 0]; // rms of the first 0.1 s and after
    try {
      const e = start
        ? {
            ...experiment,
            plant: {
              ...experiment.plant,
              initial_state: [start.q1_rad, start.dq1_rad_s, start.q2_rad, start.dq2_rad_s],
            },
          }
        : experiment;
      this.sim = new this.Lab(JSON.stringify({ ...e, history_s: 1 }));
      this.ts = this.sim.sampleTime();
      if (start) {
        this.sim.importControllerState(Float64Array.from(start.controller));
        this.simFrom = `, from the rig's state at the start (held torque ${fmtNum(start.held_torque_nm)} N m)`;
      }
    } catch (err) {
      this.simErr = String(err.message || err);
    }
    this.mode = experiment?.controller?.mode === 'force' ? 'force' : 'position';
    this.newPlots(runId, experiment);
    $('rig-prediction').textContent = this.simErr
      ? `prediction unavailable: ${this.simErr}`
      : `prediction: wasm simulation of ${experiment.name} (${experiment.controller.law.toUpperCase()}, g = ${experiment.controller.dob_bandwidth_rad_s} rad/s)${this.simFrom}`;
    $('rig-prediction').dataset.from = this.simFrom ? 'rig-state' : 'rest';
  }

  newPlots(epoch, experiment) {
    if (this.plots) this.plots.destroy();
    this.epoch = epoch;
    this.epochSamples = 0;
    this.frozen = false;
    const run = epoch != null && experiment;
    const total = run ? Math.round(experiment.duration_s / this.ts) : Math.round(10 / this.ts);
    this.plots = new Plots($('rig-plots'), {
      twins: TWINS,
      fields: this.FIELDS,
      mode: run ? this.mode : 'position',
      ts: this.ts,
      total,
      window: run ? 'run' : '10',
      measured: true,
      omit: ['tau_m_true', 'tau_mis_true', 'ext_link_true'],
    }); // a rig cannot know the true disturbances
    $('rig-live').hidden = true;
  }

  onTelemetry(m) {
    const n = m.n | 0;
    if (n <= 0) return;
    this.samples += n;
    const cnt = $('rig-samples');
    cnt.dataset.count = String(this.samples);
    cnt.dataset.q2 = String(m.q2_meas[n - 1]);
    this.q2 = Number(m.q2_meas[n - 1]);
    if (m.q1_meas) this.q1 = Number(m.q1_meas[n - 1]);
    if (m.run != null) {
      // how far the link strays from where the run started (a start "from here" must not snap it)
      if (!this.run || this.run.id !== m.run)
        this.run = { id: m.run, q2Start: Number(m.q2_meas[0]), min: Infinity, max: -Infinity };
      for (let i = 0; i < n; i++) {
        const v = Number(m.q2_meas[i]);
        if (v < this.run.min) this.run.min = v;
        if (v > this.run.max) this.run.max = v;
      }
      Object.assign(cnt.dataset, {
        run: m.run,
        runQ2Start: String(this.run.q2Start),
        runQ2Min: String(this.run.min),
        runQ2Max: String(this.run.max),
      });
    }
    cnt.textContent = `${this.samples} samples received, q2 = ${Number(m.q2_meas[n - 1]).toFixed(4)} rad`;
    const run = m.run ?? null;
    if (run !== this.epoch) {
      if (run == null) {
        // Idle samples after a run's plots were set up: either late ones from before the run
        // (dropped) or the run is over (its plots stay on screen until "back to live view").
        if (this.epoch != null) {
          if (this.epochSamples > 0) {
            this.frozen = true;
            $('rig-live').hidden = false;
          }
          return;
        }
        this.newPlots(null, null);
      } else if (run === this.simRun && this.simExp) {
        this.newPlots(run, this.simExp);
      } else {
        // joined mid-run: no prediction (it needs the run from its first sample)
        if (this.sim) {
          this.sim.free();
          this.sim = null;
        }
        this.simRun = run;
        this.simExp = null;
        this.mode = 'position';
        $('rig-prediction').textContent = 'prediction: none (this view joined the run after its start)';
        this.newPlots(run, { duration_s: this.status?.run?.duration_s || 60 });
      }
    }
    this.epochSamples += n;
    const { FIELDS, NF } = this;
    const rig = new Float64Array(n * NF).fill(NaN);
    for (const c of this.columns) {
      const f = FIELDS[c];
      const col = m[c];
      if (f === undefined || !col) continue;
      for (let i = 0; i < n; i++) rig[i * NF + f] = col[i] == null ? NaN : col[i];
    }
    const sim = new Float64Array(n * NF).fill(NaN);
    if (run != null && this.sim && run === this.simRun) {
      // Step the prediction up to the rig's last sample; match rows by sample index (the gateway
      // may skip ticks).
      const last = Math.round(m.t[n - 1] / this.ts);
      let s0 = this.sim.samplesDone();
      let need = last + 1 - s0;
      // rig and prediction compared on the same measured quantity (the prediction's encoders)
      const ef = this.mode === 'force' ? FIELDS.spring_force_meas : FIELDS.q2_meas;
      // Lab.step advances at most 4096 samples a call: step in slices, matching rows in each.
      while (need > 0) {
        const got = this.sim.step(Math.min(need, 4096));
        if (got === 0) break;
        const b = this.sim.batch('0');
        for (let i = 0; i < n; i++) {
          const j = Math.round(m.t[i] / this.ts) - s0;
          if (j < 0 || j >= got) continue;
          sim.set(b.subarray(j * NF, (j + 1) * NF), i * NF);
          const d = rig[i * NF + ef] - b[j * NF + ef];
          if (Number.isFinite(d)) {
            this.errSum += d * d;
            this.errN++;
            const w = (s0 + j) * this.ts < 0.1 ? this.errFirst : this.errLater;
            w[0] += d * d;
            w[1]++;
          }
        }
        s0 += got;
        need -= got;
      }
      const unit = this.mode === 'force' ? 'N m' : 'rad';
      const me = $('rig-model-error');
      me.dataset.value = String(this.errN ? Math.sqrt(this.errSum / this.errN) : NaN);
      const rmsOf = ([s, c]) => String(c ? Math.sqrt(s / c) : NaN);
      me.dataset.first = rmsOf(this.errFirst);
      me.dataset.later = rmsOf(this.errLater);
      me.textContent = this.errN
        ? `model error (rig − prediction, ${this.mode === 'force' ? 'spring force' : 'q2'}) rms ${fmtNum(Math.sqrt(this.errSum / this.errN))} ${unit} over ${this.errN} samples`
        : '';
    }
    this.plots.append([rig, sim], NF);
  }

  /** Called every animation frame while the tab is shown. */
  frame() {
    if (this.plots) this.plots.redraw();
  }

  /** Refits the plots to their container (they also follow it by themselves). */
  resize() {
    if (this.plots) this.plots.resize();
  }
}
