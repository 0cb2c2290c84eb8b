// Identification in the simulation lab: the user sets a truth plant, the page designs the
// identification experiment (sea-ident, in wasm), runs it on the simulator, fits m1, m2, k, b1,
// b2 and the Coulomb levels with 95 % intervals from u, q1, q2 only, and shows fitted against
// true and the measured FRF against the fitted and the true model. The fitted model can become
// the lab's nominal model.

const PARAMS = [
  ['m1', 'm1', 'kg m²'],
  ['m2', 'm2', 'kg m²'],
  ['k', 'k', 'N m/rad'],
  ['b1', 'b1', 'N m s/rad'],
  ['b2', 'b2', 'N m s/rad'],
  ['coulomb1_nm', 'Coulomb, motor', 'N m'],
  ['coulomb2_nm', 'Coulomb, link', 'N m'],
];
const INPUTS = [
  [
    'm1',
    'm1 (kg m²)',
    (p) => p.params.m1,
    (p, v) => {
      p.params.m1 = v;
    },
  ],
  [
    'm2',
    'm2 (kg m²)',
    (p) => p.params.m2,
    (p, v) => {
      p.params.m2 = v;
    },
  ],
  [
    'k',
    'k (N m/rad)',
    (p) => p.params.k,
    (p, v) => {
      p.params.k = v;
    },
  ],
  [
    'b1',
    'b1 (N m s/rad)',
    (p) => p.params.b1,
    (p, v) => {
      p.params.b1 = v;
    },
  ],
  [
    'b2',
    'b2 (N m s/rad)',
    (p) => p.params.b2,
    (p, v) => {
      p.params.b2 = v;
    },
  ],
  // A changed Coulomb level sets stiction with it; an unchanged one keeps the plant's stiction (the lab's is higher).
  [
    'fc1',
    'Coulomb motor (N m)',
    (p) => p.motor_friction.coulomb_nm,
    (p, v) => {
      if (v !== p.motor_friction.coulomb_nm) {
        p.motor_friction.coulomb_nm = v;
        p.motor_friction.stiction_nm = v;
      }
    },
  ],
  [
    'fc2',
    'Coulomb link (N m)',
    (p) => p.link_friction.coulomb_nm,
    (p, v) => {
      if (v !== p.link_friction.coulomb_nm) {
        p.link_friction.coulomb_nm = v;
        p.link_friction.stiction_nm = v;
      }
    },
  ],
  [
    'cpr1',
    'motor counts/rev',
    (p) => p.motor_counts_per_rev,
    (p, v) => {
      p.motor_counts_per_rev = Math.round(v);
    },
  ],
  [
    'cpr2',
    'link counts/rev',
    (p) => p.link_counts_per_rev,
    (p, v) => {
      p.link_counts_per_rev = Math.round(v);
    },
  ],
  [
    'noise',
    'noise (rad)',
    (p) => p.noise_rad,
    (p, v) => {
      p.noise_rad = v;
    },
  ],
];

/**
 * The fitted nominal model to the digits its fit warrants: each parameter to the fewest
 * significant digits (at least 4) whose rounding stays under a tenth of its 95 % interval's
 * half-width, so the lab's fields and link carry 2.401e-6, not 2.40109837212e-6.
 */
export function roundedNominal(report) {
  const out = {};
  for (const [k, v] of Object.entries(report.nominal)) {
    const ci = report[k]?.ci95;
    const half = ci ? Math.abs(ci[1] - ci[0]) / 2 : 0;
    let d = 4;
    let r = +v.toPrecision(d);
    while (d < 17 && !(Math.abs(r - v) <= half / 10)) {
      d++;
      r = +v.toPrecision(d);
    }
    out[k] = r;
  }
  return out;
}

const fmt = (v) => (v === 0 ? '0' : Math.abs(v) >= 1e-2 && Math.abs(v) < 1e3 ? v.toPrecision(4) : v.toExponential(3));
const abs = (z) => Math.hypot(z[0], z[1]);
const db = (x) => 20 * Math.log10(Math.max(x, 1e-300));

