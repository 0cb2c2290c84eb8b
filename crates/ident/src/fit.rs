//! Grey-box fit of the two-mass SEA from `u`, `q1`, `q2` (paper eq. 1 with Coulomb friction):
//!
//! ```text
//! m1 q1'' + b1 q1' + fc1 s(q1') + k (q1 - q2) + c = u
//! m2 q2'' + b2 q2' + fc2 s(q2') - k (q1 - q2) - c = 0        s(v) = tanh(v / v_s)
//! ```
//!
//! `c = -k d0` absorbs a spring preload (encoders zeroed at a deflected spring). Both equations
//! are linear in `theta = [m1, m2, k, b1, b2, fc1, fc2, c]`, so after one zero-phase low-pass
//! filter `F` applied to every term (which keeps the equations exact and removes quantisation
//! noise above the band) the fit is a weighted linear least-squares problem, solved by SVD.
//!
//! Discretisation, exact for the zero-order-held torque: the central second difference of
//! positions equals the triangle-weighted average of the acceleration over two samples, which is
//! `(u[k-1] + u[k]) / 2` for the held torque and, to `O((w Ts)^4)`, the Numerov average
//! `(f[k-1] + 10 f[k] + f[k+1]) / 12` for the smooth terms. Velocities are central differences
//! of the filtered positions.
//!
//! Uncertainty: the two equations are weighted by their residual variances (two passes); the
//! covariance is the sandwich `H^-1 Omega H^-1` with a Newey-West (Bartlett) estimate of
//! `Omega` over the per-sample scores, because the filtered residuals are correlated over a few
//! filter time constants. 95 % intervals are `value +/- 1.96 std`.

use crate::filter::Biquad;
use crate::{IdentError, RunData};
use nalgebra::{DMatrix, SMatrix, SVector};
use sea_core::model::Params;
use sea_core::reference::Reference;
use sea_core::Experiment;

/// Number of fitted parameters.
pub const NPAR: usize = 8;
/// Parameter names in the order of the fit vector.
pub const NAMES: [&str; NPAR] = [
    "m1",
    "m2",
    "k",
    "b1",
    "b2",
    "coulomb1_nm",
    "coulomb2_nm",
    "spring_offset_nm",
];
/// Units, in the order of [`NAMES`].
pub const UNITS: [&str; NPAR] = [
    "kg m^2",
    "kg m^2",
    "N m/rad",
    "N m s/rad",
    "N m s/rad",
    "N m",
    "N m",
    "N m",
];

/// The two-sided 97.5 % normal quantile.
pub const Z95: f64 = 1.959_963_984_540_054;

/// How to fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    /// Low-pass cut-off of the zero-phase filter, Hz (about 1.25 x the highest excited frequency).
    pub filter_cutoff_hz: f64,
    /// `v_s` of the Coulomb model `fc tanh(v / v_s)`, rad/s.
    pub friction_smoothing_rad_s: f64,
    /// Fit the two Coulomb levels (otherwise they are fixed at zero).
    pub fit_friction: bool,
    /// First sample used (skips the fade-in and the loop's transient).
    pub start: usize,
    /// One past the last sample used (`None`: to the end).
    pub end: Option<usize>,
    /// Newey-West lag, samples (`None`: 4 filter time constants, `4 / (cutoff Ts)`).
    pub hac_lag: Option<usize>,
    /// Low-pass cut-off of the velocity whose sign drives the Coulomb term, Hz (`None`: 2 x the
    /// filter cut-off, at most 0.4 of the sample rate). Wider than the fit filter: a filtered
    /// velocity crosses zero at other times than the true one, and the sign is not linear.
    pub friction_velocity_cutoff_hz: Option<f64>,
    /// Period of a periodic excitation, samples: if set, the fit uses instrumental variables
    /// (each row's instrument is the mean of the same row in the other periods), which removes
    /// the bias that encoder quantisation and noise in the regressors (and their feedback into
    /// `u` in closed loop) cause in ordinary least squares.
    pub period_samples: Option<usize>,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            filter_cutoff_hz: 150.0,
            friction_smoothing_rad_s: 0.05,
            fit_friction: true,
            start: 0,
            end: None,
            hac_lag: None,
            friction_velocity_cutoff_hz: None,
            period_samples: None,
        }
    }
}

