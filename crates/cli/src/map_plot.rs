//! The figures of `sea map --plot` and `sea map plot`: heat maps of a grid (one, two or three
//! axes; a third axis as small multiples, one row of law panels per value) and, for Monte Carlo,
//! a histogram and an ECDF of the metric per law with the summary's percentiles marked.
//!
//! Every figure is a pure function of the map's spec and cells (no clock, no thread count, no
//! font metrics beyond plotters' built-in estimate), so the same map gives the same bytes.
//! Cells are looked up by their index: a shard or an interrupted map draws its missing cells
//! grey (grids) or counts only the runs present (Monte Carlo), and says so in the title.

use crate::plot::{labelled_bars, labelled_line, legend_at, padded_range, percentile_marks};
use anyhow::{anyhow, bail, Result};
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use sea_core::map::{self, Cell, GridSpec, Verdict};
use sea_experiment::map_file::{self, Study};

/// Most slices (values of the third axis) drawn as rows in one figure; more needs `--slice`.
pub const MAX_SLICES: usize = 12;

/// The unit of `metric` in a run of the given mode: the tracking error's (rad in position
/// mode, N m of spring torque in force mode) or the torques' (N m).
pub fn metric_unit(force: bool, metric: &str) -> &'static str {
    let torque = ["control_effort", "u_noise", "estimate_error"];
    if torque.iter().any(|t| metric.starts_with(t)) || force {
        "N m"
    } else {
        "rad"
    }
}

/// The rows of a grid figure: which axis runs left to right, which bottom to top, and which
/// axis (and which of its values, one row each) the slices are.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// The axis along x.
    pub x: usize,
    /// The axis along y (none for a one-axis map).
    pub y: Option<usize>,
    /// The sliced axis and the value indices drawn, one row each (none: one row).
    pub slices: Option<(usize, Vec<usize>)>,
}