function el(tag, attrs = {}, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs))
    if (k === 'text') e.textContent = v;
    else e.setAttribute(k, v);
  e.append(...kids);
  return e;
}

/**
 * Draws |q1/u| and |q2/u| (dB) against log f: measured (with its ± 2σ bars where they reach
 * past the dot), fitted model, true model (dashed, over the fitted one). The canvas is sized to
 * its box in device pixels, so its 12 px labels stay 12 px on a phone; it redraws when the box
 * changes width. The legend names only what is drawn (`data-legend`).
 */
function drawFrf(canvas, report, trueFrf) {
  canvas.frf = [report, trueFrf];
  if (!canvas.frfObserved && typeof ResizeObserver !== 'undefined') {
    canvas.frfObserved = true;
    new ResizeObserver(() => {
      if (canvas.frf && Math.round(canvas.clientWidth) !== canvas.frfWidth)
        requestAnimationFrame(() => drawFrf(canvas, ...canvas.frf));
    }).observe(canvas);
  }
  const pts = report.frf.points;
  const ctx = canvas.getContext('2d');
  const dpr = window.devicePixelRatio || 1;
  const W = Math.max(240, Math.round(canvas.clientWidth || 720));
  const H = Math.round(Math.min(420, Math.max(320, W * 0.58)));
  canvas.frfWidth = W;
  canvas.width = Math.round(W * dpr);
  canvas.height = Math.round(H * dpr);
  canvas.style.height = `${H}px`;
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, W, H);
  ctx.font = '12px system-ui, sans-serif';
  const f0 = pts[0].f_hz * 0.8,
    f1 = pts[pts.length - 1].f_hz * 1.25;
  const L = 48,
    R = 8,
    panelH = H / 2;
  const x = (f) => L + ((W - L - R) * Math.log(f / f0)) / Math.log(f1 / f0);
  const DOT = 2.5;
  const legends = [];
  [
    ['q1', 'model_q1', 1],
    ['q2', 'model_q2', 3],
  ].forEach(([key, mk, ti], p) => {
    const vals0 = pts
      .flatMap((q) => [db(abs(q[key])), db(abs(q[mk]))])
      .concat(trueFrf.map((t) => db(Math.hypot(t[ti], t[ti + 1]))));
    const lo0 = Math.min(...vals0) - 6,
      hi0 = Math.max(...vals0) + 3;
    // Which of the ± 2σ bars reach past the dot (the rest are not drawn, nor promised).
    const top0 = p * panelH + 18,
      bot0 = (p + 1) * panelH - 22;
    const y0 = (v) => bot0 - ((bot0 - top0) * (v - lo0)) / (hi0 - lo0);
    const bars = pts.filter((q) => {
      const m = abs(q[key]),
        s = q[`${key}_std`];
      return (
        Math.abs(y0(db(m + 2 * s)) - y0(db(m))) > DOT + 0.5 ||
        (m > 2 * s ? Math.abs(y0(db(m - 2 * s)) - y0(db(m))) > DOT + 0.5 : true)
      );
    }).length;
    const barsNote = bars
      ? `, bars ± 2σ at ${bars} of ${pts.length} points; the others within the dot`
      : '; its ± 2σ within the dot';
    const parts = [`|${key} / u|: measured (blue${barsNote})`, 'fitted model (black)'];
    if (trueFrf.length) parts.push('true plant (grey, dashed)');
    // Wrapped to the canvas width: on a phone the legend takes two or three lines.
    const lines = [];
    for (const part of parts) {
      const cand = lines.length ? `${lines[lines.length - 1]}, ${part}` : part;
      if (lines.length && ctx.measureText(cand).width > W - L - R - 4) lines.push(part);
      else if (lines.length) lines[lines.length - 1] = cand;
      else lines.push(part);
    }
    legends.push(parts.join(', '));
    const top = p * panelH + 6 + 14 * lines.length,
      bot = (p + 1) * panelH - 22;
    const vals = pts
      .flatMap((q) => [db(abs(q[key])), db(abs(q[mk]))])
      .concat(trueFrf.map((t) => db(Math.hypot(t[ti], t[ti + 1]))));
    const lo = Math.min(...vals) - 6,
      hi = Math.max(...vals) + 3;
    const y = (v) => bot - ((bot - top) * (v - lo)) / (hi - lo);
    ctx.strokeStyle = '#d5d9e0';
    ctx.fillStyle = '#5b6470';
    ctx.lineWidth = 1;
    ctx.strokeRect(L, top, W - L - R, bot - top);
    for (const f of [1, 10, 100, 1000])
      if (f >= f0 && f <= f1) {
        ctx.beginPath();
        ctx.moveTo(x(f), top);
        ctx.lineTo(x(f), bot);
        ctx.stroke();
        ctx.fillText(`${f} Hz`, x(f) - 12, bot + 14);
      }
    ctx.fillText(`${Math.round(hi)} dB`, 2, top + 10);
    ctx.fillText(`${Math.round(lo)} dB`, 2, bot);
    ctx.fillStyle = '#1b1f24';
    lines.forEach((t, i) => ctx.fillText(t, 4, p * panelH + 14 + 14 * i));
    const line = (xy, color, dash) => {
      ctx.strokeStyle = color;
      ctx.setLineDash(dash);
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      xy.forEach(([a, b], i) => (i ? ctx.lineTo(x(a), y(b)) : ctx.moveTo(x(a), y(b))));
      ctx.stroke();
      ctx.setLineDash([]);
    };
    line(
      pts.map((q) => [q.f_hz, db(abs(q[mk]))]),
      '#1b1f24',
      [],
    );
    // The true plant over the fitted model (where they agree, the dashes show on the black line).
    line(
      trueFrf.map((t) => [t[0], db(Math.hypot(t[ti], t[ti + 1]))]),
      '#8c8c8c',
      [5, 4],
    );
    ctx.strokeStyle = '#1f6fd1';
    ctx.fillStyle = '#1f6fd1';
    ctx.lineWidth = 1.5;
    for (const q of pts) {
      const m = abs(q[key]),
        s = q[`${key}_std`];
      ctx.beginPath();
      ctx.moveTo(x(q.f_hz), y(db(m + 2 * s)));
      ctx.lineTo(x(q.f_hz), y(m > 2 * s ? db(m - 2 * s) : lo));
      ctx.stroke();
      ctx.beginPath();
      ctx.arc(x(q.f_hz), y(db(m)), DOT, 0, 2 * Math.PI);
      ctx.fill();
    }
  });
  canvas.dataset.legend = legends.join(' | ');
  canvas.dataset.trueLine = String(trueFrf.length);
  canvas.dataset.cssWidth = String(W);
}

