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

pub use crate::error::InputError;
use sea_core::controller::Law;
use sea_core::map::{self, Axis, Cell, GridSpec, Verdict};
use sea_core::Experiment;
use sea_experiment::map_file::{self, Study};
use sea_experiment::map_spec::StudySpec;
use wasm_bindgen::prelude::*;

/// Most cells one [`MapJob::compute`] call runs (the worker asks for small chunks anyway).
pub const MAX_CHUNK: usize = 256;

/// Parses the page's study spec: a grid (`{"axes": [{"factor", "from", "to", "n"}], "laws":
/// ["prc", "dfc"]}`) or a Monte Carlo study (`{"monte_carlo": {"samples", "seed", "dists":
/// [{"factor", "kind", "a", "b"}]}, "laws": [..]}`), by `sea_experiment::map_spec`, the one
/// conversion `sea map --axis/--dist/--law` goes through too.
pub fn parse_study(json: &str) -> Result<Study, InputError> {
    Ok(StudySpec::from_json(json)?.study()?)
}

/// The per-cell value columns of [`MapJob::compute`]: `bounded` (1 if the run did not diverge,
/// else 0), `samples`, `linear_stable` (1, 0 or NaN if unknown), `spectral_radius` (of the
/// linearised mismatched sampled loop, NaN if unknown), `verdict` (the code of
/// `Cell::verdict`, an index into [`MapJob::verdicts`]), every scalar metric of
/// `sea_core::map::METRICS`, then `WINDOW.rms_error`, `WINDOW.max_abs_error`,
/// `WINDOW.mean_error`, `WINDOW.p2p_error` per window.
pub fn column_names(e: &Experiment) -> Vec<String> {
    let mut c: Vec<String> = [
        "bounded",
        "samples",
        "linear_stable",
        "spectral_radius",
        "verdict",
    ]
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

fn push_values(out: &mut Vec<f64>, cols: &[String], span: f64, c: &Cell) {
    for name in cols {
        out.push(match name.as_str() {
            "bounded" => f64::from(u8::from(c.metrics.stable)),
            "verdict" => c.verdict(span).code() as f64,
            "samples" => c.metrics.samples as f64,
            "linear_stable" => c.linear_stable.map_or(f64::NAN, |l| f64::from(u8::from(l))),
            "spectral_radius" => c.spectral_radius.unwrap_or(f64::NAN),
            m => map::metric(&c.metrics, m).unwrap_or(f64::NAN),
        });
    }
}

/// A map being computed (or opened from a file): experiment, study and the derived header (no
/// state changes as cells are computed, so any number of jobs in any number of workers give the
/// same cells).
pub struct RobustnessMap {
    e: Experiment,
    study: Study,
    cols: Vec<String>,
    /// The reference span the verdicts measure errors against (`map::reference_span`).
    span: f64,
    /// The file this map was opened from ([`RobustnessMap::open`]), `None` for a computed one.
    opened: Option<map_file::Opened>,
}

impl RobustnessMap {
    /// From an experiment JSON (the format of `scenarios/*.json`) and a study spec JSON
    /// ([`parse_study`]: a grid or a Monte Carlo study).
    pub fn new(experiment_json: &str, spec_json: &str) -> Result<RobustnessMap, InputError> {
        let e = sea_experiment::from_json(experiment_json)?;
        let study = parse_study(spec_json)?;
        let cols = column_names(&e);
        let span = map::reference_span(&e);
        Ok(RobustnessMap {
            e,
            study,
            cols,
            span,
            opened: None,
        })
    }

    /// From a `sea-map/1` file (`sea map --out`, `sea map merge`, a shard, the page's export),
    /// checked by `map_file::open`; the message says what is wrong.
    pub fn open(text: &str) -> Result<RobustnessMap, InputError> {
        let o = map_file::open(text).map_err(InputError::whole)?;
        let cols = column_names(&o.experiment);
        Ok(RobustnessMap {
            span: map::reference_span(&o.experiment),
            e: o.experiment.clone(),
            study: o.study.clone(),
            cols,
            opened: Some(o),
        })
    }

    /// The grid (`None` for a Monte Carlo study).
    pub fn spec(&self) -> Option<&GridSpec> {
        match &self.study {
            Study::Grid(g) => Some(g),
            Study::MonteCarlo(_) => None,
        }
    }

    /// The study.
    pub fn study(&self) -> &Study {
        &self.study
    }

    /// Cells `from..to` (at most [`MAX_CHUNK`]): the value columns, row by row, and the file lines.
    pub fn compute(&self, from: usize, to: usize) -> Result<(Vec<f64>, Vec<String>), InputError> {
        if from > to || to > self.study.cell_count() || to - from > MAX_CHUNK {
            return Err(InputError::at(
                "cells",
                format!(
                    "{from}..{to}: need from <= to <= {} and at most {MAX_CHUNK} at once",
                    self.study.cell_count()
                ),
            ));
        }
        let mut values = Vec::with_capacity((to - from) * self.cols.len());
        let mut lines = Vec::with_capacity(to - from);
        for i in from..to {
            let c = self
                .study
                .cell(&self.e, i)
                .map_err(|e| InputError::at(format!("cells[{i}]"), e))?;
            push_values(&mut values, &self.cols, self.span, &c);
            lines.push(map_file::cell_line(&c));
        }
        Ok((values, lines))
    }

    /// The opened file's cells: their indices, value columns (row by row) and lines.
    pub fn opened_cells(&self) -> (Vec<u32>, Vec<f64>, Vec<String>) {
        let Some(o) = &self.opened else {
            return (vec![], vec![], vec![]);
        };
        let mut values = Vec::with_capacity(o.cells.len() * self.cols.len());
        for c in &o.cells {
            push_values(&mut values, &self.cols, self.span, c);
        }
        let idx = o.cells.iter().map(|c| c.index as u32).collect();
        (idx, values, o.parts.cells.clone())
    }

    /// The opened file's state as JSON: `{"complete", "shard": null | {index, count, from, to},
    /// "cells_done", "cells_total"}` (`null` for a computed map).
    pub fn opened_info(&self) -> String {
        let Some(o) = &self.opened else {
            return "null".into();
        };
        serde_json::json!({
            "complete": o.parts.complete,
            "shard": o.parts.shard.map(|(i, n, a, b)| serde_json::json!({"index": i, "count": n, "from": a, "to": b})),
            "cells_done": o.cells.len(),
            "cells_total": self.study.cell_count(),
        })
        .to_string()
    }

    /// The experiment JSON of cell `index` (law and factors applied), for the lab to run live.
    pub fn cell_experiment(&self, index: usize) -> Result<String, InputError> {
        let x = self.study.experiment(&self.e, index)?;
        Ok(crate::load::to_json(&x))
    }

    /// The `sea-map/1` file of this study with `lines` (one per cell, in index order, from
    /// [`RobustnessMap::compute`]): what `sea map --out` writes. `complete` false marks a cancelled map.
    /// For an opened file: that file's text again (same bytes), whatever `lines`.
    pub fn file_text(&self, lines: &[String], complete: bool) -> String {
        if let Some(o) = &self.opened {
            return o.parts.text();
        }
        map_file::text(
            &map_file::header(&self.study, &self.e),
            None,
            complete,
            lines,
        )
    }

    fn cells(lines: &[String]) -> Result<Vec<Cell>, InputError> {
        lines
            .iter()
            .enumerate()
            .map(|(i, l)| {
                serde_json::from_str::<Cell>(l)
                    .map_err(|e| InputError::at(format!("lines[{i}]"), e))
            })
            .collect()
    }

    /// The CSV of `lines` (cells from [`RobustnessMap::compute`]): what `sea map --csv` writes.
    pub fn csv_text(&self, lines: &[String]) -> Result<String, InputError> {
        let cells = Self::cells(lines)?;
        Ok(map_file::csv(&self.study.factor_names(), self.span, &cells))
    }

    /// The summary of `lines` for `metric` as JSON: `{"text": the table sea map prints,
    /// "levels": [5, 25, 50, 75, 95] (grid: [0, .., 100]), "rows": [map_file::SummaryRow]}`.
    pub fn summary(&self, lines: &[String], metric: &str) -> Result<String, InputError> {
        let cells = Self::cells(lines)?;
        let mc = matches!(self.study, Study::MonteCarlo(_));
        Ok(serde_json::json!({
            "text": map_file::summary_text(&self.study, self.span, &cells, metric),
            "levels": map_file::summary_levels(mc),
            "rows": map_file::summary_rows(&self.study, self.span, &cells, metric),
        })
        .to_string())
    }

    /// The study as JSON: `{"kind": "grid", "axes": [{factor, values}], "laws"}` or `{"kind":
    /// "monte_carlo", "samples", "seed", "factors": [[factor, {kind, ..}]], "laws"}`.
    pub fn spec_json(&self) -> String {
        let (kind, v) = match &self.study {
            Study::Grid(g) => ("grid", serde_json::to_value(g)),
            Study::MonteCarlo(m) => ("monte_carlo", serde_json::to_value(m)),
        };
        let mut v = v.expect("spec serialises");
        v["kind"] = kind.into();
        v.to_string()
    }
}

/// The `FROM`, `TO`, `N` of `sea map --axis` that give exactly `a`'s values through
/// `Axis::linspace` (`TO` the shortest decimal that does), or `None` if no such numbers exist
/// (the values are not an even grid). One value: `TO = FROM`.
pub fn axis_range(a: &Axis) -> Option<(f64, f64, usize)> {
    let n = a.values.len();
    let from = *a.values.first()?;
    if n == 1 {
        return Some((from, from, 1));
    }
    let last = a.values[n - 1];
    // The last value is from + (to - from), which need not be `to` itself: try the shortest
    // decimals near it first (what a person types), then the value itself.
    let candidates = (0..17)
        .filter_map(|p| format!("{last:.p$e}").parse::<f64>().ok())
        .chain([last]);
    for to in candidates {
        if let Ok(b) = Axis::linspace(a.factor, from, to, n) {
            if b.values
                .iter()
                .zip(&a.values)
                .all(|(x, y)| x.to_bits() == y.to_bits())
            {
                return Some((from, to, n));
            }
        }
    }
    None
}

fn law_names(laws: &[Law]) -> Vec<&'static str> {
    laws.iter().map(|l| l.name()).collect()
}

