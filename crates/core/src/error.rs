//! The error type of every fallible numeric entry point.

use thiserror::Error;

/// What can go wrong when building or analysing a controller.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    /// A value that must be finite is NaN or infinite.
    #[error("{what}: must be finite, got {value}")]
    NotFinite {
        /// Which value.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A value outside its allowed range.
    #[error("{what}: {rule}, got {value}")]
    OutOfRange {
        /// Which value.
        what: &'static str,
        /// The rule it breaks, e.g. "must be negative".
        rule: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The pair (A, b) is not controllable, so no gain places the poles.
    #[error(
        "model is not controllable (controllability matrix rank-deficient, rcond {rcond:.3e})"
    )]
    Uncontrollable {
        /// Reciprocal condition estimate of the scaled controllability matrix.
        rcond: f64,
    },
    /// Complex poles must come in conjugate pairs so that the gain is real.
    #[error("complex poles must come in conjugate pairs")]
    NotConjugate,
    /// Wrong number of poles for the model order.
    #[error("expected {expected} poles, got {got}")]
    PoleCount {
        /// Model order.
        expected: usize,
        /// Poles supplied.
        got: usize,
    },
    /// A numerical routine failed (e.g. a singular matrix where one was not expected).
    #[error("numerical failure: {0}")]
    Numerical(&'static str),
}

/// Returns `Err` if `value` is not finite.
pub fn finite(what: &'static str, value: f64) -> Result<f64, CoreError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(CoreError::NotFinite { what, value })
    }
}

/// Returns `Err` unless `value` is finite and strictly positive.
pub fn positive(what: &'static str, value: f64) -> Result<f64, CoreError> {
    finite(what, value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(CoreError::OutOfRange {
            what,
            rule: "must be positive",
            value,
        })
    }
}

/// Returns `Err` unless `value` is finite and not negative.
pub fn non_negative(what: &'static str, value: f64) -> Result<f64, CoreError> {
    finite(what, value)?;
    if value >= 0.0 {
        Ok(value)
    } else {
        Err(CoreError::OutOfRange {
            what,
            rule: "must not be negative",
            value,
        })
    }
}
