//! The study of a robustness map as its numbers: the page sends them as JSON ([`StudySpec`]),
//! `sea map` builds the same [`AxisSpec`]s and [`DistSpec`]s from `--axis F=FROM:TO:N` and
//! `--dist F=KIND:A:B`. One conversion turns them into the core's [`Study`], so the page and the
//! CLI refuse the same studies; errors are [`LoadError`]s with the field's path.
//!
//! ```
//! use sea_experiment::map_spec::StudySpec;
//! let s = StudySpec::from_json(r#"{"axes": [{"factor": "k", "from": 0.5, "to": 1.5, "n": 3}],
//!                                  "laws": ["prc", "dfc"]}"#).unwrap();
//! assert_eq!(s.study().unwrap().cell_count(), 6);
//! let bad = StudySpec::from_json(r#"{"axes": [{"factor": "mass", "from": 1, "to": 2, "n": 2}],
//!                                    "laws": ["prc"]}"#).unwrap();
//! assert_eq!(bad.study().unwrap_err().path(), "axes[0].factor");
//! ```

use crate::LoadError;
use sea_core::map::{Axis, Dist, Factor, GridSpec, MonteCarloSpec, Study};
use sea_core::Law;
use serde::Deserialize;

/// Largest study spec JSON accepted, bytes.
pub const MAX_SPEC_BYTES: usize = 64 * 1024;

/// One grid axis: factor `factor` from `from` to `to` in `n` steps (`Axis::linspace`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSpec {
    /// The factor's name (`Factor::parse`).
    pub factor: String,
    /// First value.
    pub from: f64,
    /// Last value.
    pub to: f64,
    /// Number of values.
    pub n: usize,
}

/// One Monte Carlo factor: `kind` (`uniform`, `normal`, `lognormal`) with parameters `a`, `b`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistSpec {
    /// The factor's name (`Factor::parse`).
    pub factor: String,
    /// The distribution (`Dist::from_kind`).
    pub kind: String,
    /// First parameter (low, mean or median).
    pub a: f64,
    /// Second parameter (high, standard deviation or sigma).
    pub b: f64,
}

/// A Monte Carlo study's draws.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonteCarloSpecIn {
    /// Number of draws.
    pub samples: usize,
    /// Seed of the draws.
    pub seed: u64,
    /// One distribution per factor.
    pub dists: Vec<DistSpec>,
}

/// A study: a grid (`axes`) or a Monte Carlo study (`monte_carlo`), and the laws.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudySpec {
    /// Grid axes (none for a Monte Carlo study).
    #[serde(default)]
    pub axes: Vec<AxisSpec>,
    /// The laws' names (`prc`, `dfc`).
    pub laws: Vec<String>,
    /// The Monte Carlo draws, if this is a Monte Carlo study.
    #[serde(default)]
    pub monte_carlo: Option<MonteCarloSpecIn>,
}

fn invalid(path: impl Into<String>, message: impl ToString) -> LoadError {
    LoadError::Invalid {
        path: path.into(),
        message: message.to_string(),
    }
}

fn factor(name: &str) -> Result<Factor, LoadError> {
    Factor::parse(name.trim()).ok_or_else(|| {
        let names: Vec<&str> = Factor::ALL.iter().map(|f| f.name()).collect();
        invalid(
            "factor",
            format!("unknown factor {name:?}; known: {}", names.join(", ")),
        )
    })
}

impl AxisSpec {
    /// The axis; an error's path is relative to the axis (`factor`, or `.`).
    pub fn axis(&self) -> Result<Axis, LoadError> {
        Axis::linspace(factor(&self.factor)?, self.from, self.to, self.n)
            .map_err(|e| invalid(".", e))
    }
}

impl DistSpec {
    /// The factor and its distribution; an error's path is relative (`factor`, `kind`, or `.`).
    pub fn dist(&self) -> Result<(Factor, Dist), LoadError> {
        let f = factor(&self.factor)?;
        let d = Dist::from_kind(self.kind.trim(), self.a, self.b).ok_or_else(|| {
            invalid(
                "kind",
                format!("expected uniform, normal or lognormal, got {:?}", self.kind),
            )
        })?;
        d.validate().map_err(|e| invalid(".", e))?;
        Ok((f, d))
    }
}

impl StudySpec {
    /// Parses the JSON (at most [`MAX_SPEC_BYTES`]); unknown fields are errors.
    pub fn from_json(json: &str) -> Result<StudySpec, LoadError> {
        if json.len() > MAX_SPEC_BYTES {
            return Err(LoadError::Format {
                path: ".".into(),
                message: format!(
                    "study spec is {} bytes, at most {MAX_SPEC_BYTES}",
                    json.len()
                ),
            });
        }
        let de = &mut serde_json::Deserializer::from_str(json);
        serde_path_to_error::deserialize(de).map_err(|err| LoadError::Format {
            path: err.path().to_string(),
            message: err.inner().to_string(),
        })
    }

