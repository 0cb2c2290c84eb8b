//! The page's Robustness view: cells of a robustness map (`sea_core::map::grid_cell`, nothing
//! computed here), one wasm instance per web worker. A [`MapJob`] holds the experiment and the grid;
//! the workers ask it for ranges of cells and get back, per cell, the values the heat map draws
//! (a `Float64Array`, [`column_names`] per cell) and the cell's line of the `sea-map/1` file (the bytes
//! `sea map --out` writes, from `sea_experiment::map_file`).
//!
//! ```js
//! const job = new MapJob(experimentJson, JSON.stringify({
//!   axes: [{ factor: 'm2', from: 0.5, to: 2, n: 16 }, { factor: 'k', from: 0.6, to: 1.4, n: 16 }],
//!   laws: ['prc', 'dfc'] }));
//! const r = job.compute(0, 8);        // cells 0..8
//! r.values;                           // Float64Array, 8 * job.columns().length
//! r.lines;                            // 8 lines of the map file, joined by '\n'
//! ```

use sea_core::controller::Law;
use sea_core::map::{self, Axis, Cell, Factor, GridSpec};
use sea_core::Experiment;
use sea_experiment::map_file;
use serde::Deserialize;
use wasm_bindgen::prelude::*;

/// Most cells one [`MapJob::compute`] call runs (the worker asks for small chunks anyway).
pub const MAX_CHUNK: usize = 256;
/// Largest grid spec JSON accepted, bytes.
pub const MAX_SPEC_BYTES: usize = 64 * 1024;

/// One axis as the page sends it: the `sea map --axis FACTOR=FROM:TO:N` numbers.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AxisIn {
    factor: String,
    from: f64,
    to: f64,
    n: usize,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecIn {
    axes: Vec<AxisIn>,
    laws: Vec<String>,
}

