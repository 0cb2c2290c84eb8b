//! Monte Carlo studies: `samples` draws of the factors from their distributions, each run with
//! every law. Draw `i` depends on the seed and `i` only.

use super::{cell_of, check_laws, Cell, Factor, MAX_CELLS};
use crate::controller::Law;
use crate::error::{finite, positive, CoreError};
use crate::experiment::Experiment;
use crate::rng::Rng;
use alloc::vec::Vec;

/// A distribution of one factor's scale.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(tag = "kind", rename_all = "snake_case"))]
pub enum Dist {
    /// Uniform on `(lo, hi]`.
    Uniform {
        /// Lower end.
        lo: f64,
        /// Upper end.
        hi: f64,
    },
    /// Normal with `mean` and standard deviation `sd`, truncated to scales >= `mean / 100` and
    /// > 0 (draws below are redrawn).
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation.
        sd: f64,
    },
    /// Log-normal: `median * exp(sigma * N(0, 1))`.
    LogNormal {
        /// Median.
        median: f64,
        /// Standard deviation of the logarithm.
        sigma: f64,
    },
}

impl Dist {
    /// The law of `kind` (`uniform`, `normal` or `lognormal`, as the command line and the page
    /// spell it) with its two parameters: `lo hi`, `mean sd` or `median sigma`. `None` for
    /// another kind; the parameters are not checked ([`Dist::validate`]).
    pub fn from_kind(kind: &str, a: f64, b: f64) -> Option<Dist> {
        Some(match kind {
            "uniform" => Dist::Uniform { lo: a, hi: b },
            "normal" => Dist::Normal { mean: a, sd: b },
            "lognormal" => Dist::LogNormal {
                median: a,
                sigma: b,
            },
            _ => return None,
        })
    }

    /// The inverse of [`Dist::from_kind`]: the kind's name and the two parameters.
    pub fn kind(&self) -> (&'static str, f64, f64) {
        match *self {
            Dist::Uniform { lo, hi } => ("uniform", lo, hi),
            Dist::Normal { mean, sd } => ("normal", mean, sd),
            Dist::LogNormal { median, sigma } => ("lognormal", median, sigma),
        }
    }

    /// Checks the parameters (positive scales reachable, finite).
    pub fn validate(&self) -> Result<(), CoreError> {
        match *self {
            Dist::Uniform { lo, hi } => {
                positive("uniform lo", finite("uniform lo", lo)?)?;
                finite("uniform hi", hi)?;
                if hi < lo {
                    return Err(CoreError::OutOfRange {
                        what: "uniform hi",
                        rule: "must be at least lo",
                        value: hi,
                    });
                }
            }
            Dist::Normal { mean, sd } => {
                positive("normal mean", finite("normal mean", mean)?)?;
                crate::error::non_negative("normal sd", finite("normal sd", sd)?)?;
            }
            Dist::LogNormal { median, sigma } => {
                positive("lognormal median", finite("lognormal median", median)?)?;
                crate::error::non_negative("lognormal sigma", finite("lognormal sigma", sigma)?)?;
            }
        }
        Ok(())
    }

    fn draw(&self, r: &mut Rng) -> f64 {
        match *self {
            Dist::Uniform { lo, hi } => lo + (hi - lo) * r.uniform(),
            Dist::Normal { mean, sd } => {
                for _ in 0..64 {
                    let v = mean + sd * r.normal();
                    if v >= mean / 100.0 {
                        return v;
                    }
                }
                mean
            }
            Dist::LogNormal { median, sigma } => median * crate::math::exp(sigma * r.normal()),
        }
    }
}

/// A Monte Carlo study: `samples` draws of the factors, every draw run with every law (paired:
/// PRC and DFC see the same plant).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MonteCarloSpec {
    /// Number of draws.
    pub samples: usize,
    /// Seed; draw `i` depends only on `(seed, i)`.
    pub seed: u64,
    /// Distribution of each varied factor.
    pub factors: Vec<(Factor, Dist)>,
    /// Laws.
    pub laws: Vec<Law>,
}