/// What [`FitOptions::for_experiment`] reads from an identification experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Excitation {
    /// Start of the multisine, s.
    pub t0_s: f64,
    /// Fade-in, s.
    pub fade_in_s: f64,
    /// Period, s.
    pub period_s: f64,
    /// Excited harmonics (multiples of `1 / period_s`).
    pub harmonics: Vec<u32>,
}

impl Excitation {
    /// The multisine of an identification experiment (its reference), if it is one.
    pub fn of(e: &Experiment) -> Result<Self, IdentError> {
        match &e.reference {
            Reference::Multisine {
                t0_s,
                period_s,
                components,
                fade_in_s,
            } => {
                let mut harmonics: Vec<u32> = components.iter().map(|c| c[0] as u32).collect();
                harmonics.sort_unstable();
                harmonics.dedup();
                Ok(Self {
                    t0_s: *t0_s,
                    fade_in_s: *fade_in_s,
                    period_s: *period_s,
                    harmonics,
                })
            }
            _ => Err(IdentError::Experiment(format!(
                "experiment {:?} is not an identification experiment (its reference is not a multisine; see `sea identify design`)",
                e.name
            ))),
        }
    }

    /// Highest excited frequency, Hz.
    pub fn f_max_hz(&self) -> f64 {
        self.harmonics.last().copied().unwrap_or(1) as f64 / self.period_s
    }

    /// First sample of the periodic steady state: after the fade-in and one more period.
    pub fn steady_start(&self, ts_s: f64) -> usize {
        ((self.t0_s + self.fade_in_s + self.period_s) / ts_s).ceil() as usize
    }
}

impl FitOptions {
    /// Options for a run of the identification experiment `e`: the filter above its band, the
    /// fit from its periodic steady state.
    pub fn for_experiment(e: &Experiment) -> Result<Self, IdentError> {
        let x = Excitation::of(e)?;
        let ts = e.controller.ts_s;
        Ok(Self {
            filter_cutoff_hz: (1.25 * x.f_max_hz()).min(0.4 / ts),
            start: x.steady_start(ts),
            period_samples: Some(libm::round(x.period_s / ts) as usize),
            ..Self::default()
        })
    }
}

/// One fitted parameter.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Estimate {
    /// Point estimate.
    pub value: f64,
    /// Standard error.
    pub std: f64,
    /// 95 % confidence interval.
    pub ci95: [f64; 2],
}

impl Estimate {
    /// True if `truth` lies in the 95 % interval.
    pub fn covers(&self, truth: f64) -> bool {
        self.ci95[0] <= truth && truth <= self.ci95[1]
    }
}

/// The result of [`fit`].
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// The estimates in the order of [`NAMES`].
    pub estimates: [Estimate; NPAR],
    /// The fitted model as a nominal model (dampings below zero are clamped to zero).
    pub params: Params,
    /// Covariance of the estimates, in the order of [`NAMES`].
    pub covariance: SMatrix<f64, NPAR, NPAR>,
    /// RMS equation error of the motor equation (filtered), N m.
    pub rms_motor_nm: f64,
    /// RMS equation error of the link equation (filtered), N m.
    pub rms_link_nm: f64,
    /// Rows per equation used.
    pub samples: usize,
    /// Newey-West lag used, samples.
    pub hac_lag: usize,
    /// Condition number of the (column-scaled) normal matrix.
    pub condition: f64,
    /// The options used.
    pub options: FitOptions,
}

impl Fit {
    /// The estimate called `name` (one of [`NAMES`]).
    pub fn get(&self, name: &str) -> Option<&Estimate> {
        NAMES
            .iter()
            .position(|n| *n == name)
            .map(|i| &self.estimates[i])
    }
}

/// The per-sample regressors of both equations: `(row1, y1, row2)` with `y2 = 0`.
type Rows = (Vec<Row>, Vec<f64>, Vec<Row>);

