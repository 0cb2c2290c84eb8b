// Settings of the page <-> the experiment JSON (the one format of scenarios/*.json). Every control
// reads its value from the experiment and writes it back; nothing here computes control.

const num = (s) => {
  const t = String(s).trim();
  if (t === '') throw new Error('a number is required');
  const v = Number(t);
  if (!Number.isFinite(v)) throw new Error(`not a finite number: ${t}`);
  return v;
};
const pos = (s) => {
  const v = num(s);
  if (!(v > 0)) throw new Error('must be positive');
  return v;
};
const nonneg = (s) => {
  const v = num(s);
  if (v < 0) throw new Error('must not be negative');
  return v;
};
const int = (s) => {
  const v = nonneg(s);
  if (!Number.isInteger(v) || v > 4294967295) throw new Error('must be a whole number of counts');
  return v;
};
const g = (s) => String(+Number(s).toPrecision(12));

/** How the page shows a metric value (the e2e test formats the CLI's numbers the same way). */
export function fmtNum(v) {
  if (typeof v !== 'number') return String(v);
  if (v === 0 || Number.isInteger(v)) return String(v);
  return Math.abs(v) >= 1e-3 && Math.abs(v) < 1e4 ? (+v.toPrecision(4)).toString() : v.toExponential(3);
}

/** Unit factor for reference values shown in the form: rad in position mode, mN m in force mode. */
export const refUnit = (e) => (e.controller.mode === 'force' ? { f: 1e3, name: '(mN m)' } : { f: 1, name: '(rad)' });

function parsePole(t) {
  const s = t.replace(/\s+/g, '');
  if (s === '') throw new Error('empty pole');
  const m = s.match(/^([+-]?[\d.]+(?:e[+-]?\d+)?)(?:([+-][\d.]*(?:e[+-]?\d+)?)[ij])?$/i);
  if (!m) throw new Error(`cannot read pole "${t}" (use e.g. -100 or -60+40j)`);
  const re = Number(m[1]);
  let im = 0;
  if (m[2] !== undefined) im = m[2] === '+' || m[2] === '-' ? Number(m[2] + '1') : Number(m[2]);
  if (!Number.isFinite(re) || !Number.isFinite(im)) throw new Error(`not finite: "${t}"`);
  if (!(re < 0)) throw new Error(`poles must have negative real parts, got ${t}`);
  return im === 0 ? re : { re, im };
}
function fmtPole(p) {
  if (typeof p === 'number') return g(p);
  if (!p.im) return g(p.re);
  return `${g(p.re)}${p.im < 0 ? '-' : '+'}${g(Math.abs(p.im))}j`;
}

function friction(e, side) {
  return e.plant[side] ?? (e.plant[side] = {});
}
function setCoulomb(e, side, mnm) {
  const f = friction(e, side);
  const c = mnm * 1e-3;
  const ratio = f.coulomb_nm > 0 && f.stiction_nm > 0 ? f.stiction_nm / f.coulomb_nm : 1.5;
  f.coulomb_nm = c;
  f.stiction_nm = c * ratio;
  if (!(f.stribeck_rad_s > 0)) f.stribeck_rad_s = 0.5;
  if (!(f.smoothing_rad_s > 0)) f.smoothing_rad_s = 0.05;
  if (f.viscous_nms === undefined) f.viscous_nms = 0;
}

/** A default reference of `kind` for mode (used when the type is changed). */
function defaultReference(kind, e, old) {
  const force = e.controller.mode === 'force';
  const amp = old && old.amplitude !== undefined ? old.amplitude : force ? 0.005 : 0.32;
  const t0 = old && old.t0_s !== undefined ? old.t0_s : 1;
  switch (kind) {
    case 'step':
      return { kind, t0_s: t0, amplitude: amp, prefilter_rad_s: 20 };
    case 'sine':
      return { kind, t0_s: t0, amplitude: amp / 2, frequency_hz: 1, offset: 0, fade_in_s: 0.5 };
    case 'constant':
      return { kind, value: amp };
    case 'staircase': {
      const a = force ? 0.005 : 0.16;
      return {
        kind,
        steps: [
          [1, a],
          [3, 2 * a],
          [5, a],
          [7, 0],
        ],
        prefilter_rad_s: 40,
      };
    }
    default:
      throw new Error(`unknown reference type ${kind}`);
  }
}

/**
 * The controls, in the order in which overrides are applied (the reference type before its
 * parameters). Each: key (URL and element id c-<key>), get(e, lab) -> string, set(e, string, lab).
 * `lab` holds page-only options: {compare}.
 */