/**
 * Mounts the identification panel in `root`.
 * @param {HTMLElement} root
 * @param {{identDesign: Function, identSimulate: Function, useNominal: (p: object) => void,
 *   labPlant?: () => object}} api
 */
export function mountIdent(root, { identDesign, identSimulate, useNominal, labPlant }) {
  const base = JSON.parse(identDesign('{}'));
  let plant = structuredClone(base.plant);
  const form = el('div', { class: 'ident-inputs' });
  for (const [key, label, get] of INPUTS) {
    const input = el('input', { id: `ident-${key}`, inputmode: 'decimal', size: '9', value: String(get(plant)) });
    form.append(el('label', {}, `${label} `, input));
  }
  const run = el('button', { type: 'button', id: 'ident-run', class: 'primary', text: 'Identify' });
  const use = el('button', {
    type: 'button',
    id: 'ident-use',
    text: 'Use the fitted model as nominal',
    disabled: '',
    title:
      "Restarts the lab (above) from t = 0 with the fitted m1, m2, k, b1, b2 as the controller's " +
      'nominal model; the truth plant stays',
  });
  const fromLab = el('button', { type: 'button', id: 'ident-lab-plant', text: "Use the lab's truth plant" });
  const fromDefault = el('button', {
    type: 'button',
    id: 'ident-default-plant',
    text: 'Back to the identification default',
  });
  const save = el('button', { type: 'button', id: 'ident-save', text: 'Save the identification experiment' });
  const msg = el('span', { id: 'ident-msg', class: 'msg', role: 'status' });
  const table = el('table', { id: 'ident-table', class: 'ident-table' });
  const canvas = el('canvas', {
    id: 'ident-frf',
    width: '720',
    height: '420',
    'aria-label': 'Measured FRF against the fitted and the true model',
  });
  canvas.hidden = true; // nothing to show before Identify: no blank box (issue 24)
  const fmtP = (q) =>
    `m1 ${fmt(q.params.m1)}, m2 ${fmt(q.params.m2)}, k ${fmt(q.params.k)}, ` +
    `${q.motor_counts_per_rev}/${q.link_counts_per_rev} counts/rev`;
  const plantNote = el('p', { id: 'ident-plant-note', class: 'msg' });
  const notePlant = (which) => {
    const lab = labPlant?.();
    plantNote.textContent =
      which === 'lab'
        ? `Truth plant: the lab's (${fmtP(plant)}; its stiction and Stribeck curve kept, which the fitted ` +
          `Coulomb level does not model). The lab's nominal stays as it is until "Use the fitted model as nominal".`
        : `Truth plant: sea-ident's default for the identification experiment (${fmtP(base.plant)}, ROS3P), ` +
          `not the lab's${lab ? ` (${fmtP(lab)})` : ''}: ` +
          `it differs from the controller's nominal model (m1 ${fmt(base.nominal.m1)}, k ${fmt(base.nominal.k)}) ` +
          `so the fit has something to find, with the paper's coarser encoders. ` +
          `Set any field, or take the lab's plant with the button below.`;
    root.dataset.plant = which;
  };
  root.append(
    el(
      'details',
      { id: 'ident-details' },
      el('summary', {
        text: 'Identify the model of a simulated actuator (m1, m2, k, b1, b2, friction from u, q1, q2)',
      }),
      el('p', {
        class: 'msg',
        text:
          'Set the truth plant; the page designs the identification experiment (a multisine link reference ' +
          'under a gentle DFC loop, 10 s), runs it here, and fits the parameters with 95 % intervals from ' +
          'the torque and the two encoder positions only (docs/identification.md). The intervals cover ' +
          "noise, not the method's small deterministic errors, so with fine encoders (8192/4096) they can " +
          'miss the truth by a fraction of a percent. The measured FRF leaves the linear model where ' +
          'Coulomb friction matters (the slow components).',
      }),
      plantNote,
      form,
      el('div', { class: 'runbar' }, fromLab, fromDefault),
      el('div', { class: 'runbar' }, run, use, save, msg),
      el('p', {
        id: 'ident-after',
        class: 'msg',
        text:
          'After Identify: the fitted parameters against the truth, with their 95 % intervals, and the ' +
          'measured FRF against the fitted and the true model (about 10 s of simulated run, a few seconds ' +
          'here).',
      }),
      el(
        'div',
        {
          class: 'ident-table-wrap',
          role: 'region',
          'aria-label': 'Identified parameters (the table scrolls sideways on a narrow screen)',
          tabindex: '0',
        },
        table,
      ),
      canvas,
    ),
  );
  let fitted = null;
  const fill = () => {
    for (const [key, , get] of INPUTS) $id(`ident-${key}`).value = String(get(plant));
  };
  fromLab.hidden = !labPlant;
  fromLab.addEventListener('click', () => {
    plant = structuredClone(labPlant());
    fill();
    notePlant('lab');
  });
  fromDefault.addEventListener('click', () => {
    plant = structuredClone(base.plant);
    fill();
    notePlant('default');
  });
  notePlant('default');
  const experiment = () => {
    const p = structuredClone(plant);
    for (const [key, label, , set] of INPUTS) {
      const v = Number($id(`ident-${key}`).value);
      if (!Number.isFinite(v) || v < 0) throw new Error(`${label}: must be a non-negative number`);
      set(p, v);
    }
    return identDesign(JSON.stringify({ plant: p }));
  };
  const $id = (id) => root.querySelector(`#${id}`);
  run.addEventListener('click', () => {
    msg.textContent = 'running the identification experiment…';
    run.disabled = true;
    setTimeout(() => {
      try {
        const t0 = performance.now();
        const out = JSON.parse(identSimulate(experiment()));
        fitted = roundedNominal(out.report);
        show(out, performance.now() - t0);
        use.disabled = false;
      } catch (e) {
        msg.textContent = `error: ${e.message || e}`;
        table.replaceChildren();
        root.dataset.state = 'error';
      } finally {
        run.disabled = false;
      }
    }, 0);
  });
  const show = (out, ms) => {
    const r = out.report;
    table.replaceChildren(
      el(
        'tr',
        {},
        ...['parameter', 'true', 'fitted', '95 % interval', 'error', 'interval holds truth'].map((h) =>
          el('th', { text: h }),
        ),
      ),
    );
    for (const [key, label, unit] of PARAMS) {
      const p = r[key],
        t = out.truth[key];
      const err = t ? `${(100 * (p.value / t - 1)).toFixed(2)} %` : '–';
      const ok = p.ci95[0] <= t && t <= p.ci95[1];
      table.append(
        el(
          'tr',
          { 'data-param': key, 'data-fit': String(p.value), 'data-truth': String(t), 'data-covered': String(ok) },
          el('td', { text: `${label} (${unit})` }),
          el('td', { text: fmt(t) }),
          el('td', { text: fmt(p.value) }),
          el('td', { text: `[${fmt(p.ci95[0])}, ${fmt(p.ci95[1])}]` }),
          el('td', { text: err }),
          el('td', { text: ok ? 'yes' : 'no' }),
        ),
      );
    }
    canvas.hidden = false;
    root.querySelector('#ident-after').hidden = true;
    drawFrf(canvas, r, out.true_frf);
    msg.textContent =
      `fitted from ${r.fit.samples} samples in ${Math.round(ms)} ms ` +
      `(filter ${Math.round(r.fit.filter_cutoff_hz)} Hz, FRF over ${r.frf.periods} periods)`;
    root.dataset.state = 'done';
  };
  use.addEventListener('click', () => {
    if (!fitted) return;
    useNominal(fitted);
    msg.textContent =
      `the lab restarted from t = 0 with the fitted nominal (m1 ${fmt(fitted.m1)}, m2 ${fmt(fitted.m2)}, ` +
      `k ${fmt(fitted.k)}); its truth plant is unchanged. The run is at the top of the page.`;
    root.dataset.used = '1';
  });
  save.addEventListener('click', () => {
    try {
      const text = experiment();
      const a = el('a', {
        href: URL.createObjectURL(new Blob([text], { type: 'application/json' })),
        download: 'ident.json',
      });
      a.click();
      setTimeout(() => URL.revokeObjectURL(a.href), 1000);
    } catch (e) {
      msg.textContent = `error: ${e.message || e}`;
    }
  });
}

