// The bandwidth sweep's chart (paper fig. 5): error and u noise against the DOb bandwidth g.
import uPlot from './vendor/uPlot.esm.js';
import { COLORS } from './plot-style.js';

/**
 * The point of a bandwidth sweep (paper fig. 5): error and noise against the DOb bandwidth g, one
 * point per sweep twin, error on the left axis, u noise on the right. Returns the uPlot.
 */
export function sweepChart(container, { gs, error, noise, errorLabel, width }) {
  const div = document.createElement('div');
  div.className = 'plot';
  div.id = 'plot-sweep';
  div.setAttribute('role', 'figure');
  div.setAttribute(
    'aria-label',
    `${errorLabel} and u noise (mN m) against the DOb bandwidth g: ` +
      `${gs.map((g, i) => `g ${g}: ${+error[i].toPrecision(3)}, ${+noise[i].toPrecision(3)}`).join('; ')}`,
  );
  const h = document.createElement('h3');
  h.textContent = `Sweep: ${errorLabel} and u noise against g`;
  div.append(h);
  container.append(div);
  const u = new uPlot(
    {
      width: Math.max(160, width),
      height: 180,
      scales: { x: { time: false }, err: {}, noise: {} },
      series: [
        { label: 'g (rad/s)' },
        { label: errorLabel, scale: 'err', stroke: COLORS.prc, width: 2, points: { size: 7 } },
        { label: 'u noise (mN m)', scale: 'noise', stroke: COLORS.dfc, width: 2, dash: [5, 3], points: { size: 7 } },
      ],
      axes: [
        { label: 'g (rad/s)', size: 40 },
        { scale: 'err', size: 56, values: (x, v) => v.map((a) => +a.toPrecision(3)) },
        { scale: 'noise', side: 1, size: 56, grid: { show: false }, values: (x, v) => v.map((a) => +a.toPrecision(3)) },
      ],
    },
    [gs, error, noise],
    div,
  );
  new ResizeObserver(() => {
    if (div.clientWidth) u.setSize({ width: div.clientWidth, height: 180 });
  }).observe(div);
  return u;
}
