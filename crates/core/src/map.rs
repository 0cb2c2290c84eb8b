//! Robustness maps: one experiment run over a grid (or a Monte Carlo sample) of truth-plant
//! mismatch factors, per control law. A map is a pure function of (experiment, spec): every
//! cell is computed from its index alone ([`grid_cell`], [`monte_carlo_cell`]), so the result
//! does not depend on how many threads, workers or machines compute the cells or in which order;
//! callers put the cells in index order. No IO, no threads, no clock here.

use crate::controller::Law;
use crate::error::{finite, positive, CoreError};
use crate::experiment::{Experiment, Profile};
use crate::metrics::Metrics;
use alloc::vec::Vec;

mod monte_carlo;
mod study;
mod verdict;

pub use monte_carlo::{monte_carlo_cell, monte_carlo_experiment, Dist, MonteCarloSpec};
pub use study::Study;
pub use verdict::{reference_span, Verdict, LARGE_ERROR_SHARE, OSCILLATION_SHARE};

/// A truth-plant (or controller) factor a map varies. Every value is a multiplicative scale of
/// the experiment's own setting (1 = the scenario as written); only the truth plant (and, for
/// [`Factor::DobBandwidth`], the controller) changes, the nominal model the controller is
/// designed on stays, so the scale is the model mismatch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Factor {
    /// True motor inertia m1.
    M1,
    /// True link inertia m2.
    M2,
    /// True spring stiffness k.
    K,
    /// Friction levels (Coulomb, stiction, extra viscous) on both sides.
    Friction,
    /// Every disturbance profile's torque (loads, hands, pulses).
    Load,
    /// Encoder resolution (counts per revolution of both encoders, rounded, at least 1; exact
    /// sensors stay exact).
    Encoder,
    /// The disturbance observer's bandwidth g.
    DobBandwidth,
}

impl Factor {
    /// All factors, in name order of [`Factor::name`].
    pub const ALL: [Factor; 7] = [
        Factor::M1,
        Factor::M2,
        Factor::K,
        Factor::Friction,
        Factor::Load,
        Factor::Encoder,
        Factor::DobBandwidth,
    ];

    /// Short name (`m1`, `m2`, `k`, `friction`, `load`, `encoder`, `dob`).
    pub fn name(&self) -> &'static str {
        match self {
            Factor::M1 => "m1",
            Factor::M2 => "m2",
            Factor::K => "k",
            Factor::Friction => "friction",
            Factor::Load => "load",
            Factor::Encoder => "encoder",
            Factor::DobBandwidth => "dob",
        }
    }

    /// The factor called `name` (see [`Factor::name`]).
    pub fn parse(name: &str) -> Option<Factor> {
        Factor::ALL.into_iter().find(|f| f.name() == name)
    }

    /// Scales this factor of `e` by `s` (positive and finite, else an error).
    pub fn apply(&self, e: &mut Experiment, s: f64) -> Result<(), CoreError> {
        positive("map factor scale", finite("map factor scale", s)?)?;
        let p = &mut e.plant;
        match self {
            Factor::M1 => p.params.m1 *= s,
            Factor::M2 => p.params.m2 *= s,
            Factor::K => p.params.k *= s,
            Factor::Friction => {
                for f in [&mut p.motor_friction, &mut p.link_friction] {
                    f.coulomb_nm *= s;
                    f.stiction_nm *= s;
                    f.viscous_nms *= s;
                }
            }
            Factor::Load => {
                for d in &mut e.disturbances {
                    match &mut d.profile {
                        Profile::Constant { torque_nm, .. }
                        | Profile::Push { torque_nm, .. }
                        | Profile::PushPull { torque_nm, .. }
                        | Profile::Pulse { torque_nm, .. } => *torque_nm *= s,
                    }
                }
            }
            Factor::Encoder => {
                for c in [&mut p.motor_counts_per_rev, &mut p.link_counts_per_rev] {
                    if *c > 0 {
                        let v = crate::math::round(*c as f64 * s);
                        *c = v.clamp(1.0, u32::MAX as f64) as u32;
                    }
                }
            }
            Factor::DobBandwidth => e.controller.dob_bandwidth_rad_s *= s,
        }
        Ok(())
    }
}