fn regressors(run: &RunData, o: &FitOptions) -> Result<Rows, IdentError> {
    let ts = run.ts_s;
    let f = Biquad::lowpass(o.filter_cutoff_hz, ts)?;
    if !(o.friction_smoothing_rad_s.is_finite() && o.friction_smoothing_rad_s > 0.0) {
        return Err(IdentError::OutOfRange {
            what: "friction_smoothing_rad_s",
            rule: "must be positive",
            value: o.friction_smoothing_rad_s,
        });
    }
    let n = run.len();
    let q1 = f.filtfilt(&run.q1);
    let q2 = f.filtfilt(&run.q2);
    let u = f.filtfilt(&run.u);
    let vel = |q: &[f64]| -> Vec<f64> {
        let mut v = vec![0.0; n];
        for k in 1..n - 1 {
            v[k] = (q[k + 1] - q[k - 1]) / (2.0 * ts);
        }
        v
    };
    let (v1, v2) = (vel(&q1), vel(&q2));
    let fv = Biquad::lowpass(
        o.friction_velocity_cutoff_hz
            .unwrap_or(2.0 * o.filter_cutoff_hz)
            .min(0.4 / ts),
        ts,
    )?;
    // With a periodic excitation the velocity under the sign is averaged over the periods at
    // the same phase: the sign of a noisy velocity is a biased (softened) sign, and averaging
    // shrinks the noise by sqrt(periods) without distorting the periodic motion.
    let periodic_mean = |v: Vec<f64>| -> Vec<f64> {
        let Some(np) = o
            .period_samples
            .filter(|&np| np > 0 && o.start + 2 * np <= n)
        else {
            return v;
        };
        let (lo, periods) = (o.start, (n - o.start) / np);
        let mut mean = vec![0.0; np];
        for p in 0..periods {
            for j in 0..np {
                mean[j] += v[lo + p * np + j] / periods as f64;
            }
        }
        let mut out = v;
        for (k, x) in out.iter_mut().enumerate().skip(lo) {
            *x = mean[(k - lo) % np];
        }
        out
    };
    // The Coulomb term switches sign between samples, where the Numerov weights do not hold:
    // its triangle average over [k-1, k+1] is taken on a linearly interpolated velocity at
    // SUB points per sample.
    const SUB: usize = 8;
    let sgn = |q: &[f64]| -> Vec<f64> {
        let v = periodic_mean(vel(&fv.filtfilt(q)));
        let c = |x: f64| libm::tanh(x / o.friction_smoothing_rad_s);
        let mut s = vec![0.0; n];
        for k in 1..n - 1 {
            let mut acc = c(v[k]) * SUB as f64;
            for j in 1..SUB {
                let a = j as f64 / SUB as f64;
                let w = (SUB - j) as f64;
                acc += w * (c(v[k] + a * (v[k + 1] - v[k])) + c(v[k] + a * (v[k - 1] - v[k])));
            }
            s[k] = acc / (SUB * SUB) as f64;
        }
        f.filtfilt(&s)
    };
    let (s1, s2) = (sgn(&run.q1), sgn(&run.q2));
    let d: Vec<f64> = q1.iter().zip(&q2).map(|(a, b)| a - b).collect();
    // Triangle averages over [k-1, k+1] to O((w Ts)^4): Numerov weights for a sampled smooth
    // term; for the central-difference velocity (itself low by (w Ts)^2 / 6) the weights that
    // make the product right to the same order.
    let num = |x: &[f64], k: usize| (x[k - 1] + 10.0 * x[k] + x[k + 1]) / 12.0;
    let num_v = |x: &[f64], k: usize| (-x[k - 1] + 14.0 * x[k] - x[k + 1]) / 12.0;
    let acc = |q: &[f64], k: usize| (q[k + 1] - 2.0 * q[k] + q[k - 1]) / (ts * ts);
    // Skip the filter's start-up at both ends (the forward-backward pass starts from a steady
    // state that is not the data's).
    let edge = (5.0 / (o.filter_cutoff_hz * ts)).ceil() as usize + 2;
    let end = o.end.unwrap_or(n).min(n);
    let lo = o.start.max(edge);
    let mut hi = end.saturating_sub(edge);
    if let Some(np) = o.period_samples {
        // Whole periods only, so every phase has the same number of rows.
        if np == 0 || hi <= lo || (hi - lo) / np < 2 {
            return Err(IdentError::Data(format!(
                "instrumental variables need at least 2 whole periods of {np} samples between sample {lo} and {hi}"
            )));
        }
        hi = lo + (hi - lo) / np * np;
    }
    if hi <= lo || hi - lo < 50 * NPAR {
        return Err(IdentError::Data(format!(
            "too few samples to fit: {} usable between sample {lo} and {hi} (need {})",
            hi.saturating_sub(lo),
            50 * NPAR
        )));
    }
    let ff = if o.fit_friction { 1.0 } else { 0.0 };
    let mut r1 = Vec::with_capacity(hi - lo);
    let mut r2 = Vec::with_capacity(hi - lo);
    let mut y1 = Vec::with_capacity(hi - lo);
    for k in lo..hi {
        let nd = num(&d, k);
        r1.push([
            acc(&q1, k),
            0.0,
            nd,
            num_v(&v1, k),
            0.0,
            ff * s1[k],
            0.0,
            1.0,
        ]);
        r2.push([
            0.0,
            acc(&q2, k),
            -nd,
            0.0,
            num_v(&v2, k),
            0.0,
            ff * s2[k],
            -1.0,
        ]);
        y1.push((u[k - 1] + u[k]) / 2.0);
    }
    Ok((r1, y1, r2))
}