    /// The study, checked by the core (`GridSpec::validate`, `MonteCarloSpec::validate`).
    pub fn study(&self) -> Result<Study, LoadError> {
        let laws = self
            .laws
            .iter()
            .enumerate()
            .map(|(i, l)| {
                l.trim()
                    .parse::<Law>()
                    .map_err(|e| invalid(format!("laws[{i}]"), e))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let Some(mc) = &self.monte_carlo else {
            let axes = self
                .axes
                .iter()
                .enumerate()
                .map(|(i, a)| a.axis().map_err(|e| e.within(&format!("axes[{i}]"))))
                .collect::<Result<Vec<_>, _>>()?;
            let g = GridSpec { axes, laws };
            g.validate().map_err(|e| invalid("axes", e))?;
            return Ok(Study::Grid(g));
        };
        if !self.axes.is_empty() {
            return Err(invalid("axes", "axes and monte_carlo exclude each other"));
        }
        let factors = mc
            .dists
            .iter()
            .enumerate()
            .map(|(i, d)| {
                d.dist()
                    .map_err(|e| e.within(&format!("monte_carlo.dists[{i}]")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let m = MonteCarloSpec {
            samples: mc.samples,
            seed: mc.seed,
            factors,
            laws,
        };
        m.validate().map_err(|e| invalid("monte_carlo", e))?;
        Ok(Study::MonteCarlo(m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refused(json: &str) -> LoadError {
        StudySpec::from_json(json)
            .and_then(|s| s.study())
            .unwrap_err()
    }

    #[test]
    fn each_refusal_names_its_field() {
        let axis = |f: &str, from: i32, n: i32| {
            format!(
                r#"{{"axes": [{{"factor": "{f}", "from": {from}, "to": 2, "n": {n}}}], "laws": ["prc"]}}"#
            )
        };
        let mc = |dist: &str, samples: u32| {
            format!(
                r#"{{"monte_carlo": {{"samples": {samples}, "seed": 1, "dists": [{dist}]}}, "laws": ["prc"]}}"#
            )
        };
        let uniform = r#"{"factor": "k", "kind": "uniform", "a": 1, "b": 2}"#;
        // (spec, path, words of the message)
        let cases = [
            (
                r#"{"axes": [], "laws": ["prc"]}"#.to_string(),
                "axes",
                "map axes",
            ),
            (
                axis("mass", 1, 2),
                "axes[0].factor",
                "unknown factor \"mass\"",
            ),
            (axis("k", 1, 0), "axes[0]", "axis count"),
            (axis("k", -1, 2), "axes", "axis value"),
            (
                axis("k", 1, 2).replace("prc", "lqr"),
                "laws[0]",
                "expected prc or dfc",
            ),
            (r#"{"laws": [], "x": 1}"#.into(), "x", "unknown field"),
            (
                r#"{"axes": [{"factor": "k"}], "laws": []}"#.into(),
                "axes[0]",
                "missing field",
            ),
            (mc(uniform, 0), "monte_carlo", "at least one sample"),
            (
                mc(&uniform.replace("uniform", "beta"), 2),
                "monte_carlo.dists[0].kind",
                "beta",
            ),
            (
                mc(&uniform.replace("\"a\": 1", "\"a\": 3"), 2),
                "monte_carlo.dists[0]",
                "uniform",
            ),
            (
                format!(
                    r#"{{"axes": [{}], "monte_carlo": {}, "laws": ["prc"]}}"#,
                    r#"{"factor": "k", "from": 1, "to": 2, "n": 2}"#,
                    r#"{"samples": 2, "seed": 1, "dists": []}"#
                ),
                "axes",
                "exclude",
            ),
            (" ".repeat(MAX_SPEC_BYTES + 1), ".", "bytes"),
        ];
        for (spec, path, words) in cases {
            let e = refused(&spec);
            assert_eq!(e.path(), path, "{spec}: {e}");
            assert!(e.to_string().contains(words), "{spec}: {e}");
        }
    }

    #[test]
    fn the_spec_is_the_cores_study() {
        let s = StudySpec {
            axes: vec![AxisSpec {
                factor: "m2".into(),
                from: 0.5,
                to: 2.0,
                n: 4,
            }],
            laws: vec!["dfc".into()],
            monte_carlo: None,
        };
        let Study::Grid(g) = s.study().unwrap() else {
            panic!("not a grid");
        };
        assert_eq!(g.axes[0], Axis::linspace(Factor::M2, 0.5, 2.0, 4).unwrap());
        assert_eq!(g.laws, [Law::Dfc]);
    }
}
