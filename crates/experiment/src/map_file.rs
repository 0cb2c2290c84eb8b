//! The robustness map file (`sea-map/1`), written the same way by `sea map` (CLI) and by the
//! page's Robustness view (wasm), so a map computed in the browser is byte for byte the CLI's.
//!
//! One JSON object laid out in lines so that shards merge by copying text: line 1 the format,
//! line 2 the header (scenario, experiment, spec, cell count), line 3 the shard and completeness,
//! then `"cells": [`, one cell per line in index order, `]}`. Every line is a pure function of the
//! inputs.
//!
//! ```
//! use sea_core::map::{Axis, Factor, GridSpec};
//! let e = sea_experiment::builtin("fig4").unwrap();
//! let spec = GridSpec { axes: vec![Axis::linspace(Factor::K, 0.5, 1.5, 3).unwrap()],
//!                       laws: vec![sea_core::Law::Prc] };
//! let h = sea_experiment::map_file::grid_header(&e, &spec);
//! let text = sea_experiment::map_file::text(&h, None, false, &[]);
//! assert!(text.starts_with("{\"format\": \"sea-map/1\",\n\"header\": {"));
//! assert!(text.ends_with("\"cells_done\": 0,\n\"cells\": [\n]}\n"));
//! ```

use sea_core::controller::Law;
use sea_core::map::{self, Cell, GridSpec, MonteCarloSpec};
use sea_core::{CoreError, Experiment};

/// The format name on the file's first line.
pub const FORMAT: &str = "sea-map/1";

fn header(e: &Experiment, kind: &str, spec: serde_json::Value, cells_total: usize) -> String {
    let exp: serde_json::Value =
        serde_json::from_str(&crate::to_json(e)).expect("experiment serialises");
    serde_json::json!({
        "scenario": e.name, "kind": kind, "spec": spec,
        "cells_total": cells_total, "experiment": exp,
    })
    .to_string()
}

/// The header line's JSON (without the `"header": ` key) of a grid map of `e`.
pub fn grid_header(e: &Experiment, spec: &GridSpec) -> String {
    let s = serde_json::to_value(spec).expect("spec serialises");
    header(e, "grid", s, spec.cell_count())
}

/// The header line's JSON of a Monte Carlo study of `e`.
pub fn monte_carlo_header(e: &Experiment, spec: &MonteCarloSpec) -> String {
    let s = serde_json::to_value(spec).expect("spec serialises");
    header(e, "monte_carlo", s, spec.cell_count())
}

/// One cell as its line of the file (compact JSON of [`Cell`]).
pub fn cell_line(c: &Cell) -> String {
    serde_json::to_string(c).expect("cell serialises")
}

/// The whole file: `header` from [`grid_header`] / [`monte_carlo_header`], `shard` as
/// `(index, count, from, to)` (`None`: a whole map), `complete` false for an interrupted run,
/// `cells` from [`cell_line`] in index order.
pub fn text(
    header: &str,
    shard: Option<(usize, usize, usize, usize)>,
    complete: bool,
    cells: &[String],
) -> String {
    let shard = match shard {
        None => "null".to_string(),
        Some((i, n, a, b)) => {
            format!("{{\"index\": {i}, \"count\": {n}, \"from\": {a}, \"to\": {b}}}")
        }
    };
    let mut s = format!(
        "{{\"format\": \"{FORMAT}\",\n\"header\": {header},\n\"shard\": {shard}, \"complete\": {complete}, \"cells_done\": {},\n\"cells\": [\n",
        cells.len()
    );
    s.push_str(&cells.join(",\n"));
    s.push_str(if cells.is_empty() { "]}\n" } else { "\n]}\n" });
    s
}

/// Every cell as a CSV row: index, law, the factor scales, stable, samples, linear_stable,
/// spectral_radius (empty if unknown), every scalar metric, then each window's rms error.
pub fn csv(factors: &[&str], cells: &[Cell]) -> String {
    let windows: Vec<String> = cells
        .first()
        .map(|c| c.metrics.windows.iter().map(|w| w.name.clone()).collect())
        .unwrap_or_default();
    let mut s = String::from("index,law");
    for f in factors {
        s.push_str(&format!(",{f}"));
    }
    s.push_str(",stable,samples,linear_stable,spectral_radius");
    for m in sea_core::map::METRICS {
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
        for m in sea_core::map::METRICS {
            s.push_str(&format!(
                ",{}",
                sea_core::map::metric(&c.metrics, m).unwrap_or(f64::NAN)
            ));
        }
        for w in &windows {
            let v = c.metrics.window(w).map_or(f64::NAN, |w| w.rms_error);
            s.push_str(&format!(",{v}"));
        }
        s.push('\n');
    }
    s
}

