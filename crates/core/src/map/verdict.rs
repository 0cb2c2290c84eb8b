//! What a map calls a cell: the run's verdict from its divergence, its linearised loop's spectral
//! radius and its tracking error, the same reading the lab's oscillation flag gives a live run.
//! "Did not diverge" alone (`Metrics::stable`) calls a limit cycle of 5 rad peak to peak on a
//! 0.32 rad step stable; the verdict does not.

use super::Cell;
use crate::experiment::Experiment;

/// A steady-state peak-to-peak error above this share of the reference span is an oscillation
/// (the lab's "oscillates" flag uses the same 5 %).
pub const OSCILLATION_SHARE: f64 = 0.05;

/// An rms tracking error above this share of the reference span is a large error: on average the
/// output is further from the reference than the whole move the reference makes.
pub const LARGE_ERROR_SHARE: f64 = 1.0;

/// The verdict on one cell, the worst that applies, in the order of [`Verdict::ALL`] from the
/// worst: a run that diverged, then a linearised loop with spectral radius >= 1, then a large
/// rms error, then an oscillation; `Stable` only if none applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The run left the divergence bound.
    Diverged,
    /// The run stayed bounded, but the linearised mismatched sampled loop has spectral radius
    /// >= 1 (friction, saturation or quantisation hold it, not the design).
    LinearUnstable,
    /// rms error above [`LARGE_ERROR_SHARE`] of the reference span.
    LargeError,
    /// Steady-state peak-to-peak error above [`OSCILLATION_SHARE`] of the reference span.
    Oscillates,
    /// None of the above: bounded, linearly stable, tracking.
    Stable,
}

impl Verdict {
    /// Every verdict, worst first; a verdict's code ([`Verdict::code`]) is its place here.
    pub const ALL: [Verdict; 5] = [
        Verdict::Diverged,
        Verdict::LinearUnstable,
        Verdict::LargeError,
        Verdict::Oscillates,
        Verdict::Stable,
    ];

    /// The name in the CSV and the page (`diverged`, `linear_unstable`, `large_error`,
    /// `oscillates`, `stable`).
    pub fn name(&self) -> &'static str {
        match self {
            Verdict::Diverged => "diverged",
            Verdict::LinearUnstable => "linear_unstable",
            Verdict::LargeError => "large_error",
            Verdict::Oscillates => "oscillates",
            Verdict::Stable => "stable",
        }
    }

    /// The index in [`Verdict::ALL`] (what the page's value column holds).
    pub fn code(&self) -> usize {
        Verdict::ALL.iter().position(|v| v == self).unwrap_or(0)
    }
}

/// The span of `e`'s reference from rest: the largest minus the smallest of 0 (the plant starts
/// at rest) and the reference at every controller sample of the run (rad, or N m in force mode).
/// The scale the verdict's error shares refer to.
pub fn reference_span(e: &Experiment) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for k in 0..=e.samples() {
        let r = e.reference.eval(k as f64 * e.controller.ts_s)[0];
        if r.is_finite() {
            lo = lo.min(r);
            hi = hi.max(r);
        }
    }
    hi - lo
}

impl Cell {
    /// This cell's verdict for a reference of span `span` ([`reference_span`] of the map's
    /// experiment; the error checks need a span above 0).
    pub fn verdict(&self, span: f64) -> Verdict {
        let m = &self.metrics;
        // A NaN error is not within any bound: it counts as exceeding it.
        let above = |v: f64, bound: f64| span > 0.0 && (v.is_nan() || v > bound);
        if !m.stable {
            Verdict::Diverged
        } else if self.linear_stable == Some(false) {
            Verdict::LinearUnstable
        } else if above(m.rms_error, LARGE_ERROR_SHARE * span) {
            Verdict::LargeError
        } else if above(m.steady_state_p2p, OSCILLATION_SHARE * span) {
            Verdict::Oscillates
        } else {
            Verdict::Stable
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{grid_cell, Axis, Factor, GridSpec};
    use crate::metrics::Metrics;
    use crate::Law;

    fn cell(stable: bool, linear: Option<bool>, rms: f64, p2p: f64) -> Cell {
        Cell {
            index: 0,
            law: Law::Prc,
            scales: alloc::vec![1.0],
            metrics: Metrics {
                stable,
                rms_error: rms,
                steady_state_p2p: p2p,
                ..Metrics::default()
            },
            spectral_radius: linear.map(|l| if l { 0.9 } else { 1.1 }),
            linear_stable: linear,
        }
    }

    #[test]
    fn the_worst_reading_decides() {
        // (bounded, linearised loop stable, rms, steady p2p) on a 0.32 span -> verdict.
        let span = 0.32;
        let cases = [
            (true, Some(true), 0.01, 0.001, Verdict::Stable),
            (true, None, 0.01, 0.001, Verdict::Stable),
            (false, Some(true), 0.01, 0.001, Verdict::Diverged),
            (false, Some(false), 5.0, 5.0, Verdict::Diverged),
            (true, Some(false), 0.01, 0.001, Verdict::LinearUnstable),
            (true, Some(false), 1.9, 5.4, Verdict::LinearUnstable),
            (true, Some(true), 0.89, 0.001, Verdict::LargeError),
            (true, Some(true), f64::NAN, 0.001, Verdict::LargeError),
            (true, Some(true), 0.2, 0.02, Verdict::Oscillates),
            (true, Some(true), 0.2, 0.016, Verdict::Stable),
        ];
        for (bounded, linear, rms, p2p, want) in cases {
            let c = cell(bounded, linear, rms, p2p);
            assert_eq!(c.verdict(span), want, "{bounded} {linear:?} {rms} {p2p}");
        }
        // No span (a reference at rest): only divergence and the linearised loop count.
        assert_eq!(
            cell(true, Some(true), 9.0, 9.0).verdict(0.0),
            Verdict::Stable
        );
        for (i, v) in Verdict::ALL.iter().enumerate() {
            assert_eq!(v.code(), i);
        }
    }

    #[test]
    fn the_span_is_the_reference_from_rest() {
        let mut e = crate::sim::tests_support::step_experiment();
        e.duration_s = 0.3;
        let crate::reference::Reference::Step { amplitude, .. } = e.reference else {
            panic!("a step experiment")
        };
        let span = reference_span(&e);
        assert!(span > 0.0 && span <= amplitude.abs(), "{span} {amplitude}");
        e.reference = crate::reference::Reference::Constant { value: -0.5 };
        assert_eq!(reference_span(&e), 0.5);
    }

    #[test]
    fn an_unstable_linearised_loop_is_not_stable_even_when_the_run_stays_bounded() {
        // g x 100 makes the sampled loop unstable; the run may stay inside the bound.
        let mut e = crate::sim::tests_support::step_experiment();
        e.plant.params = e.nominal;
        let s = GridSpec {
            axes: alloc::vec![Axis {
                factor: Factor::DobBandwidth,
                values: alloc::vec![1.0, 100.0],
            }],
            laws: alloc::vec![Law::Prc],
        };
        let span = reference_span(&e);
        let hi = grid_cell(&e, &s, 1).unwrap();
        assert_ne!(
            hi.verdict(span),
            Verdict::Stable,
            "{:?}",
            hi.spectral_radius
        );
        let nominal = grid_cell(&e, &s, 0).unwrap();
        assert_eq!(
            nominal.verdict(span),
            Verdict::Stable,
            "{:?}",
            nominal.metrics
        );
    }
}