/// One axis of a grid: a factor and the scales it takes.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Axis {
    /// The factor.
    pub factor: Factor,
    /// Its scales, in order.
    pub values: Vec<f64>,
}

impl Axis {
    /// `n` scales evenly spaced from `from` to `to` inclusive (`n = 1`: just `from`).
    pub fn linspace(factor: Factor, from: f64, to: f64, n: usize) -> Result<Axis, CoreError> {
        finite("axis from", from)?;
        finite("axis to", to)?;
        if n == 0 || n > MAX_AXIS_VALUES {
            return Err(CoreError::OutOfRange {
                what: "axis count",
                rule: "must be 1..=1000",
                value: n as f64,
            });
        }
        let values = (0..n)
            .map(|i| {
                if n == 1 {
                    from
                } else {
                    from + (to - from) * i as f64 / (n - 1) as f64
                }
            })
            .collect();
        Ok(Axis { factor, values })
    }
}

/// Most values on one axis.
pub const MAX_AXIS_VALUES: usize = 1000;
/// Most cells (or Monte Carlo runs) in one map, all laws together.
pub const MAX_CELLS: usize = 1_000_000;

pub(crate) fn check_laws(laws: &[Law]) -> Result<(), CoreError> {
    if laws.is_empty() || laws.len() > 2 || (laws.len() == 2 && laws[0] == laws[1]) {
        return Err(CoreError::OutOfRange {
            what: "map laws",
            rule: "must be one or two different laws",
            value: laws.len() as f64,
        });
    }
    Ok(())
}

/// A grid: one to three axes and the laws to run at every point.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GridSpec {
    /// Axes, outermost first.
    pub axes: Vec<Axis>,
    /// Laws, outermost of all (all PRC cells, then all DFC cells).
    pub laws: Vec<Law>,
}

impl GridSpec {
    /// Checks the spec: 1..=3 axes of different factors, 1..=1000 positive finite scales each,
    /// one or two different laws, at most [`MAX_CELLS`] cells.
    pub fn validate(&self) -> Result<(), CoreError> {
        if self.axes.is_empty() || self.axes.len() > 3 {
            return Err(CoreError::OutOfRange {
                what: "map axes",
                rule: "must be 1..=3",
                value: self.axes.len() as f64,
            });
        }
        for (i, a) in self.axes.iter().enumerate() {
            if self.axes[..i].iter().any(|b| b.factor == a.factor) {
                return Err(CoreError::OutOfRange {
                    what: "map axes",
                    rule: "each factor at most once",
                    value: i as f64,
                });
            }
            if a.values.is_empty() || a.values.len() > MAX_AXIS_VALUES {
                return Err(CoreError::OutOfRange {
                    what: "axis count",
                    rule: "must be 1..=1000",
                    value: a.values.len() as f64,
                });
            }
            for &v in &a.values {
                positive("axis value", finite("axis value", v)?)?;
            }
        }
        check_laws(&self.laws)?;
        let n = self.cell_count_unchecked();
        if n > MAX_CELLS {
            return Err(CoreError::OutOfRange {
                what: "map cells",
                rule: "must be at most 1000000",
                value: n as f64,
            });
        }
        Ok(())
    }

    fn cell_count_unchecked(&self) -> usize {
        self.axes
            .iter()
            .fold(self.laws.len(), |n, a| n.saturating_mul(a.values.len()))
    }

    /// Points per law.
    pub fn points(&self) -> usize {
        self.axes.iter().map(|a| a.values.len()).product()
    }

    /// Number of cells (points times laws).
    pub fn cell_count(&self) -> usize {
        self.cell_count_unchecked()
    }