impl RobustnessMap {
    /// The page's study form for this map (an opened file), as JSON: `{"scenario": the built-in
    /// scenario whose experiment the map runs, or null, "experiment_name", "experiment_why":
    /// null or why the experiment is none of the built-in scenarios (not one of them, or one with
    /// changed settings; the page may still find it equal to its lab settings), "mode": "grid" |
    /// "mc", "laws", "axes": [{factor, from, to, n}]` (grid) or `"samples", "seed", "dists":
    /// [{factor, kind, a, b}]` (Monte Carlo), `"why": [..]}`: `why` lists what else keeps the form
    /// from recomputing exactly this study (empty if nothing does): laws in an order the form
    /// cannot give, an axis that is not an even grid, a seed beyond what a page number holds. The
    /// page puts it in the form through the same checks as a link's settings.
    pub fn form_settings(&self) -> String {
        let mut why: Vec<String> = Vec::new();
        let canon = crate::load::to_json(&self.e);
        let (scenario, experiment_why) = match sea_experiment::builtin(&self.e.name) {
            Some(b) if crate::load::to_json(&b) == canon => (Some(self.e.name.clone()), None),
            Some(_) => (
                None,
                Some(format!(
                    "its experiment differs from the built-in scenario {:?} (changed settings)",
                    self.e.name
                )),
            ),
            None => (
                None,
                Some(format!(
                    "its experiment {:?} is not one of the page's scenarios",
                    self.e.name
                )),
            ),
        };
        let laws = law_names(self.study.laws());
        if laws == ["dfc", "prc"] {
            why.push("its laws are in the order DFC, PRC (the form computes PRC first)".into());
        }
        let mut v = serde_json::json!({
            "scenario": scenario, "experiment_name": self.e.name,
            "experiment_why": experiment_why, "laws": laws,
        });
        match &self.study {
            Study::Grid(g) => {
                v["mode"] = "grid".into();
                let mut axes = Vec::new();
                for (i, a) in g.axes.iter().enumerate() {
                    match axis_range(a) {
                        Some((from, to, n)) => axes.push(serde_json::json!({
                            "factor": a.factor.name(), "from": from, "to": to, "n": n })),
                        None => why.push(format!(
                            "axis {} ({}) is not an even FROM:TO:N grid",
                            i + 1,
                            a.factor.name()
                        )),
                    }
                }
                v["axes"] = axes.into();
            }
            Study::MonteCarlo(m) => {
                v["mode"] = "mc".into();
                v["samples"] = m.samples.into();
                v["seed"] = m.seed.into();
                if m.seed > (1u64 << 53) - 1 {
                    why.push(format!(
                        "its seed {} is larger than the form holds exactly",
                        m.seed
                    ));
                }
                let dists: Vec<serde_json::Value> = m
                    .factors
                    .iter()
                    .map(|(f, d)| {
                        let (kind, a, b) = d.kind();
                        serde_json::json!({"factor": f.name(), "kind": kind, "a": a, "b": b})
                    })
                    .collect();
                v["dists"] = dists.into();
            }
        }
        v["why"] = why.into();
        v.to_string()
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
    core: RobustnessMap,
}

/// The result of [`MapJob::compute`].
#[wasm_bindgen(getter_with_clone)]
pub struct MapChunk {
    /// `columns().length` values per cell, cell by cell.
    pub values: js_sys::Float64Array,
    /// The cells' lines of the map file, joined by `\n`.
    pub lines: String,
}

/// The cells of an opened map file ([`MapJob::opened`]).
#[wasm_bindgen(getter_with_clone)]
pub struct OpenedCells {
    /// Each cell's index in the map.
    pub indices: js_sys::Uint32Array,
    /// `columns().length` values per cell, cell by cell.
    pub values: js_sys::Float64Array,
    /// The cells' lines of the file, joined by `\n`.
    pub lines: String,
}

#[wasm_bindgen]
impl MapJob {
    /// Parses the experiment and the study spec (a grid or a Monte Carlo study, see
    /// [`parse_study`]); throws an `Error` whose `field`
    /// names the field at fault (see [`InputError`]).
    #[wasm_bindgen(constructor)]
    pub fn new(experiment_json: &str, spec_json: &str) -> Result<MapJob, InputError> {
        crate::install_panic_hook();
        RobustnessMap::new(experiment_json, spec_json).map(|core| MapJob { core })
    }

