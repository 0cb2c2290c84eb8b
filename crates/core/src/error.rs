//! The error type of every fallible numeric entry point.
//!
//! A refused field of a configuration value (a controller, a model, a reference, an experiment)
//! is a [`CoreError::Invalid`]: its [`Field`] says where the value sits in parts (the checked
//! value's scope, the list item and its index, the field's name), so a file loader names the
//! full path by placing the parts in its document, without parsing the core's names. A refused
//! function argument (`ts_s`, `map axes`) is a [`CoreError::NotFinite`] or
//! [`CoreError::OutOfRange`] with its name.
//!
//! ```
//! use sea_core::error::{CoreError, Field};
//! let err = Field::new("reference", "time_s").in_item("steps", 2).non_negative(-1.0).unwrap_err();
//! assert_eq!(err.to_string(), "reference.steps[2].time_s: must not be negative, got -1");
//! let CoreError::Invalid { field, .. } = err else { unreachable!() };
//! assert_eq!((field.scope, field.item.map(|i| i.index), field.name), ("reference", Some(2), "time_s"));
//! ```

use core::fmt;
use thiserror::Error;

/// An item of a list inside a checked value: the list's field name and the item's index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Item {
    /// The list's field name, e.g. `steps`, `poles`.
    pub list: &'static str,
    /// The item's index in the list, from 0.
    pub index: usize,
}

/// Where a refused field sits, in parts: `scope.list[index].name`, each part optional.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    /// The checked value as the core names it when it is checked on its own (`reference`,
    /// `friction`, `disturbances[]`); empty for a field of the top-level value.
    pub scope: &'static str,
    /// The list item the field belongs to, if it is in a list.
    pub item: Option<Item>,
    /// The field's name (`coulomb_nm`, `time_s`); empty when the item itself is refused.
    pub name: &'static str,
}

impl Field {
    /// A field of the value checked on its own as `scope` (empty for the top-level value).
    pub const fn new(scope: &'static str, name: &'static str) -> Self {
        Field {
            scope,
            item: None,
            name,
        }
    }
    /// A field of the top-level value (`m1`, `duration_s`).
    pub const fn top(name: &'static str) -> Self {
        Field::new("", name)
    }
    /// The same field inside item `index` of the list `list` (e.g. a staircase's step).
    pub const fn in_item(self, list: &'static str, index: usize) -> Self {
        Field {
            item: Some(Item { list, index }),
            ..self
        }
    }
    /// The most specific part: the name, else the list's name, else the scope (`coulomb_nm`,
    /// `poles`), for a report that holds one static name.
    pub fn leaf(&self) -> &'static str {
        match (self.name, self.item) {
            ("", Some(item)) => item.list,
            ("", None) => self.scope,
            (name, _) => name,
        }
    }
    /// The error for this field breaking `rule` with `value`.
    pub fn refuse(self, rule: Rule, value: f64) -> CoreError {
        CoreError::Invalid {
            field: self,
            rule,
            value,
        }
    }
    /// `Err` unless `value` is finite.
    pub fn finite(self, value: f64) -> Result<f64, CoreError> {
        if value.is_finite() {
            Ok(value)
        } else {
            Err(self.refuse(Rule::Finite, value))
        }
    }
    /// `Err` unless `value` is finite and strictly positive.
    pub fn positive(self, value: f64) -> Result<f64, CoreError> {
        self.finite(value)?;
        if value > 0.0 {
            Ok(value)
        } else {
            Err(self.refuse(Rule::Is("must be positive"), value))
        }
    }
    /// `Err` unless `value` is finite and not negative.
    pub fn non_negative(self, value: f64) -> Result<f64, CoreError> {
        self.finite(value)?;
        if value >= 0.0 {
            Ok(value)
        } else {
            Err(self.refuse(Rule::Is("must not be negative"), value))
        }
    }
}

/// `scope.list[index].name`, the empty parts left out (`reference.steps[1].time_s`, `poles[2]`).
impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut dot = "";
        if !self.scope.is_empty() {
            f.write_str(self.scope)?;
            dot = ".";
        }
        if let Some(Item { list, index }) = self.item {
            write!(f, "{dot}{list}[{index}]")?;
            dot = ".";
        }
        if !self.name.is_empty() {
            write!(f, "{dot}{}", self.name)?;
        }
        Ok(())
    }
}

/// The rule a refused field breaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// It must be finite (not NaN or infinite).
    Finite,
    /// Any other rule, as a phrase: `must be negative`, `must increase`.
    Is(&'static str),
}

impl fmt::Display for Rule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Rule::Finite => "must be finite",
            Rule::Is(rule) => rule,
        })
    }
}

/// What can go wrong when building or analysing a controller.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    /// A field of a configuration value breaks a rule; `field` says where it sits.
    #[error("{field}: {rule}, got {value}")]
    Invalid {
        /// Where the field sits.
        field: Field,
        /// The rule it breaks.
        rule: Rule,
        /// The offending value.
        value: f64,
    },
    /// A function argument that must be finite is NaN or infinite.
    #[error("{what}: must be finite, got {value}")]
    NotFinite {
        /// Which value.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A function argument outside its allowed range.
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
