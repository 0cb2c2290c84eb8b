//! Frequency responses of the sampled closed loop, exact in discrete time.
//!
//! The loop is the one [`crate::analysis::sampled_loop`] reads off [`crate::Controller::step`]
//! (`z[k+1] = M z[k] + B w[k]`, `y[k] = C z[k] + D w[k]`); its transfer matrix is evaluated on the
//! unit circle, `H(e^{j w Ts}) = C (e^{j w Ts} I - M)^{-1} B + D`, for `0 < w <= pi/Ts` (Nyquist).
//! The disturbances are torques held over each sample, so a response is the exact gain from a
//! sampled sinusoidal torque to the sampled output; the reference response feeds the controller
//! `q2_des = e^{j w t}` with its four exact derivatives `(j w)^i e^{j w t}`, as a sinusoidal
//! reference would.
//!
//! The linear solve is a plain Gaussian elimination with partial pivoting on the balanced
//! matrices (a power-of-two diagonal similarity, which changes no transfer function): loops written
//! out in a fixed order, so native and WebAssembly give the same bits.
//!
//! ```
//! use sea_core::{ControllerConfig, Law, model::Params, analysis::sampled_loop};
//! use sea_core::frequency::{Response, bode};
//! let p = Params::paper();
//! let w = [10.0, 100.0];
//! let prc = bode(&sampled_loop(&ControllerConfig::default(), &p).unwrap(),
//!                Response::LinkDisturbanceToError, &w).unwrap();
//! let dfc_cfg = ControllerConfig { law: Law::Dfc, ..ControllerConfig::default() };
//! let dfc = bode(&sampled_loop(&dfc_cfg, &p).unwrap(),
//!                Response::LinkDisturbanceToError, &w).unwrap();
//! // The observer removes most of a slow link disturbance from the error.
//! assert!(prc.magnitude[0] < 0.05 * dfc.magnitude[0]);
//! ```

use crate::analysis::SampledLoop;
use crate::error::{positive, CoreError};
use crate::linalg::balance;
use crate::math;
use alloc::vec::Vec;
use nalgebra::{Complex, DMatrix};

type C64 = Complex<f64>;

/// The responses of the sampled closed loop that the design view shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Response {
    /// Link-side (mismatched) disturbance torque -> tracking error, rad/(N m): the paper's
    /// robustness claim (PRC rejects what DFC lets through).
    LinkDisturbanceToError,
    /// Motor-side (matched) disturbance torque -> tracking error, rad/(N m).
    MotorDisturbanceToError,
    /// Reference `q2_des` -> link angle q2 (rad/rad).
    ReferenceToOutput,
    /// True link disturbance -> its estimate (N m/N m): the observer's effective bandwidth in
    /// the loop.
    LinkEstimateOverDisturbance,
    /// True motor disturbance -> its estimate (N m/N m).
    MotorEstimateOverDisturbance,
}

impl Response {
    /// Every response, in the order the CLI prints them.
    pub const ALL: [Response; 5] = [
        Response::LinkDisturbanceToError,
        Response::MotorDisturbanceToError,
        Response::ReferenceToOutput,
        Response::LinkEstimateOverDisturbance,
        Response::MotorEstimateOverDisturbance,
    ];

    /// Name used in JSON and on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Response::LinkDisturbanceToError => "link_disturbance_to_error",
            Response::MotorDisturbanceToError => "motor_disturbance_to_error",
            Response::ReferenceToOutput => "reference_to_output",
            Response::LinkEstimateOverDisturbance => "link_estimate_over_disturbance",
            Response::MotorEstimateOverDisturbance => "motor_estimate_over_disturbance",
        }
    }

    /// The response called `name`, if any.
    pub fn from_name(name: &str) -> Option<Response> {
        Response::ALL.iter().copied().find(|r| r.name() == name)
    }

    /// Unit of the magnitude.
    pub fn unit(&self) -> &'static str {
        match self {
            Response::LinkDisturbanceToError | Response::MotorDisturbanceToError => "rad/(N m)",
            Response::ReferenceToOutput => "rad/rad",
            _ => "N m/N m",
        }
    }

    /// (output, input) of the transfer matrix this response reads; the reference response
    /// combines the five reference-derivative inputs.
    fn channel(&self) -> (usize, usize) {
        match self {
            Response::LinkDisturbanceToError => (SampledLoop::ERROR, SampledLoop::LINK_DISTURBANCE),
            Response::MotorDisturbanceToError => {
                (SampledLoop::ERROR, SampledLoop::MOTOR_DISTURBANCE)
            }
            Response::ReferenceToOutput => (SampledLoop::LINK_ANGLE, SampledLoop::REFERENCE),
            Response::LinkEstimateOverDisturbance => {
                (SampledLoop::LINK_ESTIMATE, SampledLoop::LINK_DISTURBANCE)
            }
            Response::MotorEstimateOverDisturbance => {
                (SampledLoop::MOTOR_ESTIMATE, SampledLoop::MOTOR_DISTURBANCE)
            }
        }
    }
}

