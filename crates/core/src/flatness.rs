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
/// sample) does only the per-sample arithmetic. Each product is the very expression
/// [`references`] used to form per call, so results keep their bits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficients {
    m2: f64,
    b2: f64,
    k: f64,
    /// `m1 m2`, `m1 b2 + m2 b1`, `b1 b2 + k (m1 + m2)`, `k (b1 + b2)`: the factors of y'''',
    /// y''', y'', y' in u_ref.
    u: [f64; 4],
    /// `b1 / k`: the factor of tau_mis_hat' in u_ref.
    b1_k: f64,
    /// `m1 / k`: the factor of tau_mis_hat'' in u_ref.
    m1_k: f64,
}

impl Coefficients {
    /// For the nominal model `p`.
    pub fn new(p: &Params) -> Self {
        let Params { m1, m2, k, b1, b2 } = *p;
        Self {
            m2,
            b2,
            k,
            u: [
                m1 * m2,
                m1 * b2 + m2 * b1,
                b1 * b2 + k * (m1 + m2),
                k * (b1 + b2),
            ],
            b1_k: b1 / k,
            m1_k: m1 / k,
        }
    }

    /// [`references`] with these coefficients.
    #[inline]
    pub fn references(&self, y: &[f64; 5], est: &Estimate) -> (Vector4<f64>, f64) {
        let Self { m2, b2, k, u, .. } = *self;
        let [tm, _, _] = est.matched;
        let [tmis, dtmis, ddtmis] = est.mismatched;
        let x_ref = Vector4::new(
            m2 * y[2] + b2 * y[1] + k * y[0] + tmis / k,
            m2 * y[3] + b2 * y[2] + k * y[1] + dtmis / k,
            k * y[0],
            k * y[1],
        );
        let u_ref = u[0] * y[4]
            + u[1] * y[3]
            + u[2] * y[2]
            + u[3] * y[1]
            + tm
            + tmis
            + self.b1_k * dtmis
            + self.m1_k * ddtmis;
        (x_ref, u_ref)
    }
}

/// Position mode (eq. 35-36): `y = q2_des / k`, derivative by derivative.
pub fn flat_output_position(p: &Params, q2_des: &[f64; 5]) -> [f64; 5] {
    q2_des.map(|v| v / p.k)
}

/// Force mode (eq. 37-38): `y'' = (F - tau_mis - b2 k y') / (k m2)` and its two derivatives,
/// given `y, y'` (integrated by the caller) and the force reference `[F, F', F'']`.
pub fn flat_output_force(
    p: &Params,
    y: f64,
    dy: f64,
    f_des: &[f64; 5],
    est: &Estimate,
) -> [f64; 5] {
    let c = p.k * p.m2;
    let kb = p.b2 * p.k;
    let ddy = (f_des[0] - est.mismatched[0] - kb * dy) / c;
    let d3y = (f_des[1] - est.mismatched[1] - kb * ddy) / c;
    let d4y = (f_des[2] - est.mismatched[2] - kb * d3y) / c;
    [y, dy, ddy, d3y, d4y]
}

#[cfg(test)]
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

    #[test]
    fn force_mode_spring_force_matches_the_demand() {
        let p = Params::paper();
        let est = Estimate {
            matched: [0.0; 3],
            mismatched: [3e-3, 0.0, 0.0],
            velocity: None,
        };
        let y = flat_output_force(&p, 0.1, 0.2, &[0.01, 0.0, 0.0, 0.0, 0.0], &est);
        let (x, _) = references(&p, &y, &est);
        let spring = p.k * (x[0] - x[2]);
        assert!((spring - 0.01).abs() < 1e-15);
    }
}