    /// Law and per-axis indices of cell `index` (the last axis varies fastest).
    pub fn coords(&self, index: usize) -> Option<(Law, Vec<usize>)> {
        if index >= self.cell_count() {
            return None;
        }
        let mut rest = index % self.points();
        let law = self.laws[index / self.points()];
        let mut at = alloc::vec![0; self.axes.len()];
        for (i, a) in self.axes.iter().enumerate().rev() {
            at[i] = rest % a.values.len();
            rest /= a.values.len();
        }
        Some((law, at))
    }
}

/// One computed cell.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Cell {
    /// Index in the map (see [`GridSpec::coords`]; for Monte Carlo, law-major sample index).
    pub index: usize,
    /// The law.
    pub law: Law,
    /// The scale of each factor, in the order of the spec's axes (or factors).
    pub scales: Vec<f64>,
    /// The run's metrics (`stable = false`: it diverged and stopped early).
    pub metrics: Metrics,
    /// Spectral radius of the sampled closed loop of the cell's controller (designed on the
    /// nominal model) on the *linear part* of the cell's truth plant (m1, m2, k, b1, b2): see
    /// [`linear_spectral_radius`]. `None` if the eigenvalues did not converge.
    #[cfg_attr(feature = "serde", serde(default))]
    pub spectral_radius: Option<f64>,
    /// `spectral_radius < 1`: the linearised mismatched loop is stable. Friction, backlash,
    /// contact, torque saturation and encoder quantisation are not in it, so this can differ
    /// from `metrics.stable` (did the nonlinear run stay bounded).
    #[cfg_attr(feature = "serde", serde(default))]
    pub linear_stable: Option<bool>,
}

/// Spectral radius of the sampled closed loop of `x`'s controller, designed on `x.nominal`,
/// running on the linear part of `x`'s truth plant (`analysis::sampled_loop_on`; position mode,
/// saturation lifted; friction, backlash, contact and quantisation are not in it).
pub fn linear_spectral_radius(x: &Experiment) -> Option<f64> {
    let lp = crate::analysis::sampled_loop_on(&x.controller, &x.nominal, &x.plant.params).ok()?;
    let ev = crate::linalg::eigenvalues(&lp.transition)?;
    Some(
        ev.iter()
            .map(|z| crate::math::hypot(z.re, z.im))
            .fold(0.0, f64::max),
    )
}

pub(crate) fn cell_of(x: &Experiment, index: usize, scales: Vec<f64>) -> Result<Cell, CoreError> {
    let rho = linear_spectral_radius(x);
    Ok(Cell {
        index,
        law: x.controller.law,
        scales,
        metrics: crate::sim::run(x, |_| {})?,
        spectral_radius: rho,
        linear_stable: rho.map(|r| r < 1.0),
    })
}

/// The experiment of grid cell `index` (law set, factors applied), without running it.
pub fn grid_experiment(
    e: &Experiment,
    spec: &GridSpec,
    index: usize,
) -> Result<Experiment, CoreError> {
    spec.validate()?;
    let (law, at) = spec.coords(index).ok_or(CoreError::OutOfRange {
        what: "map cell index",
        rule: "must be below the cell count",
        value: index as f64,
    })?;
    let mut x = e.clone();
    x.controller.law = law;
    for (a, &i) in spec.axes.iter().zip(&at) {
        a.factor.apply(&mut x, a.values[i])?;
    }
    x.validate()?;
    Ok(x)
}

/// Runs grid cell `index` of `spec` on `e`. Depends on nothing else.
pub fn grid_cell(e: &Experiment, spec: &GridSpec, index: usize) -> Result<Cell, CoreError> {
    let x = grid_experiment(e, spec, index)?;
    let (law, at) = spec
        .coords(index)
        .ok_or(CoreError::Numerical("cell index"))?;
    let scales = spec
        .axes
        .iter()
        .zip(&at)
        .map(|(a, &i)| a.values[i])
        .collect();
    debug_assert_eq!(law, x.controller.law);
    cell_of(&x, index, scales)
}

