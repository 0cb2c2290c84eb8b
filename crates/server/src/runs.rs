//! Turning a `start_run` request into a validated, built run (outside the loop's lock: the
//! stability analysis takes milliseconds).

use crate::config::Config;
use crate::drive::PendingRun;
use crate::recorder::{csv_columns, new_id, RunMeta};
use sea_core::Controller;
use sea_protocol::gateway::RigInfo;
use sea_protocol::ui::Overrides;
use sea_protocol::{ErrorCode, ProtoError};

fn settings(msg: impl Into<String>) -> ProtoError {
    ProtoError::new(ErrorCode::InvalidSettings, msg)
}

/// A built-in experiment, without `sea_experiment::builtin`'s panic on a broken scenario file.
pub fn builtin(name: &str) -> Result<sea_core::Experiment, ProtoError> {
    let text = sea_experiment::builtin_source(name).ok_or_else(|| {
        settings(format!(
            "experiment: no built-in named {name:?} (known: {})",
            sea_experiment::builtin_names().join(", ")
        ))
    })?;
    sea_experiment::from_json(text).map_err(|e| settings(format!("scenarios/{name}.json: {e}")))
}

/// Loads the experiment (built-in name or object), applies the overrides, validates it against
/// the rig and the server's limits, refuses an unstable sampled loop, builds the controller.
pub fn prepare_run(
    cfg: &Config,
    rig: &RigInfo,
    experiment: &serde_json::Value,
    overrides: Option<&Overrides>,
    operator: &str,
) -> Result<PendingRun, ProtoError> {
    let mut e = match experiment {
        serde_json::Value::String(name) => builtin(name)?,
        serde_json::Value::Object(_) => sea_experiment::from_json(&experiment.to_string())
            .map_err(|e| settings(format!("experiment: {e}")))?,
        _ => {
            return Err(ProtoError::new(
                ErrorCode::Malformed,
                "experiment: must be a name or an object",
            ))
        }
    };
    if let Some(o) = overrides {
        o.apply(&mut e);
    }
    e.validate().map_err(|err| settings(err.to_string()))?;
    let c = &e.controller;
    if (c.ts_s - rig.ts_s).abs() > 1e-12 {
        return Err(ProtoError::new(
            ErrorCode::OutOfRange,
            format!(
                "controller.ts_s: {} s differs from the rig's {} s",
                c.ts_s, rig.ts_s
            ),
        ));
    }
    let tlim = rig.torque_limit_nm.min(cfg.limits.torque_nm);
    if c.torque_limit_nm > tlim * (1.0 + 1e-12) {
        return Err(ProtoError::new(
            ErrorCode::OutOfRange,
            format!(
                "controller.torque_limit_nm: {} N m over the rig/server limit {tlim} N m",
                c.torque_limit_nm
            ),
        ));
    }
    if c.velocity == sea_core::velocity::VelocitySource::Measured {
        // The rig has encoders only: "measured" velocities would be zero and the loop undamped.
        return Err(settings(
            "controller.velocity: the rig measures positions only; use \"filtered_difference\" (or the encoder observer)"
                .to_string(),
        ));
    }
    let rho = sea_core::analysis::spectral_radius(c, &e.nominal)
        .map_err(|err| settings(err.to_string()))?;
    if rho.is_nan() || rho >= 1.0 {
        return Err(ProtoError::new(
            ErrorCode::Unstable,
            format!("sampled closed loop unstable: spectral radius {rho:.6} >= 1 (law {}, g = {} rad/s)", c.law.name(), c.dob_bandwidth_rad_s),
        ));
    }
    let controller = Controller::new(c, &e.nominal).map_err(|err| settings(err.to_string()))?;
    let meta = RunMeta {
        id: new_id(&cfg.runs_dir, &e.name),
        experiment: e.name.clone(),
        description: e.description.clone(),
        operator: operator.to_string(),
        rig: Some(rig.clone()),
        // Chosen when the run is committed (`Core::start_run`), against the gateway's modes.
        run_mode: None,
        settings: c.clone(),
        experiment_json: serde_json::to_value(&e).unwrap_or_default(),
        overrides: overrides.cloned(),
        ts_s: c.ts_s,
        seq0: None,
        started_unix_ms: crate::state::unix_ms(),
        ended_unix_ms: None,
        end_reason: None,
        samples: 0,
        columns: csv_columns(),
    };
    Ok(PendingRun {
        meta,
        controller,
        reference: e.reference.clone(),
        disturbances: e.disturbances.clone(),
        duration_samples: e.samples(),
        unattended: false,
        requested_mode: None,
    })
}
