// Loop figures of the designed sampled loop: the loop broken at the plant input. designLoop gives
// the closed loop z[k+1] = M z[k] (+ inputs), z = [plant x (4), controller state], whose torque
// row is u = C[4] z and whose plant rows are M[:4] = [Phi 0] + Gam C[4] (design-export.js checks
// this in Python). Opened at u: the plant driven by u_in, the controller rows M[4:] as they run,
// u_out = C[4] z; L(z) = -u_out/u_in, so that 1 + L = 0 gives M's eigenvalues. Gain and phase
// margins, the peak sensitivity Ms = max |1/(1+L)| and the closed-loop bandwidth (reference -> q2,
// -3 dB) on the page's frequency grid. Linearised: friction, saturation and encoders are not in it.

/** Solves (zI - A) x = b for complex z (re, im), A real n x n (rows), b real; returns [re[], im[]]. */
function solveShifted(A, zr, zi, b) {
  const n = A.length;
  const R = A.map((row, i) => row.map((v, j) => (i === j ? zr : 0) - v));
  const I = A.map((row, i) => row.map((_, j) => (i === j ? zi : 0)));
  const br = b.slice();
  const bi = b.map(() => 0);
  for (let k = 0; k < n; k++) {
    let p = k;
    let best = -1;
    for (let r = k; r < n; r++) {
      const m = Math.abs(R[r][k]) + Math.abs(I[r][k]);
      if (m > best) {
        best = m;
        p = r;
      }
    }
    if (p !== k) {
      [R[k], R[p]] = [R[p], R[k]];
      [I[k], I[p]] = [I[p], I[k]];
      [br[k], br[p]] = [br[p], br[k]];
      [bi[k], bi[p]] = [bi[p], bi[k]];
    }
    const pr = R[k][k];
    const pi = I[k][k];
    const d = pr * pr + pi * pi;
    for (let r = k + 1; r < n; r++) {
      const ar = R[r][k];
      const ai = I[r][k];
      if (ar === 0 && ai === 0) continue;
      const fr = (ar * pr + ai * pi) / d;
      const fi = (ai * pr - ar * pi) / d; // f = a / piv
      for (let j = k; j < n; j++) {
        const vr = R[k][j];
        const vi = I[k][j];
        R[r][j] -= fr * vr - fi * vi;
        I[r][j] -= fr * vi + fi * vr;
      }
      const vr = br[k];
      const vi = bi[k];
      br[r] -= fr * vr - fi * vi;
      bi[r] -= fr * vi + fi * vr;
    }
  }
  const xr = new Array(n).fill(0);
  const xi = new Array(n).fill(0);
  for (let i = n - 1; i >= 0; i--) {
    let sr = br[i];
    let si = bi[i];
    for (let j = i + 1; j < n; j++) {
      sr -= R[i][j] * xr[j] - I[i][j] * xi[j];
      si -= R[i][j] * xi[j] + I[i][j] * xr[j];
    }
    const pr = R[i][i];
    const pi = I[i][i];
    const d = pr * pr + pi * pi;
    xr[i] = (sr * pr + si * pi) / d;
    xi[i] = (si * pr - sr * pi) / d;
  }
  return [xr, xi];
}

/** L(e^{jwTs}) of one law's loop at the frequencies `w` (rad/s): [{re, im}]. */
export function loopGain(law, ts, w) {
  const { M, C } = law;
  const n = M.length;
  const u = C[4];
  // Gam (the plant's torque input) from the plant rows: M[:4][j] = [Phi 0][j] + Gam u[j] for j >= 4.
  const j0 = u.findIndex((v, j) => j >= 4 && Math.abs(v) > 0);
  const gam = [0, 1, 2, 3].map((i) => (j0 < 0 ? 0 : M[i][j0] / u[j0]));
  const A = M.map((row, i) => (i < 4 ? row.map((v, j) => v - gam[i] * u[j]) : row.slice()));
  const b = [...gam, ...new Array(n - 4).fill(0)];
  return w.map((wk) => {
    const [xr, xi] = solveShifted(A, Math.cos(wk * ts), Math.sin(wk * ts), b);
    let re = 0;
    let im = 0;
    for (let j = 0; j < n; j++) {
      re += u[j] * xr[j];
      im += u[j] * xi[j];
    }
    return { re: -re, im: -im };
  });
}