type Mat = SMatrix<f64, NPAR, NPAR>;
type Vect = SVector<f64, NPAR>;
type Row = [f64; NPAR];

/// The instruments: each row's leave-one-out mean over the other periods at the same phase
/// (the periodic part of the regressor, without that row's own noise).
fn periodic_instruments(r: &[Row], np: usize) -> Vec<Row> {
    let periods = r.len() / np;
    let mut sum = vec![[0.0; NPAR]; np];
    for (t, row) in r.iter().enumerate() {
        for i in 0..NPAR {
            sum[t % np][i] += row[i];
        }
    }
    r.iter()
        .enumerate()
        .map(|(t, row)| core::array::from_fn(|i| (sum[t % np][i] - row[i]) / (periods - 1) as f64))
        .collect()
}

/// Weighted instrumental-variable (or least-squares, `z = r`) solution in scaled coordinates:
/// `theta = (sum w z r')^-1 sum w z y`. Returns `(theta, (sum w z r')^-1, condition)`.
fn solve(
    (r1, y1, r2): (&[Row], &[f64], &[Row]),
    (z1, z2): (&[Row], &[Row]),
    w: [f64; 2],
    active: &[bool; NPAR],
) -> Result<(Vect, Mat, f64), IdentError> {
    let mut h = Mat::zeros();
    let mut g = Vect::zeros();
    for t in 0..r1.len() {
        for i in 0..NPAR {
            g[i] += w[0] * z1[t][i] * y1[t];
            for j in 0..NPAR {
                h[(i, j)] += w[0] * z1[t][i] * r1[t][j] + w[1] * z2[t][i] * r2[t][j];
            }
        }
    }
    // Inactive parameters are pinned at zero (on the scale of the active ones, so that the
    // pinning does not set the condition number).
    let pin = (0..NPAR)
        .filter(|&i| active[i])
        .map(|i| h[(i, i)].abs())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    for i in 0..NPAR {
        if !active[i] {
            for j in 0..NPAR {
                h[(i, j)] = 0.0;
                h[(j, i)] = 0.0;
            }
            h[(i, i)] = pin;
            g[i] = 0.0;
        }
    }
    let svd = DMatrix::from_iterator(NPAR, NPAR, h.iter().copied()).svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    if smin.is_nan() || smin <= 1e-13 * smax {
        return Err(IdentError::Data(format!(
            "the data do not determine all parameters (normal matrix condition {:.1e}): excite more of the band, or fix the friction (--no-friction)",
            smax / smin
        )));
    }
    let hinv = svd
        .pseudo_inverse(0.0)
        .map_err(|e| IdentError::Data(e.to_string()))?;
    let hinv = Mat::from_iterator(hinv.iter().copied());
    Ok((hinv * g, hinv, smax / smin))
}