/// The whole grid, cell by cell in index order (what any parallel computation must equal).
pub fn grid(e: &Experiment, spec: &GridSpec) -> Result<Vec<Cell>, CoreError> {
    spec.validate()?;
    (0..spec.cell_count())
        .map(|i| grid_cell(e, spec, i))
        .collect()
}

/// The cells shard `i` of `n` computes: a contiguous index range, the shards together covering
/// `0..cells` once (sizes differ by at most one).
pub fn shard_range(cells: usize, i: usize, n: usize) -> Option<core::ops::Range<usize>> {
    if n == 0 || i >= n {
        return None;
    }
    let at = |k: usize| (cells as u128 * k as u128 / n as u128) as usize;
    Some(at(i)..at(i + 1))
}

/// Names of the scalar metrics [`metric`] knows (window metrics: `WINDOW.rms_error`,
/// `WINDOW.max_abs_error`, `WINDOW.mean_error`, `WINDOW.p2p_error`).
pub const METRICS: [&str; 8] = [
    "rms_error",
    "max_abs_error",
    "steady_state_error",
    "steady_state_p2p",
    "control_effort",
    "u_noise",
    "estimate_error_matched",
    "estimate_error_mismatched",
];

/// The value of the metric `name` (see [`METRICS`]) of `m`, if it exists.
pub fn metric(m: &Metrics, name: &str) -> Option<f64> {
    Some(match name {
        "rms_error" => m.rms_error,
        "max_abs_error" => m.max_abs_error,
        "steady_state_error" => m.steady_state_error,
        "steady_state_p2p" => m.steady_state_p2p,
        "control_effort" => m.control_effort,
        "u_noise" => m.u_noise,
        "estimate_error_matched" => m.estimate_error_matched,
        "estimate_error_mismatched" => m.estimate_error_mismatched,
        _ => {
            let (w, what) = name.split_once('.')?;
            let w = m.window(w)?;
            match what {
                "rms_error" => w.rms_error,
                "max_abs_error" => w.max_abs_error,
                "mean_error" => w.mean_error,
                "p2p_error" => w.p2p_error,
                _ => return None,
            }
        }
    })
}

