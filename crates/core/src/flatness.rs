//! Differential-flatness references (paper eq. 31-38) from the flat output `y` (the paper's
//! `y_DFO`) and the disturbance estimates. DFC is exactly this with all estimates zero.

use crate::model::Params;
use crate::observer::Estimate;
use nalgebra::Vector4;

/// State and feed-forward references from the flat output derivatives `[y, .., y'''']` and the
/// estimates (torque units). Eq. 33-34, in the consistent form of NOTES.md section 4.
pub fn references(p: &Params, y: &[f64; 5], est: &Estimate) -> (Vector4<f64>, f64) {
    Coefficients::new(p).references(y, est)
}

/// The parameter products of eq. 33-34, formed once per nominal model so that
/// [`Coefficients::references`] (what [`crate::controller::Controller::step`] calls every
/// sample) does only the per-sample arithmetic: products and sums, no division.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficients {
    m2: f64,
    b2: f64,
    k: f64,
    /// `1 / k`: the factor of tau_mis_hat and tau_mis_hat' in x_ref, and of `q2_des` in y.
    inv_k: f64,
    /// `m1 m2`, `m1 b2 + m2 b1`, `b1 b2 + k (m1 + m2)`, `k (b1 + b2)`: the factors of y'''',
    /// y''', y'', y' in u_ref.
    u: [f64; 4],
    /// `b1 / k`: the factor of tau_mis_hat' in u_ref.
    b1_k: f64,
    /// `m1 / k`: the factor of tau_mis_hat'' in u_ref.
    m1_k: f64,
    /// `b2 k`, `1 / (k m2)` and `b2 / m2`: force mode's flat output (eq. 37-38) and its
    /// integrator.
    kb: f64,
    inv_km2: f64,
    b2_m2: f64,
}

/// The references of eq. 33-34 without the disturbance estimates (what DFC uses), from
/// [`Coefficients::without_estimates`]. With the estimates,
/// `x_ref = x + [tau_mis/k, tau_mis'/k, 0, 0]` and
/// `u_ref = u + tau_m + tau_mis + (b1/k) tau_mis' + (m1/k) tau_mis''`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WithoutEstimates {
    /// State reference without estimates.
    pub x: Vector4<f64>,
    /// Feed-forward torque without estimates, N m.
    pub u: f64,
}

impl Coefficients {
    /// For the nominal model `p`.
    pub fn new(p: &Params) -> Self {
        let Params { m1, m2, k, b1, b2 } = *p;
        Self {
            m2,
            b2,
            k,
            inv_k: 1.0 / k,
            u: [
                m1 * m2,
                m1 * b2 + m2 * b1,
                b1 * b2 + k * (m1 + m2),
                k * (b1 + b2),
            ],
            b1_k: b1 / k,
            m1_k: m1 / k,
            kb: b2 * k,
            inv_km2: 1.0 / (k * m2),
            b2_m2: b2 / m2,
        }
    }

    /// `b2 / m2`: in force mode the flat-output integrator's input is `y'' + (b2/m2) y'`.
    pub fn b2_m2(&self) -> f64 {
        self.b2_m2
    }

    /// The factors of `[tau_m, tau_mis, tau_mis', tau_mis'']` in `u_ref + K (x_ref - x)` for the
    /// feedback gain `gain`: `[1, 1 + K0/k, b1/k + K1/k, m1/k]` (the estimates enter `x_ref` in
    /// its first two rows only). The controller adds the estimates to its feedback through
    /// these, in one short sum.
    pub fn feedback_factors(&self, gain: &Vector4<f64>) -> [f64; 4] {
        [
            1.0,
            1.0 + gain[0] * self.inv_k,
            self.b1_k + gain[1] * self.inv_k,
            self.m1_k,
        ]
    }

    /// The references without estimates from the flat output derivatives `[y, .., y'''']`.
    #[inline]
    pub fn without_estimates(&self, y: &[f64; 5]) -> WithoutEstimates {
        let Self { m2, b2, k, u, .. } = *self;
        WithoutEstimates {
            x: Vector4::new(
                (m2 * y[2] + b2 * y[1]) + k * y[0],
                (m2 * y[3] + b2 * y[2]) + k * y[1],
                k * y[0],
                k * y[1],
            ),
            u: (u[0] * y[4] + u[1] * y[3]) + (u[2] * y[2] + u[3] * y[1]),
        }
    }

    /// The nominal references with the estimates added: `(x_ref, u_ref)`.
    #[inline]
    pub fn with_estimates(&self, n: &WithoutEstimates, est: &Estimate) -> (Vector4<f64>, f64) {
        let [tm, _, _] = est.matched;
        let [tmis, dtmis, ddtmis] = est.mismatched;
        let mut x = n.x;
        x[0] += tmis * self.inv_k;
        x[1] += dtmis * self.inv_k;
        let u = n.u + ((tm + tmis) + (self.b1_k * dtmis + self.m1_k * ddtmis));
        (x, u)
    }

    /// [`references`] with these coefficients.
    #[inline]
    pub fn references(&self, y: &[f64; 5], est: &Estimate) -> (Vector4<f64>, f64) {
        self.with_estimates(&self.without_estimates(y), est)
    }

