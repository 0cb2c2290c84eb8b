//! The health check of a rig in a pool: a short identification run between sessions, and the
//! comparison of its fit with the rig's reference fit (docs/health.md).
//!
//! - [`check_experiment`]: the multisine of [`crate::design`] at the rig's sample time and
//!   torque limit, as short as the length study of docs/health.md found still informative for
//!   the rig's encoder resolution.
//! - [`fit_check`]: the fit of a check run, reduced to the compared parameters with their 95 %
//!   half-widths ([`Fit`], the JSON a health record keeps).
//! - [`sim_reference`]: the fit of the experiment's own truth plant run through the check (a
//!   nominal simulated rig's reference).
//! - [`assess`]: the verdict of a check against the reference under [`Limits`].

mod assess;

pub use assess::{assess, assess_fault, Assessment, Limits, ParamLimits, Verdict};

use crate::design::{design, DesignSpec};
use crate::fit::{fit, FitOptions, Z95};
use crate::{IdentError, RunData};
use sea_core::plant::PlantConfig;
use sea_core::Experiment;

/// What a rig's gateway tells about it (its `RigInfo`) that the check's design needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigShape {
    /// Sample time the gateway paces, s.
    pub ts_s: f64,
    /// The gateway clamps every command to this, N m.
    pub torque_limit_nm: f64,
    /// Motor encoder resolution, counts/rev.
    pub motor_counts_per_rev: u32,
    /// Link encoder resolution, counts/rev.
    pub link_counts_per_rev: u32,
}

/// The built-in experiment whose truth plant a simulated rig steps by default
/// (`sea-gateway --sim` without `--experiment`).
pub const SIM_EXPERIMENT: &str = "fig4";

/// The truth plant of a nominal simulated rig: [`SIM_EXPERIMENT`]'s.
pub fn sim_truth() -> Result<PlantConfig, IdentError> {
    sea_experiment::load_builtin(SIM_EXPERIMENT)
        .map(|e| e.plant)
        .map_err(|e| IdentError::Experiment(e.to_string()))
}

/// Period of the check's multisine, s (rounded to whole samples of the rig): the length study
/// of docs/health.md found 0.5 s as informative per second of run as 1 s and 2 s, and shorter.
pub const CHECK_PERIOD_S: f64 = 0.5;

/// The sample time the length study was run at, s.
pub const STUDY_TS_S: f64 = 5e-4;

/// Periods recorded after the settling period for `rig`: the shortest length at which the study
/// of docs/health.md (`cargo run --release -p sea-ident --example check_length`) found every
/// seed's 95 % interval within 2 % for k, 5 % for m1 and m2, 10 % for the Coulomb levels. The
/// resolution is the coarser of the link encoder and half the motor encoder (the study's rigs
/// have twice the link's counts on the motor); a slower sample time has fewer samples per period
/// and gets proportionally more periods. Encoders coarser than the study's coarsest (1024/512)
/// are refused: the study cannot say how long their check must be.
pub fn check_periods(rig: &RigShape) -> Result<u32, IdentError> {
    check_rig(rig)?;
    let counts = (rig.motor_counts_per_rev / 2).min(rig.link_counts_per_rev);
    let base = match counts {
        1024.. => 3.0,
        512.. => 12.0,
        _ => {
            return Err(IdentError::OutOfRange {
                what: "encoder resolution",
                rule: "the health check is measured down to 1024/512 counts/rev (motor/link)",
                value: counts as f64,
            })
        }
    };
    Ok((base * (rig.ts_s / STUDY_TS_S).max(1.0)).ceil() as u32)
}

fn check_rig(rig: &RigShape) -> Result<(), IdentError> {
    for (what, v) in [
        ("ts_s", rig.ts_s),
        ("torque_limit_nm", rig.torque_limit_nm),
        ("motor_counts_per_rev", rig.motor_counts_per_rev as f64),
        ("link_counts_per_rev", rig.link_counts_per_rev as f64),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(IdentError::OutOfRange {
                what,
                rule: "must be positive",
                value: v,
            });
        }
    }
    Ok(())
}

/// The check's design for `rig` with `period_s`, `periods` and `phase_seed` (the length study
/// varies them; [`check_experiment`] uses [`check_period_s`], [`check_periods`] and Schroeder
/// phases).
pub fn check_design(
    rig: &RigShape,
    period_s: f64,
    periods: u32,
    phase_seed: u64,
) -> Result<DesignSpec, IdentError> {
    check_rig(rig)?;
    let plant = PlantConfig {
        motor_counts_per_rev: rig.motor_counts_per_rev,
        link_counts_per_rev: rig.link_counts_per_rev,
        ..sim_truth()?
    };
    let prior = sea_experiment::load_builtin(SIM_EXPERIMENT)
        .map_err(|e| IdentError::Experiment(e.to_string()))?
        .nominal;
    Ok(DesignSpec {
        nominal: prior,
        plant,
        torque_limit_nm: rig.torque_limit_nm,
        ts_s: rig.ts_s,
        period_s,
        periods,
        phase_seed,
        ..DesignSpec::default()
    })
}

