//! The Monte Carlo figure: histogram and ECDF per metric and law (plotters).

use super::metric_unit;
use crate::plot::{labelled_bars, labelled_line, legend_at, padded_range, percentile_marks};
use anyhow::{anyhow, bail, Result};
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use sea_core::map::{self, Cell};
use sea_experiment::map_file::{self, Study};

/// One law's bounded runs (those that did not diverge) in a Monte Carlo figure.
struct LawRuns {
    /// `PRC` / `DFC`.
    name: String,
    /// The metric of the bounded runs, ascending.
    values: Vec<f64>,
    colour: RGBColor,
    /// Histogram counts per bin.
    counts: Vec<usize>,
    /// The summary's p5, median and p95 (`None` if every run diverged).
    marks: [Option<f64>; 3],
}

/// p5, median and p95 among the summary's five levels (`map_file::summary_levels(true)`).
const MARKED: [(usize, &str); 3] = [(0, "p5"), (2, "median"), (4, "p95")];

/// The Monte Carlo figure, one row per metric of `metrics`: per law a histogram (the same bins
/// for every law, PRC and DFC overlaid) and an ECDF of the runs that did not diverge, the
/// summary's p5, median and p95 (`map_file::summary_rows`, the numbers `sea map` prints) marked
/// as dashed lines and written below with the runs and the count of each verdict (for a
/// reference of span `span`; diverged runs are in neither panel). The
/// x axis is logarithmic (log-spaced bins) when the values are positive and span more than a
/// factor of 20, linear otherwise.
pub fn monte_carlo_svg(
    name: &str,
    force: bool,
    span: f64,
    study: &Study,
    cells: &[Cell],
    metrics: &[&str],
) -> Result<String> {
    let Study::MonteCarlo(m) = study else {
        bail!("monte_carlo_svg: not a Monte Carlo study");
    };
    if metrics.is_empty() || metrics.len() > MAX_METRICS {
        bail!(
            "--metric: a Monte Carlo figure draws 1 to {MAX_METRICS} metrics, got {}",
            metrics.len()
        );
    }
    let text_h = 30 + 22 * m.laws.len() as u32;
    let row_h = 440 + text_h;
    let (wpx, hpx) = (1200u32, 30 + row_h * metrics.len() as u32);
    let total = m.cell_count();
    let partial = if cells.len() < total {
        format!(" — PARTIAL: {} of {total} runs in the file", cells.len())
    } else {
        String::new()
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (wpx, hpx)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        let title = format!(
            "{name} — Monte Carlo, {} draws, seed {}: the runs that did not diverge{partial}",
            m.samples, m.seed
        );
        let mut rest = root
            .titled(&title, ("sans-serif", 18))
            .map_err(|e| anyhow!("{e}"))?;
        for metric in metrics {
            let (row, next) = rest.split_vertically(row_h);
            monte_carlo_row(&row, force, span, study, cells, metric, text_h)?;
            rest = next;
        }
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    svg.push('\n');
    Ok(svg)
}

/// Most metrics in one Monte Carlo figure (one row each).
pub const MAX_METRICS: usize = 8;

/// One metric's row of the Monte Carlo figure: histogram | ECDF, then `text_h` px of numbers.
fn monte_carlo_row(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    force: bool,
    span: f64,
    study: &Study,
    cells: &[Cell],
    metric: &str,
    text_h: u32,
) -> Result<()> {
    let Study::MonteCarlo(m) = study else {
        bail!("monte_carlo_row: not a Monte Carlo study");
    };
    let rows = map_file::summary_rows(study, span, cells, metric);
    let levels = map_file::summary_levels(true);
    let mut laws: Vec<LawRuns> = m
        .laws
        .iter()
        .zip(&rows)
        .map(|(law, row)| {
            let mut values: Vec<f64> = cells
                .iter()
                .filter(|c| c.law == *law && c.metrics.stable)
                .filter_map(|c| map::metric(&c.metrics, metric))
                .filter(|v| v.is_finite())
                .collect();
            values.sort_by(f64::total_cmp);
            let colour = match law {
                sea_core::controller::Law::Prc => RGBColor(31, 119, 180),
                sea_core::controller::Law::Dfc => RGBColor(214, 39, 40),
            };
            LawRuns {
                name: law.name().to_uppercase(),
                values,
                colour,
                counts: vec![],
                marks: MARKED.map(|(k, _)| row.percentiles[k]),
            }
        })
        .collect();
    let all = laws.iter().flat_map(|l| l.values.iter().copied());
    let (vmin, vmax) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let (lo, hi) = if vmin < vmax {
        (vmin, vmax)
    } else if vmin.is_finite() {
        let d = (vmin.abs() * 0.05).max(1e-12);
        (vmin - d, vmin + d)
    } else {
        (0.0, 1.0)
    };
    let log = lo > 0.0 && hi / lo > 20.0;
    let most = laws.iter().map(|l| l.values.len()).max().unwrap_or(0);
    let bins = ((2.0 * (most as f64).sqrt()).ceil() as usize).clamp(8, 60);
    // Bin edges: evenly spaced in x, or in log10 x.
    type Map1 = fn(f64) -> f64;
    let (t, untransform): (Map1, Map1) = if log {
        (f64::log10, |v| 10f64.powf(v))
    } else {
        (|v| v, |v| v)
    };
    let (tlo, thi) = (t(lo), t(hi));
    let w = (thi - tlo) / bins as f64;
    let edges: Vec<f64> = (0..=bins)
        .map(|b| untransform(tlo + b as f64 * w))
        .collect();
    for l in &mut laws {
        l.counts = vec![0; bins];
        for x in &l.values {
            l.counts[(((t(*x) - tlo) / w) as usize).min(bins - 1)] += 1;
        }
    }
    let top = laws
        .iter()
        .flat_map(|l| l.counts.iter().copied())
        .max()
        .unwrap_or(0)
        .max(1) as f64
        * 1.3;
    let (p0, p1) = padded_range([tlo, thi]);
    let (x0, x1) = (untransform(p0), untransform(p1));
    let unit = metric_unit(force, metric);
    {
        let (charts, notes) = area.split_vertically(area.dim_in_pixel().1 - text_h);
        let panels = charts.split_evenly((1, 2));
        let x_desc = format!("{metric} ({unit}){}", if log { ", log scale" } else { "" });
        let p = McPanels {
            laws: &laws,
            edges: &edges,
            top,
            levels: MARKED.map(|(k, _)| levels[k] / 100.0),
            x_desc: &x_desc,
            x_labels: if log { 12 } else { 6 },
            metric,
        };
        if log {
            p.draw(&panels, || (x0..x1).log_scale())?;
        } else {
            p.draw(&panels, || x0..x1)?;
        }
        // The numbers: the summary's own strings.
        let style = ("sans-serif", 15).into_font();
        let mut y = 10;
        for (row, l) in rows.iter().zip(&laws) {
            let marks: Vec<String> = MARKED
                .iter()
                .map(|(k, what)| format!("{what} = {}", row.printed[*k]))
                .collect();
            let line = format!(
                "{}: {} runs: {} stable, {} oscillate, {} large error, {} linearised loop unstable, {} diverged (left out of both panels); {} {unit}",
                l.name,
                row.runs,
                row.verdicts[4],
                row.verdicts[3],
                row.verdicts[2],
                row.verdicts[1],
                row.verdicts[0],
                marks.join(", ")
            );
            notes
                .draw(&Text::new(line, (20, y), style.clone().color(&l.colour)))
                .map_err(|e| anyhow!("{e}"))?;
            y += 22;
        }
        let spacing = if log { "log-spaced" } else { "evenly spaced" };
        notes
            .draw(&Text::new(
                format!(
                    "percentiles as `sea map` prints them (linear between ranks, over the runs that did not diverge); {bins} {spacing} bins from {lo:.3e} to {hi:.3e} {unit}"
                ),
                (20, y),
                ("sans-serif", 13).into_font().color(&RGBColor(80, 80, 80)),
            ))
            .map_err(|e| anyhow!("{e}"))?;
    }
    Ok(())
}

/// The two panels of the Monte Carlo figure, for a linear or a log x axis.
struct McPanels<'a> {
    laws: &'a [LawRuns],
    edges: &'a [f64],
    /// The histogram's y range.
    top: f64,
    /// The ECDF level of each mark (0.05, 0.5, 0.95).
    levels: [f64; 3],
    x_desc: &'a str,
    metric: &'a str,
    /// How many x tick labels to ask for.
    x_labels: usize,
}