    /// Position mode (eq. 35-36): `y = q2_des / k`, derivative by derivative, through the
    /// stored `1 / k`.
    #[inline]
    pub fn flat_output_position(&self, q2_des: &[f64; 5]) -> [f64; 5] {
        q2_des.map(|v| v * self.inv_k)
    }

    /// Force mode (eq. 37-38): `y'' = (F - tau_mis - b2 k y') / (k m2)` and its two
    /// derivatives, given `y, y'` (integrated by the caller, whose input is
    /// `y'' + (b2/m2) y'`, [`Coefficients::b2_m2`]) and the force reference `[F, F', F'']`;
    /// divisions by `k m2` through the stored `1 / (k m2)`.
    #[inline]
    pub fn flat_output_force(&self, y: f64, dy: f64, f_des: &[f64; 5], est: &Estimate) -> [f64; 5] {
        let (kb, c) = (self.kb, self.inv_km2);
        let ddy = (f_des[0] - est.mismatched[0] - kb * dy) * c;
        let d3y = (f_des[1] - est.mismatched[1] - kb * ddy) * c;
        let d4y = (f_des[2] - est.mismatched[2] - kb * d3y) * c;
        [y, dy, ddy, d3y, d4y]
    }
}

#[cfg(test)]
#[allow(clippy::disallowed_methods)] // std's f64 methods build test signals (clippy.toml)
mod tests {
    use super::*;

    /// On the nominal model the flat references satisfy the model equations exactly:
    /// x_ref' = A x_ref + b u_ref - tau_dis, checked with y = polynomial and constant disturbances.
    #[test]
    fn references_satisfy_the_model() {
        let p = Params::paper();
        let y_of = |t: f64| -> [f64; 6] {
            // y = t^5 so derivatives up to the 5th exist.
            [
                t.powi(5),
                5.0 * t.powi(4),
                20.0 * t.powi(3),
                60.0 * t * t,
                120.0 * t,
                120.0,
            ]
        };
        let est = Estimate {
            matched: [2e-3, 0.0, 0.0],
            mismatched: [-1e-3, 0.0, 0.0],
            velocity: None,
        };
        let t = 0.3;
        let y = y_of(t);
        let (x, u) = references(&p, &[y[0], y[1], y[2], y[3], y[4]], &est);
        let (xd, _) = references(&p, &[y[1], y[2], y[3], y[4], y[5]], &Estimate::default());
        // With constant estimates the derivative of x_ref is x_ref evaluated on shifted y, without
        // the constant estimate terms.
        let tau = p.e() * nalgebra::Vector2::new(est.matched[0], est.mismatched[0]);
        let rhs = p.a() * x + p.b() * u + tau;
        for i in 0..4 {
            assert!(
                (xd[i] - rhs[i]).abs() <= 1e-9 * rhs[i].abs().max(1.0),
                "row {i}: {} vs {}",
                xd[i],
                rhs[i]
            );
        }
    }

    /// The estimates through [`Coefficients::feedback_factors`] give `u_ref + K (x_ref - x)`:
    /// the folded sum the controller computes equals the unfolded one to rounding, for random
    /// flat outputs, estimates, states and gains.
    #[test]
    fn feedback_factors_fold_the_estimates_into_the_feedback() {
        let p = Params::paper();
        let c = Coefficients::new(&p);
        let mut rng = crate::rng::Rng::new(11);
        for _ in 0..2000 {
            let y: [f64; 5] = core::array::from_fn(|i| 1e-3 * rng.normal() * 10f64.powi(i as i32));
            let est = Estimate {
                matched: core::array::from_fn(|i| 1e-3 * rng.normal() * 10f64.powi(i as i32)),
                mismatched: core::array::from_fn(|i| 1e-3 * rng.normal() * 10f64.powi(i as i32)),
                velocity: None,
            };
            let x = Vector4::from_fn(|_, _| 0.1 * rng.normal());
            let gain = Vector4::new(0.5, 2e-3, -0.3, 1e-3).map(|g| g * (1.0 + rng.normal()));
            let (x_ref, u_ref) = c.references(&y, &est);
            let unfolded = u_ref + gain.dot(&(x_ref - x));
            let base = c.without_estimates(&y);
            let f = c.feedback_factors(&gain);
            let folded = base.u
                + gain.dot(&(base.x - x))
                + f[0] * est.matched[0]
                + f[1] * est.mismatched[0]
                + f[2] * est.mismatched[1]
                + f[3] * est.mismatched[2];
            let scale = u_ref.abs() + gain.abs().dot(&(x_ref.abs() + x.abs()));
            assert!(
                (folded - unfolded).abs() <= 1e-12 * scale,
                "{folded} vs {unfolded} (scale {scale})"
            );
        }
    }

    #[test]
    fn force_mode_spring_force_matches_the_demand() {
        let p = Params::paper();
        let est = Estimate {
            matched: [0.0; 3],
            mismatched: [3e-3, 0.0, 0.0],
            velocity: None,
        };
        let y =
            Coefficients::new(&p).flat_output_force(0.1, 0.2, &[0.01, 0.0, 0.0, 0.0, 0.0], &est);
        let (x, _) = references(&p, &y, &est);
        let spring = p.k * (x[0] - x[2]);
        assert!((spring - 0.01).abs() < 1e-15);
    }
}
