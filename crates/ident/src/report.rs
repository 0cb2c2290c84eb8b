//! One serialisable report of a fit and its FRF, the same for `sea identify --json` and the
//! page: one key per parameter (`{"m1": {"value", "std", "ci95", "unit"}, ...}`), the fitted
//! `nominal` section, the fit's settings and residuals, and the FRF with the fitted model's
//! response beside every measured point.

use crate::fit::{Estimate, Fit, NAMES, UNITS};
use crate::frf::{self, Frf, FrfPoint};
use crate::IdentError;
use sea_core::model::Params;
use std::collections::BTreeMap;

/// One parameter with its unit.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Parameter {
    /// Point estimate.
    pub value: f64,
    /// Standard error.
    pub std: f64,
    /// 95 % interval.
    pub ci95: [f64; 2],
    /// Unit.
    pub unit: &'static str,
}

/// The fit's settings and residuals.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FitSummary {
    /// Rows per equation.
    pub samples: usize,
    /// RMS equation error, motor side, N m.
    pub rms_motor_nm: f64,
    /// RMS equation error, link side, N m.
    pub rms_link_nm: f64,
    /// Newey-West lag, samples.
    pub hac_lag: usize,
    /// Condition number of the scaled normal matrix.
    pub condition: f64,
    /// Filter cut-off, Hz.
    pub filter_cutoff_hz: f64,
    /// `v_s` of the friction model, rad/s.
    pub friction_smoothing_rad_s: f64,
    /// First sample used.
    pub first_sample: usize,
    /// True if periodic instruments were used.
    pub instruments: bool,
}

/// A measured FRF point with the fitted model's response.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FrfRow {
    /// The measured point (`f_hz`, `q1`, `q1_std`, `q2`, `q2_std`).
    #[serde(flatten)]
    pub measured: FrfPoint,
    /// Fitted model `q1/u`, `[re, im]`.
    pub model_q1: [f64; 2],
    /// Fitted model `q2/u`, `[re, im]`.
    pub model_q2: [f64; 2],
}

/// The FRF section.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FrfReport {
    /// Periods averaged.
    pub periods: usize,
    /// One row per harmonic.
    pub points: Vec<FrfRow>,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Report {
    /// One entry per parameter name ([`NAMES`]).
    #[serde(flatten)]
    pub parameters: BTreeMap<&'static str, Parameter>,
    /// The fitted nominal model (dampings clamped at zero).
    pub nominal: Params,
    /// Settings and residuals.
    pub fit: FitSummary,
    /// The FRF, if the run was of an identification experiment.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frf: Option<FrfReport>,
}

impl Report {
    /// Builds the report of `fit` (and `frf`, sampled at `ts_s`).
    pub fn new(fit: &Fit, frf: Option<&Frf>, ts_s: f64) -> Result<Self, IdentError> {
        let parameters = NAMES
            .iter()
            .zip(UNITS)
            .zip(&fit.estimates)
            .map(|((n, unit), e): ((&&str, &str), &Estimate)| {
                (
                    *n,
                    Parameter {
                        value: e.value,
                        std: e.std,
                        ci95: e.ci95,
                        unit,
                    },
                )
            })
            .collect();
        let frf = match frf {
            None => None,
            Some(r) => {
                let mut points = Vec::with_capacity(r.points.len());
                for p in &r.points {
                    let (model_q1, model_q2) = frf::model(&fit.params, ts_s, p.f_hz)?;
                    points.push(FrfRow {
                        measured: *p,
                        model_q1,
                        model_q2,
                    });
                }
                Some(FrfReport {
                    periods: r.periods,
                    points,
                })
            }
        };
        let o = &fit.options;
        Ok(Self {
            parameters,
            nominal: fit.params,
            fit: FitSummary {
                samples: fit.samples,
                rms_motor_nm: fit.rms_motor_nm,
                rms_link_nm: fit.rms_link_nm,
                hac_lag: fit.hac_lag,
                condition: fit.condition,
                filter_cutoff_hz: o.filter_cutoff_hz,
                friction_smoothing_rad_s: o.friction_smoothing_rad_s,
                first_sample: o.start,
                instruments: o.period_samples.is_some(),
            },
            frf,
        })
    }
}

/// Fits a recorded run of the identification experiment `e` (or, without `e`, any run with the
/// default options and no FRF): the one entry point the CLI, the page and the rig flow share.
pub fn identify(
    run: &crate::RunData,
    e: Option<&sea_core::Experiment>,
) -> Result<(Fit, Option<Frf>), IdentError> {
    let opts = match e {
        Some(e) => {
            if (e.controller.ts_s - run.ts_s).abs() > 1e-6 * run.ts_s {
                return Err(IdentError::Data(format!(
                    "sample time {} s differs from the experiment's {} s",
                    run.ts_s, e.controller.ts_s
                )));
            }
            crate::fit::FitOptions::for_experiment(e)?
        }
        None => crate::fit::FitOptions::default(),
    };
    let f = crate::fit::fit(run, &opts)?;
    let r = match e {
        Some(e) => Some(frf::measure(run, &crate::fit::Excitation::of(e)?)?),
        None => None,
    };
    Ok((f, r))
}
