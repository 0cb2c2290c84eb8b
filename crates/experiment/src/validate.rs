//! Validation with full field paths, on top of the core's own checks.

use crate::LoadError;
use sea_core::error::CoreError;
use sea_core::reference::Reference;
use sea_core::Experiment;

/// Turns a core error into a path error: `what` (e.g. `friction.coulomb_nm`) is rewritten by
/// replacing `from` with `to` (`friction` -> `plant.motor_friction`), or prefixed with `to`.
fn at(e: CoreError, from: &str, to: &str) -> LoadError {
    match e {
        CoreError::NotFinite { what, value } => LoadError::Invalid {
            path: rebase(what, from, to),
            message: format!("must be finite, got {value}"),
        },
        CoreError::OutOfRange { what, rule, value } => LoadError::Invalid {
            path: rebase(what, from, to),
            message: format!("{rule}, got {value}"),
        },
        other => LoadError::Invalid {
            path: to.to_string(),
            message: other.to_string(),
        },
    }
}

fn rebase(what: &str, from: &str, to: &str) -> String {
    if !from.is_empty() && what.starts_with(from) {
        format!("{to}{}", &what[from.len()..])
    } else if to.is_empty() {
        what.to_string()
    } else {
        format!("{to}.{what}")
    }
}

fn reference(r: &Reference, path: &str) -> Result<(), LoadError> {
    match r {
        Reference::Sum { parts } => {
            for (i, p) in parts.iter().enumerate() {
                reference(p, &format!("{path}.parts[{i}]"))?;
            }
            Ok(())
        }
        Reference::Staircase { steps, .. } => {
            let mut last = f64::NEG_INFINITY;
            for (i, [t, level]) in steps.iter().enumerate() {
                let p = format!("{path}.steps[{i}]");
                if !t.is_finite() || !level.is_finite() {
                    return Err(LoadError::Invalid {
                        path: p,
                        message: format!("must be finite, got [{t}, {level}]"),
                    });
                }
                if *t < 0.0 || *t <= last {
                    return Err(LoadError::Invalid {
                        path: p,
                        message: format!("times must be non-negative and increasing, got {t}"),
                    });
                }
                last = *t;
            }
            r.validate().map_err(|e| at(e, "reference", path))
        }
        _ => r.validate().map_err(|e| at(e, "reference", path)),
    }
}

/// Checks the whole experiment, naming the first offending field.
pub fn experiment(e: &Experiment) -> Result<(), LoadError> {
    let top = |r: Result<(), CoreError>| r.map_err(|err| at(err, "", ""));
    if e.name.trim().is_empty() {
        return Err(LoadError::Invalid {
            path: "name".into(),
            message: "must not be empty".into(),
        });
    }
    top(sea_core::error::positive("duration_s", e.duration_s).map(|_| ()))?;
    e.nominal.validate().map_err(|err| at(err, "", "nominal"))?;
    let p = &e.plant;
    p.params
        .validate()
        .map_err(|err| at(err, "", "plant.params"))?;
    p.motor_friction
        .validate()
        .map_err(|err| at(err, "friction", "plant.motor_friction"))?;
    p.link_friction
        .validate()
        .map_err(|err| at(err, "friction", "plant.link_friction"))?;
    if let Some(c) = &p.contact {
        c.validate()
            .map_err(|err| at(err, "contact", "plant.contact"))?;
    }
    p.validate().map_err(|err| at(err, "plant", "plant"))?;
    let c = &e.controller;
    for (i, pole) in c.poles.iter().enumerate() {
        let path = format!("controller.poles[{i}]");
        if !pole.re.is_finite() || !pole.im.is_finite() {
            return Err(LoadError::Invalid {
                path,
                message: format!("must be finite, got {pole}"),
            });
        }
        if pole.re >= 0.0 {
            return Err(LoadError::Invalid {
                path,
                message: format!("must be negative, got {pole}"),
            });
        }
    }
    if c.poles.len() != 4 {
        return Err(LoadError::Invalid {
            path: "controller.poles".into(),
            message: format!("must hold 4 poles, got {}", c.poles.len()),
        });
    }
    c.validate().map_err(|err| at(err, "", "controller"))?;
    reference(&e.reference, "reference")?;
    for (i, d) in e.disturbances.iter().enumerate() {
        d.profile
            .validate()
            .map_err(|err| at(err, "disturbances[]", &format!("disturbances[{i}].profile")))?;
    }
    for (i, w) in e.windows.iter().enumerate() {
        if !(w.t0_s >= 0.0 && w.t1_s.is_finite() && w.t1_s > w.t0_s) {
            return Err(LoadError::Invalid {
                path: format!("windows[{i}]"),
                message: format!("needs 0 <= t0_s < t1_s, got [{}, {}]", w.t0_s, w.t1_s),
            });
        }
    }
    if let Some(s) = &e.sweep {
        for (i, g) in s.dob_bandwidths_rad_s.iter().enumerate() {
            if !(g.is_finite() && *g > 0.0) {
                return Err(LoadError::Invalid {
                    path: format!("sweep.dob_bandwidths_rad_s[{i}]"),
                    message: format!("must be positive, got {g}"),
                });
            }
        }
    }
    // Catch-all: whatever the core checks beyond the above.
    e.validate().map_err(|err| at(err, "", ""))?;
    // The gain and observer designs must succeed for this nominal model (e.g. controllable).
    sea_core::Controller::new(&e.controller, &e.nominal)
        .map_err(|err| at(err, "", "controller"))?;
    Ok(())
}