/// Parses the page's grid spec (`{"axes": [{"factor", "from", "to", "n"}], "laws": ["prc",
/// "dfc"]}`) into the grid `sea map --axis .. --law ..` builds (same `Axis::linspace`).
pub fn parse_spec(json: &str) -> Result<GridSpec, String> {
    if json.len() > MAX_SPEC_BYTES {
        return Err(format!(
            "grid spec is {} bytes, at most {MAX_SPEC_BYTES}",
            json.len()
        ));
    }
    let s: SpecIn = serde_json::from_str(json).map_err(|e| format!("grid spec: {e}"))?;
    let axes = s
        .axes
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let f = Factor::parse(&a.factor)
                .ok_or_else(|| format!("axes[{i}].factor: unknown factor {:?}", a.factor))?;
            Axis::linspace(f, a.from, a.to, a.n).map_err(|e| format!("axes[{i}]: {e}"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let laws = s
        .laws
        .iter()
        .map(|l| match l.as_str() {
            "prc" => Ok(Law::Prc),
            "dfc" => Ok(Law::Dfc),
            o => Err(format!("laws: expected prc and/or dfc, got {o:?}")),
        })
        .collect::<Result<Vec<_>, _>>()?;
    let g = GridSpec { axes, laws };
    g.validate().map_err(|e| format!("grid spec: {e}"))?;
    Ok(g)
}

/// The per-cell value columns of [`MapJob::compute`]: `stable` (1 or 0), `samples`,
/// `linear_stable` (1, 0 or NaN if unknown), `spectral_radius` (of the linearised mismatched
/// sampled loop, NaN if unknown), every scalar metric of `sea_core::map::METRICS`, then
/// `WINDOW.rms_error`, `WINDOW.max_abs_error`, `WINDOW.mean_error`, `WINDOW.p2p_error` per window.
pub fn column_names(e: &Experiment) -> Vec<String> {
    let mut c: Vec<String> = ["stable", "samples", "linear_stable", "spectral_radius"]
        .map(String::from)
        .into();
    c.extend(map::METRICS.iter().map(|m| m.to_string()));
    for w in &e.windows {
        for m in ["rms_error", "max_abs_error", "mean_error", "p2p_error"] {
            c.push(format!("{}.{m}", w.name));
        }
    }
    c
}

fn push_values(out: &mut Vec<f64>, cols: &[String], c: &Cell) {
    for name in cols {
        out.push(match name.as_str() {
            "stable" => f64::from(u8::from(c.metrics.stable)),
            "samples" => c.metrics.samples as f64,
            "linear_stable" => c.linear_stable.map_or(f64::NAN, |l| f64::from(u8::from(l))),
            "spectral_radius" => c.spectral_radius.unwrap_or(f64::NAN),
            m => map::metric(&c.metrics, m).unwrap_or(f64::NAN),
        });
    }
}

/// A map being computed: experiment, grid and the derived header (no state changes as cells
/// are computed, so any number of jobs in any number of workers give the same cells).
pub struct MapCore {
    e: Experiment,
    spec: GridSpec,
    cols: Vec<String>,
}

impl MapCore {
    /// From an experiment JSON (the format of `scenarios/*.json`) and a grid spec JSON
    /// ([`parse_spec`]).
    pub fn new(experiment_json: &str, spec_json: &str) -> Result<MapCore, String> {
        let e = crate::load::from_json(experiment_json)?;
        let spec = parse_spec(spec_json)?;
        let cols = column_names(&e);
        Ok(MapCore { e, spec, cols })
    }

    /// The grid.
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    /// Cells `from..to` (at most [`MAX_CHUNK`]): the value columns, row by row, and the file lines.
    pub fn compute(&self, from: usize, to: usize) -> Result<(Vec<f64>, Vec<String>), String> {
        if from > to || to > self.spec.cell_count() || to - from > MAX_CHUNK {
            return Err(format!(
                "cells {from}..{to}: need from <= to <= {} and at most {MAX_CHUNK} at once",
                self.spec.cell_count()
            ));
        }
        let mut values = Vec::with_capacity((to - from) * self.cols.len());
        let mut lines = Vec::with_capacity(to - from);
        for i in from..to {
            let c = map::grid_cell(&self.e, &self.spec, i).map_err(|e| format!("cell {i}: {e}"))?;
            push_values(&mut values, &self.cols, &c);
            lines.push(map_file::cell_line(&c));
        }
        Ok((values, lines))
    }

    /// The experiment JSON of cell `index` (law and factors applied), for the lab to run live.
    pub fn cell_experiment(&self, index: usize) -> Result<String, String> {
        map::grid_experiment(&self.e, &self.spec, index)
            .map(|x| crate::load::to_json(&x))
            .map_err(|e| e.to_string())
    }

    /// The `sea-map/1` file of this grid with `lines` (one per cell, in index order, from
    /// [`MapCore::compute`]): what `sea map --out` writes. `complete` false marks a cancelled map.
    pub fn file_text(&self, lines: &[String], complete: bool) -> String {
        map_file::text(
            &map_file::grid_header(&self.e, &self.spec),
            None,
            complete,
            lines,
        )
    }

    /// The CSV of `lines` (cells from [`MapCore::compute`]): what `sea map --csv` writes.
    pub fn csv_text(&self, lines: &[String]) -> Result<String, String> {
        let cells = lines
            .iter()
            .map(|l| serde_json::from_str::<Cell>(l).map_err(|e| format!("cell line: {e}")))
            .collect::<Result<Vec<_>, _>>()?;
        let names: Vec<&str> = self.spec.axes.iter().map(|a| a.factor.name()).collect();
        Ok(map_file::csv(&names, &cells))
    }
}

fn split_lines(lines: &str) -> Vec<String> {
    if lines.is_empty() {
        vec![]
    } else {
        lines.split('\n').map(str::to_string).collect()
    }
}

/// A robustness map job for JS (see the module docs).
#[wasm_bindgen]
pub struct MapJob {
    core: MapCore,
}

/// The result of [`MapJob::compute`].
#[wasm_bindgen(getter_with_clone)]
pub struct MapChunk {
    /// `columns().length` values per cell, cell by cell.
    pub values: js_sys::Float64Array,
    /// The cells' lines of the map file, joined by `\n`.
    pub lines: String,
}

#[wasm_bindgen]
impl MapJob {
    /// Parses the experiment and the grid spec; throws with a message naming the field.
    #[wasm_bindgen(constructor)]
    pub fn new(experiment_json: &str, spec_json: &str) -> Result<MapJob, JsError> {
        crate::install_panic_hook();
        MapCore::new(experiment_json, spec_json)
            .map(|core| MapJob { core })
            .map_err(|e| JsError::new(&e))
    }

    /// Number of cells (points times laws; law-major, the last axis fastest).
    #[wasm_bindgen(js_name = cellCount)]
    pub fn cell_count(&self) -> usize {
        self.core.spec.cell_count()
    }

    /// The value columns of every cell (see [`column_names`]).
    pub fn columns(&self) -> js_sys::Array {
        self.core
            .cols
            .iter()
            .map(|c| JsValue::from_str(c))
            .collect()
    }

    /// The grid as JSON (the `spec` of the map file: axes with their values, laws).
    pub fn spec(&self) -> String {
        serde_json::to_string(&self.core.spec).expect("spec serialises")
    }

    /// Computes cells `from..to` (at most 256).
    pub fn compute(&self, from: usize, to: usize) -> Result<MapChunk, JsError> {
        let (v, l) = self.core.compute(from, to).map_err(|e| JsError::new(&e))?;
        Ok(MapChunk {
            values: js_sys::Float64Array::from(&v[..]),
            lines: l.join("\n"),
        })
    }

    /// The experiment JSON of cell `index` (its law and factors applied).
    #[wasm_bindgen(js_name = cellExperiment)]
    pub fn cell_experiment(&self, index: usize) -> Result<String, JsError> {
        self.core
            .cell_experiment(index)
            .map_err(|e| JsError::new(&e))
    }

    /// The map file (`sea map --out` format) from the cells' lines joined by `\n`, in index order.
    #[wasm_bindgen(js_name = fileText)]
    pub fn file_text(&self, lines: &str, complete: bool) -> String {
        self.core.file_text(&split_lines(lines), complete)
    }

    /// The map's CSV (`sea map --csv` format) from the cells' lines joined by `\n`.
    #[wasm_bindgen(js_name = csvText)]
    pub fn csv_text(&self, lines: &str) -> Result<String, JsError> {
        self.core
            .csv_text(&split_lines(lines))
            .map_err(|e| JsError::new(&e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fig4_short() -> String {
        let mut v: serde_json::Value =
            serde_json::from_str(sea_experiment::builtin_source("fig4").unwrap()).unwrap();
        v["duration_s"] = 0.5.into();
        v.to_string()
    }

    const SPEC: &str = r#"{"axes": [{"factor": "m2", "from": 0.5, "to": 2, "n": 3},
        {"factor": "k", "from": 0.6, "to": 1.4, "n": 2}], "laws": ["prc", "dfc"]}"#;

    #[test]
    fn cells_are_sea_core_grid_cells_and_the_file_is_the_cli_format() {
        let m = MapCore::new(&fig4_short(), SPEC).unwrap();
        let e = sea_experiment::from_json(&fig4_short()).unwrap();
        assert_eq!(m.spec().cell_count(), 12);
        let (v, lines) = m.compute(0, 12).unwrap();
        let cols = column_names(&e);
        assert_eq!(v.len(), 12 * cols.len());
        let want = map::grid(&e, m.spec()).unwrap();
        for (i, c) in want.iter().enumerate() {
            assert_eq!(lines[i], map_file::cell_line(c));
            let row = &v[i * cols.len()..(i + 1) * cols.len()];
            assert_eq!(row[0], if c.metrics.stable { 1.0 } else { 0.0 });
            assert_eq!(row[3].to_bits(), c.spectral_radius.unwrap().to_bits());
            assert_eq!(row[2], if c.linear_stable.unwrap() { 1.0 } else { 0.0 });
            assert_eq!(row[4].to_bits(), c.metrics.rms_error.to_bits());
        }
        // Chunks in any order give the same lines.
        let (_, b) = m.compute(6, 12).unwrap();
        assert_eq!(&lines[6..], &b[..]);
        let text = m.file_text(&lines, true);
        assert_eq!(
            text,
            map_file::text(&map_file::grid_header(&e, m.spec()), None, true, &lines)
        );
        assert!(text.contains("\"complete\": true, \"cells_done\": 12,"));
        let names = ["m2", "k"];
        assert_eq!(m.csv_text(&lines).unwrap(), map_file::csv(&names, &want));
        assert!(m.csv_text(&["{".to_string()]).is_err());
        // The clicked cell's experiment: law and factors applied.
        let x = sea_experiment::from_json(&m.cell_experiment(11).unwrap()).unwrap();
        assert_eq!(x.controller.law, Law::Dfc);
        assert_eq!(x.plant.params.m2, 2.0 * e.plant.params.m2);
        assert_eq!(x.plant.params.k, 1.4 * e.plant.params.k);
    }

    #[test]
    fn bad_specs_and_ranges_are_refused_with_messages() {
        let e = fig4_short();
        let bad = |s: &str| MapCore::new(&e, s).err().unwrap();
        // (factor, from, n, law, what the message names); factor "" = no axis.
        let cases = [
            ("", 1, 2, "prc", "map axes"),
            ("mass", 1, 2, "prc", "axes[0].factor"),
            ("k", 1, 0, "prc", "axes[0]"),
            ("k", -1, 2, "prc", "axis value"),
            ("k", 1, 2, "lqr", "laws"),
        ];
        for (f, from, n, law, why) in cases {
            let axes = if f.is_empty() {
                String::new()
            } else {
                format!(r#"{{"factor": "{f}", "from": {from}, "to": 2, "n": {n}}}"#)
            };
            let spec = format!(r#"{{"axes": [{axes}], "laws": ["{law}"]}}"#);
            let got = bad(&spec);
            assert!(got.contains(why), "{spec}: {got}");
        }
        assert!(bad(r#"{"axes": [], "laws": [], "x": 1}"#).contains("unknown field"));
        assert!(bad(&" ".repeat(MAX_SPEC_BYTES + 1)).contains("bytes"));
        let m = MapCore::new(&e, SPEC).unwrap();
        assert!(m.compute(0, 13).is_err());
        assert!(m.compute(5, 4).is_err());
        assert!(m.cell_experiment(12).is_err());
        assert_eq!(m.compute(3, 3).unwrap().1.len(), 0);
    }
}
