//! # sea-experiment
//!
//! Must never: ignore a field it does not know, accept a file the core cannot build a
//! `Simulation` from (the mutation fuzz test), or report an error without the field's path.
//!
//! One file format for experiments (JSON), used by the CLI, the browser and the server. The
//! paper's scenarios are files in the repository's `scenarios/` folder, compiled in and parsed by
//! exactly the same [`from_json`] as user files.
//!
//! Errors name the field: `controller.poles[2]: must be negative, got 50`. Unknown fields are
//! errors, so a typo is never silently ignored.
//!
//! ```
//! let e = sea_experiment::builtin("fig4").unwrap();
//! assert_eq!(e.controller.poles.len(), 4);
//! let bad = sea_experiment::to_json(&e).replace("\"poles\": [\n      -100.0", "\"poles\": [\n      50.0");
//! let err = sea_experiment::from_json(&bad).unwrap_err();
//! assert_eq!(err.to_string(), "controller.poles[0]: must be negative, got 50");
//! ```

pub mod design_json;
pub mod map_file;
pub mod map_spec;
mod validate;

use sea_core::Experiment;
use thiserror::Error;

/// Why a file was refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LoadError {
    /// The text is not valid JSON or does not match the format.
    #[error("{path}: {message}")]
    Format {
        /// Field path, e.g. `controller.poles[2]` (`.` for the whole document).
        path: String,
        /// What is wrong.
        message: String,
    },
    /// A value is out of its range.
    #[error("{path}: {message}")]
    Invalid {
        /// Field path.
        path: String,
        /// The rule and the value, e.g. `must be negative, got 50`.
        message: String,
    },
}

impl LoadError {
    /// The field path of the error.
    pub fn path(&self) -> &str {
        match self {
            LoadError::Format { path, .. } | LoadError::Invalid { path, .. } => path,
        }
    }

    /// The same error for a value nested at `prefix`: `factor` within `axes[0]` is
    /// `axes[0].factor`, the value itself (`.`) is `axes[0]`.
    pub fn within(self, prefix: &str) -> LoadError {
        let nest = |path: String| match path.as_str() {
            "." | "" => prefix.to_string(),
            p if p.starts_with('[') => format!("{prefix}{p}"),
            p => format!("{prefix}.{p}"),
        };
        match self {
            LoadError::Format { path, message } => LoadError::Format {
                path: nest(path),
                message,
            },
            LoadError::Invalid { path, message } => LoadError::Invalid {
                path: nest(path),
                message,
            },
        }
    }
}

/// Largest accepted file, bytes.
pub const MAX_FILE_BYTES: usize = 1 << 20;

/// Parses and validates an experiment.
pub fn from_json(text: &str) -> Result<Experiment, LoadError> {
    if text.len() > MAX_FILE_BYTES {
        return Err(LoadError::Format {
            path: ".".into(),
            message: format!(
                "file is {} bytes, at most {MAX_FILE_BYTES} accepted",
                text.len()
            ),
        });
    }
    let de = &mut serde_json::Deserializer::from_str(text);
    let e: Experiment = serde_path_to_error::deserialize(de).map_err(|err| {
        let path = err.path().to_string();
        LoadError::Format {
            path,
            message: err.inner().to_string(),
        }
    })?;
    validate::experiment(&e)?;
    Ok(e)
}

/// The JSON Schema of the experiment format, generated from the Rust types (pretty JSON).
#[cfg(feature = "schema")]
pub fn schema() -> String {
    let s = schemars::schema_for!(Experiment);
    serde_json::to_string_pretty(&s).expect("schemas serialise") + "\n"
}

/// Serialises an experiment as pretty JSON (what [`from_json`] reads back identically).
pub fn to_json(e: &Experiment) -> String {
    serde_json::to_string_pretty(e).expect("experiment types always serialise")
}

macro_rules! builtins {
    ($($name:literal),* $(,)?) => {
        /// Names of the built-in scenarios, in display order.
        pub fn builtin_names() -> &'static [&'static str] {
            &[$($name),*]
        }
        fn builtin_text(name: &str) -> Option<&'static str> {
            match name {
                $($name => Some(include_str!(concat!("../../../scenarios/", $name, ".json"))),)*
                _ => None,
            }
        }
    };
}

builtins!("nominal", "fig4", "fig5", "fig6-1hz", "fig6-5hz", "fig7", "fig8-1hz", "fig8-5hz");

/// Why [`load_builtin`] has no experiment for a name.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum BuiltinError {
    /// No built-in scenario has this name.
    #[error("no built-in named {name:?} (known: {known})", known = builtin_names().join(", "))]
    Unknown {
        /// The name asked for.
        name: String,
    },
    /// The compiled-in file does not load (the tests load every file, so a release never has one).
    #[error("scenarios/{name}.json: {error}")]
    Invalid {
        /// The scenario's name.
        name: String,
        /// Why its file was refused.
        error: LoadError,
    },
}

/// A built-in scenario by name, parsed and validated like a user's file.
pub fn load_builtin(name: &str) -> Result<Experiment, BuiltinError> {
    let text = builtin_text(name).ok_or_else(|| BuiltinError::Unknown { name: name.into() })?;
    from_json(text).map_err(|error| BuiltinError::Invalid {
        name: name.into(),
        error,
    })
}

/// A built-in scenario by name: [`load_builtin`] for callers that only need to know whether
/// there is one (`None` also for a file that fails to load, which [`load_builtin`] tells apart).
pub fn builtin(name: &str) -> Option<Experiment> {
    load_builtin(name).ok()
}

/// The raw file text of a built-in scenario.
pub fn builtin_source(name: &str) -> Option<&'static str> {
    builtin_text(name)
}

/// `(name, description)` of every built-in scenario.
pub fn builtin_list() -> Vec<(&'static str, String)> {
    builtin_names()
        .iter()
        .map(|n| (*n, builtin(n).map(|e| e.description).unwrap_or_default()))
        .collect()
}