/// What a map computes: a grid of factor scales or a Monte Carlo sample of them (the `kind` of
/// the header). Shared by `sea map` and the page so both compute and describe a study alike.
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

    /// Runs cell `i` (`map::grid_cell` / `map::monte_carlo_cell`).
    pub fn cell(&self, e: &Experiment, i: usize) -> Result<Cell, CoreError> {
        match self {
            Study::Grid(g) => map::grid_cell(e, g, i),
            Study::MonteCarlo(m) => map::monte_carlo_cell(e, m, i),
        }
    }

    /// The experiment of cell `i` (law and scales applied), without running it.
    pub fn experiment(&self, e: &Experiment, i: usize) -> Result<Experiment, CoreError> {
        match self {
            Study::Grid(g) => map::grid_experiment(e, g, i),
            Study::MonteCarlo(m) => map::monte_carlo_experiment(e, m, i).map(|(x, _)| x),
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

    /// The header line's JSON ([`grid_header`] / [`monte_carlo_header`]).
    pub fn header(&self, e: &Experiment) -> String {
        match self {
            Study::Grid(g) => grid_header(e, g),
            Study::MonteCarlo(m) => monte_carlo_header(e, m),
        }
    }
}

/// A map file split into its parts ([`parse`]); `cells` are the cell lines as written.
#[derive(Debug, Clone, PartialEq)]
pub struct Parts {
    /// The header line's JSON.
    pub header: String,
    /// `(index, count, from, to)` of a shard, `None` for a whole map.
    pub shard: Option<(usize, usize, usize, usize)>,
    /// False for an interrupted run.
    pub complete: bool,
    /// `cells_done` as the file states it.
    pub cells_done: Option<usize>,
    /// One line per cell, in file order.
    pub cells: Vec<String>,
}

impl Parts {
    /// The file again ([`text`]): parsing then writing gives back the same bytes.
    pub fn text(&self) -> String {
        text(&self.header, self.shard, self.complete, &self.cells)
    }
}

/// Splits a `sea-map/1` file into its lines' parts, checking the layout; the error says which
/// part is wrong (`first line`, `header line`, `header JSON`, `shard line`, `cells line`,
/// `cell JSON`, `truncated`, `shard`, `complete`).
pub fn parse(text: &str) -> Result<Parts, &'static str> {
    let mut lines = text.lines();
    if lines.next() != Some(&format!("{{\"format\": \"{FORMAT}\",")) {
        return Err("first line");
    }
    let header = lines
        .next()
        .and_then(|l| l.strip_prefix("\"header\": "))
        .and_then(|l| l.strip_suffix(','))
        .ok_or("header line")?
        .to_string();
    serde_json::from_str::<serde_json::Value>(&header).map_err(|_| "header JSON")?;
    let state: serde_json::Value = lines
        .next()
        .and_then(|l| l.strip_suffix(','))
        .and_then(|l| serde_json::from_str(&format!("{{{l}}}")).ok())
        .ok_or("shard line")?;
    if lines.next() != Some("\"cells\": [") {
        return Err("cells line");
    }
    let mut cells = vec![];
    let mut closed = false;
    let mut lines = lines.peekable();
    while let Some(l) = lines.next() {
        if l == "]}" {
            closed = true;
            break;
        }
        let l = l.strip_suffix(',').unwrap_or(l);
        // A broken last line is a cut file, not a bad cell.
        serde_json::from_str::<serde_json::Value>(l).map_err(|_| {
            if lines.peek().is_none() {
                "truncated"
            } else {
                "cell JSON"
            }
        })?;
        cells.push(l.to_string());
    }
    if !closed {
        return Err("truncated");
    }
    let shard = match &state["shard"] {
        serde_json::Value::Null => None,
        s => {
            let g = |k: &str| s[k].as_u64().map(|v| v as usize).ok_or("shard");
            Some((g("index")?, g("count")?, g("from")?, g("to")?))
        }
    };
    Ok(Parts {
        header,
        shard,
        complete: state["complete"].as_bool().ok_or("complete")?,
        cells_done: state["cells_done"].as_u64().map(|v| v as usize),
        cells,
    })
}

/// A map file read back whole: the experiment and study of its header and its cells, checked
/// against each other (what the page's "Open map file" shows).
#[derive(Debug, Clone)]
pub struct Opened {
    /// The file's parts (its text is `parts.text()`).
    pub parts: Parts,
    /// The header's experiment.
    pub experiment: Experiment,
    /// The header's grid or Monte Carlo spec.
    pub study: Study,
    /// The cells, in file (= index) order.
    pub cells: Vec<Cell>,
}