/**
 * Margins of L on the grid `w`, as MATLAB's `margin` picks them (the smallest of each): the gain
 * margin (dB) over the phase crossovers (L real and negative) and the phase margin (deg) over the
 * gain crossovers (|L| = 1), with their frequencies; a crossover where |L| > 1 gives a negative
 * gain margin (the gain may not be lowered that much: a conditionally stable loop). Ms = max
 * |1/(1+L)| and where.
 */
export function margins(L, w) {
  const mag = L.map((z) => Math.hypot(z.re, z.im));
  const ph = L.map((z) => (Math.atan2(z.im, z.re) * 180) / Math.PI);
  const gms = [];
  const pms = [];
  let ms = 0;
  let wms = null;
  for (let k = 0; k < w.length; k++) {
    const s = 1 / Math.hypot(1 + L[k].re, L[k].im);
    if (s > ms) {
      ms = s;
      wms = w[k];
    }
    if (k === 0) continue;
    if ((mag[k - 1] - 1) * (mag[k] - 1) <= 0 && mag[k - 1] !== mag[k]) {
      const f = (1 - mag[k - 1]) / (mag[k] - mag[k - 1]);
      let d = ph[k] - ph[k - 1];
      if (d > 180) d -= 360;
      if (d < -180) d += 360;
      const pm = ((((180 + ph[k - 1] + f * d + 180) % 360) + 360) % 360) - 180;
      pms.push({ pm, w: w[k - 1] + f * (w[k] - w[k - 1]) });
    }
    if (L[k - 1].im * L[k].im <= 0 && L[k - 1].im !== L[k].im) {
      const f = L[k - 1].im / (L[k - 1].im - L[k].im);
      const re = L[k - 1].re + f * (L[k].re - L[k - 1].re);
      if (re < 0) gms.push({ gm: -20 * Math.log10(-re), w: w[k - 1] + f * (w[k] - w[k - 1]) });
    }
  }
  const gm = gms.reduce((a, b) => (a && Math.abs(a.gm) <= Math.abs(b.gm) ? a : b), null);
  const pm = pms.reduce((a, b) => (a && Math.abs(a.pm) <= Math.abs(b.pm) ? a : b), null);
  return {
    gain_margin_db: gm?.gm ?? null,
    phase_crossover_rad_s: gm?.w ?? null,
    phase_margin_deg: pm?.pm ?? null,
    gain_crossover_rad_s: pm?.w ?? null,
    gain_margins: gms,
    phase_margins: pms,
    ms,
    ms_rad_s: wms,
  };
}

/** -3 dB bandwidth (rad/s) of a magnitude curve relative to its first point; null if it never drops. */
export function bandwidth(mag, w) {
  const ref = mag[0] / Math.SQRT2;
  for (let k = 1; k < w.length; k++)
    if (mag[k] < ref) {
      const f = (mag[k - 1] - ref) / (mag[k - 1] - mag[k]);
      return w[k - 1] + f * (w[k] - w[k - 1]);
    }
  return null;
}

/**
 * The closed loop's motor disturbance -> torque response H (sea-core's matrices, no opening):
 * the disturbance enters where u does (with the opposite sign), so H = L/(1+L) and 1 - H is the
 * input sensitivity 1/(1+L). A check of loopGain's opening (e2e review.test.js).
 */
export function motorDisturbanceToTorque(law, ts, w) {
  const { M, B, C, D } = law;
  const b = M.map((_, i) => B[i][0]);
  return w.map((wk) => {
    const [xr, xi] = solveShifted(M, Math.cos(wk * ts), Math.sin(wk * ts), b);
    let re = D[4][0];
    let im = 0;
    for (let j = 0; j < M.length; j++) {
      re += C[4][j] * xr[j];
      im += C[4][j] * xi[j];
    }
    return { re, im };
  });
}