/// The `p`-th percentile (0..=100) of `sorted` (ascending, non-empty), linear between ranks.
pub fn percentile(sorted: &[f64], p: f64) -> Option<f64> {
    if sorted.is_empty() || !(0.0..=100.0).contains(&p) {
        return None;
    }
    let r = p / 100.0 * (sorted.len() - 1) as f64;
    let lo = r as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    Some(sorted[lo] + (sorted[hi] - sorted[lo]) * (r - lo as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn short() -> Experiment {
        let mut e = crate::sim::tests_support::step_experiment();
        e.duration_s = 0.3;
        e
    }

    fn spec() -> GridSpec {
        GridSpec {
            axes: alloc::vec![
                Axis::linspace(Factor::M2, 0.5, 2.0, 3).unwrap(),
                Axis::linspace(Factor::K, 0.6, 1.4, 2).unwrap(),
            ],
            laws: alloc::vec![Law::Prc, Law::Dfc],
        }
    }

    #[test]
    fn coords_cover_the_grid_once_law_major() {
        let s = spec();
        assert_eq!(s.cell_count(), 12);
        assert_eq!(s.coords(0), Some((Law::Prc, alloc::vec![0, 0])));
        assert_eq!(s.coords(1), Some((Law::Prc, alloc::vec![0, 1])));
        assert_eq!(s.coords(2), Some((Law::Prc, alloc::vec![1, 0])));
        assert_eq!(s.coords(6), Some((Law::Dfc, alloc::vec![0, 0])));
        assert_eq!(s.coords(11), Some((Law::Dfc, alloc::vec![2, 1])));
        assert_eq!(s.coords(12), None);
    }

    #[test]
    fn cells_do_not_depend_on_order() {
        let (e, s) = (short(), spec());
        let forward = grid(&e, &s).unwrap();
        let mut backward: Vec<Cell> = (0..s.cell_count())
            .rev()
            .map(|i| grid_cell(&e, &s, i).unwrap())
            .collect();
        backward.reverse();
        assert_eq!(forward, backward);
        // The factors change the runs: not every cell is the same.
        assert_ne!(forward[0].metrics, forward[5].metrics);
        assert_eq!(forward[5].scales, alloc::vec![2.0, 1.4]);
    }

    #[test]
    fn shards_cover_every_cell_once() {
        for cells in [0, 1, 7, 12, 256] {
            for n in 1..9 {
                let mut next = 0;
                for i in 0..n {
                    let r = shard_range(cells, i, n).unwrap();
                    assert_eq!(r.start, next);
                    next = r.end;
                }
                assert_eq!(next, cells);
            }
        }
        assert!(shard_range(10, 3, 3).is_none() && shard_range(10, 0, 0).is_none());
    }

    #[test]
    fn bad_specs_are_refused() {
        let mut s = spec();
        s.axes[1].factor = Factor::M2;
        assert!(s.validate().is_err());
        let mut s = spec();
        s.axes[0].values[1] = 0.0;
        assert!(s.validate().is_err());
        let mut s = spec();
        s.laws = alloc::vec![Law::Prc, Law::Prc];
        assert!(s.validate().is_err());
        assert!(grid_cell(&short(), &spec(), 12).is_err());
        assert!(Axis::linspace(Factor::K, 1.0, 2.0, 0).is_err());
    }

    #[test]
    fn factors_scale_the_truth_plant_only() {
        let e = short();
        let mut x = e.clone();
        Factor::M2.apply(&mut x, 2.0).unwrap();
        assert_eq!(x.plant.params.m2, 2.0 * e.plant.params.m2);
        assert_eq!(x.nominal, e.nominal);
        x.plant.motor_counts_per_rev = 8192;
        Factor::Encoder.apply(&mut x, 0.25).unwrap();
        assert_eq!(x.plant.motor_counts_per_rev, 2048);
        assert_eq!(x.plant.link_counts_per_rev, 0, "exact stays exact");
        assert!(Factor::K.apply(&mut x, -1.0).is_err());
        for f in Factor::ALL {
            assert_eq!(Factor::parse(f.name()), Some(f));
        }
    }

    #[test]
    fn linear_stability_is_the_sampled_loop_on_the_mismatched_truth() {
        let mut e = short();
        e.plant.params = e.nominal;
        let s = GridSpec {
            axes: alloc::vec![Axis {
                factor: Factor::DobBandwidth,
                values: alloc::vec![1.0, 100.0],
            }],
            laws: alloc::vec![Law::Prc],
        };
        let c = grid_cell(&e, &s, 0).unwrap();
        let want = crate::analysis::spectral_radius(&e.controller, &e.nominal).unwrap();
        assert_eq!(
            c.spectral_radius,
            Some(want),
            "no mismatch: the nominal analysis"
        );
        assert_eq!(c.linear_stable, Some(true));
        let hi = grid_cell(&e, &s, 1).unwrap();
        assert_eq!(
            hi.linear_stable,
            Some(false),
            "g x 100: {:?}",
            hi.spectral_radius
        );
        // A mismatched truth plant changes the loop, the nominal model stays.
        let mut m = e.clone();
        m.plant.params.k *= 0.5;
        let r = linear_spectral_radius(&m).unwrap();
        assert_ne!(Some(r), c.spectral_radius);
        let mut nominal_only = e.clone();
        nominal_only.nominal.k *= 0.5;
        assert_ne!(linear_spectral_radius(&nominal_only), Some(r));
    }

    #[test]
    fn percentiles_interpolate() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(percentile(&v, 50.0), Some(3.0));
        assert_eq!(percentile(&v, 0.0), Some(1.0));
        assert_eq!(percentile(&v, 100.0), Some(5.0));
        assert_eq!(percentile(&v, 12.5), Some(1.5));
        assert_eq!(percentile(&[], 50.0), None);
        let m = Metrics::default();
        assert_eq!(metric(&m, "u_noise"), Some(0.0));
        assert_eq!(metric(&m, "nope"), None);
    }
}