/// Most bytes [`open`] reads (a 1000x1000 map of two laws does not fit; a 256x256 one does).
pub const MAX_OPEN_BYTES: usize = 256 * 1024 * 1024;

/// Reads a `sea-map/1` file (of `sea map --out`, `sea map merge`, a shard, or the page) and checks
/// it: the layout ([`parse`]), the header's experiment and spec, the cell count, every cell a
/// valid cell with an index inside the map (inside the shard's range for a shard), in increasing
/// order, `cells_done` equal to the cells present, and a whole map marked complete holding every
/// cell. The message says what is wrong.
pub fn open(text: &str) -> Result<Opened, String> {
    if text.len() > MAX_OPEN_BYTES {
        return Err(format!(
            "the file is {} bytes, at most {MAX_OPEN_BYTES}",
            text.len()
        ));
    }
    let parts = parse(text).map_err(|why| format!("not a {FORMAT} file ({why})"))?;
    let h: serde_json::Value = serde_json::from_str(&parts.header).expect("parse checked it");
    let experiment = crate::from_json(&h["experiment"].to_string())
        .map_err(|e| format!("header experiment: {e}"))?;
    let study = match h["kind"].as_str() {
        Some("grid") => serde_json::from_value(h["spec"].clone()).map(Study::Grid),
        Some("monte_carlo") => serde_json::from_value(h["spec"].clone()).map(Study::MonteCarlo),
        _ => return Err("header kind: expected \"grid\" or \"monte_carlo\"".into()),
    }
    .map_err(|e| format!("header spec: {e}"))?;
    study.validate().map_err(|e| format!("header spec: {e}"))?;
    let total = study.cell_count();
    if h["cells_total"].as_u64() != Some(total as u64) {
        return Err(format!(
            "header cells_total: {} but the spec has {total} cells",
            h["cells_total"]
        ));
    }
    let range = match parts.shard {
        None => 0..total,
        Some((i, n, a, b)) => match map::shard_range(total, i, n) {
            Some(r) if r == (a..b) => r,
            _ => {
                return Err(format!(
                    "shard {i}/{n}: cells {a}..{b} are not that shard's"
                ))
            }
        },
    };
    let mut cells: Vec<Cell> = Vec::with_capacity(parts.cells.len());
    for (k, l) in parts.cells.iter().enumerate() {
        let c: Cell = serde_json::from_str(l).map_err(|e| format!("cell line {k}: {e}"))?;
        if !range.contains(&c.index) || cells.last().is_some_and(|p| p.index >= c.index) {
            return Err(format!(
                "cell line {k}: index {} out of order or outside {range:?}",
                c.index
            ));
        }
        if c.scales.len() != study.factor_names().len() || !study.laws().contains(&c.law) {
            return Err(format!("cell line {k}: law or scales do not fit the spec"));
        }
        cells.push(c);
    }
    if parts.cells_done != Some(cells.len()) {
        return Err(format!(
            "cells_done says {:?}, the file holds {} cells",
            parts.cells_done,
            cells.len()
        ));
    }
    if parts.complete && cells.len() != range.len() {
        return Err(format!(
            "marked complete but holds {} of {} cells",
            cells.len(),
            range.len()
        ));
    }
    Ok(Opened {
        parts,
        experiment,
        study,
        cells,
    })
}

/// One law's row of the summary `sea map` prints ([`summary_text`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SummaryRow {
    /// `prc` or `dfc`.
    pub law: &'static str,
    /// Runs (cells) of this law.
    pub runs: usize,
    /// Runs that did not diverge (`metrics.stable`).
    pub stable: usize,
    /// Cells whose linearised mismatched loop is stable.
    pub linear_stable: usize,
    /// The metric over the stable runs at [`summary_levels`] (`map::percentile`), `None` if no
    /// run is stable.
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

