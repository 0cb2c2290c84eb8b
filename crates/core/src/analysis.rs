//! Eigenvalue analysis of the sampled closed loop: the nominal ZOH plant in feedback with the
//! controller exactly as it runs (velocity estimator, observer, flatness references, gain).
//!
//! The loop matrix is not re-derived by hand: it is read off the real [`Controller::step`] by
//! feeding it unit perturbations of the joint state (plant state + controller state) with a zero
//! reference. The loop is linear (saturation is lifted for the analysis), so these columns are the
//! exact one-sample transition matrix of what runs. The torque computed from the sample at `k` is
//! applied over `[k, k+1)` (no extra computation delay). Encoder quantisation and friction are
//! nonlinear and not part of it. Force mode adds the flat-output integrator, whose `y` state is a
//! pure integral (eigenvalue 1 in free space), so the analysis is done in position mode, which has
//! the same observer and feedback loop.

use crate::controller::{Controller, ControllerConfig, Measurement, Mode};
use crate::error::CoreError;
use crate::gains::Pole;
use crate::linalg::eigenvalues;
use crate::model::Params;
use alloc::{vec, vec::Vec};
use nalgebra::{Complex, DMatrix, Vector4};

/// The sampled closed loop with its inputs and outputs, read off [`Controller::step`]:
/// `z[k+1] = M z[k] + B w[k]`, `y[k] = C z[k] + D w[k]`, with the joint state `z` (plant x, then
/// the controller's state), the inputs `w` and outputs `y` indexed by the constants below.
///
/// The disturbances are torques held over the sample (exact ZOH, `Gamma_d`); the reference input
/// is the value of `q2_des` and its four time derivatives at sample k, as the controller receives
/// them. The outputs are read at sample k, before the plant moves.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledLoop {
    /// One-sample transition matrix M (n x n).
    pub transition: DMatrix<f64>,
    /// Input matrix B (n x [`SampledLoop::INPUTS`]).
    pub input: DMatrix<f64>,
    /// Output matrix C ([`SampledLoop::OUTPUTS`] x n).
    pub output: DMatrix<f64>,
    /// Feed-through D ([`SampledLoop::OUTPUTS`] x [`SampledLoop::INPUTS`]).
    pub feedthrough: DMatrix<f64>,
    /// Row time, s.
    pub ts_s: f64,
}

impl SampledLoop {
    /// Input: matched (motor-side) disturbance torque `tau_m`, N m.
    pub const MOTOR_DISTURBANCE: usize = 0;
    /// Input: mismatched (link-side) disturbance torque `tau_mis`, N m.
    pub const LINK_DISTURBANCE: usize = 1;
    /// Input: `q2_des` (rad); its i-th derivative is input `REFERENCE + i`, i = 0..=4.
    pub const REFERENCE: usize = 2;
    /// Number of inputs.
    pub const INPUTS: usize = 7;
    /// Output: link angle q2, rad.
    pub const LINK_ANGLE: usize = 0;
    /// Output: tracking error `q2 - q2_des`, rad (the sign of [`crate::telemetry::Row::error`]).
    pub const ERROR: usize = 1;
    /// Output: estimate of `tau_m`, N m.
    pub const MOTOR_ESTIMATE: usize = 2;
    /// Output: estimate of `tau_mis`, N m.
    pub const LINK_ESTIMATE: usize = 3;
    /// Output: motor torque u, N m (unsaturated).
    pub const TORQUE: usize = 4;
    /// Number of outputs.
    pub const OUTPUTS: usize = 5;
}

/// The sampled closed loop of `cfg` on the nominal model, with inputs and outputs
/// ([`SampledLoop`]); position mode, saturation lifted (see the module doc).
pub fn sampled_loop(cfg: &ControllerConfig, nominal: &Params) -> Result<SampledLoop, CoreError> {
    sampled_loop_on(cfg, nominal, nominal)
}