    /// A map read from a `sea-map/1` file; throws with what is wrong (bad or truncated file).
    #[wasm_bindgen(js_name = openFile)]
    pub fn open_file(text: &str) -> Result<MapJob, InputError> {
        crate::install_panic_hook();
        RobustnessMap::open(text).map(|core| MapJob { core })
    }

    /// The experiment JSON the map runs (the header's for an opened file).
    pub fn experiment(&self) -> String {
        crate::load::to_json(&self.core.e)
    }

    /// The opened file's cells (empty for a computed map).
    pub fn opened(&self) -> OpenedCells {
        let (i, v, l) = self.core.opened_cells();
        OpenedCells {
            indices: js_sys::Uint32Array::from(&i[..]),
            values: js_sys::Float64Array::from(&v[..]),
            lines: l.join("\n"),
        }
    }

    /// The opened file's state (see [`RobustnessMap::opened_info`]).
    #[wasm_bindgen(js_name = openedInfo)]
    pub fn opened_info(&self) -> String {
        self.core.opened_info()
    }

    /// Number of cells (points times laws; law-major, the last axis fastest).
    #[wasm_bindgen(js_name = cellCount)]
    pub fn cell_count(&self) -> usize {
        self.core.study.cell_count()
    }

    /// The verdict names, worst first: the `verdict` column holds an index into these
    /// (`sea_core::map::Verdict::ALL`).
    pub fn verdicts() -> js_sys::Array {
        Verdict::ALL
            .iter()
            .map(|v| JsValue::from_str(v.name()))
            .collect()
    }