export const CONTROLS = [
  {
    key: 'law',
    get: (e, lab) => (lab.sweep ? 'sweep' : lab.compare ? 'compare' : e.controller.law),
    set: (e, v, lab) => {
      if (!['compare', 'prc', 'dfc', 'sweep'].includes(v)) throw new Error('compare, prc, dfc or sweep');
      if (v === 'sweep' && !e.sweep?.dob_bandwidths_rad_s?.length)
        throw new Error('this experiment has no bandwidth sweep');
      lab.compare = v === 'compare';
      lab.sweep = v === 'sweep';
      e.controller.law = v === 'dfc' ? 'dfc' : 'prc';
    },
  },
  {
    key: 'mode',
    get: (e) => e.controller.mode,
    set: (e, v) => {
      if (!['position', 'force'].includes(v)) throw new Error('position or force');
      // A reference in rad means nothing in N m: start from the default step of the new mode.
      if (v !== e.controller.mode) {
        e.controller.mode = v;
        e.reference = defaultReference('step', e, null);
      }
    },
  },
  {
    key: 'poles',
    get: (e) => e.controller.poles.map(fmtPole).join(', '),
    set: (e, v) => {
      const p = v.split(',').map(parsePole);
      if (p.length !== 4) throw new Error(`four poles are needed, got ${p.length}`);
      e.controller.poles = p;
    },
  },
  {
    key: 'design',
    get: (e) => e.controller.gain_design ?? 'continuous',
    set: (e, v) => {
      if (!['continuous', 'discrete'].includes(v)) throw new Error('continuous or discrete');
      e.controller.gain_design = v;
    },
  },
  {
    key: 'obs',
    get: (e) => e.controller.observer ?? 'digital',
    set: (e, v) => {
      if (!['digital', 'paper'].includes(v)) throw new Error('digital or paper');
      e.controller.observer = v;
    },
  },
  {
    key: 'g',
    get: (e) => g(e.controller.dob_bandwidth_rad_s),
    set: (e, v) => {
      e.controller.dob_bandwidth_rad_s = pos(v);
    },
  },
  {
    key: 'vel',
    get: (e) => {
      const v = e.controller.velocity;
      return !v || v.kind === 'measured' ? '0' : g(v.bandwidth_rad_s);
    },
    set: (e, v) => {
      const b = nonneg(v);
      e.controller.velocity = b === 0 ? { kind: 'measured' } : { kind: 'filtered_difference', bandwidth_rad_s: b };
    },
  },
  {
    key: 'tlim',
    get: (e) => g(e.controller.torque_limit_nm * 1e3),
    set: (e, v) => {
      e.controller.torque_limit_nm = pos(v) * 1e-3;
    },
  },
  {
    key: 'ref',
    get: (e) => e.reference.kind,
    set: (e, v) => {
      if (v !== e.reference.kind) e.reference = defaultReference(v, e, e.reference);
    },
  },
  {
    key: 'amp',
    get: (e) => {
      const r = e.reference;
      const u = refUnit(e).f;
      return r.kind === 'constant' ? g(r.value * u) : r.amplitude !== undefined ? g(r.amplitude * u) : '';
    },
    set: (e, v) => {
      const r = e.reference;
      const a = num(v) / refUnit(e).f;
      if (r.kind === 'constant') r.value = a;
      else if (r.amplitude !== undefined) r.amplitude = a;
      else throw new Error(`no amplitude for a ${r.kind} reference`);
    },
  },
  {
    key: 'freq',
    get: (e) => (e.reference.frequency_hz !== undefined ? g(e.reference.frequency_hz) : ''),
    set: (e, v) => {
      if (e.reference.kind !== 'sine') throw new Error('only for a sine');
      e.reference.frequency_hz = pos(v);
    },
  },
  {
    key: 'offset',
    get: (e) => (e.reference.kind === 'sine' ? g((e.reference.offset ?? 0) * refUnit(e).f) : ''),
    set: (e, v) => {
      if (e.reference.kind !== 'sine') throw new Error('only for a sine');
      e.reference.offset = num(v) / refUnit(e).f;
    },
  },
  {
    key: 't0',
    get: (e) => (e.reference.t0_s !== undefined ? g(e.reference.t0_s) : ''),
    set: (e, v) => {
      if (e.reference.t0_s === undefined) throw new Error(`no start time for a ${e.reference.kind} reference`);
      e.reference.t0_s = nonneg(v);
    },
  },
  {
    key: 'steps',
    get: (e) =>
      e.reference.kind === 'staircase'
        ? e.reference.steps.map(([t, l]) => `${g(t)}:${g(l * refUnit(e).f)}`).join(', ')
        : '',
    set: (e, v) => {
      if (e.reference.kind !== 'staircase') throw new Error('only for a staircase');
      const u = refUnit(e).f;
      const steps = v
        .split(',')
        .filter((s) => s.trim() !== '')
        .map((s) => {
          const [t, l] = s.split(':');
          if (l === undefined) throw new Error(`write each step as time:level, got "${s.trim()}"`);
          return [nonneg(t), num(l) / u];
        });
      for (let i = 1; i < steps.length; i++)
        if (!(steps[i][0] > steps[i - 1][0])) throw new Error('step times must increase');
      e.reference.steps = steps;
    },
  },
  {
    key: 'pre',
    get: (e) => (e.reference.prefilter_rad_s !== undefined ? g(e.reference.prefilter_rad_s) : ''),
    set: (e, v) => {
      if (e.reference.prefilter_rad_s === undefined) throw new Error('no prefilter for this reference');
      e.reference.prefilter_rad_s = pos(v);
    },
  },
  {
    key: 'dur',
    get: (e) => g(e.duration_s),
    set: (e, v) => {
      const d = pos(v);
      if (d > 3600) throw new Error('at most 3600 s');
      e.duration_s = d;
    },
  },
  {
    key: 'm1x',
    get: (e) => g(e.plant.params.m1 / e.nominal.m1),
    set: (e, v) => {
      e.plant.params.m1 = pos(v) * e.nominal.m1;
    },
  },
  {
    key: 'm2x',
    get: (e) => g(e.plant.params.m2 / e.nominal.m2),
    set: (e, v) => {
      e.plant.params.m2 = pos(v) * e.nominal.m2;
    },
  },
  {
    key: 'kx',
    get: (e) => g(e.plant.params.k / e.nominal.k),
    set: (e, v) => {
      e.plant.params.k = pos(v) * e.nominal.k;
    },
  },
  {
    key: 'fm',
    get: (e) => g((e.plant.motor_friction?.coulomb_nm ?? 0) * 1e3),
    set: (e, v) => setCoulomb(e, 'motor_friction', nonneg(v)),
  },
  {
    key: 'fl',
    get: (e) => g((e.plant.link_friction?.coulomb_nm ?? 0) * 1e3),
    set: (e, v) => setCoulomb(e, 'link_friction', nonneg(v)),
  },
  {
    key: 'enc1',
    get: (e) => String(e.plant.motor_counts_per_rev ?? 0),
    set: (e, v) => {
      e.plant.motor_counts_per_rev = int(v);
    },
  },
  {
    key: 'enc2',
    get: (e) => String(e.plant.link_counts_per_rev ?? 0),
    set: (e, v) => {
      e.plant.link_counts_per_rev = int(v);
    },
  },
];
export const CONTROL = Object.fromEntries(CONTROLS.map((c) => [c.key, c]));