impl McPanels<'_> {
    fn draw<XR>(
        &self,
        panels: &[DrawingArea<SVGBackend, plotters::coord::Shift>],
        x: impl Fn() -> XR,
    ) -> Result<()>
    where
        XR: AsRangedCoord<Value = f64>,
        XR::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
    {
        let fmt = |v: &f64| format!("{v:.2e}");
        let chart = |area, caption, ys| {
            ChartBuilder::on(area)
                .caption(caption, ("sans-serif", 16))
                .margin(14)
                .x_label_area_size(50)
                .y_label_area_size(60)
                .build_cartesian_2d(x(), ys)
                .map_err(|e| anyhow!("{e}"))
        };
        let caption = format!("{}: histogram (the same bins for every law)", self.metric);
        let mut hist = chart(&panels[0], caption.as_str(), 0.0..self.top)?;
        hist.configure_mesh()
            .x_desc(self.x_desc)
            .y_desc("runs per bin")
            .x_labels(self.x_labels)
            .light_line_style(WHITE)
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 15))
            .x_label_formatter(&fmt)
            .y_label_formatter(&|v| {
                // Counts are whole: no label on a fractional tick.
                if (v - v.round()).abs() < 1e-9 {
                    format!("{v:.0}")
                } else {
                    String::new()
                }
            })
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        for l in self.laws {
            let bars = l
                .counts
                .iter()
                .enumerate()
                .map(|(b, &n)| (self.edges[b], self.edges[b + 1], n as f64));
            let label = format!("{} ({} bounded runs)", l.name, l.values.len());
            labelled_bars(&mut hist, bars, l.colour, label)?;
        }
        for l in self.laws {
            let marks: Vec<f64> = l.marks.iter().flatten().copied().collect();
            percentile_marks(&mut hist, &marks, (0.0, self.top / 1.3), l.colour, 1)?;
        }
        legend_at(&mut hist, SeriesLabelPosition::UpperRight)?;
        let mut ecdf = chart(
            &panels[1],
            "ECDF of the bounded runs (dashed: p5, median, p95)",
            0.0..1.05,
        )?;
        ecdf.configure_mesh()
            .x_desc(self.x_desc)
            .y_desc("fraction of the law's bounded runs ≤ x")
            .x_labels(self.x_labels)
            .light_line_style(WHITE)
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 15))
            .x_label_formatter(&fmt)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        let (first, last) = (self.edges[0], self.edges[self.edges.len() - 1]);
        for l in self.laws {
            let n = l.values.len() as f64;
            let mut pts = vec![];
            if let Some(v0) = l.values.first() {
                pts.push((first.min(*v0), 0.0));
            }
            for (i, x) in l.values.iter().enumerate() {
                pts.push((*x, i as f64 / n));
                pts.push((*x, (i + 1) as f64 / n));
            }
            if let Some(v1) = l.values.last() {
                pts.push((last.max(*v1), 1.0));
            }
            labelled_line(&mut ecdf, pts, l.colour, 2, l.name.clone())?;
            for (mark, level) in l.marks.iter().zip(self.levels) {
                if let Some(p) = mark {
                    percentile_marks(&mut ecdf, &[*p], (0.0, level), l.colour, 2)?;
                }
            }
        }
        Ok(())
    }
}