    /// The reference span the verdicts measure errors against (rad, or N m in force mode).
    #[wasm_bindgen(js_name = referenceSpan)]
    pub fn reference_span(&self) -> f64 {
        self.core.span
    }

    /// The value columns of every cell (see [`column_names`]).
    pub fn columns(&self) -> js_sys::Array {
        self.core
            .cols
            .iter()
            .map(|c| JsValue::from_str(c))
            .collect()
    }

    /// The study form's settings for this map (see [`RobustnessMap::form_settings`]).
    #[wasm_bindgen(js_name = formSettings)]
    pub fn form_settings(&self) -> String {
        self.core.form_settings()
    }

    /// The study as JSON (see [`RobustnessMap::spec_json`]).
    pub fn spec(&self) -> String {
        self.core.spec_json()
    }

    /// Computes cells `from..to` (at most 256).
    pub fn compute(&self, from: usize, to: usize) -> Result<MapChunk, InputError> {
        let (v, l) = self.core.compute(from, to)?;
        Ok(MapChunk {
            values: js_sys::Float64Array::from(&v[..]),
            lines: l.join("\n"),
        })
    }

    /// The experiment JSON of cell `index` (its law and factors applied).
    #[wasm_bindgen(js_name = cellExperiment)]
    pub fn cell_experiment(&self, index: usize) -> Result<String, InputError> {
        self.core.cell_experiment(index)
    }

