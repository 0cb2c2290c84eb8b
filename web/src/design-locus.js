// The DOb root locus on the z-plane: g labels along the branches and the readout of a point
// (g, z, and the equivalent s = ln(z)/Ts). A branch is an eigenvalue that moves with g: at a
// marked g, the eigenvalues that moved between the neighbouring locus points (the others belong
// to the state feedback and filters, fixed in g). The readout follows the pointer near a branch
// (mouse hover, a touch or mouse drag) and the g slider (keyboard).
import { el, fmt } from './design-axes.js';

/** The g values (rad/s) marked along the branches, where the locus has them. */
export const MARK_G = [3, 10, 30, 100, 300, 1000, 3000];
const MOVED = 1e-6; // |dz| between neighbouring locus points above which an eigenvalue is on a branch
const LABEL_GAP = 26; // viewBox units between two labels (later ones are left out)

/** Index of the locus point nearest `g` (log distance). */
export function nearestPoint(locus, g) {
  let best = 0;
  let d = Infinity;
  locus.points.forEach((p, k) => {
    const dd = Math.abs(Math.log(p.g_rad_s / g));
    if (dd < d) {
      d = dd;
      best = k;
    }
  });
  return best;
}

/** The eigenvalues of locus point `k` that move with g ([re, im] list). */
export function branchPoints(locus, k) {
  const P = locus.points;
  const near = [P[k - 1], P[k + 1]].filter(Boolean);
  return P[k].z.filter(([re, im]) =>
    near.some((q) => Math.min(...q.z.map(([a, b]) => Math.hypot(a - re, b - im))) > MOVED),
  );
}

/** The readout's text of eigenvalue z = [re, im] at gain g: `g = .. rad/s: z = .., s = ..`. */
export function readoutText(g, [re, im], ts) {
  const mag = Math.hypot(re, im);
  const sr = Math.log(mag) / ts;
  const si = Math.atan2(im, re) / ts;
  const c = (a, b, u = '') => {
    const sign = b < 0 ? '−' : '+';
    return `${fmt(+a.toPrecision(4))} ${sign} ${fmt(+Math.abs(b).toPrecision(4))}j${u}`;
  };
  const outside = mag >= 1 ? ', outside the unit circle' : '';
  return (
    `g = ${fmt(+g.toPrecision(4))} rad/s: z = ${c(re, im)} (|z| = ${mag.toFixed(4)}${outside}), ` +
    `s = ln z / Ts = ${c(sr, si, ' rad/s')}`
  );
}

/** The g labels (rings and `g = N` text) for the locus layer, in view only, never overlapping. */
export function drawLabels(A, locus, layer) {
  const placed = [];
  const inView = (re, im) => re >= A.x0 && re <= A.x1 && im >= A.y0 && im <= A.y1;
  for (const gm of MARK_G) {
    if (gm < locus.points[0].g_rad_s || gm > locus.points[locus.points.length - 1].g_rad_s) continue;
    const k = nearestPoint(locus, gm);
    const g = locus.points[k].g_rad_s;
    for (const [re, im] of branchPoints(locus, k)) {
      if (!inView(re, im)) continue;
      el('circle', { cx: A.X(re), cy: A.Y(im), r: 3.5, class: 'd-gmark', 'data-g': g }, layer);
      if (im < -1e-9) continue; // a conjugate pair is labelled once, on its upper half
      const x = A.X(re) + 5;
      const y = A.Y(im) - 5;
      if (placed.some(([px, py]) => Math.hypot(px - x, py - y) < LABEL_GAP)) continue;
      placed.push([x, y]);
      const t = el('text', { x, y, class: 'd-tick d-glabel', 'data-g': g }, layer);
      t.textContent = `g=${fmt(+g.toPrecision(2))}`;
    }
  }
}

/**
 * The locus point nearest to the pointer, in screen px: `{g, z: [re, im], px}` or null when the
 * locus is farther than `within` px.
 */
export function pick(A, locus, ev, within = Infinity) {
  const r = A.svg.getBoundingClientRect();
  const sx = r.width / A.w;
  const sy = r.height / A.h;
  const px = ev.clientX - r.left;
  const py = ev.clientY - r.top;
  let best = null;
  let d = Infinity;
  for (const p of locus.points) {
    for (const z of p.z) {
      const dd = Math.hypot(A.X(z[0]) * sx - px, A.Y(z[1]) * sy - py);
      if (dd < d) {
        d = dd;
        best = { g: p.g_rad_s, z, px: dd };
      }
    }
  }
  return best && best.px <= within ? best : null;
}

/** The branch eigenvalue at g nearest the unit circle (what the keyboard's readout shows). */
export function dominant(locus, g) {
  const k = nearestPoint(locus, g);
  const b = branchPoints(locus, k);
  const z = (b.length ? b : locus.points[k].z).reduce((a, q) => (Math.hypot(...q) > Math.hypot(...a) ? q : a));
  return { g: locus.points[k].g_rad_s, z };
}
