//! ROS3P's constants and the linear algebra of one substep (the 2x2 core of `I - gamma h J`).

#[cfg(doc)]
use super::TruthPlant;

/// ROS3P's `gamma` (Lang & Verwer 2001).
pub(super) const ROS3P_GAMMA: f64 = 7.886751345948129e-1;

/// ROS3P's stage coefficients `c21`, `c31`, `c32` (Hairer-Wanner form, per unit step).
pub(super) const ROS3P_C: [f64; 3] = [-1.607695154586736, -3.464101615137755, -1.732050807568877];

/// The constants of ROS3P's substeps over a sample of `ts_s` in `n` substeps (`h = ts_s / n`):
/// what [`TruthPlant::ros3p`] and [`Factored`] use. Formed per call (two divisions, off the
/// chain from one sample's state to the next: caching it per `(Ts, n)` measured no faster).
#[derive(Debug, Clone, Copy)]
pub(super) struct StepSize {
    /// `gamma h`.
    pub(super) a: f64,
    /// `(gamma h)^2`.
    pub(super) a2: f64,
    /// `gamma h / m1`, `gamma h / m2`.
    pub(super) a_inv_m: [f64; 2],
    /// `c21 / h`, `c31 / h`, `c32 / h`.
    pub(super) c: [f64; 3],
}

impl StepSize {
    pub(super) fn of(ts_s: f64, n: u32, inv_m: [f64; 2]) -> Self {
        let h = ts_s / n as f64;
        let a = ROS3P_GAMMA * h;
        let ih = n as f64 / ts_s;
        Self {
            a,
            a2: a * a,
            a_inv_m: inv_m.map(|im| a * im),
            c: ROS3P_C.map(|c| c * ih),
        }
    }
}

/// `I - a J` for the Jacobian of an [`Eval`], eliminated down to its 2x2 core. `J` has rows
/// `[0 1 0 0]`, `[j10 j11 -j10 0]`, `[0 0 0 1]`, `[j30 0 j32 j33]` with `j11 = -d1 / m1`,
/// `j33 = -d3 / m2` (the damping slopes of [`Eval`]); with `z0 = r0 + a z1` and
/// `z2 = r2 + a z3` two equations in `z1, z3` remain:
/// `m11 = 1 - a j11 - a^2 j10`, `m12 = a^2 j10`, `m21 = -a^2 j30`, `m22 = 1 - a j33 - a^2 j32`.
/// The products with `a` that [`Factored::solve`] needs are formed here, once per substep.
#[derive(Debug, Clone, Copy)]
pub(super) struct Factored {
    pub(super) a: f64,
    /// `a j10`, `a j30`, `a j32`.
    pub(super) aj10: f64,
    pub(super) aj30: f64,
    pub(super) aj32: f64,
    /// `a m11`, `a m12`, `a m21`, `a m22`.
    pub(super) am11: f64,
    pub(super) am12: f64,
    pub(super) am21: f64,
    pub(super) am22: f64,
    pub(super) inv_det: f64,
}

impl Factored {
    #[inline]
    pub(super) fn new(e: &Eval, s: &StepSize) -> Self {
        let (a, a2) = (s.a, s.a2);
        let m11 = (1.0 - a2 * e.j10) + s.a_inv_m[0] * e.damp[0];
        let m12 = a2 * e.j10;
        let m21 = -a2 * e.j30;
        let m22 = (1.0 - a2 * e.j32) + s.a_inv_m[1] * e.damp[1];
        // With non-negative damping slopes m11 >= 1 + a^2 kd/m1 and m22 >= 1 + a^2 kd/m2, so
        // m11 m22 > a^4 kd^2 / (m1 m2) = m12 m21: not singular. A falling Stribeck branch has a
        // negative slope and lowers m11, m22 (fig4's motor: b1 + df/dv >= -7.5e-4 N m s/rad, so
        // by at most 0.13 with a/m1 = 179); a drop steep enough against a light enough inertia
        // could make `I - a J` singular, and the step's non-finite state is then reported as a
        // divergence by the simulation.
        Self {
            a,
            aj10: a * e.j10,
            aj30: a * e.j30,
            aj32: a * e.j32,
            am11: a * m11,
            am12: a * m12,
            am21: a * m21,
            am22: a * m22,
            inv_det: 1.0 / (m11 * m22 - m12 * m21),
        }
    }

    /// `a z` with `(I - a J) z = r` (ROS3P's stage `K = gamma h (I - gamma h J)^-1 r`).
    #[inline]
    pub(super) fn solve(&self, r: [f64; 4]) -> [f64; 4] {
        let a = self.a;
        let r1 = r[1] + self.aj10 * (r[0] - r[2]);
        let r3 = r[3] + (self.aj30 * r[0] + self.aj32 * r[2]);
        let k1 = (r1 * self.am22 - self.am12 * r3) * self.inv_det;
        let k3 = (self.am11 * r3 - self.am21 * r1) * self.inv_det;
        [a * r[0] + a * k1, k1, a * r[2] + a * k3, k3]
    }
}

/// Right-hand side at a state with the entries of its Jacobian that are not constant.
#[derive(Debug, Clone, Copy)]
pub(super) struct Eval {
    /// `[q1', q1'', q2', q2'']`.
    pub(super) dx: [f64; 4],
    /// d q1''/d q1 (= -d q1''/d q2).
    pub(super) j10: f64,
    /// d q2''/d q1.
    pub(super) j30: f64,
    /// d q2''/d q2.
    pub(super) j32: f64,
    /// The damping slopes, N m s/rad: `-m1 d q1''/d q1'` and `-m2 d q2''/d q2'`.
    pub(super) damp: [f64; 2],
}
