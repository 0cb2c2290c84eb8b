//! Turning a `start_run` request into a validated, built run (outside the loop's lock: the
//! stability analysis takes milliseconds).

use crate::config::{builtin, Config};
use crate::drive::PendingRun;
use crate::flow::RunMeta;
use crate::run_files::{csv_columns, new_id};
use sea_core::Controller;
use sea_protocol::gateway::RigInfo;
use sea_protocol::ui::Overrides;
use sea_protocol::{ErrorCode, ProtoError};

fn settings(msg: impl Into<String>) -> ProtoError {
    ProtoError::new(ErrorCode::InvalidSettings, msg)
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
    // Before the experiment is built: its gain design would call a pole too far "not
    // controllable".
    let poles = serde_json::from_value::<Vec<sea_core::gains::Pole>>(
        experiment["controller"]["poles"].clone(),
    )
    .unwrap_or_default();
    check_poles(&poles, rig.ts_s)?;
    if let Some(p) = overrides.and_then(|o| o.poles.as_ref()) {
        check_poles(p, rig.ts_s)?;
    }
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
    check_on_rig(c, &e.nominal, &cfg.rig_model, cfg.rig_model_margin)?;
    check_reference(&e, &cfg.limits)?;
    let controller = Controller::new(c, &e.nominal).map_err(|err| settings(err.to_string()))?;
    Ok(pending(cfg, rig, e, controller, overrides, operator))
}

/// Largest `|pole| * ts_s` accepted: `e^-100` is far past anything a sampled loop can tell from
/// zero, and the gain design's polynomial overflows long before `1e300`.
pub const MAX_POLE_TS: f64 = 100.0;

/// Every closed-loop pole within [`MAX_POLE_TS`]` / ts_s` rad/s.
pub fn check_poles(poles: &[sea_core::gains::Pole], ts_s: f64) -> Result<(), ProtoError> {
    let max = MAX_POLE_TS / ts_s;
    for (i, p) in poles.iter().enumerate() {
        let m = p.re.hypot(p.im);
        if m.is_nan() || m > max {
            return Err(ProtoError::new(
                ErrorCode::OutOfRange,
                format!(
                    "controller.poles[{i}]: |p| = {m:e} rad/s is beyond {max:e} rad/s ({MAX_POLE_TS} / ts_s): no sampled loop can place it"
                ),
            ));
        }
    }
    Ok(())
}

/// The rig's model with each of m1, m2 and k scaled by `1 - margin` or `1 + margin` (the eight
/// corners), and unscaled first.
pub fn model_corners(model: &sea_core::model::Params, margin: f64) -> Vec<sea_core::model::Params> {
    let mut out = vec![*model];
    for bits in 0..8u8 {
        let f = |b: u8| {
            if bits & b != 0 {
                1.0 + margin
            } else {
                1.0 - margin
            }
        };
        let mut p = *model;
        p.m1 *= f(1);
        p.m2 *= f(2);
        p.k *= f(4);
        out.push(p);
    }
    out
}

/// `Err(unstable)` unless the loop of `c`, designed on `nominal`, is stable on the rig's `model`
/// and on each of its [`model_corners`]: a nominal model far from the rig (`k` 1000 instead of
/// 0.133) is refused before anything moves.
pub fn check_on_rig(
    c: &sea_core::ControllerConfig,
    nominal: &sea_core::model::Params,
    model: &sea_core::model::Params,
    margin: f64,
) -> Result<(), ProtoError> {
    for (i, p) in model_corners(model, margin).iter().enumerate() {
        let rho = sea_core::analysis::sampled_loop_on(c, nominal, p)
            .ok()
            .and_then(|l| spectral_radius_of(&l.transition));
        match rho {
            Some(r) if r < 1.0 => {}
            r => {
                let at = if i == 0 {
                    "the rig's model".to_string()
                } else {
                    format!(
                        "the rig's model with m1, m2, k off by up to {:.0} %",
                        margin * 100.0
                    )
                };
                return Err(ProtoError::new(
                    ErrorCode::Unstable,
                    format!(
                        "nominal: the loop designed on it is unstable on {at} (spectral radius {}; rig m1 {:e} kg m^2, m2 {:e} kg m^2, k {:e} N m/rad)",
                        r.map_or("not computable".to_string(), |r| format!("{r:.6}")),
                        model.m1, model.m2, model.k
                    ),
                ));
            }
        }
    }
    Ok(())
}

