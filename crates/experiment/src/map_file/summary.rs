//! What `sea map` and the page's Robustness view say about a map's cells: the CSV of every cell
//! and the per-law summary table (the verdict counts and the metric's percentiles), one function
//! each for both front ends so their bytes agree.

use sea_core::map::{self, Cell, Study, Verdict};

/// Every cell as a CSV row: index, law, the factor scales, bounded (the run did not diverge),
/// samples, linear_stable, spectral_radius (empty if unknown), the verdict
/// ([`Cell::verdict`] for a reference of span `span`), every scalar metric, then each window's
/// rms error.
pub fn csv(factors: &[&str], span: f64, cells: &[Cell]) -> String {
    let windows: Vec<String> = cells
        .first()
        .map(|c| c.metrics.windows.iter().map(|w| w.name.clone()).collect())
        .unwrap_or_default();
    let mut s = String::from("index,law");
    for f in factors {
        s.push_str(&format!(",{f}"));
    }
    s.push_str(",bounded,samples,linear_stable,spectral_radius,verdict");
    for m in map::METRICS {
        s.push_str(&format!(",{m}"));
    }
    for w in &windows {
        s.push_str(&format!(",{w}.rms_error"));
    }
    s.push('\n');
    for c in cells {
        s.push_str(&format!("{},{}", c.index, c.law.name()));
        for v in &c.scales {
            s.push_str(&format!(",{v}"));
        }
        s.push_str(&format!(",{},{}", c.metrics.stable, c.metrics.samples));
        match (c.linear_stable, c.spectral_radius) {
            (Some(l), Some(r)) => s.push_str(&format!(",{l},{r}")),
            _ => s.push_str(",,"),
        }
        s.push_str(&format!(",{}", c.verdict(span).name()));
        for m in map::METRICS {
            let v = map::metric(&c.metrics, m).unwrap_or(f64::NAN);
            s.push_str(&format!(",{v}"));
        }
        for w in &windows {
            let v = c.metrics.window(w).map_or(f64::NAN, |w| w.rms_error);
            s.push_str(&format!(",{v}"));
        }
        s.push('\n');
    }
    s
}

/// One law's row of the summary `sea map` prints ([`summary_text`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SummaryRow {
    /// `prc` or `dfc`.
    pub law: &'static str,
    /// Runs (cells) of this law.
    pub runs: usize,
    /// Cells per verdict, in the order of `Verdict::ALL` (diverged, linear_unstable,
    /// large_error, oscillates, stable): they add up to `runs`.
    pub verdicts: [usize; 5],
    /// Cells whose verdict is stable (`verdicts[4]`).
    pub stable: usize,
    /// Runs that did not diverge (`metrics.stable`): the runs the percentiles are over.
    pub bounded: usize,
    /// Cells whose linearised mismatched loop is stable (spectral radius < 1).
    pub linear_stable: usize,
    /// The metric over the bounded runs at [`summary_levels`] (`map::percentile`), `None` if
    /// every run diverged.
    pub percentiles: Vec<Option<f64>>,
    /// The same, as `sea map` prints them (`{:.4e}`, `-` for none).
    pub printed: Vec<String>,
}

/// The percentile levels of the summary: 5, 25, 50, 75, 95 for Monte Carlo; 0 (min), 25, 50, 75,
/// 100 (max) for a grid.
pub fn summary_levels(monte_carlo: bool) -> [f64; 5] {
    let (lo, hi) = if monte_carlo {
        (5.0, 95.0)
    } else {
        (0.0, 100.0)
    };
    [lo, 25.0, 50.0, 75.0, hi]
}

/// Per law: runs, the cells of each verdict (for a reference of span `span`), the bounded runs,
/// the linearly stable cells and the percentiles of `metric` over the bounded runs of `cells`.
pub fn summary_rows(study: &Study, span: f64, cells: &[Cell], metric: &str) -> Vec<SummaryRow> {
    let levels = summary_levels(study.is_monte_carlo());
    study
        .laws()
        .iter()
        .map(|law| {
            let mine: Vec<&Cell> = cells.iter().filter(|c| c.law == *law).collect();
            let mut v: Vec<f64> = mine
                .iter()
                .filter(|c| c.metrics.stable)
                .filter_map(|c| map::metric(&c.metrics, metric))
                .collect();
            v.sort_by(f64::total_cmp);
            let percentiles: Vec<Option<f64>> =
                levels.iter().map(|&q| map::percentile(&v, q)).collect();
            let mut verdicts = [0; 5];
            for c in &mine {
                verdicts[c.verdict(span).code()] += 1;
            }
            SummaryRow {
                law: law.name(),
                runs: mine.len(),
                verdicts,
                stable: verdicts[Verdict::Stable.code()],
                bounded: mine.iter().filter(|c| c.metrics.stable).count(),
                linear_stable: mine
                    .iter()
                    .filter(|c| c.linear_stable == Some(true))
                    .count(),
                printed: percentiles
                    .iter()
                    .map(|p| p.map_or("-".into(), |x| format!("{x:.4e}")))
                    .collect(),
                percentiles,
            }
        })
        .collect()
}

