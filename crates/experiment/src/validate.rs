//! The core's checks, their errors placed in the file: a field the core names by parts
//! ([`sea_core::error::Field`]) becomes its JSON path. The rules themselves are the core's, apart
//! from the few that only a file has (a name, the windows' and the sweep's lists as a whole).

use crate::LoadError;
use sea_core::error::{CoreError, Field};
use sea_core::reference::Reference;
use sea_core::Experiment;

/// The JSON path of `field` when the checked value sits at `at` (`plant.motor_friction`,
/// `disturbances[2].profile`; empty for the whole experiment): `at` takes the place of the
/// core's scope.
fn path(field: &Field, at: &str) -> String {
    let mut p = at.to_string();
    let mut push = |part: &str| {
        if !p.is_empty() {
            p.push('.');
        }
        p.push_str(part);
    };
    if let Some(item) = field.item {
        push(&format!("{}[{}]", item.list, item.index));
    }
    if !field.name.is_empty() {
        push(field.name);
    }
    p
}

/// A core error for the value at `place` as a path error.
fn at(e: CoreError, place: &str) -> LoadError {
    match e {
        CoreError::Invalid { field, rule, value } => LoadError::Invalid {
            path: path(&field, place),
            message: format!("{rule}, got {value}"),
        },
        // The pole list's length is the controller's `poles` field.
        CoreError::PoleCount { expected, got } => LoadError::Invalid {
            path: path(&Field::top("poles"), place),
            message: format!("must hold {expected} poles, got {got}"),
        },
        other => LoadError::Invalid {
            path: place.to_string(),
            message: other.to_string(),
        },
    }
}

/// A reference's checks; the parts of a sum are walked here, since the core does not number them.
fn reference(r: &Reference, path: &str) -> Result<(), LoadError> {
    match r {
        Reference::Sum { parts } => {
            for (i, p) in parts.iter().enumerate() {
                reference(p, &format!("{path}.parts[{i}]"))?;
            }
            Ok(())
        }
        _ => r.validate().map_err(|e| at(e, path)),
    }
}

/// Checks the whole experiment, naming the first offending field.
pub fn experiment(e: &Experiment) -> Result<(), LoadError> {
    if e.name.trim().is_empty() {
        return Err(LoadError::Invalid {
            path: "name".into(),
            message: "must not be empty".into(),
        });
    }
    Field::top("duration_s")
        .positive(e.duration_s)
        .map_err(|err| at(err, ""))?;
    e.nominal.validate().map_err(|err| at(err, "nominal"))?;
    let p = &e.plant;
    p.params.validate().map_err(|err| at(err, "plant.params"))?;
    p.motor_friction
        .validate()
        .map_err(|err| at(err, "plant.motor_friction"))?;
    p.link_friction
        .validate()
        .map_err(|err| at(err, "plant.link_friction"))?;
    if let Some(c) = &p.contact {
        c.validate().map_err(|err| at(err, "plant.contact"))?;
    }
    p.validate().map_err(|err| at(err, "plant"))?;
    // The velocity source is a value inside the controller with its own scope: checked first,
    // at its place (so with several bad fields, this one is named before the poles).
    e.controller
        .velocity
        .validate()
        .map_err(|err| at(err, "controller.velocity"))?;
    e.controller
        .validate()
        .map_err(|err| at(err, "controller"))?;
    reference(&e.reference, "reference")?;
    for (i, d) in e.disturbances.iter().enumerate() {
        d.profile
            .validate()
            .map_err(|err| at(err, &format!("disturbances[{i}].profile")))?;
    }
    for (i, w) in e.windows.iter().enumerate() {
        if !(w.t0_s >= 0.0 && w.t1_s.is_finite() && w.t1_s > w.t0_s) {
            return Err(LoadError::Invalid {
                path: format!("windows[{i}]"),
                message: format!("needs 0 <= t0_s < t1_s, got [{}, {}]", w.t0_s, w.t1_s),
            });
        }
    }
    // The rest of the core's checks (the sweep, the divergence bound, ...), at their own paths:
    // the sub-values above have passed, so an error here is a top-level field's.
    e.validate().map_err(|err| match err {
        CoreError::Invalid { field, rule, value } => LoadError::Invalid {
            path: field.to_string(),
            message: format!("{rule}, got {value}"),
        },
        other => at(other, ""),
    })?;
    // The gain and observer designs must succeed for this nominal model (e.g. controllable).
    sea_core::Controller::new(&e.controller, &e.nominal).map_err(|err| at(err, "controller"))?;
    Ok(())
}
