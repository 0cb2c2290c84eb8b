//! What a map computes: a grid of factor scales or a Monte Carlo sample of them. `sea map` and the
//! page's Robustness view both go through this one type, so they compute and describe a study alike.

use super::{grid_cell, grid_experiment, monte_carlo_cell, monte_carlo_experiment};
use super::{Cell, GridSpec, MonteCarloSpec};
use crate::controller::Law;
use crate::error::CoreError;
use crate::experiment::Experiment;
use alloc::vec::Vec;

/// A grid or a Monte Carlo study (the `kind` of a map file's header).
#[derive(Debug, Clone, PartialEq)]
pub enum Study {
    /// A grid (`sea map --axis ...`).
    Grid(GridSpec),
    /// A Monte Carlo study (`sea map --monte-carlo N --seed S --dist ...`).
    MonteCarlo(MonteCarloSpec),
}

impl Study {
    /// Checks the spec.
    pub fn validate(&self) -> Result<(), CoreError> {
        match self {
            Study::Grid(g) => g.validate(),
            Study::MonteCarlo(m) => m.validate(),
        }
    }

    /// Number of cells (runs), all laws together.
    pub fn cell_count(&self) -> usize {
        match self {
            Study::Grid(g) => g.cell_count(),
            Study::MonteCarlo(m) => m.cell_count(),
        }
    }

    /// Runs cell `i` ([`grid_cell`] / [`monte_carlo_cell`]).
    pub fn cell(&self, e: &Experiment, i: usize) -> Result<Cell, CoreError> {
        match self {
            Study::Grid(g) => grid_cell(e, g, i),
            Study::MonteCarlo(m) => monte_carlo_cell(e, m, i),
        }
    }

    /// The experiment of cell `i` (law and scales applied), without running it.
    pub fn experiment(&self, e: &Experiment, i: usize) -> Result<Experiment, CoreError> {
        match self {
            Study::Grid(g) => grid_experiment(e, g, i),
            Study::MonteCarlo(m) => monte_carlo_experiment(e, m, i).map(|(x, _)| x),
        }
    }

    /// The laws, outermost in the cell index.
    pub fn laws(&self) -> &[Law] {
        match self {
            Study::Grid(g) => &g.laws,
            Study::MonteCarlo(m) => &m.laws,
        }
    }

    /// The varied factors' names, in the order of a cell's `scales`.
    pub fn factor_names(&self) -> Vec<&'static str> {
        match self {
            Study::Grid(g) => g.axes.iter().map(|a| a.factor.name()).collect(),
            Study::MonteCarlo(m) => m.factors.iter().map(|(f, _)| f.name()).collect(),
        }
    }

    /// True for a Monte Carlo study.
    pub fn is_monte_carlo(&self) -> bool {
        matches!(self, Study::MonteCarlo(_))
    }
}
