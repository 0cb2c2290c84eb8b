//! Experiment loading: the project's one loader (`sea-experiment`), errors as strings.

use sea_core::Experiment;

/// Parses and validates an experiment JSON (errors name the field).
pub fn from_json(json: &str) -> Result<Experiment, String> {
    sea_experiment::from_json(json).map_err(|e| e.to_string())
}

/// Serialises an experiment (what [`from_json`] reads back identically).
pub fn to_json(e: &Experiment) -> String {
    sea_experiment::to_json(e)
}

/// The built-in scenarios `(name, description)`.
pub fn builtin_list() -> Vec<(&'static str, String)> {
    sea_experiment::builtin_list()
}

/// The file text of a built-in scenario.
pub fn builtin_source(name: &str) -> Option<&'static str> {
    sea_experiment::builtin_source(name)
}