/** Which control an error path from the loader belongs to (e.g. `controller.poles[2]` -> poles). */
export function controlForPath(path) {
  const rules = [
    [/^controller\.poles/, 'poles'],
    [/dob_bandwidth/, 'g'],
    [/^controller\.velocity/, 'vel'],
    [/torque_limit/, 'tlim'],
    [/^controller\.mode/, 'mode'],
    [/^controller\.observer/, 'obs'],
    [/^controller\.gain_design/, 'design'],
    [/^reference\.(amplitude|value)/, 'amp'],
    [/^reference\.frequency/, 'freq'],
    [/^reference\.offset/, 'offset'],
    [/^reference\.t0/, 't0'],
    [/^reference\.steps/, 'steps'],
    [/^reference\.prefilter/, 'pre'],
    [/^reference/, 'ref'],
    [/^duration_s/, 'dur'],
    [/^plant\.params\.m1/, 'm1x'],
    [/^plant\.params\.m2/, 'm2x'],
    [/^plant\.params\.k/, 'kx'],
    [/^plant\.motor_friction/, 'fm'],
    [/^plant\.link_friction/, 'fl'],
    [/^plant\.motor_counts/, 'enc1'],
    [/^plant\.link_counts/, 'enc2'],
  ];
  for (const [re, key] of rules) if (re.test(path)) return key;
  return null;
}

// ---- URL state ----------------------------------------------------------------------------