/// A Bode curve: magnitude (linear, in the response's unit) and phase in degrees, unwrapped
/// along the frequency grid (consecutive phases differ by at most 180 degrees).
#[derive(Debug, Clone, PartialEq)]
pub struct Bode {
    /// |H|.
    pub magnitude: Vec<f64>,
    /// arg H, degrees, unwrapped.
    pub phase_deg: Vec<f64>,
}

/// The Nyquist frequency `pi / Ts`, rad/s.
pub fn nyquist_rad_s(ts_s: f64) -> f64 {
    core::f64::consts::PI / ts_s
}

/// `n >= 2` logarithmically spaced frequencies from `from` to `to` (rad/s, both included).
pub fn log_frequencies(from: f64, to: f64, n: usize) -> Result<Vec<f64>, CoreError> {
    positive("from", from)?;
    positive("to", to)?;
    if to <= from {
        return Err(CoreError::OutOfRange {
            what: "to",
            rule: "must exceed from",
            value: to,
        });
    }
    if !(2..=100_000).contains(&n) {
        return Err(CoreError::OutOfRange {
            what: "points",
            rule: "must be in 2..=100000",
            value: n as f64,
        });
    }
    let (l0, l1) = (math::ln(from), math::ln(to));
    let mut w: Vec<f64> = (0..n)
        .map(|i| math::exp(l0 + (l1 - l0) * i as f64 / (n - 1) as f64))
        .collect();
    w[0] = from;
    w[n - 1] = to;
    Ok(w)
}

/// Evaluates the transfer matrix of one [`SampledLoop`] on the unit circle (balanced once).
#[derive(Debug, Clone)]
pub struct Evaluator {
    n: usize,
    ts_s: f64,
    /// Balanced M, row-major.
    m: Vec<f64>,
    /// Balanced B, row-major (n x INPUTS).
    b: Vec<f64>,
    /// Balanced C, row-major (OUTPUTS x n).
    c: Vec<f64>,
    d: DMatrix<f64>,
}

/// The transfer matrix at one frequency: `h[output][input]`.
pub type TransferMatrix = [[C64; SampledLoop::INPUTS]; SampledLoop::OUTPUTS];

impl Evaluator {
    /// Prepares `lp` (checks shapes and finiteness, balances M).
    pub fn new(lp: &SampledLoop) -> Result<Self, CoreError> {
        let n = lp.transition.nrows();
        let (ni, no) = (SampledLoop::INPUTS, SampledLoop::OUTPUTS);
        if n == 0
            || lp.transition.ncols() != n
            || lp.input.shape() != (n, ni)
            || lp.output.shape() != (no, n)
            || lp.feedthrough.shape() != (no, ni)
        {
            return Err(CoreError::Numerical(
                "sampled loop matrices of inconsistent shape",
            ));
        }
        positive("ts_s", lp.ts_s)?;
        let all = [&lp.transition, &lp.input, &lp.output, &lp.feedthrough];
        if all.iter().any(|m| m.iter().any(|v| !v.is_finite())) {
            return Err(CoreError::Numerical(
                "sampled loop holds a non-finite entry",
            ));
        }
        let s = balance(&lp.transition);
        let mut m = Vec::with_capacity(n * n);
        for i in 0..n {
            for j in 0..n {
                m.push(lp.transition[(i, j)] * s[j] / s[i]);
            }
        }
        let mut b = Vec::with_capacity(n * ni);
        for i in 0..n {
            for j in 0..ni {
                b.push(lp.input[(i, j)] / s[i]);
            }
        }
        let mut c = Vec::with_capacity(no * n);
        for i in 0..no {
            for j in 0..n {
                c.push(lp.output[(i, j)] * s[j]);
            }
        }
        Ok(Self {
            n,
            ts_s: lp.ts_s,
            m,
            b,
            c,
            d: lp.feedthrough.clone(),
        })
    }

    /// Sample time of the loop, s.
    pub fn ts_s(&self) -> f64 {
        self.ts_s
    }