/// The sampled closed loop of `cfg` designed on `nominal` and running on a plant whose linear
/// part is `truth` (the ZOH of `truth`'s m1, m2, k, b1, b2): the model-mismatch case. Friction,
/// backlash, contact, saturation and encoder quantisation are not in it (see the module doc).
pub fn sampled_loop_on(
    cfg: &ControllerConfig,
    nominal: &Params,
    truth: &Params,
) -> Result<SampledLoop, CoreError> {
    let mut cfg = cfg.clone();
    cfg.mode = Mode::Position;
    cfg.torque_limit_nm = f64::MAX;
    let proto = Controller::new(&cfg, nominal)?;
    let d = truth.discretize(cfg.ts_s)?;
    let nc = proto.state_len();
    let n = 4 + nc;
    let (ni, no) = (SampledLoop::INPUTS, SampledLoop::OUTPUTS);
    let mut lp = SampledLoop {
        transition: DMatrix::zeros(n, n),
        input: DMatrix::zeros(n, ni),
        output: DMatrix::zeros(no, n),
        feedthrough: DMatrix::zeros(no, ni),
        ts_s: cfg.ts_s,
    };
    let mut z = vec![0.0; n];
    let mut cs = vec![0.0; nc];
    // Columns 0..n: unit joint states, zero reference; n..n+5: unit reference derivatives.
    for j in 0..n + 5 {
        z.iter_mut().for_each(|v| *v = 0.0);
        let mut r = [0.0; 5];
        if j < n {
            z[j] = 1.0;
        } else {
            r[j - n] = 1.0;
        }
        let mut c = proto.clone();
        c.set_state(&z[4..]);
        let x = Vector4::new(z[0], z[1], z[2], z[3]);
        let out = c.step(
            &Measurement {
                q1: x[0],
                q2: x[2],
                dq1: x[1],
                dq2: x[3],
            },
            &r,
        );
        let xn = d.phi * x + d.gamma * out.u;
        c.state(&mut cs);
        let y = [
            x[2],
            x[2] - r[0],
            out.estimate.matched[0],
            out.estimate.mismatched[0],
            out.u,
        ];
        let (mut next, mut outs) = if j < n {
            (lp.transition.column_mut(j), lp.output.column_mut(j))
        } else {
            let col = SampledLoop::REFERENCE + j - n;
            (lp.input.column_mut(col), lp.feedthrough.column_mut(col))
        };
        for i in 0..4 {
            next[i] = xn[i];
        }
        for i in 0..nc {
            next[4 + i] = cs[i];
        }
        for (i, v) in y.iter().enumerate() {
            outs[i] = *v;
        }
    }
    for i in 0..4 {
        lp.input[(i, SampledLoop::MOTOR_DISTURBANCE)] = d.gamma_d[(i, 0)];
        lp.input[(i, SampledLoop::LINK_DISTURBANCE)] = d.gamma_d[(i, 1)];
    }
    Ok(lp)
}

/// The one-sample transition matrix of the sampled closed loop (state: plant x, then controller).
pub fn sampled_closed_loop(
    cfg: &ControllerConfig,
    nominal: &Params,
) -> Result<DMatrix<f64>, CoreError> {
    Ok(sampled_loop(cfg, nominal)?.transition)
}

/// Spectral radius of the sampled closed loop (< 1: stable).
pub fn spectral_radius(cfg: &ControllerConfig, nominal: &Params) -> Result<f64, CoreError> {
    let m = sampled_closed_loop(cfg, nominal)?;
    let ev = eigenvalues(&m).ok_or(CoreError::Numerical("eigenvalues did not converge"))?;
    Ok(ev.iter().map(|z| z.norm()).fold(0.0, f64::max))
}

/// The sampled closed loop's eigenvalues mapped to equivalent continuous poles `ln(z)/Ts`
/// (rad/s), sorted by real part; eigenvalues at 0 (pure delays) are left out.
pub fn closed_loop_poles(cfg: &ControllerConfig, nominal: &Params) -> Result<Vec<Pole>, CoreError> {
    let m = sampled_closed_loop(cfg, nominal)?;
    let ev = eigenvalues(&m).ok_or(CoreError::Numerical("eigenvalues did not converge"))?;
    Ok(to_s_plane(&ev, cfg.ts_s))
}

fn to_s_plane(ev: &[Complex<f64>], ts: f64) -> Vec<Pole> {
    let mut out: Vec<Pole> = ev
        .iter()
        .filter(|z| z.norm() > 1e-9)
        .map(|z| {
            let s = z.ln() / ts;
            Pole {
                re: s.re,
                im: if s.im.abs() < 1e-6 { 0.0 } else { s.im },
            }
        })
        .collect();
    out.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
    out
}

/// Poles of the plant with state feedback alone and exact states, sampled: `ln(eig(Phi - Gamma K))/Ts`.
pub fn sampled_state_feedback_poles(
    cfg: &ControllerConfig,
    nominal: &Params,
) -> Result<Vec<Pole>, CoreError> {
    let c = Controller::new(cfg, nominal)?;
    let d = nominal.discretize(cfg.ts_s)?;
    let cl = d.phi - d.gamma * c.gain().transpose();
    let ev = eigenvalues(&DMatrix::from_fn(4, 4, |i, j| cl[(i, j)]))
        .ok_or(CoreError::Numerical("eigenvalues did not converge"))?;
    Ok(to_s_plane(&ev, cfg.ts_s))
}

/// Result of [`max_stable_bandwidth`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StableRange {
    /// Smallest bandwidth scanned, rad/s.
    pub scanned_from: f64,
    /// Largest bandwidth scanned, rad/s.
    pub scanned_to: f64,
    /// Largest g such that every g' in `[scanned_from, g]` is stable, rad/s; `None` if even the
    /// smallest is unstable.
    pub max_stable: Option<f64>,
    /// True if the whole scanned range is stable (the limit lies beyond `scanned_to`).
    pub beyond_range: bool,
}