/**
 * The identification flow on the Rig tab: the operator runs the identification experiment on the
 * rig (a normal experiment object in `start_run`), the page fits the run's recording
 * (`api/runs/ID.csv`, u and the encoder positions q1, q2) in wasm, shows the fit and the FRF
 * against the fitted model, and starts the next run with the identified nominal model.
 * @param {HTMLElement} root
 * @param {{rig: object, identDesign: Function, identCsv: Function, scenario: Function}} api
 */
export function mountIdentRig(root, { rig, identDesign, identCsv, scenario }) {
  const runBtn = el('button', { type: 'button', id: 'rig-ident-run', text: 'Run the identification experiment' });
  const nextBtn = el('button', {
    type: 'button',
    id: 'rig-ident-next',
    text: 'Start the selected experiment with the identified nominal',
    disabled: '',
  });
  const msg = el('span', { id: 'rig-ident-msg', class: 'msg', role: 'status' });
  const table = el('table', { id: 'rig-ident-table', class: 'ident-table' });
  const canvas = el('canvas', {
    id: 'rig-ident-frf',
    width: '720',
    height: '420',
    'aria-label': 'Rig FRF against the fitted model',
  });
  canvas.hidden = true;
  root.append(
    el('h3', { text: 'Identification' }),
    el('p', {
      class: 'msg',
      text:
        'Runs a multisine link reference under a gentle DFC loop (10 s, link within ±0.5 rad, ' +
        'feed-forward within 40 % of the torque limit), then fits m1, m2, k, b1, b2 and Coulomb friction ' +
        'with 95 % intervals from the recorded torque and encoder positions.',
    }),
    el('div', { class: 'runbar' }, runBtn, nextBtn, msg),
    table,
    canvas,
  );
  let design = null;
  let runId = null;
  let fitted = null;
  const orig = rig.onMessage.bind(rig);
  rig.onMessage = (m) => {
    orig(m);
    if (m.type === 'run_started' && design && m.experiment?.name === design.name && runId === 'pending')
      runId = m.run_id;
    if (m.type === 'run_ended' && m.run_id === runId) fit(m);
  };
  const fit = async (m) => {
    if (m.reason !== 'completed') {
      msg.textContent = `the identification run ended early (${m.reason}): no fit`;
      root.dataset.state = 'error';
      return;
    }
    msg.textContent = 'fitting the recorded run…';
    try {
      // the watched rig's recording (a pool server: `?rig=`, rig.js `watch`)
      const q = rig.rigId ? `?rig=${encodeURIComponent(rig.rigId)}` : '';
      const res = await fetch(`api/runs/${encodeURIComponent(m.run_id)}.csv${q}`);
      if (!res.ok) throw new Error(`HTTP ${res.status} for the run's CSV`);
      const r = JSON.parse(identCsv(await res.text(), JSON.stringify(design)));
      fitted = r.nominal;
      table.replaceChildren(
        el('tr', {}, ...['parameter', 'fitted', '95 % interval'].map((h) => el('th', { text: h }))),
      );
      for (const [key, label, unit] of PARAMS) {
        const p = r[key];
        table.append(
          el(
            'tr',
            {
              'data-param': key,
              'data-fit': String(p.value),
              'data-lo': String(p.ci95[0]),
              'data-hi': String(p.ci95[1]),
            },
            el('td', { text: `${label} (${unit})` }),
            el('td', { text: fmt(p.value) }),
            el('td', { text: `[${fmt(p.ci95[0])}, ${fmt(p.ci95[1])}]` }),
          ),
        );
      }
      canvas.hidden = false;
      drawFrf(canvas, r, []);
      msg.textContent = `run ${m.run_id}: fitted from ${r.fit.samples} samples (FRF over ${r.frf.periods} periods)`;
      nextBtn.disabled = false;
      root.dataset.state = 'done';
    } catch (e) {
      msg.textContent = `error: ${e.message || e}`;
      root.dataset.state = 'error';
    }
  };
  runBtn.addEventListener('click', () => {
    design = JSON.parse(identDesign('{}'));
    runId = 'pending';
    root.dataset.state = 'running';
    msg.textContent = 'identification run requested';
    rig.command('start_run', { experiment: design });
  });
  nextBtn.addEventListener('click', () => {
    if (!fitted) return;
    const name = document.getElementById('rig-exp')?.value || 'fig4';
    const e = JSON.parse(scenario(name));
    rig.command('start_run', { experiment: { ...e, nominal: fitted } });
    msg.textContent =
      `started ${name} with the identified nominal ` +
      `(m1 ${fmt(fitted.m1)}, m2 ${fmt(fitted.m2)}, k ${fmt(fitted.k)})`;
  });
}
