//! Nonparametric frequency response `u -> q1` and `u -> q2` at the excited harmonics of a
//! periodic multisine, with its standard error from the spread over periods; and the response of
//! a model (exact zero-order-hold discretisation, the same sampling as the data) to compare.
//!
//! Each recorded period `p` gives the DFT coefficients `U_p, Q1_p, Q2_p` at every excited
//! harmonic (no leakage: the window is exactly one period). The estimate is the ratio of the
//! period means, `H = mean(Q) / mean(U)`; its standard error is the spread of the per-period
//! ratios `Q_p / U_p` divided by `sqrt(P)`. In closed loop this is the indirect estimate
//! (both `Q` and `U` are responses to the reference), unbiased while the noise is small.

use crate::fit::Excitation;
use crate::{IdentError, RunData};
use nalgebra::{Complex, Matrix4, Vector4};
use sea_core::model::Params;

/// The response at one frequency.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FrfPoint {
    /// Frequency, Hz.
    pub f_hz: f64,
    /// `q1 / u`, rad/(N m), as `[re, im]`.
    pub q1: [f64; 2],
    /// Standard error of `q1 / u` (modulus of the complex error), rad/(N m).
    pub q1_std: f64,
    /// `q2 / u`, rad/(N m), as `[re, im]`.
    pub q2: [f64; 2],
    /// Standard error of `q2 / u`, rad/(N m).
    pub q2_std: f64,
}

/// A measured response.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Frf {
    /// One point per excited harmonic.
    pub points: Vec<FrfPoint>,
    /// Periods averaged.
    pub periods: usize,
}

/// Modulus of `[re, im]`.
pub fn abs(z: [f64; 2]) -> f64 {
    libm::hypot(z[0], z[1])
}

/// Phase of `[re, im]`, degrees.
pub fn phase_deg(z: [f64; 2]) -> f64 {
    libm::atan2(z[1], z[0]).to_degrees()
}

/// Measures the FRF over the whole periods after the settling period of `x`.
pub fn measure(run: &RunData, x: &Excitation) -> Result<Frf, IdentError> {
    run.validate()?;
    let np_f = x.period_s / run.ts_s;
    let np = libm::round(np_f) as usize;
    if np < 4 || (np_f - np as f64).abs() > 1e-6 * np_f {
        return Err(IdentError::Data(format!(
            "the multisine period {} s is not a whole number of {} s samples",
            x.period_s, run.ts_s
        )));
    }
    let start = x.steady_start(run.ts_s);
    let periods = run.len().saturating_sub(start) / np;
    if periods < 2 {
        return Err(IdentError::Data(format!(
            "the run holds {periods} whole periods after settling (from sample {start}); the FRF needs at least 2"
        )));
    }
    let mut points = Vec::with_capacity(x.harmonics.len());
    let two_pi = 2.0 * core::f64::consts::PI;
    let mut tw = vec![Complex::new(0.0, 0.0); np];
    for &h in &x.harmonics {
        for (n, t) in tw.iter_mut().enumerate() {
            let (s, c) = libm::sincos(-two_pi * (h as f64) * (n % np) as f64 / np as f64);
            *t = Complex::new(c, s);
        }
        let dft = |sig: &[f64], p: usize| -> Complex<f64> {
            let base = start + p * np;
            sig[base..base + np]
                .iter()
                .zip(&tw)
                .map(|(v, t)| t * *v)
                .sum()
        };
        let mut su = Complex::new(0.0, 0.0);
        let (mut s1, mut s2) = (su, su);
        let mut per = Vec::with_capacity(periods);
        for p in 0..periods {
            let (u, a, b) = (dft(&run.u, p), dft(&run.q1, p), dft(&run.q2, p));
            su += u;
            s1 += a;
            s2 += b;
            per.push((a / u, b / u));
        }
        let (h1, h2) = (s1 / su, s2 / su);
        let spread = |m: Complex<f64>, second: bool| {
            let v: f64 = per
                .iter()
                .map(|z| (if second { z.1 } else { z.0 } - m).norm_sqr())
                .sum::<f64>()
                / (periods as f64 - 1.0);
            libm::sqrt(v / periods as f64)
        };
        let q1_std = spread(h1, false);
        let q2_std = spread(h2, true);
        if !(h1.re.is_finite() && h1.im.is_finite() && h2.re.is_finite() && h2.im.is_finite()) {
            return Err(IdentError::Data(format!(
                "no torque at harmonic {h} (the run is not of this experiment?)"
            )));
        }
        points.push(FrfPoint {
            f_hz: h as f64 / x.period_s,
            q1: [h1.re, h1.im],
            q1_std,
            q2: [h2.re, h2.im],
            q2_std,
        });
    }
    Ok(Frf { points, periods })
}

/// The model's `q1 / u` and `q2 / u` at `f_hz` for the sampled loop `x[k+1] = Phi x[k] + Gamma
/// u[k]`, `q = C x[k]`: `C (z I - Phi)^-1 Gamma` at `z = exp(j 2 pi f Ts)`.
pub fn model(p: &Params, ts_s: f64, f_hz: f64) -> Result<([f64; 2], [f64; 2]), IdentError> {
    let d = p.discretize(ts_s)?;
    let (s, c) = libm::sincos(2.0 * core::f64::consts::PI * f_hz * ts_s);
    let z = Complex::new(c, s);
    let m: Matrix4<Complex<f64>> =
        Matrix4::from_fn(|i, j| if i == j { z } else { Complex::new(0.0, 0.0) })
            - d.phi.map(|v| Complex::new(v, 0.0));
    let g: Vector4<Complex<f64>> = d.gamma.map(|v| Complex::new(v, 0.0));
    let x = m
        .lu()
        .solve(&g)
        .ok_or_else(|| IdentError::Data(format!("the model has a pole at {f_hz} Hz")))?;
    Ok(([x[0].re, x[0].im], [x[2].re, x[2].im]))
}