/// The layout of `g`: axes 1 and 2 as x and y, a third axis as one row per value; with
/// `slice` (`F=VALUE` or `F=#I`, 0-based index) only that value of axis F, the other axes as x
/// and y. A value must be on the axis (within 1e-9 relative).
pub fn layout(g: &GridSpec, slice: Option<&str>) -> Result<Layout> {
    let n = g.axes.len();
    let Some(s) = slice else {
        return match n {
            1 => Ok(Layout {
                x: 0,
                y: None,
                slices: None,
            }),
            2 => Ok(Layout {
                x: 0,
                y: Some(1),
                slices: None,
            }),
            3 => {
                let k = g.axes[2].values.len();
                if k > MAX_SLICES {
                    bail!(
                        "--plot draws at most {MAX_SLICES} slices of the third axis ({} has {k} values); pick one with --slice {}=VALUE",
                        g.axes[2].factor.name(),
                        g.axes[2].factor.name()
                    );
                }
                Ok(Layout {
                    x: 0,
                    y: Some(1),
                    slices: Some((2, (0..k).collect())),
                })
            }
            _ => bail!("--plot draws maps of 1 to 3 axes, this one has {n}"),
        };
    };
    if n < 2 {
        bail!("--slice: this map has one axis, nothing to slice");
    }
    let (f, v) = s
        .split_once('=')
        .ok_or_else(|| anyhow!("--slice: expected FACTOR=VALUE or FACTOR=#INDEX, got {s:?}"))?;
    let axis = g
        .axes
        .iter()
        .position(|a| a.factor.name() == f.trim())
        .ok_or_else(|| {
            let names: Vec<&str> = g.axes.iter().map(|a| a.factor.name()).collect();
            anyhow!(
                "--slice: {f:?} is not an axis of this map ({})",
                names.join(", ")
            )
        })?;
    let values = &g.axes[axis].values;
    let shown = || {
        values
            .iter()
            .map(|v| tick(*v))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let at = if let Some(i) = v.trim().strip_prefix('#') {
        let i: usize = i
            .parse()
            .map_err(|_| anyhow!("--slice {f}: bad index {v:?}"))?;
        if i >= values.len() {
            bail!(
                "--slice {f}: index {i} is not on the axis (0..{})",
                values.len()
            );
        }
        i
    } else {
        let x: f64 = v
            .trim()
            .parse()
            .map_err(|_| anyhow!("--slice {f}: not a number: {v:?}"))?;
        values
            .iter()
            .position(|a| (a - x).abs() <= 1e-9 * a.abs().max(x.abs()))
            .ok_or_else(|| {
                anyhow!(
                    "--slice {f}={v}: not a value of the axis; it has {}",
                    shown()
                )
            })?
    };
    let rest: Vec<usize> = (0..n).filter(|&k| k != axis).collect();
    Ok(Layout {
        x: rest[0],
        y: rest.get(1).copied(),
        slices: Some((axis, vec![at])),
    })
}

/// The cell index of law `law_index` at the per-axis value indices `at` (the last axis fastest,
/// as `GridSpec::coords`).
fn cell_index(g: &GridSpec, law_index: usize, at: &[usize]) -> usize {
    let point = g
        .axes
        .iter()
        .zip(at)
        .fold(0, |p, (a, &i)| p * a.values.len() + i);
    law_index * g.points() + point
}

/// The heat map of a grid: one panel per law side by side, one row per slice, on one log colour
/// scale spanning every computed cell whose run did not diverge; diverged cells hatched, missing
/// cells (a shard, an interrupted run) plain grey, in every panel the boundary of the cells
/// whose verdict is stable (`Cell::verdict` for a reference of span `span`: bounded, linearised
/// loop stable, tracking) and that of the linearised loop alone, one colour bar.
#[allow(clippy::too_many_arguments)]
pub fn heatmap_svg(
    name: &str,
    force: bool,
    span: f64,
    g: &GridSpec,
    cells: &[Cell],
    metric: &str,
    slice: Option<&str>,
) -> Result<String> {
    let lay = layout(g, slice)?;
    let mut by_index: Vec<Option<&Cell>> = vec![None; g.cell_count()];
    for c in cells {
        if let Some(slot) = by_index.get_mut(c.index) {
            *slot = Some(c);
        }
    }
    let missing = by_index.iter().filter(|c| c.is_none()).count();
    let ax = &g.axes[lay.x];
    let ay = lay.y.map(|y| &g.axes[y]);
    let nx = ax.values.len();
    let ny = ay.map_or(1, |a| a.values.len());
    let rows: Vec<Option<(usize, usize)>> = match &lay.slices {
        None => vec![None],
        Some((s, vals)) => vals.iter().map(|&v| Some((*s, v))).collect(),
    };
    // Panel size: a strip for one axis, smaller panels for small multiples.
    let (pw0, ph0) = match (ay, rows.len()) {
        (None, 1) => (360.0, 90.0),
        (None, _) => (300.0, 70.0),
        (Some(_), 1) => (360.0, 300.0),
        (Some(_), _) => (300.0, 220.0),
    };
    let (cw, ch) = ((pw0 / nx as f64).max(4.0), (ph0 / ny as f64).max(4.0));
    let (pw, ph) = (cw * nx as f64, ch * ny as f64);
    let (left, top, gap, row_gap) = (80.0, 78.0, 80.0, 70.0);
    let bar_x = left + g.laws.len() as f64 * (pw + gap) - 10.0;
    let width = bar_x + 130.0;
    // The colour bar is at least 160 px tall, beside the first row.
    let bh = ph.max(160.0);
    let height = (top + rows.len() as f64 * (ph + row_gap) - row_gap + 56.0).max(top + bh + 20.0);
    let value = |c: &Cell| {
        map::metric(&c.metrics, metric)
            .filter(|v| c.metrics.stable && *v > 0.0 && v.is_finite())
            .map(f64::log10)
    };
    let (lo, hi) = cells
        .iter()
        .filter_map(value)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    let decades = if hi > lo { hi - lo } else { 1.0 };
    let unit = metric_unit(force, metric);
    let partial = if missing > 0 {
        format!(
            "; PARTIAL: {missing} of {} cells not computed (grey)",
            g.cell_count()
        )
    } else {
        String::new()
    };
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" font-family=\"sans-serif\" font-size=\"12\" shape-rendering=\"crispEdges\">\n\
         <defs><pattern id=\"hatch\" width=\"6\" height=\"6\" patternUnits=\"userSpaceOnUse\" patternTransform=\"rotate(45)\">\
         <rect width=\"6\" height=\"6\" fill=\"#ccc\"/><line x1=\"0\" y1=\"0\" x2=\"0\" y2=\"6\" stroke=\"#888\" stroke-width=\"2\"/></pattern></defs>\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{left}\" y=\"20\" font-size=\"15\">{} — {} ({unit}), log colour scale{}</text>\n",
        xml(name),
        xml(metric),
        xml(&partial)
    );
    // The key: what hatching, grey and the two boundary lines mean.
    let ky = 38.0;
    let mut kx = left;
    let key = |s: &mut String, kx: &mut f64, swatch: &str, label: &str| {
        s.push_str(swatch);
        s.push_str(&format!(
            "<text x=\"{:.1}\" y=\"{:.1}\">{label}</text>\n",
            *kx + 22.0,
            ky + 4.0
        ));
        *kx += 34.0 + 5.6 * label.chars().count() as f64;
    };
    let sw = format!("<rect class=\"key\" x=\"{kx:.1}\" y=\"{:.1}\" width=\"16\" height=\"10\" fill=\"url(#hatch)\" stroke=\"#666\"/>\n", ky - 5.0);
    key(&mut s, &mut kx, &sw, "diverged");
    let sw = format!("<rect class=\"key\" x=\"{kx:.1}\" y=\"{:.1}\" width=\"16\" height=\"10\" fill=\"#bdbdbd\" stroke=\"#666\"/>\n", ky - 5.0);
    key(&mut s, &mut kx, &sw, "not computed");
    let sw = format!("<path d=\"M{kx:.1} {ky:.1}h16\" stroke=\"black\" stroke-width=\"3\"/>\n");
    key(&mut s, &mut kx, &sw, "boundary of the stable verdict");
    let sw = format!(
        "<path d=\"M{kx:.1} {ky:.1}h16\" stroke=\"#d62728\" stroke-width=\"2\" stroke-dasharray=\"5 3\"/>\n"
    );
    key(&mut s, &mut kx, &sw, "boundary of the linearised loop");
    for (ri, row) in rows.iter().enumerate() {
        let y0 = top + ri as f64 * (ph + row_gap);
        for (li, law) in g.laws.iter().enumerate() {
            let x0 = left + li as f64 * (pw + gap);
            let title = match row {
                None => law.name().to_uppercase(),
                Some((sa, sv)) => format!(
                    "{}, {} = {}",
                    law.name().to_uppercase(),
                    g.axes[*sa].factor.name(),
                    tick(g.axes[*sa].values[*sv])
                ),
            };
            s.push_str(&format!(
                "<text class=\"panel\" x=\"{:.1}\" y=\"{:.1}\" font-size=\"14\" text-anchor=\"middle\">{}</text>\n",
                x0 + pw / 2.0,
                y0 - 8.0,
                xml(&title)
            ));
            let at = |ix: usize, iy: usize| {
                let mut k = vec![0; g.axes.len()];
                k[lay.x] = ix;
                if let Some(y) = lay.y {
                    k[y] = iy;
                }
                if let Some((sa, sv)) = row {
                    k[*sa] = *sv;
                }
                by_index[cell_index(g, li, &k)]
            };
            for ix in 0..nx {
                for iy in 0..ny {
                    let (x, y) = (x0 + ix as f64 * cw, y0 + (ny - 1 - iy) as f64 * ch);
                    let Some(c) = at(ix, iy) else {
                        s.push_str(&format!(
                            "<rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{cw:.1}\" height=\"{ch:.1}\" fill=\"#bdbdbd\"><title>not computed</title></rect>\n"
                        ));
                        continue;
                    };
                    let fill = match value(c) {
                        Some(v) => colour((v - lo) / decades),
                        None => "url(#hatch)".to_string(),
                    };
                    let scales: Vec<String> = g
                        .axes
                        .iter()
                        .zip(&c.scales)
                        .map(|(a, v)| format!("{}={v}", a.factor.name()))
                        .collect();
                    s.push_str(&format!(
                        "<rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{cw:.1}\" height=\"{ch:.1}\" fill=\"{fill}\"><title>{} {} verdict={} spectral_radius={} {}={:e}</title></rect>\n",
                        law.name(),
                        scales.join(" "),
                        c.verdict(span).name(),
                        c.spectral_radius.map_or("-".to_string(), |r| format!("{r:.6}")),
                        xml(metric),
                        map::metric(&c.metrics, metric).unwrap_or(f64::NAN)
                    ));
                }
            }
            // Boundaries: edges between a stable and a not stable neighbour, of the verdict
            // (thick black) and of the linearised mismatched loop alone (dashed red); none next
            // to a missing cell.
            let boundary = |stable: &dyn Fn(&Cell) -> Option<bool>| {
                let st = |ix: usize, iy: usize| at(ix, iy).and_then(stable);
                let mut path = String::new();
                for ix in 0..nx {
                    for iy in 0..ny {
                        let Some(here) = st(ix, iy) else {
                            continue;
                        };
                        let (x, y) = (x0 + ix as f64 * cw, y0 + (ny - 1 - iy) as f64 * ch);
                        if ix + 1 < nx && st(ix + 1, iy).is_some_and(|o| o != here) {
                            path.push_str(&format!("M{:.1} {y:.1}v{ch:.1}", x + cw));
                        }
                        if iy + 1 < ny && st(ix, iy + 1).is_some_and(|o| o != here) {
                            path.push_str(&format!("M{x:.1} {y:.1}h{cw:.1}"));
                        }
                    }
                }
                path
            };
            let run = boundary(&|c: &Cell| Some(c.verdict(span) == Verdict::Stable));
            if !run.is_empty() {
                s.push_str(&format!(
                    "<path d=\"{run}\" stroke=\"black\" stroke-width=\"3\" fill=\"none\"/>\n"
                ));
            }
            let lin = boundary(&|c: &Cell| c.linear_stable);
            if !lin.is_empty() {
                s.push_str(&format!(
                    "<path d=\"{lin}\" stroke=\"#d62728\" stroke-width=\"2\" stroke-dasharray=\"5 3\" fill=\"none\"/>\n"
                ));
            }
            s.push_str(&format!(
                "<rect x=\"{x0:.1}\" y=\"{y0:.1}\" width=\"{pw:.1}\" height=\"{ph:.1}\" fill=\"none\" stroke=\"black\"/>\n"
            ));
            // Ticks: first, middle and last value of each axis.
            for ix in ticks(nx) {
                let x = x0 + (ix as f64 + 0.5) * cw;
                s.push_str(&format!(
                    "<path d=\"M{x:.1} {:.1}v4\" stroke=\"black\"/><text x=\"{x:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>\n",
                    y0 + ph,
                    y0 + ph + 16.0,
                    tick(ax.values[ix])
                ));
            }
            s.push_str(&format!(
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{} (× scenario value)</text>\n",
                x0 + pw / 2.0,
                y0 + ph + 33.0,
                ax.factor.name()
            ));
            if let Some(ay) = ay {
                for iy in ticks(ny) {
                    let y = y0 + (ny as f64 - iy as f64 - 0.5) * ch;
                    s.push_str(&format!(
                        "<path d=\"M{x0:.1} {y:.1}h-4\" stroke=\"black\"/><text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>\n",
                        x0 - 6.0,
                        y + 4.0,
                        tick(ay.values[iy])
                    ));
                }
                let (lx, ly) = (x0 - 50.0, y0 + ph / 2.0);
                s.push_str(&format!(
                    "<text x=\"{lx:.1}\" y=\"{ly:.1}\" text-anchor=\"middle\" transform=\"rotate(-90 {lx:.1} {ly:.1})\">{} (× scenario value)</text>\n",
                    ay.factor.name()
                ));
            }
        }
    }
    // One colour bar for every panel, beside the first row.
    s.push_str("<g class=\"colourbar\">\n");
    for k in 0..50 {
        let t = 1.0 - k as f64 / 49.0;
        s.push_str(&format!(
            "<rect x=\"{bar_x:.1}\" y=\"{:.1}\" width=\"14\" height=\"{:.2}\" fill=\"{}\"/>\n",
            top + k as f64 * bh / 50.0,
            bh / 50.0 + 0.3,
            colour(t)
        ));
    }
    s.push_str(&format!(
        "<rect x=\"{bar_x:.1}\" y=\"{top:.1}\" width=\"14\" height=\"{bh:.1}\" fill=\"none\" stroke=\"black\"/>\n"
    ));
    if lo.is_finite() {
        let n = if hi > lo { 4 } else { 0 };
        for k in 0..=n {
            let f = if n == 0 { 0.0 } else { k as f64 / n as f64 };
            let y = top + bh * (1.0 - f);
            s.push_str(&format!(
                "<path d=\"M{:.1} {y:.1}h4\" stroke=\"black\"/><text x=\"{:.1}\" y=\"{:.1}\" font-size=\"11\">{:.2e}</text>\n",
                bar_x + 14.0,
                bar_x + 20.0,
                y + 4.0,
                10f64.powf(lo + f * decades)
            ));
        }
    }
    let (lx, ly) = (bar_x + 96.0, top + bh / 2.0);
    s.push_str(&format!(
        "<text x=\"{lx:.1}\" y=\"{ly:.1}\" text-anchor=\"middle\" transform=\"rotate(-90 {lx:.1} {ly:.1})\">{} ({unit})</text>\n</g>\n",
        xml(metric)
    ));
    s.push_str("</svg>\n");
    Ok(s)
}