    /// `H(e^{j w Ts})` for `0 <= w <= pi/Ts`; `Err` if `w` is out of range or `e^{j w Ts}` is
    /// (numerically) an eigenvalue of M.
    pub fn transfer(&self, w_rad_s: f64) -> Result<TransferMatrix, CoreError> {
        crate::error::non_negative("frequency", w_rad_s)?;
        if w_rad_s > nyquist_rad_s(self.ts_s) * (1.0 + 1e-12) {
            return Err(CoreError::OutOfRange {
                what: "frequency",
                rule: "must not exceed the Nyquist frequency pi/Ts",
                value: w_rad_s,
            });
        }
        let (n, ni, no) = (self.n, SampledLoop::INPUTS, SampledLoop::OUTPUTS);
        let (sin, cos) = math::sin_cos(w_rad_s * self.ts_s);
        let z = C64::new(cos, sin);
        // Augmented [zI - M | B], row-major, n x (n + ni).
        let wd = n + ni;
        let mut a: Vec<C64> = Vec::with_capacity(n * wd);
        for i in 0..n {
            for j in 0..n {
                let diag = if i == j { z } else { C64::new(0.0, 0.0) };
                a.push(diag - C64::new(self.m[i * n + j], 0.0));
            }
            for j in 0..ni {
                a.push(C64::new(self.b[i * ni + j], 0.0));
            }
        }
        let mag1 = |v: C64| v.re.abs() + v.im.abs();
        let scale = self.m.iter().fold(1.0f64, |s, v| s.max(v.abs()));
        for k in 0..n {
            let p = (k..n)
                .max_by(|&r, &s| mag1(a[r * wd + k]).total_cmp(&mag1(a[s * wd + k])))
                .unwrap_or(k);
            let piv_mag = mag1(a[p * wd + k]);
            if piv_mag.is_nan() || piv_mag <= 1e-14 * scale {
                return Err(CoreError::Numerical(
                    "e^{j w Ts} is an eigenvalue of the sampled loop",
                ));
            }
            if p != k {
                for j in 0..wd {
                    a.swap(k * wd + j, p * wd + j);
                }
            }
            let piv = a[k * wd + k];
            for r in k + 1..n {
                let f = a[r * wd + k] / piv;
                if f.re == 0.0 && f.im == 0.0 {
                    continue;
                }
                for j in k..wd {
                    let v = a[k * wd + j];
                    a[r * wd + j] -= f * v;
                }
            }
        }
        // Back substitution: X (n x ni) overwrites the B block.
        for col in 0..ni {
            for i in (0..n).rev() {
                let mut s = a[i * wd + n + col];
                for j in i + 1..n {
                    s -= a[i * wd + j] * a[j * wd + n + col];
                }
                a[i * wd + n + col] = s / a[i * wd + i];
            }
        }
        let mut h = [[C64::new(0.0, 0.0); SampledLoop::INPUTS]; SampledLoop::OUTPUTS];
        for (o, row) in h.iter_mut().enumerate().take(no) {
            for (col, hv) in row.iter_mut().enumerate() {
                let mut s = C64::new(self.d[(o, col)], 0.0);
                for j in 0..n {
                    s += a[j * wd + n + col] * self.c[o * n + j];
                }
                *hv = s;
            }
        }
        if h.iter()
            .flatten()
            .any(|v| !(v.re.is_finite() && v.im.is_finite()))
        {
            return Err(CoreError::Numerical("frequency response is not finite"));
        }
        Ok(h)
    }

    /// The complex response `which` at frequency `w_rad_s`.
    pub fn response(&self, which: Response, w_rad_s: f64) -> Result<C64, CoreError> {
        let h = self.transfer(w_rad_s)?;
        Ok(pick(&h, which, w_rad_s))
    }
}

/// Reads `which` out of the transfer matrix at `w`.
pub fn pick(h: &TransferMatrix, which: Response, w_rad_s: f64) -> C64 {
    let (o, i) = which.channel();
    if which == Response::ReferenceToOutput {
        // Inputs REFERENCE + k carry the k-th derivative (j w)^k of the sinusoid.
        let jw = C64::new(0.0, w_rad_s);
        let mut p = C64::new(1.0, 0.0);
        let mut s = C64::new(0.0, 0.0);
        for k in 0..5 {
            s += h[o][i + k] * p;
            p *= jw;
        }
        s
    } else {
        h[o][i]
    }
}

/// Magnitude and unwrapped phase (degrees) of a complex response along a frequency grid.
pub fn magnitude_phase(h: &[C64]) -> Bode {
    let mut magnitude = Vec::with_capacity(h.len());
    let mut phase_deg: Vec<f64> = Vec::with_capacity(h.len());
    for v in h {
        magnitude.push(math::hypot(v.re, v.im));
        let mut ph = math::atan2(v.im, v.re).to_degrees();
        if let Some(&prev) = phase_deg.last() {
            while ph - prev > 180.0 {
                ph -= 360.0;
            }
            while ph - prev < -180.0 {
                ph += 360.0;
            }
        }
        phase_deg.push(ph);
    }
    Bode {
        magnitude,
        phase_deg,
    }
}