/// The largest DOb bandwidth up to which the sampled loop is stable, from `g_from` on: a
/// logarithmic scan in 1 % steps, then bisection on the first crossing to 0.1 %: the first loss of
/// stability as g grows (the eigenvalues are computed after balancing; without it the badly scaled
/// loop matrix gave spurious crossings).
pub fn max_stable_bandwidth(
    cfg: &ControllerConfig,
    nominal: &Params,
    g_from: f64,
    g_to: f64,
) -> Result<StableRange, CoreError> {
    crate::error::positive("g_from", g_from)?;
    crate::error::positive("g_to", g_to)?;
    if g_to <= g_from {
        return Err(CoreError::OutOfRange {
            what: "g_to",
            rule: "must exceed g_from",
            value: g_to,
        });
    }
    let rho = |g: f64| -> Result<f64, CoreError> {
        let mut c = cfg.clone();
        c.dob_bandwidth_rad_s = g;
        spectral_radius(&c, nominal)
    };
    let stable = |g: f64| rho(g).map(|r| r < 1.0);
    let mut range = StableRange {
        scanned_from: g_from,
        scanned_to: g_to,
        max_stable: None,
        beyond_range: false,
    };
    if !stable(g_from)? {
        return Ok(range);
    }
    let n =
        crate::math::ceil(crate::math::ln(g_to / g_from) / crate::math::ln(1.01)).max(1.0) as i32;
    let ratio = crate::math::powf(g_to / g_from, 1.0 / n as f64);
    let mut lo = g_from;
    for i in 1..=n {
        let g = g_from * crate::math::powi(ratio, i);
        if !stable(g)? {
            let mut hi = g;
            while (hi - lo) / lo > 1e-3 {
                let mid = 0.5 * (lo + hi);
                if stable(mid)? {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            range.max_stable = Some(lo);
            return Ok(range);
        }
        lo = g;
    }
    range.max_stable = Some(g_to);
    range.beyond_range = true;
    Ok(range)
}

#[cfg(test)]
#[allow(clippy::disallowed_methods)] // std's f64 methods build test signals (clippy.toml)
mod tests {
    use super::*;
    use crate::observer::ObserverKind;
    use crate::velocity::VelocitySource;

    /// Growth rate of `M^k x` over many steps: an eigen-solver-free estimate of the spectral radius.
    fn growth_rate(m: &DMatrix<f64>) -> f64 {
        let n = m.nrows();
        let mut x = nalgebra::DVector::from_fn(n, |i, _| 1.0 + (i as f64 * 0.37).sin());
        let mut log_growth = 0.0;
        let steps = 40_000;
        for k in 0..steps {
            x = m * x;
            let nrm = x.norm();
            if k >= steps / 2 {
                log_growth += nrm.ln();
            }
            x /= nrm;
        }
        (log_growth / (steps / 2) as f64).exp()
    }

    #[test]
    fn spectral_radius_agrees_with_the_growth_of_the_loop() {
        let p = Params::paper();
        let cases = [
            (ObserverKind::Paper, VelocitySource::Measured, 1000.0),
            (ObserverKind::Paper, VelocitySource::Measured, 1650.0),
            (
                ObserverKind::Paper,
                VelocitySource::FilteredDifference {
                    bandwidth_rad_s: 300.0,
                },
                250.0,
            ),
            (
                ObserverKind::Digital,
                VelocitySource::FilteredDifference {
                    bandwidth_rad_s: 1000.0,
                },
                700.0,
            ),
            (
                ObserverKind::Encoder,
                VelocitySource::FilteredDifference {
                    bandwidth_rad_s: 1000.0,
                },
                750.0,
            ),
        ];
        for (observer, velocity, g) in cases {
            let cfg = ControllerConfig {
                observer,
                velocity,
                dob_bandwidth_rad_s: g,
                ..ControllerConfig::default()
            };
            let rho = spectral_radius(&cfg, &p).unwrap();
            let grow = growth_rate(&sampled_closed_loop(&cfg, &p).unwrap());
            assert!(
                (rho - grow).abs() < 2e-4,
                "{observer:?} {velocity:?} g={g}: eig {rho} vs growth {grow}"
            );
        }
    }

    #[test]
    fn sampled_state_feedback_poles_match_the_known_values() {
        // NOTES.md: design -100 x4 lands at about -246, -70 +/- 49j, -61 rad/s.
        let poles =
            sampled_state_feedback_poles(&ControllerConfig::default(), &Params::paper()).unwrap();
        let want = [
            (-245.9, 0.0),
            (-70.37, -48.67),
            (-70.37, 48.67),
            (-60.79, 0.0),
        ];
        for (p, (re, im)) in poles.iter().zip(want) {
            assert!(
                (p.re - re).abs() < 0.05 && (p.im - im).abs() < 0.05,
                "{poles:?}"
            );
        }
    }
}