/// First, middle and last index of `n` (each once).
fn ticks(n: usize) -> Vec<usize> {
    let mut t = vec![0, n / 2, n - 1];
    t.dedup();
    t
}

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

/// A colour on a perceptually ordered dark-blue -> yellow ramp, `t` in 0..=1.
fn colour(t: f64) -> String {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (t as usize).min(STOPS.len() - 2);
    let f = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let m = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    format!("#{:02x}{:02x}{:02x}", m(a.0, b.0), m(a.1, b.1), m(a.2, b.2))
}

fn tick(v: f64) -> String {
    format!("{}", (v * 1000.0).round() / 1000.0)
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;
    use sea_core::map::{Axis, Factor};
    use sea_core::Law;

    fn g3() -> GridSpec {
        GridSpec {
            axes: vec![
                Axis::linspace(Factor::M2, 0.5, 2.0, 3).unwrap(),
                Axis::linspace(Factor::K, 0.6, 1.4, 2).unwrap(),
                Axis::linspace(Factor::Load, 0.5, 1.5, 3).unwrap(),
            ],
            laws: vec![Law::Prc, Law::Dfc],
        }
    }

    #[test]
    fn cell_index_is_the_inverse_of_coords() {
        let g = g3();
        for i in 0..g.cell_count() {
            let (law, at) = g.coords(i).unwrap();
            let li = g.laws.iter().position(|l| *l == law).unwrap();
            assert_eq!(cell_index(&g, li, &at), i);
        }
    }

    #[test]
    fn slices_pick_a_value_on_the_axis_or_refuse() {
        let g = g3();
        let all = layout(&g, None).unwrap();
        assert_eq!(all.slices, Some((2, vec![0, 1, 2])));
        let one = layout(&g, Some("load=1.5")).unwrap();
        assert_eq!((one.x, one.y, one.slices), (0, Some(1), Some((2, vec![2]))));
        let by_index = layout(&g, Some("m2=#1")).unwrap();
        assert_eq!(
            (by_index.x, by_index.y, by_index.slices),
            (1, Some(2), Some((0, vec![1])))
        );
        for (bad, why) in [
            ("load=1.2", "not a value of the axis"),
            ("load=#3", "not on the axis"),
            ("friction=1", "not an axis"),
            ("load", "FACTOR=VALUE"),
            ("load=x", "not a number"),
        ] {
            let err = layout(&g, Some(bad)).unwrap_err().to_string();
            assert!(err.contains(why), "{bad}: {err}");
        }
        let mut many = g3();
        many.axes[2] = Axis::linspace(Factor::Load, 0.5, 1.5, MAX_SLICES + 1).unwrap();
        assert!(layout(&many, None)
            .unwrap_err()
            .to_string()
            .contains("--slice"));
    }
}
