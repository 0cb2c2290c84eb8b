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

use sea_core::map::{Cell, GridSpec, MonteCarloSpec};
use sea_core::Experiment;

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