/// The Bode curve of `which` for the loop `lp` on the frequency grid `w` (rad/s).
pub fn bode(lp: &SampledLoop, which: Response, w: &[f64]) -> Result<Bode, CoreError> {
    Ok(bode_all(lp, &[which], w)?.remove(0))
}

/// Several Bode curves of one loop at once (one linear solve per frequency for all of them).
pub fn bode_all(lp: &SampledLoop, which: &[Response], w: &[f64]) -> Result<Vec<Bode>, CoreError> {
    let ev = Evaluator::new(lp)?;
    let mut h: Vec<Vec<C64>> = which.iter().map(|_| Vec::with_capacity(w.len())).collect();
    for &wk in w {
        let t = ev.transfer(wk)?;
        for (r, out) in which.iter().zip(h.iter_mut()) {
            out.push(pick(&t, *r, wk));
        }
    }
    Ok(h.iter().map(|v| magnitude_phase(v)).collect())
}

#[cfg(test)]
#[allow(clippy::disallowed_methods)] // std's f64 methods build test signals (clippy.toml)
mod tests {
    use super::*;
    use crate::analysis::sampled_loop;
    use crate::controller::{ControllerConfig, Law};
    use crate::model::Params;
    use nalgebra::DVector;

    fn cfg(law: Law) -> ControllerConfig {
        ControllerConfig {
            law,
            ..ControllerConfig::default()
        }
    }

    /// Simulates the linear loop `z+ = M z + B w` with a sampled sinusoidal input on `input` and
    /// fits the steady-state output `y` to `a cos + b sin`: an eigen-solver- and solve-free
    /// estimate of the response at `w`.
    fn simulated_response(lp: &SampledLoop, input: &[f64], output: usize, w: f64) -> C64 {
        let n = lp.transition.nrows();
        let bvec = DVector::from_fn(n, |i, _| {
            (0..SampledLoop::INPUTS)
                .map(|j| lp.input[(i, j)] * input[j])
                .sum::<f64>()
        });
        let dval: f64 = (0..SampledLoop::INPUTS)
            .map(|j| lp.feedthrough[(output, j)] * input[j])
            .sum();
        let mut z = DVector::zeros(n);
        let ts = lp.ts_s;
        let period = (2.0 * core::f64::consts::PI / (w * ts)).round() as usize;
        let settle = 40_000;
        let (mut sc, mut ss) = (0.0, 0.0);
        let cycles = 8;
        for k in 0..settle + cycles * period {
            let (s, c) = (w * ts * k as f64).sin_cos();
            let y = (lp.output.row(output) * &z)[0] + dval * c;
            if k >= settle {
                sc += y * c;
                ss += y * s;
            }
            z = &lp.transition * z + &bvec * c;
        }
        let m = (cycles * period) as f64 / 2.0;
        // y = Re(H e^{jwt}) = Hr cos - Hi sin.
        C64::new(sc / m, -ss / m)
    }

    #[test]
    fn disturbance_response_agrees_with_a_simulated_sinusoid() {
        let p = Params::paper();
        let ts = 5e-4;
        for law in [Law::Prc, Law::Dfc] {
            let lp = sampled_loop(&cfg(law), &p).unwrap();
            let ev = Evaluator::new(&lp).unwrap();
            // Frequencies with an integer number of samples per period.
            for period in [400usize, 40] {
                let w = 2.0 * core::f64::consts::PI / (period as f64 * ts);
                let mut inp = [0.0; SampledLoop::INPUTS];
                inp[SampledLoop::LINK_DISTURBANCE] = 1.0;
                let sim = simulated_response(&lp, &inp, SampledLoop::ERROR, w);
                let h = ev.response(Response::LinkDisturbanceToError, w).unwrap();
                assert!(
                    (sim - h).norm() < 1e-6 * h.norm(),
                    "{law:?} w={w}: simulated {sim} vs evaluated {h}"
                );
            }
        }
    }