function b64url(s) {
  const bytes = new TextEncoder().encode(s);
  let bin = '';
  for (const b of bytes) bin += String.fromCharCode(b);
  return btoa(bin).replace(/\+/g, '-').replace(/\//g, '_').replace(/=+$/, '');
}
function unb64url(s) {
  const bin = atob(s.replace(/-/g, '+').replace(/_/g, '/'));
  return new TextDecoder().decode(Uint8Array.from(bin, (c) => c.charCodeAt(0)));
}

/**
 * Encodes the page state: base scenario (or a custom experiment inline), the settings that differ
 * from the base, and the view (speed, window, free play, run anyway).
 */
export function encodeState(st, baseExp, curExp, short = null) {
  const p = new URLSearchParams();
  const nom = st.base === 'custom' && short ? short(st.custom) : null;
  if (nom) {
    p.set('s', nom.base);
    p.set('nom', nom.nom);
  } else if (st.base === 'custom') p.set('x', b64url(JSON.stringify(st.custom)));
  else p.set('s', st.base);
  const baseLab = { compare: st.baseCompare, sweep: false };
  for (const c of CONTROLS) {
    const a = c.get(baseExp, baseLab);
    const b = c.get(curExp, st.lab);
    if (a !== b) p.set(c.key, b);
  }
  if (st.free) p.set('free', '1');
  if (st.speed !== '1') p.set('speed', st.speed);
  if (st.window !== 'run') p.set('win', st.window);
  if (st.anyway) p.set('anyway', '1');
  return p.toString();
}

/** JSON with sorted keys (two objects with the same content give the same text). */
export function canonical(v) {
  if (Array.isArray(v)) return `[${v.map(canonical).join(',')}]`;
  if (v && typeof v === 'object')
    return `{${Object.keys(v)
      .sort()
      .map((k) => `${JSON.stringify(k)}:${canonical(v[k])}`)
      .join(',')}}`;
  return JSON.stringify(v);
}

/**
 * The short link of an experiment that is a built-in scenario with another nominal model (as
 * "Use the fitted model as nominal" makes): `{base: NAME, nom: 'm1:2.401e-6,k:0.1432'}` (the
 * nominal fields that differ, shortest round-trip numbers), or null when the experiment is not
 * exactly that (checked by rebuilding it: `rebuild(name, nominal)` gives the normalised
 * experiment JSON object or throws).
 */
export function nominalLink(custom, rebuild) {
  if (!custom?.nominal || typeof custom.name !== 'string') return null;
  let sc;
  try {
    sc = rebuild(custom.name, {});
  } catch {
    return null;
  }
  if (!sc?.nominal) return null;
  const keys = Object.keys(custom.nominal);
  if (Object.keys(sc.nominal).some((k) => !keys.includes(k))) return null;
  const diff = keys.filter((k) => custom.nominal[k] !== sc.nominal[k]);
  if (!diff.length || diff.some((k) => !/^[a-z0-9_]+$/.test(k) || !Number.isFinite(custom.nominal[k]))) return null;
  const nom = diff.map((k) => `${k}:${custom.nominal[k]}`).join(',');
  try {
    if (canonical(rebuild(custom.name, parseNominal(nom))) !== canonical(custom)) return null;
  } catch {
    return null;
  }
  return { base: custom.name, nom };
}

/** `m1:2.401e-6,k:0.1432` -> {m1: 2.401e-6, k: 0.1432} (throws, naming the bad part). */
export function parseNominal(text) {
  const out = {};
  for (const part of text.split(',')) {
    const [k, v, extra] = part.split(':');
    const x = Number(v);
    if (
      extra !== undefined ||
      !/^[a-z0-9_]+$/.test(k || '') ||
      v === undefined ||
      v.trim() === '' ||
      !Number.isFinite(x)
    )
      throw new Error(`the nominal model in the link (nom=) has a part "${part.slice(0, 40)}" that is not name:number`);
    out[k] = x;
  }
  return out;
}

/** Decodes a URL hash (without '#'). Returns {base, custom, overrides: [[key, value]], view, error (an unreadable experiment)}. */
export function decodeState(hash) {
  const p = new URLSearchParams(hash);
  const out = {
    base: p.get('s') || 'fig4',
    custom: null,
    overrides: [],
    free: p.get('free') === '1',
    speed: p.get('speed') || '1',
    window: p.get('win') || null,
    anyway: p.get('anyway') === '1',
  };
  if (p.has('x')) {
    out.base = 'custom';
    // A cut or mistyped link: say what is wrong with the experiment it carries, not the browser's
    // "Failed to execute 'atob'" or a JSON parser's offset.
    // The rest of the link (speed, window, ...) is still read; `error` says what was wrong.
    let text = null;
    try {
      text = unb64url(p.get('x'));
    } catch {
      out.error = 'the experiment in the link (x=) is not valid base64url: was the link cut or changed?';
    }
    if (text != null)
      try {
        out.custom = JSON.parse(text);
      } catch {
        out.error = `the experiment in the link (x=, ${text.length} characters) is not complete JSON: was the link cut?`;
      }
    if (out.error) out.base = 'fig4';
  }
  if (p.has('nom') && !p.has('x')) {
    try {
      out.nominal = parseNominal(p.get('nom'));
    } catch (err) {
      out.nominalError = err.message;
    }
  }
  for (const c of CONTROLS) if (p.has(c.key)) out.overrides.push([c.key, p.get(c.key)]);
  return out;
}