impl MonteCarloSpec {
    /// Checks the spec.
    pub fn validate(&self) -> Result<(), CoreError> {
        if self.samples == 0 || self.factors.is_empty() {
            return Err(CoreError::OutOfRange {
                what: "monte carlo",
                rule: "needs at least one sample and one factor",
                value: self.samples as f64,
            });
        }
        for (i, (f, d)) in self.factors.iter().enumerate() {
            if self.factors[..i].iter().any(|(g, _)| g == f) {
                return Err(CoreError::OutOfRange {
                    what: "monte carlo factors",
                    rule: "each factor at most once",
                    value: i as f64,
                });
            }
            d.validate()?;
        }
        check_laws(&self.laws)?;
        if self.samples.saturating_mul(self.laws.len()) > MAX_CELLS {
            return Err(CoreError::OutOfRange {
                what: "monte carlo samples",
                rule: "times laws must be at most 1000000",
                value: self.samples as f64,
            });
        }
        Ok(())
    }

    /// Number of runs (samples times laws).
    pub fn cell_count(&self) -> usize {
        self.samples * self.laws.len()
    }

    /// The scales of draw `sample`, in the order of `factors`.
    pub fn draw(&self, sample: usize) -> Vec<f64> {
        // Decorrelate neighbouring draws: the stream of draw i starts at a hashed seed.
        let mut seeder = Rng::new(self.seed ^ (sample as u64).wrapping_mul(0xD1B5_4A32_D192_ED03));
        let mut r = Rng::new(seeder.next_u64());
        self.factors.iter().map(|(_, d)| d.draw(&mut r)).collect()
    }
}

/// The experiment of Monte Carlo run `index` (law set, the draw's scales applied) and those
/// scales, without running it.
pub fn monte_carlo_experiment(
    e: &Experiment,
    spec: &MonteCarloSpec,
    index: usize,
) -> Result<(Experiment, Vec<f64>), CoreError> {
    spec.validate()?;
    if index >= spec.cell_count() {
        return Err(CoreError::OutOfRange {
            what: "monte carlo index",
            rule: "must be below samples times laws",
            value: index as f64,
        });
    }
    let law = spec.laws[index / spec.samples];
    let scales = spec.draw(index % spec.samples);
    let mut x = e.clone();
    x.controller.law = law;
    for ((f, _), &s) in spec.factors.iter().zip(&scales) {
        f.apply(&mut x, s)?;
    }
    Ok((x, scales))
}

/// Runs Monte Carlo run `index` (law-major: `index = law * samples + sample`).
pub fn monte_carlo_cell(
    e: &Experiment,
    spec: &MonteCarloSpec,
    index: usize,
) -> Result<Cell, CoreError> {
    let (x, scales) = monte_carlo_experiment(e, spec, index)?;
    cell_of(&x, index, scales)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn short() -> Experiment {
        let mut e = crate::sim::tests_support::step_experiment();
        e.duration_s = 0.3;
        e
    }

    #[test]
    fn dist_kind_names_round_trip() {
        for (kind, a, b) in [
            ("uniform", 0.5, 2.0),
            ("normal", 1.0, 0.1),
            ("lognormal", 1.0, 0.2),
        ] {
            let d = Dist::from_kind(kind, a, b).unwrap();
            assert_eq!(d.kind(), (kind, a, b));
        }
        assert_eq!(
            Dist::from_kind("normal", 1.0, 0.1),
            Some(Dist::Normal { mean: 1.0, sd: 0.1 })
        );
        assert!(Dist::from_kind("gamma", 1.0, 1.0).is_none());
    }

    #[test]
    fn monte_carlo_draws_depend_on_seed_and_index_only() {
        let s = MonteCarloSpec {
            samples: 4,
            seed: 9,
            factors: alloc::vec![
                (Factor::M2, Dist::Uniform { lo: 0.8, hi: 1.2 }),
                (Factor::K, Dist::Normal { mean: 1.0, sd: 0.1 }),
            ],
            laws: alloc::vec![Law::Prc, Law::Dfc],
        };
        s.validate().unwrap();
        assert_eq!(s.draw(2), s.draw(2));
        assert_ne!(s.draw(1), s.draw(2));
        let d = s.draw(3);
        assert!((0.8..=1.2).contains(&d[0]) && d[1] > 0.0, "{d:?}");
        let e = short();
        let a = monte_carlo_cell(&e, &s, 5).unwrap();
        assert_eq!(a.law, Law::Dfc);
        assert_eq!(a.scales, s.draw(1));
        assert_eq!(a, monte_carlo_cell(&e, &s, 5).unwrap());
        let (x, scales) = monte_carlo_experiment(&e, &s, 5).unwrap();
        assert_eq!((x.controller.law, scales.clone()), (Law::Dfc, s.draw(1)));
        assert_eq!(x.plant.params.m2, scales[0] * e.plant.params.m2);
        assert!(monte_carlo_experiment(&e, &s, 8).is_err());
    }
}