    /// The map file (`sea map --out` format) from the cells' lines joined by `\n`, in index order.
    #[wasm_bindgen(js_name = fileText)]
    pub fn file_text(&self, lines: &str, complete: bool) -> String {
        self.core.file_text(&split_lines(lines), complete)
    }

    /// The map's CSV (`sea map --csv` format) from the cells' lines joined by `\n`.
    #[wasm_bindgen(js_name = csvText)]
    pub fn csv_text(&self, lines: &str) -> Result<String, InputError> {
        self.core.csv_text(&split_lines(lines))
    }

    /// The summary `sea map` prints, for the cells' lines joined by `\n` (see
    /// [`RobustnessMap::summary`]).
    pub fn summary(&self, lines: &str, metric: &str) -> Result<String, InputError> {
        self.core.summary(&split_lines(lines), metric)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sea_core::map::Factor;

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
        let m = RobustnessMap::new(&fig4_short(), SPEC).unwrap();
        let e = sea_experiment::from_json(&fig4_short()).unwrap();
        assert_eq!(m.spec().unwrap().cell_count(), 12);
        let (v, lines) = m.compute(0, 12).unwrap();
        let cols = column_names(&e);
        assert_eq!(v.len(), 12 * cols.len());
        let want = map::grid(&e, m.spec().unwrap()).unwrap();
        let span = map::reference_span(&e);
        for (i, c) in want.iter().enumerate() {
            assert_eq!(lines[i], map_file::cell_line(c));
            let row = &v[i * cols.len()..(i + 1) * cols.len()];
            assert_eq!(row[0], if c.metrics.stable { 1.0 } else { 0.0 });
            assert_eq!(row[3].to_bits(), c.spectral_radius.unwrap().to_bits());
            assert_eq!(row[2], if c.linear_stable.unwrap() { 1.0 } else { 0.0 });
            assert_eq!(row[4], c.verdict(span).code() as f64);
            assert_eq!(row[5].to_bits(), c.metrics.rms_error.to_bits());
        }
        // Chunks in any order give the same lines.
        let (_, b) = m.compute(6, 12).unwrap();
        assert_eq!(&lines[6..], &b[..]);
        let text = m.file_text(&lines, true);
        assert_eq!(
            text,
            map_file::text(
                &map_file::grid_header(&e, m.spec().unwrap()),
                None,
                true,
                &lines
            )
        );
        assert!(text.contains("\"complete\": true, \"cells_done\": 12,"));
        let names = ["m2", "k"];
        assert_eq!(
            m.csv_text(&lines).unwrap(),
            map_file::csv(&names, span, &want)
        );
        assert!(m.csv_text(&["{".to_string()]).is_err());
        // The clicked cell's experiment: law and factors applied.
        let x = sea_experiment::from_json(&m.cell_experiment(11).unwrap()).unwrap();
        assert_eq!(x.controller.law, Law::Dfc);
        assert_eq!(x.plant.params.m2, 2.0 * e.plant.params.m2);
        assert_eq!(x.plant.params.k, 1.4 * e.plant.params.k);
    }