/// Fits the parameters of eq. 1 with Coulomb friction from one run (see the module docs).
pub fn fit(run: &RunData, o: &FitOptions) -> Result<Fit, IdentError> {
    run.validate()?;
    let (mut r1, y1, mut r2) = regressors(run, o)?;
    let active: [bool; NPAR] = core::array::from_fn(|i| o.fit_friction || !(i == 5 || i == 6));
    // Column scaling: the parameters span 1e-6 .. 1e-1.
    let mut scale = [0.0f64; NPAR];
    for t in 0..r1.len() {
        for i in 0..NPAR {
            scale[i] += r1[t][i] * r1[t][i] + r2[t][i] * r2[t][i];
        }
    }
    for s in &mut scale {
        *s = if *s > 0.0 { libm::sqrt(*s) } else { 1.0 };
    }
    for t in 0..r1.len() {
        for i in 0..NPAR {
            r1[t][i] /= scale[i];
            r2[t][i] /= scale[i];
        }
    }
    let (z1, z2) = match o.period_samples {
        Some(np) => (periodic_instruments(&r1, np), periodic_instruments(&r2, np)),
        None => (r1.clone(), r2.clone()),
    };
    let data = (r1.as_slice(), y1.as_slice(), r2.as_slice());
    let inst = (z1.as_slice(), z2.as_slice());
    let resid = |z: &Vect, t: usize| -> (f64, f64) {
        let mut e1 = -y1[t];
        let mut e2 = 0.0;
        for i in 0..NPAR {
            e1 += r1[t][i] * z[i];
            e2 += r2[t][i] * z[i];
        }
        (e1, e2)
    };
    let ms = |z: &Vect| -> (f64, f64) {
        let (mut a, mut b) = (0.0, 0.0);
        for t in 0..r1.len() {
            let (e1, e2) = resid(z, t);
            a += e1 * e1;
            b += e2 * e2;
        }
        let n = r1.len() as f64;
        (a / n, b / n)
    };
    // Pass 1 unweighted, pass 2 weighted by the inverse residual variances.
    let (th0, _, _) = solve(data, inst, [1.0, 1.0], &active)?;
    let (v1, v2) = ms(&th0);
    let w = [1.0 / v1.max(1e-300), 1.0 / v2.max(1e-300)];
    let (th, hinv, condition) = solve(data, inst, w, &active)?;
    let (m1s, m2s) = ms(&th);
    // Newey-West over the per-sample scores.
    let n = r1.len();
    let lag = o
        .hac_lag
        .unwrap_or_else(|| (4.0 / (o.filter_cutoff_hz * run.ts_s)).ceil() as usize)
        .min(n / 4);
    let scores: Vec<Vect> = (0..n)
        .map(|t| {
            let (e1, e2) = resid(&th, t);
            Vect::from_fn(|i, _| w[0] * z1[t][i] * e1 + w[1] * z2[t][i] * e2)
        })
        .collect();
    let mut omega = Mat::zeros();
    for l in 0..=lag {
        let wl = if l == 0 {
            1.0
        } else {
            1.0 - l as f64 / (lag as f64 + 1.0)
        };
        let mut gl = Mat::zeros();
        for t in l..n {
            gl += scores[t] * scores[t - l].transpose();
        }
        if l == 0 {
            omega += gl;
        } else {
            omega += (gl + gl.transpose()) * wl;
        }
    }
    let cov_s = hinv * omega * hinv.transpose();
    let covariance = Mat::from_fn(|i, j| {
        if active[i] && active[j] {
            cov_s[(i, j)] / (scale[i] * scale[j])
        } else {
            0.0
        }
    });
    let estimates: [Estimate; NPAR] = core::array::from_fn(|i| {
        let value = th[i] / scale[i];
        let std = libm::sqrt(covariance[(i, i)].max(0.0));
        Estimate {
            value,
            std,
            ci95: [value - Z95 * std, value + Z95 * std],
        }
    });
    if estimates
        .iter()
        .any(|e| !e.value.is_finite() || !e.std.is_finite())
    {
        return Err(IdentError::Data(
            "the fit produced non-finite values".into(),
        ));
    }
    let (m1, m2, k) = (estimates[0].value, estimates[1].value, estimates[2].value);
    if !(m1 > 0.0 && m2 > 0.0 && k > 0.0) {
        return Err(IdentError::Data(format!(
            "the fit gives non-physical inertias or stiffness (m1 {m1:.3e}, m2 {m2:.3e}, k {k:.3e}): the run does not excite the actuator enough, or the columns are not u, q1, q2"
        )));
    }
    let params = Params {
        m1,
        m2,
        k,
        b1: estimates[3].value.max(0.0),
        b2: estimates[4].value.max(0.0),
    };
    Ok(Fit {
        estimates,
        params,
        covariance,
        rms_motor_nm: libm::sqrt(m1s),
        rms_link_nm: libm::sqrt(m2s),
        samples: n,
        hac_lag: lag,
        condition,
        options: o.clone(),
    })
}
