// Which plots a run shows (their titles, axis labels and series, by the run's mode and twins),
// and their y scales. Imports only the leaves plot-style.js and plot-extra.js.
import { COLORS, twinColor } from './plot-style.js';
import { labelOf } from './plot-extra.js';

/**
 * The plots of a run, [{id, title, yLabel, series: [{label, twin, field, scale, color, dash}]}]:
 * tracking, (force mode) q2, u, disturbances, flat output, then the user's `custom` plots
 * ([{x, y}]: against time, or XY with `xy: true`). `measured`: the rig's measured link angle and
 * spring force instead of the simulator's true ones; `omit`: fields with no data here; `ghost`:
 * the previous run's tracked output ({x, y, label}), drawn under the first plot.
 */
export function plotDefs({ twins, mode, measured = false, omit = [], custom = [], ghost = null }) {
  const first = twins[0];
  // A prediction (Rig mode's 'sim' twin) is drawn dashed on top of the measured line.
  // Columns by name (sea_core::telemetry::COLUMNS); legends name the quantity without its source suffix.
  const Q2 = measured ? 'q2_meas' : 'q2_true';
  const SF = measured ? 'spring_force_meas' : 'spring_force_true';
  const tw = (f, scale = 1, unit = '') =>
    twins.map((l, i) => ({
      label: `${f.replace(/_(true|meas)$/, '')} ${l.toUpperCase()}${unit}`,
      twin: l,
      field: f,
      scale,
      color: twinColor(l, i),
      dash: l === 'sim' ? [5, 4] : undefined,
    }));
  const one = (f, label, color, scale = 1, dash) => ({ label, twin: first, field: f, scale, color, dash });
  const force = mode === 'force';
  const defs = [
    force
      ? {
          id: 'track',
          title: 'Spring force (mN m) and reference',
          series: [one('r', 'reference', COLORS.ref, 1e3, [6, 4]), ...tw(SF, 1e3)],
        }
      : {
          id: 'track',
          title: 'Link angle q2 (rad) and reference',
          series: [one('r', 'reference', COLORS.ref, 1, [6, 4]), ...tw(Q2)],
        },
    ...(force ? [{ id: 'q2', title: 'Link angle q2 (rad)', yLabel: 'q2 (rad)', series: tw(Q2) }] : []),
    { id: 'u', title: 'Motor torque u (mN m)', yLabel: 'u (mN m)', series: tw('u', 1e3) },
    {
      id: 'dist',
      title: `Disturbances (mN m), ${first.toUpperCase()}: estimated vs true`,
      series: [
        one('tau_m_hat', 'τm est', '#1f6fd1', 1e3),
        one('tau_m_true', 'τm true', '#0b3d91', 1e3, [4, 3]),
        one('tau_mis_hat', 'τmis est', '#c0392b', 1e3),
        one('tau_mis_true', 'τmis true', '#6e0f0f', 1e3, [4, 3]),
        one('ext_link_true', 'push + load', COLORS.push, 1e3, [2, 2]),
      ].filter((x) => !omit.includes(x.field)),
    },
    { id: 'y', title: 'Flat output y', yLabel: 'y (rad)', series: tw('y') },
    // The user's plots: any column against time (unscaled, SI units) or against another column.
    ...custom.map((c, i) =>
      c.x === 't'
        ? {
            id: `c${i}`,
            custom: c,
            title: `${labelOf(c.y, mode)} against time`,
            yLabel: labelOf(c.y, mode),
            series: tw(c.y),
          }
        : {
            id: `c${i}`,
            custom: c,
            xy: true,
            title: `${labelOf(c.y, mode)} against ${labelOf(c.x, mode)}`,
            yLabel: labelOf(c.y, mode),
            xLabel: labelOf(c.x, mode),
            series: [],
          },
    ),
  ];
  defs[0].yLabel = force ? 'spring force (mN m)' : 'q2 (rad)';
  defs.find((d) => d.id === 'dist').yLabel = 'torque (mN m)';
  // The previous run's tracked output, grey and dotted under this run's lines ("overlay previous run").
  if (ghost) {
    defs[0].series.unshift({
      label: `previous run (${ghost.label})`,
      ghost: true,
      ext: ghost,
      color: '#8a8f98',
      dash: [2, 3],
    });
  }
  // The reference is drawn last, on top of the lines that track it (dashed, so they show through).
  for (const d of defs) d.series.sort((a, b) => (a.field === 'r') - (b.field === 'r'));
  return defs;
}

/**
 * uPlot's y scale of time plot `d`: the data's range, never narrower than `hint` ([lo, hi], the
 * scale the run will have) or a minimal span (so that a flat line near zero is not read on a
 * 0..100 axis). With `referenceAndFirst` (force mode's tracking plot with DFC beside PRC), the
 * range of the reference and the first twin only: DFC cannot hold a force in contact and runs
 * into the torque limit, and the staircase must stay readable.
 */
export function yScale(d, hint, referenceAndFirst = false) {
  const minSpan = d.id === 'track' || d.id === 'q2' || d.id === 'y' ? 1e-3 : 0.5;
  if (!referenceAndFirst)
    return {
      range: (u, lo, hi) => {
        if (!(hi >= lo)) {
          lo = hint ? hint[0] : -minSpan;
          hi = hint ? hint[1] : minSpan;
        }
        if (hint) {
          lo = Math.min(lo, hint[0]);
          hi = Math.max(hi, hint[1]);
        }
        if (hi - lo < minSpan) {
          const c = (hi + lo) / 2;
          lo = c - minSpan / 2;
          hi = c + minSpan / 2;
        }
        const pad = (hi - lo) * 0.06;
        return [lo - pad, hi + pad];
      },
    };
  return {
    range: (u) => {
      let lo = Infinity,
        hi = -Infinity;
      const first = d.series.findIndex((x) => !x.ext && x.field !== 'r') + 1;
      // the first twin, and the reference (drawn last)
      for (const k of [first, d.series.length])
        for (const v of u.data[k] || [])
          if (v != null) {
            if (v < lo) lo = v;
            if (v > hi) hi = v;
          }
      if (hint) {
        lo = Math.min(lo, hint[0]);
        hi = Math.max(hi, hint[1]);
      }
      if (!(hi >= lo)) return [0, 1];
      const pad = Math.max((hi - lo) * 0.1, 1e-3);
      return [lo - pad, hi + pad];
    },
  };
}