    #[test]
    fn an_opened_file_gives_the_form_that_recomputes_it() {
        // Typed numbers whose last grid value is not `to` itself (0.6 + 0.8 != 1.4 exactly).
        let spec = r#"{"axes": [{"factor": "m2", "from": 0.1, "to": 0.7, "n": 4},
            {"factor": "k", "from": 0.6, "to": 1.4, "n": 3}], "laws": ["prc", "dfc"]}"#;
        let m = RobustnessMap::new(&fig4_short(), spec).unwrap();
        let (_, lines) = m.compute(0, 24).unwrap();
        let o = RobustnessMap::open(&m.file_text(&lines, true)).unwrap();
        let f: serde_json::Value = serde_json::from_str(&o.form_settings()).unwrap();
        // fig4 shortened is not the built-in fig4: the form says why.
        assert_eq!(f["scenario"], serde_json::Value::Null);
        assert!(f["experiment_why"]
            .as_str()
            .unwrap()
            .contains("differs from the built-in"));
        assert_eq!(f["why"], serde_json::json!([]));
        assert_eq!(f["mode"], "grid");
        assert_eq!(f["laws"], serde_json::json!(["prc", "dfc"]));
        let back = serde_json::json!({"axes": f["axes"], "laws": f["laws"]}).to_string();
        assert_eq!(
            RobustnessMap::new(&fig4_short(), &back).unwrap().study(),
            m.study()
        );
        assert_eq!(f["axes"][0]["to"], 0.7);
        assert_eq!(f["axes"][1]["to"], 1.4);
        // The built-in scenario itself is recognised; a Monte Carlo study round-trips.
        let fig4 = sea_experiment::builtin_source("fig4").unwrap();
        let mc = r#"{"monte_carlo": {"samples": 2, "seed": 9, "dists": [
            {"factor": "friction", "kind": "lognormal", "a": 1, "b": 0.3}]}, "laws": ["dfc"]}"#;
        let m = RobustnessMap::new(fig4, mc).unwrap();
        let text = map_file::text(&map_file::header(m.study(), &m.e), None, false, &[]);
        let f: serde_json::Value =
            serde_json::from_str(&RobustnessMap::open(&text).unwrap().form_settings()).unwrap();
        assert_eq!(f["scenario"], "fig4");
        assert_eq!(f["why"], serde_json::json!([]));
        assert_eq!(f["experiment_why"], serde_json::Value::Null);
        assert_eq!(
            (
                f["mode"].as_str(),
                f["samples"].as_u64(),
                f["seed"].as_u64()
            ),
            (Some("mc"), Some(2), Some(9))
        );
        assert_eq!(
            f["dists"][0],
            serde_json::json!({"factor": "friction", "kind": "lognormal", "a": 1.0, "b": 0.3})
        );
        // An uneven axis and laws the form cannot order are named.
        let uneven = Axis {
            factor: Factor::K,
            values: vec![1.0, 2.0, 4.0],
        };
        assert_eq!(axis_range(&uneven), None);
        assert_eq!(
            axis_range(&Axis::linspace(Factor::K, 2.0, 0.5, 7).unwrap()),
            Some((2.0, 0.5, 7))
        );
        let g = Study::Grid(GridSpec {
            axes: vec![uneven],
            laws: vec![Law::Dfc, Law::Prc],
        });
        let e = sea_experiment::builtin("fig4").unwrap();
        let text = map_file::text(&map_file::header(&g, &e), None, false, &[]);
        let f = RobustnessMap::open(&text).unwrap().form_settings();
        assert!(f.contains("axis 1 (k) is not an even"), "{f}");
        assert!(f.contains("order DFC, PRC"), "{f}");
    }

    #[test]
    fn bad_specs_and_ranges_are_refused_with_messages() {
        let e = fig4_short();
        let bad = |s: &str| RobustnessMap::new(&e, s).err().unwrap().to_string();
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
        assert!(bad(&" ".repeat(sea_experiment::map_spec::MAX_SPEC_BYTES + 1)).contains("bytes"));
        // The field travels apart from the message (the JS Error's `field`).
        let spec = r#"{"axes": [{"factor": "mass", "from": 1, "to": 2, "n": 2}], "laws": ["prc"]}"#;
        assert_eq!(
            RobustnessMap::new(&e, spec).err().unwrap().field,
            "axes[0].factor"
        );
        let bad_experiment = e.replace("\"duration_s\":0.5", "\"duration_s\":-1");
        assert_ne!(bad_experiment, e);
        assert_eq!(
            RobustnessMap::new(&bad_experiment, SPEC)
                .err()
                .unwrap()
                .field,
            "duration_s"
        );
        let m = RobustnessMap::new(&e, SPEC).unwrap();
        assert!(m.compute(0, 13).is_err());
        assert!(m.compute(5, 4).is_err());
        assert!(m.cell_experiment(12).is_err());
        assert_eq!(m.compute(3, 3).unwrap().1.len(), 0);
    }

    #[test]
    fn monte_carlo_cells_are_sea_core_draws_and_files_open_again() {
        let e = sea_experiment::from_json(&fig4_short()).unwrap();
        let spec = r#"{"monte_carlo": {"samples": 3, "seed": 7, "dists": [
            {"factor": "m2", "kind": "uniform", "a": 0.8, "b": 1.2},
            {"factor": "k", "kind": "lognormal", "a": 1, "b": 0.1}]}, "laws": ["prc", "dfc"]}"#;
        let m = RobustnessMap::new(&fig4_short(), spec).unwrap();
        let Study::MonteCarlo(mc) = m.study().clone() else {
            panic!("not a Monte Carlo study")
        };
        assert_eq!((mc.samples, mc.seed, mc.factors.len()), (3, 7, 2));
        let (_, lines) = m.compute(0, 6).unwrap();
        for (i, l) in lines.iter().enumerate() {
            assert_eq!(
                *l,
                map_file::cell_line(&map::monte_carlo_cell(&e, &mc, i).unwrap())
            );
        }
        let text = m.file_text(&lines, true);
        let header = map_file::monte_carlo_header(&e, &mc);
        assert_eq!(text, map_file::text(&header, None, true, &lines));
        let sum: serde_json::Value =
            serde_json::from_str(&m.summary(&lines, "rms_error").unwrap()).unwrap();
        assert_eq!(sum["levels"][0], 5.0);
        assert_eq!(sum["rows"][1]["runs"], 3);
        // The file opens again: same study, same cells, same bytes out.
        let o = RobustnessMap::open(&text).unwrap();
        assert_eq!(o.study(), m.study());
        let (idx, v, ol) = o.opened_cells();
        assert_eq!(
            (idx, ol.clone()),
            ((0..6).collect::<Vec<u32>>(), lines.clone())
        );
        assert_eq!(v, m.compute(0, 6).unwrap().0);
        assert_eq!(o.file_text(&[], false), text);
        assert!(o.opened_info().contains("\"complete\":true"));
        assert_eq!(o.cell_experiment(4).unwrap(), m.cell_experiment(4).unwrap());
        // Bad studies.
        let bad = |s: &str| {
            RobustnessMap::new(&fig4_short(), s)
                .err()
                .unwrap()
                .to_string()
        };
        assert!(bad(r#"{"monte_carlo": {"samples": 0, "seed": 1, "dists": [{"factor": "k", "kind": "uniform", "a": 1, "b": 2}]}, "laws": ["prc"]}"#).contains("monte carlo"));
        assert!(bad(r#"{"monte_carlo": {"samples": 2, "seed": 1, "dists": [{"factor": "k", "kind": "beta", "a": 1, "b": 2}]}, "laws": ["prc"]}"#).contains("dists[0].kind"));
        assert!(bad(r#"{"monte_carlo": {"samples": 2, "seed": 1, "dists": [{"factor": "k", "kind": "uniform", "a": 2, "b": 1}]}, "laws": ["prc"]}"#).contains("dists[0]"));
        assert!(RobustnessMap::open("{\"format\": \"sea-map/1\",\n")
            .err()
            .unwrap()
            .to_string()
            .contains("header line"));
    }
}