fn spectral_radius_of(m: &sea_core::nalgebra::DMatrix<f64>) -> Option<f64> {
    let ev = sea_core::linalg::eigenvalues(m)?;
    let r = ev.iter().map(|z| z.norm()).fold(0.0, f64::max);
    r.is_finite().then_some(r)
}

/// Points at which a reference is checked against the limits, at most.
pub const REFERENCE_POINTS: f64 = 200_000.0;

/// A position reference must stay within the link-angle and velocity limits over the run (sampled
/// every `ts_s`, or at [`REFERENCE_POINTS`] points over a long run); a force reference within the
/// torque limit.
pub fn check_reference(
    e: &sea_core::Experiment,
    lim: &sea_protocol::ui::Limits,
) -> Result<(), ProtoError> {
    let d = e.duration_s;
    let dt = e.controller.ts_s.max(d / REFERENCE_POINTS);
    let n = (d / dt).ceil() as u64;
    let (mut q, mut v) = ((0.0f64, 0.0), (0.0f64, 0.0));
    for i in 0..=n {
        let t = (i as f64 * dt).min(d);
        let r = e.reference.eval(t);
        // NaN counts as beyond every limit.
        let size = |x: f64| if x.is_nan() { f64::INFINITY } else { x.abs() };
        if size(r[0]) > q.0 {
            q = (size(r[0]), t);
        }
        if size(r[1]) > v.0 {
            v = (size(r[1]), t);
        }
    }
    let out = |what: &str, val: f64, t: f64, unit: &str, lim: f64, flag: &str| {
        ProtoError::new(
            ErrorCode::OutOfRange,
            format!("reference: {what} {val:e} {unit} at t = {t} s, beyond the rig's limit {lim} {unit} ({flag})"),
        )
    };
    match e.controller.mode {
        sea_core::controller::Mode::Position => {
            if q.0 > lim.link_rad {
                return Err(out(
                    "position",
                    q.0,
                    q.1,
                    "rad",
                    lim.link_rad,
                    "--max-link-rad",
                ));
            }
            if v.0 > lim.velocity_rad_s {
                return Err(out(
                    "velocity",
                    v.0,
                    v.1,
                    "rad/s",
                    lim.velocity_rad_s,
                    "--max-velocity",
                ));
            }
        }
        sea_core::controller::Mode::Force => {
            if q.0 > lim.torque_nm {
                return Err(out(
                    "spring torque",
                    q.0,
                    q.1,
                    "N m",
                    lim.torque_nm,
                    "--max-torque",
                ));
            }
        }
    }
    Ok(())
}