/// Per law: runs, stable runs, linearly stable cells and the percentiles of `metric` over the
/// stable runs of `cells`.
pub fn summary_rows(study: &Study, cells: &[Cell], metric: &str) -> Vec<SummaryRow> {
    let levels = summary_levels(matches!(study, Study::MonteCarlo(_)));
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
            SummaryRow {
                law: law.name(),
                runs: mine.len(),
                stable: mine.iter().filter(|c| c.metrics.stable).count(),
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

/// The summary table `sea map` prints after a map (per law: runs, stable, linearly stable, the
/// metric's min/p25/median/p75/max for a grid or p5..p95 for Monte Carlo, over the stable runs).
pub fn summary_text(study: &Study, cells: &[Cell], metric: &str) -> String {
    let mc = matches!(study, Study::MonteCarlo(_));
    let mut s = format!(
        "{:<4} {:>7} {:>7} {:>7} {:>11} {:>11} {:>11} {:>11} {:>11}   {metric}\n",
        "law",
        "runs",
        "stable",
        "lin.st",
        if mc { "p5" } else { "min" },
        "p25",
        "median",
        "p75",
        if mc { "p95" } else { "max" },
    );
    for r in summary_rows(study, cells, metric) {
        let p = &r.printed;
        s.push_str(&format!(
            "{:<4} {:>7} {:>7} {:>7} {:>11} {:>11} {:>11} {:>11} {:>11}\n",
            r.law, r.runs, r.stable, r.linear_stable, p[0], p[1], p[2], p[3], p[4]
        ));
    }
    if mc {
        s.push_str(
            "(percentiles over the stable runs; every metric per run is in --out / --csv)\n",
        );
    }
    s.push_str(
        "(lin.st: cells whose linearised mismatched sampled loop has spectral radius < 1)\n",
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use sea_core::map::{Axis, Dist, Factor};

    fn short() -> Experiment {
        let mut e = crate::builtin("fig4").unwrap();
        e.duration_s = 0.2;
        e
    }

    fn grid() -> Study {
        Study::Grid(GridSpec {
            axes: vec![
                Axis::linspace(Factor::M2, 0.5, 2.0, 2).unwrap(),
                Axis::linspace(Factor::K, 0.8, 1.2, 2).unwrap(),
            ],
            laws: vec![Law::Prc, Law::Dfc],
        })
    }

    fn file(
        e: &Experiment,
        s: &Study,
        range: std::ops::Range<usize>,
        shard: Option<(usize, usize)>,
        complete: bool,
    ) -> String {
        let cells: Vec<String> = range
            .clone()
            .map(|i| cell_line(&s.cell(e, i).unwrap()))
            .collect();
        text(
            &s.header(e),
            shard.map(|(i, n)| (i, n, range.start, range.end)),
            complete,
            &cells,
        )
    }

    #[test]
    fn open_reads_back_what_was_written_and_refuses_bad_files() {
        let e = short();
        let s = grid();
        let whole = file(&e, &s, 0..8, None, true);
        let o = open(&whole).unwrap();
        assert_eq!(o.study, s);
        assert_eq!(o.cells.len(), 8);
        assert_eq!(o.cells[5], s.cell(&e, 5).unwrap());
        assert_eq!(o.parts.text(), whole, "parse then write: the same bytes");
        assert_eq!(o.experiment, e);
        // A shard and an interrupted map open; a partial one says so.
        assert!(open(&file(&e, &s, 4..8, Some((1, 2)), true))
            .unwrap()
            .parts
            .shard
            .is_some());
        let partial = file(&e, &s, 0..3, None, false);
        assert!(!open(&partial).unwrap().parts.complete);
        // Bad files: each names what is wrong.
        let cut = &whole[..whole.len() - 40];
        let cases: Vec<(String, &str)> = vec![
            (cut.to_string(), "truncated"),
            ("{}".into(), "first line"),
            (
                whole.replacen("\"kind\":\"grid\"", "\"kind\":\"x\"", 1),
                "header kind",
            ),
            (file(&e, &s, 0..3, None, true), "marked complete"),
            (
                whole.replacen("\"cells_done\": 8", "\"cells_done\": 7", 1),
                "cells_done",
            ),
            (file(&e, &s, 0..4, Some((1, 2)), true), "shard 1/2"),
            (
                whole.replacen("{\"index\":1,", "{\"index\":0,", 1),
                "out of order",
            ),
        ];
        for (t, why) in cases {
            let err = open(&t).unwrap_err();
            assert!(err.contains(why), "{why}: {err}");
        }
    }

    #[test]
    fn summary_is_the_percentiles_of_the_stable_runs() {
        let e = short();
        let m = Study::MonteCarlo(MonteCarloSpec {
            samples: 5,
            seed: 3,
            factors: vec![(Factor::M2, Dist::Uniform { lo: 0.8, hi: 1.2 })],
            laws: vec![Law::Prc, Law::Dfc],
        });
        let cells: Vec<Cell> = (0..10).map(|i| m.cell(&e, i).unwrap()).collect();
        let rows = summary_rows(&m, &cells, "rms_error");
        assert_eq!(rows.len(), 2);
        let mut v: Vec<f64> = cells[..5].iter().map(|c| c.metrics.rms_error).collect();
        v.sort_by(f64::total_cmp);
        assert_eq!(rows[0].runs, 5);
        assert_eq!(rows[0].percentiles[2], map::percentile(&v, 50.0));
        assert_eq!(rows[0].percentiles[0], map::percentile(&v, 5.0));
        let t = summary_text(&m, &cells, "rms_error");
        assert!(
            t.starts_with("law     runs  stable  lin.st          p5"),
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
}