/// The summary table `sea map` prints after a map: per law the runs, the cells of each verdict
/// (stable, oscillates, large error, linearised loop unstable, diverged) and the metric's
/// min/p25/median/p75/max for a grid or p5..p95 for Monte Carlo over the runs that did not
/// diverge; notes say what each verdict means for this reference span.
pub fn summary_text(study: &Study, span: f64, cells: &[Cell], metric: &str) -> String {
    let mc = study.is_monte_carlo();
    let mut s = format!(
        "{:<4} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8} {:>11} {:>11} {:>11} {:>11} {:>11}   {metric}\n",
        "law",
        "runs",
        "stable",
        "oscill",
        "big.err",
        "lin.uns",
        "diverged",
        if mc { "p5" } else { "min" },
        "p25",
        "median",
        "p75",
        if mc { "p95" } else { "max" },
    );
    for r in summary_rows(study, span, cells, metric) {
        let (p, v) = (&r.printed, &r.verdicts);
        s.push_str(&format!(
            "{:<4} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8} {:>11} {:>11} {:>11} {:>11} {:>11}\n",
            r.law, r.runs, v[4], v[3], v[2], v[1], v[0], p[0], p[1], p[2], p[3], p[4]
        ));
    }
    s.push_str(&format!(
        "(verdict, worst first: diverged; lin.uns: bounded, but the linearised mismatched sampled \
         loop has spectral radius >= 1; big.err: rms error > {} x the reference span {span:.4e}; \
         oscill: steady-state p2p > {} x that span; stable: none of these)\n",
        map::LARGE_ERROR_SHARE,
        map::OSCILLATION_SHARE
    ));
    s.push_str(if mc {
        "(percentiles over the runs that did not diverge; every metric per run is in --out / --csv)\n"
    } else {
        "(min .. max over the runs that did not diverge)\n"
    });
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use sea_core::map::{Dist, Factor, MonteCarloSpec};
    use sea_core::Law;

    #[test]
    fn summary_counts_verdicts_and_takes_percentiles_of_the_bounded_runs() {
        let mut e = crate::builtin("fig4").unwrap();
        e.duration_s = 6.0;
        let span = map::reference_span(&e);
        let m = Study::MonteCarlo(MonteCarloSpec {
            samples: 5,
            seed: 3,
            factors: vec![(Factor::M2, Dist::Uniform { lo: 0.8, hi: 1.2 })],
            laws: vec![Law::Prc, Law::Dfc],
        });
        let cells: Vec<Cell> = (0..10).map(|i| m.cell(&e, i).unwrap()).collect();
        let rows = summary_rows(&m, span, &cells, "rms_error");
        assert_eq!(rows.len(), 2);
        let mut v: Vec<f64> = cells[..5].iter().map(|c| c.metrics.rms_error).collect();
        v.sort_by(f64::total_cmp);
        assert_eq!(rows[0].runs, 5);
        assert_eq!(rows[0].verdicts.iter().sum::<usize>(), 5);
        assert_eq!(rows[0].percentiles[2], map::percentile(&v, 50.0));
        assert_eq!(rows[0].percentiles[0], map::percentile(&v, 5.0));
        let t = summary_text(&m, span, &cells, "rms_error");
        assert!(
            t.starts_with("law     runs  stable  oscill big.err lin.uns diverged          p5"),
            "{t}"
        );
        assert!(
            t.contains(&format!("prc        5 {:>7}", rows[0].stable)),
            "{t}"
        );
        assert!(t.contains(&rows[1].printed[4]));
        // The cell experiment of a draw: its law and scales.
        let x = m.experiment(&e, 7).unwrap();
        assert_eq!(x.plant.params.m2, cells[7].scales[0] * e.plant.params.m2);
        assert_eq!(x.controller.law, Law::Dfc);
    }

    #[test]
    fn a_bounded_cell_with_a_large_error_or_an_unstable_linear_loop_is_not_stable() {
        // fig4 (a 0.32 rad step) with the link 2x heavier and the spring 0.6x: PRC stays
        // bounded with a limit cycle of several rad and a linearised loop with spectral radius
        // above 1. Did not diverge, yet not stable.
        let e = crate::builtin("fig4").unwrap();
        let span = map::reference_span(&e);
        assert!((span - 0.32).abs() < 1e-3, "{span}");
        let g = Study::Grid(sea_core::map::GridSpec {
            axes: vec![
                sea_core::map::Axis::linspace(Factor::M2, 2.0, 2.0, 1).unwrap(),
                sea_core::map::Axis::linspace(Factor::K, 0.6, 0.6, 1).unwrap(),
            ],
            laws: vec![Law::Prc],
        });
        let c = g.cell(&e, 0).unwrap();
        assert!(
            c.metrics.stable && c.metrics.rms_error > span,
            "{:?}",
            c.metrics
        );
        assert_eq!(c.linear_stable, Some(false));
        assert_eq!(c.verdict(span), Verdict::LinearUnstable);
        let rows = summary_rows(&g, span, std::slice::from_ref(&c), "rms_error");
        assert_eq!((rows[0].stable, rows[0].bounded), (0, 1));
        let csv = csv(&["m2", "k"], span, &[c]);
        assert!(csv
            .lines()
            .next()
            .unwrap()
            .contains(",bounded,samples,linear_stable,spectral_radius,verdict,"));
        assert!(
            csv.lines().nth(1).unwrap().contains(",true,50000,false,"),
            "{csv}"
        );
        assert!(csv.contains(",linear_unstable,"), "{csv}");
        // The nominal plant: stable, linearly and by the run's error.
        let n = Study::Grid(sea_core::map::GridSpec {
            axes: vec![sea_core::map::Axis::linspace(Factor::M2, 1.0, 1.0, 1).unwrap()],
            laws: vec![Law::Prc, Law::Dfc],
        });
        for i in 0..2 {
            assert_eq!(
                n.cell(&e, i).unwrap().verdict(span),
                Verdict::Stable,
                "cell {i}"
            );
        }
    }
}
