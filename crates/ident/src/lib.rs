//! # sea-ident
//!
//! Must never: do IO, read a clock or a global random source (callers hand it the recording's
//! text or columns, so a fit is the same bytes natively and in the browser).
//!
//! System identification of the two-mass series elastic actuator (paper eq. 1) from what a rig
//! records: the motor torque command `u` and the two encoder positions `q1`, `q2` (quantised, no
//! velocity sensor).
//!
//! - [`design`]: the identification experiment, a periodic multisine link-position reference
//!   tracked by a gentle DFC loop, scaled so the feed-forward torque stays within a fraction of
//!   the torque limit and the link within a range. It is a normal experiment file.
//! - [`fit`]: the grey-box fit of `m1, m2, k, b1, b2`, Coulomb friction on both sides and a
//!   spring offset, with 95 % confidence intervals (equation error on zero-phase filtered
//!   signals, linear in the physical parameters, solved by SVD; heteroscedasticity and
//!   autocorrelation consistent covariance).
//! - [`health`]: a pool rig's health check: the short multisine for the rig, its fit and the
//!   verdict against the rig's reference fit.
//! - [`frf`]: the nonparametric frequency response `u -> q1`, `u -> q2` at the excited harmonics
//!   with its standard error from the spread over periods, and the fitted model's response.
//!
//! Pure computation (no IO, no clock, no threads): it builds for wasm32 so the page fits in the
//! browser. Numerics return `Result` on bad input.
//!
//! ```
//! use sea_ident::{design::{design, DesignSpec}, fit::{fit, FitOptions}, RunData};
//! let mut e = design(&DesignSpec { periods: 3, ..DesignSpec::default() }).unwrap().experiment;
//! e.plant.params.m2 = 5.0e-6; // a truth of our own (the prior is the paper's 4.0e-6)
//! let mut run = RunData::default();
//! sea_core::sim::run(&e, |s| run.push(s.u, s.q1_meas, s.q2_meas)).unwrap();
//! run.ts_s = e.controller.ts_s;
//! let opts = FitOptions::for_experiment(&e).unwrap();
//! let f = fit(&run, &opts).unwrap();
//! assert!((f.params.m2 / 5.0e-6 - 1.0).abs() < 0.02);
//! ```

pub mod csv;
pub mod design;
pub mod filter;
pub mod fit;
pub mod frf;
pub mod health;
pub mod report;

use thiserror::Error;

/// Why an identification step was refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum IdentError {
    /// A value is out of its range.
    #[error("{what}: {rule}, got {value}")]
    OutOfRange {
        /// The quantity.
        what: &'static str,
        /// The rule it breaks.
        rule: &'static str,
        /// Its value.
        value: f64,
    },
    /// The data cannot support the fit.
    #[error("{0}")]
    Data(String),
    /// The experiment is not an identification experiment.
    #[error("{0}")]
    Experiment(String),
    /// A sea-core routine refused.
    #[error(transparent)]
    Core(#[from] sea_core::CoreError),
}

/// One run's recording: torque command and measured positions per sample, uniformly sampled.
///
/// Sample `i` is the measurement at `t_i = i ts_s` and the torque held over `[t_i, t_{i+1})`
/// (the order of the controller and of the rig's drive).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunData {
    /// Sample time, s.
    pub ts_s: f64,
    /// Motor torque command, N m.
    pub u: Vec<f64>,
    /// Measured motor angle, rad.
    pub q1: Vec<f64>,
    /// Measured link angle, rad.
    pub q2: Vec<f64>,
}

impl RunData {
    /// Appends one sample.
    pub fn push(&mut self, u: f64, q1: f64, q2: f64) {
        self.u.push(u);
        self.q1.push(q1);
        self.q2.push(q2);
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.u.len()
    }

    /// True if there are no samples.
    pub fn is_empty(&self) -> bool {
        self.u.is_empty()
    }

    /// Checks lengths, sample time and finiteness.
    pub fn validate(&self) -> Result<(), IdentError> {
        if !(self.ts_s.is_finite() && self.ts_s > 0.0) {
            return Err(IdentError::OutOfRange {
                what: "ts_s",
                rule: "must be positive",
                value: self.ts_s,
            });
        }
        if self.q1.len() != self.u.len() || self.q2.len() != self.u.len() {
            return Err(IdentError::Data(
                "u, q1 and q2 must have the same length".into(),
            ));
        }
        let bad = self
            .u
            .iter()
            .chain(&self.q1)
            .chain(&self.q2)
            .position(|v| !v.is_finite());
        if let Some(i) = bad {
            return Err(IdentError::Data(format!(
                "non-finite value in the data (index {i} of u, q1, q2 concatenated)"
            )));
        }
        Ok(())
    }
}