    #[test]
    fn prc_rejects_slow_disturbances_that_dfc_lets_through() {
        let p = Params::paper();
        let w = log_frequencies(1.0, 10.0, 5).unwrap();
        let prc = bode(
            &sampled_loop(&cfg(Law::Prc), &p).unwrap(),
            Response::LinkDisturbanceToError,
            &w,
        )
        .unwrap();
        let dfc = bode(
            &sampled_loop(&cfg(Law::Dfc), &p).unwrap(),
            Response::LinkDisturbanceToError,
            &w,
        )
        .unwrap();
        for i in 0..w.len() {
            assert!(
                prc.magnitude[i] < 1e-2 * dfc.magnitude[i],
                "{prc:?} {dfc:?}"
            );
        }
        // DFC's low-frequency gain is the static compliance of the state-feedback loop: finite.
        assert!(dfc.magnitude[0] > 1.0 && dfc.magnitude[0] < 1e3, "{dfc:?}");
    }

    #[test]
    fn reference_is_tracked_at_low_frequency_and_the_estimate_follows_slow_disturbances() {
        let p = Params::paper();
        let lp = sampled_loop(&cfg(Law::Prc), &p).unwrap();
        let w = [1.0, 10.0];
        let r = bode(&lp, Response::ReferenceToOutput, &w).unwrap();
        let e = bode(&lp, Response::LinkEstimateOverDisturbance, &w).unwrap();
        // The flatness feed-forward tracks slow references; the sampled loop loses a little.
        assert!((r.magnitude[0] - 1.0).abs() < 1e-4, "{r:?}");
        assert!((r.magnitude[1] - 1.0).abs() < 5e-3, "{r:?}");
        for i in 0..2 {
            assert!((e.magnitude[i] - 1.0).abs() < 1e-3, "{e:?}");
        }
    }

    #[test]
    fn bad_frequencies_and_grids_are_refused() {
        let lp = sampled_loop(&ControllerConfig::default(), &Params::paper()).unwrap();
        let ev = Evaluator::new(&lp).unwrap();
        assert!(ev.transfer(-1.0).is_err());
        assert!(ev.transfer(f64::NAN).is_err());
        assert!(ev.transfer(nyquist_rad_s(5e-4) * 1.01).is_err());
        assert!(ev.transfer(nyquist_rad_s(5e-4)).is_ok());
        assert!(log_frequencies(0.0, 10.0, 5).is_err());
        assert!(log_frequencies(10.0, 1.0, 5).is_err());
        assert!(log_frequencies(1.0, 10.0, 1).is_err());
        let w = log_frequencies(1.0, 1000.0, 4).unwrap();
        assert_eq!(w[0], 1.0);
        assert_eq!(w[3], 1000.0);
        assert!((w[1] - 10.0).abs() < 1e-12);
        let mut bad = lp.clone();
        bad.transition[(0, 0)] = f64::INFINITY;
        assert!(Evaluator::new(&bad).is_err());
        bad = lp;
        bad.input = DMatrix::zeros(3, 3);
        assert!(Evaluator::new(&bad).is_err());
    }

    #[test]
    fn a_pole_on_the_unit_circle_is_reported_not_divided_by() {
        // M = diag(1, 0.5, ..): z = 1 (w = 0) is an eigenvalue.
        let n = 3;
        let mut lp = SampledLoop {
            transition: DMatrix::from_diagonal(&DVector::from_vec(alloc::vec![1.0, 0.5, 0.25])),
            input: DMatrix::from_element(n, SampledLoop::INPUTS, 1.0),
            output: DMatrix::from_element(SampledLoop::OUTPUTS, n, 1.0),
            feedthrough: DMatrix::zeros(SampledLoop::OUTPUTS, SampledLoop::INPUTS),
            ts_s: 1e-3,
        };
        let ev = Evaluator::new(&lp).unwrap();
        assert!(ev.transfer(0.0).is_err());
        // Away from it: 1/(z-1) + 1/(z-0.5) + 1/(z-0.25) at z = -1 (Nyquist).
        let h = ev.transfer(nyquist_rad_s(1e-3)).unwrap()[0][0];
        let want = -0.5 - 1.0 / 1.5 - 1.0 / 1.25;
        assert!((h.re - want).abs() < 1e-12 && h.im.abs() < 1e-12, "{h}");
        lp.transition[(0, 0)] = 0.0;
        assert!(Evaluator::new(&lp).unwrap().transfer(0.0).is_ok());
    }

    #[test]
    fn phase_is_unwrapped() {
        let h: Vec<C64> = (0..8)
            .map(|k| {
                let a = -0.9 * k as f64;
                C64::new(a.cos(), a.sin())
            })
            .collect();
        let b = magnitude_phase(&h);
        for k in 0..8 {
            assert!((b.phase_deg[k] + (0.9 * k as f64).to_degrees()).abs() < 1e-9);
            assert!((b.magnitude[k] - 1.0).abs() < 1e-15);
        }
    }
}
