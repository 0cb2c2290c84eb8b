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

pub use sea_core::map::Study;
use sea_core::map::{self, Cell, GridSpec, MonteCarloSpec};
use sea_core::Experiment;

mod summary;
pub use summary::{csv, summary_levels, summary_rows, summary_text, SummaryRow};

/// The format name on the file's first line.
pub const FORMAT: &str = "sea-map/1";

fn header_of(e: &Experiment, kind: &str, spec: serde_json::Value, cells_total: usize) -> String {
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
    header_of(e, "grid", s, spec.cell_count())
}

/// The header line's JSON of a Monte Carlo study of `e`.
pub fn monte_carlo_header(e: &Experiment, spec: &MonteCarloSpec) -> String {
    let s = serde_json::to_value(spec).expect("spec serialises");
    header_of(e, "monte_carlo", s, spec.cell_count())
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

/// The header line's JSON of `study` on `e` ([`grid_header`] / [`monte_carlo_header`]).
pub fn header(study: &Study, e: &Experiment) -> String {
    match study {
        Study::Grid(g) => grid_header(e, g),
        Study::MonteCarlo(m) => monte_carlo_header(e, m),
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

#[cfg(test)]
mod tests {
    use super::*;
    use sea_core::map::{Axis, Factor};
    use sea_core::Law;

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
            &header(s, e),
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
}