fn pending(
    cfg: &Config,
    rig: &RigInfo,
    e: sea_core::Experiment,
    controller: Controller,
    overrides: Option<&Overrides>,
    operator: &str,
) -> PendingRun {
    let c = &e.controller;
    let meta = RunMeta {
        id: new_id(&cfg.runs_dir, &e.name),
        experiment: e.name.clone(),
        description: e.description.clone(),
        operator: operator.to_string(),
        rig: Some(rig.clone()),
        // Chosen when the run is committed (`Rig::start_run`), against the gateway's modes.
        run_mode: None,
        settings: c.clone(),
        experiment_json: serde_json::to_value(&e).unwrap_or_default(),
        overrides: overrides.cloned(),
        ts_s: c.ts_s,
        seq0: None,
        started_unix_ms: crate::clock::unix_ms(),
        ended_unix_ms: None,
        end_reason: None,
        samples: 0,
        columns: csv_columns(),
    };
    PendingRun {
        meta,
        controller,
        reference: e.reference.clone(),
        disturbances: e.disturbances.clone(),
        duration_samples: e.samples(),
        unattended: false,
        requested_mode: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig() -> RigInfo {
        sea_test_support::rig_info("sim-fig4")
    }

    fn prepare(e: &sea_core::Experiment) -> Result<PendingRun, ProtoError> {
        let mut cfg = Config::new();
        cfg.runs_dir = std::env::temp_dir().join("sea-runs-test-unused");
        let v = serde_json::to_value(e).unwrap();
        prepare_run(&cfg, &rig(), &v, None, "op#1")
    }

    #[test]
    fn every_builtin_runs_on_the_rig_model() {
        for name in sea_experiment::builtin_names() {
            let e = builtin(name).unwrap();
            if e.controller.velocity == sea_core::velocity::VelocitySource::Measured {
                continue;
            }
            if let Err(err) = prepare(&e) {
                panic!("{name}: {}", err.message);
            }
        }
    }

    /// One table: a change to fig4, and the refusal's code and what its message names.
    #[test]
    fn runs_beyond_the_rig_are_refused_naming_the_field() {
        type Change = fn(&mut sea_core::Experiment);
        let cases: [(&str, Change, ErrorCode, &str); 5] = [
            (
                "k 1000",
                |e| e.nominal.k = 1000.0,
                ErrorCode::Unstable,
                "nominal: ",
            ),
            (
                "amplitude 1e6",
                |e| {
                    if let sea_core::reference::Reference::Step { amplitude, .. } = &mut e.reference
                    {
                        *amplitude = 1e6;
                    }
                },
                ErrorCode::OutOfRange,
                "reference: position 1e6 rad",
            ),
            (
                "fast sine",
                |e| {
                    e.reference = sea_core::reference::Reference::Sine {
                        t0_s: 0.0,
                        amplitude: 1.0,
                        frequency_hz: 100.0,
                        offset: 0.0,
                        fade_in_s: 0.0,
                    }
                },
                ErrorCode::OutOfRange,
                "reference: velocity",
            ),
            (
                "poles 1e300",
                |e| {
                    e.controller.poles[0] = sea_core::gains::Pole {
                        re: -1e300,
                        im: 0.0,
                    };
                },
                ErrorCode::OutOfRange,
                "controller.poles[0]: |p| = 1e300 rad/s",
            ),
            (
                "complex pole 1e300",
                |e| {
                    e.controller.poles[1] = sea_core::gains::Pole {
                        re: -1.0,
                        im: 1e300,
                    };
                },
                ErrorCode::OutOfRange,
                "controller.poles[1]: |p| = 1e300 rad/s",
            ),
        ];
        for (what, change, code, names) in cases {
            let mut e = builtin("fig4").unwrap();
            change(&mut e);
            match prepare(&e) {
                Ok(_) => panic!("{what}: accepted"),
                Err(err) => {
                    assert_eq!(err.code, code, "{what}: {}", err.message);
                    assert!(err.message.starts_with(names), "{what}: {}", err.message);
                    assert!(
                        !err.message.contains("controllable"),
                        "{what}: {}",
                        err.message
                    );
                }
            }
        }
        // The same through the overrides of start_run.
        let o: Overrides = serde_json::from_str(r#"{"poles":[1e300,-100,-100,-100]}"#).unwrap();
        let fig4 = serde_json::json!("fig4");
        let Err(err) = prepare_run(&Config::new(), &rig(), &fig4, Some(&o), "op#1") else {
            panic!("poles 1e300 in the overrides accepted");
        };
        assert!(
            err.message.starts_with("controller.poles[0]: |p| = 1e300"),
            "{}",
            err.message
        );
    }
}