/// The check's period for `rig`: [`CHECK_PERIOD_S`] rounded to whole samples.
pub fn check_period_s(rig: &RigShape) -> f64 {
    (CHECK_PERIOD_S / rig.ts_s).round().max(1.0) * rig.ts_s
}

/// The health check's experiment for `rig`: the identification multisine at the rig's sample
/// time and torque limit, [`check_periods`] periods long. Its truth plant is a nominal
/// simulated rig's with the rig's encoder resolutions (a rig ignores it).
pub fn check_experiment(rig: &RigShape) -> Result<Experiment, IdentError> {
    let mut e = design(&check_design(
        rig,
        check_period_s(rig),
        check_periods(rig)?,
        0,
    )?)?
    .experiment;
    e.name = "health-check".into();
    e.description = format!("Health check: {}", e.description);
    Ok(e)
}

/// One compared parameter: its value and the half-width of its 95 % interval.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Param {
    /// Point estimate.
    pub value: f64,
    /// Half-width of the 95 % interval (1.96 standard errors).
    pub half_width: f64,
}

/// A health check's fit: the parameters it compares, each with its 95 % half-width. Serialises
/// to the JSON of a health record: `{"k": {"value": .., "half_width": ..}, "m1": .., ...}`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Fit {
    /// Motor-side inertia, kg m^2.
    pub m1: Param,
    /// Link-side inertia, kg m^2.
    pub m2: Param,
    /// Spring stiffness, N m/rad.
    pub k: Param,
    /// Motor-side viscous damping, N m s/rad (reported, not judged: see docs/health.md).
    pub b1: Param,
    /// Link-side viscous damping, N m s/rad (reported, not judged).
    pub b2: Param,
    /// Motor-side Coulomb friction, N m.
    pub coulomb1_nm: Param,
    /// Link-side Coulomb friction, N m.
    pub coulomb2_nm: Param,
}

impl Fit {
    /// The compared parameters by name, in the order the assessment lists them.
    pub fn named(&self) -> [(&'static str, Param); 7] {
        [
            ("m1", self.m1),
            ("m2", self.m2),
            ("k", self.k),
            ("b1", self.b1),
            ("b2", self.b2),
            ("coulomb1_nm", self.coulomb1_nm),
            ("coulomb2_nm", self.coulomb2_nm),
        ]
    }

    /// The health-check summary of an identification fit.
    pub fn of(f: &crate::fit::Fit) -> Result<Self, IdentError> {
        let p = |name: &str| -> Result<Param, IdentError> {
            let e = f
                .get(name)
                .ok_or_else(|| IdentError::Data(format!("the fit has no {name}")))?;
            Ok(Param {
                value: e.value,
                half_width: Z95 * e.std,
            })
        };
        Ok(Self {
            m1: p("m1")?,
            m2: p("m2")?,
            k: p("k")?,
            b1: p("b1")?,
            b2: p("b2")?,
            coulomb1_nm: p("coulomb1_nm")?,
            coulomb2_nm: p("coulomb2_nm")?,
        })
    }

    /// Reads a health record's `fit` JSON back.
    pub fn from_json(v: &serde_json::Value) -> Result<Self, IdentError> {
        Self::deserialize(v).map_err(|e| IdentError::Data(format!("health fit JSON: {e}")))
    }
}

use serde::Deserialize as _;

/// The JSON a health record keeps for `f`: `{"k": {"value": .., "half_width": ..}, ...}`.
pub fn fit_json(f: &Fit) -> serde_json::Value {
    serde_json::json!({
        "m1": f.m1, "m2": f.m2, "k": f.k, "b1": f.b1, "b2": f.b2,
        "coulomb1_nm": f.coulomb1_nm, "coulomb2_nm": f.coulomb2_nm,
    })
}

/// Fits a run of the check experiment `e` (the recorded torque command and encoder positions).
pub fn fit_check(e: &Experiment, run: &RunData) -> Result<Fit, IdentError> {
    run.validate()?;
    if (run.ts_s - e.controller.ts_s).abs() > 1e-12 * e.controller.ts_s {
        return Err(IdentError::Data(format!(
            "the run's sample time {} s is not the experiment's {} s",
            run.ts_s, e.controller.ts_s
        )));
    }
    let need = e.samples();
    if (run.len() as u64) + 1 < need {
        return Err(IdentError::Data(format!(
            "the check run is cut short: {} of {need} samples",
            run.len()
        )));
    }
    Fit::of(&fit(run, &FitOptions::for_experiment(e)?)?)
}

/// Simulates `e` with its own truth plant (positions as the encoders quantise them) and
/// returns the recording.
pub fn simulate(e: &Experiment) -> Result<RunData, IdentError> {
    let mut run = RunData {
        ts_s: e.controller.ts_s,
        ..RunData::default()
    };
    let m = sea_core::sim::run(e, |s| run.push(s.u, s.q1_meas, s.q2_meas))?;
    if !m.stable {
        return Err(IdentError::Data(format!(
            "the simulated run of {:?} diverged",
            e.name
        )));
    }
    Ok(run)
}

/// The fit of `e`'s own truth plant run through the check: what a nominal simulated rig's
/// reference is.
pub fn sim_reference(e: &Experiment) -> Result<Fit, IdentError> {
    fit_check(e, &simulate(e)?)
}
