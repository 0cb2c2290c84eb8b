//! # sea-wasm
//!
//! Must never: hold a control law, a plant or a metric of its own (it calls the crates the CLI
//! calls, so the page's numbers are the CLI's bytes), panic on what JavaScript passes in (bad
//! input is a thrown `Error` naming the field), or read a clock or a global random source.
//!
//! The browser lab's binding to `sea-core`: a thin wasm-bindgen layer over [`lab::LabRun`], which
//! runs exactly the [`sea_core::Simulation`] (controller + truth plant) that the CLI runs. No
//! control law lives here.
//!
//! JavaScript API (ES module from `wasm-bindgen --target web`):
//!
//! ```js
//! import init, { Lab, scenarios, scenario, analyze, fields } from './pkg/sea_wasm.js';
//! await init();
//! const lab = new Lab(JSON.stringify({ ...experiment, compare: true })); // throws Error on bad input
//! const n = lab.step(200);                  // advance every twin by up to 200 samples
//! const q2 = lab.series('prc', 'q2');       // Float64Array, the last batch
//! lab.push(2e-3, 0.1);                      // 2 mN m on the link for 0.1 s, on every twin
//! JSON.parse(lab.metrics());                // {prc: Metrics, dfc: Metrics}
//! ```
//!
//! Errors come back as JS exceptions (`Error` with the message, naming the field); a panic (a bug)
//! is logged to the console by the hook installed on first use.

// Two modules from one crate (issue: first download under budget): feature `lab` (what every
// visitor needs: `Lab` and the scenario functions) and feature `tools` (the Design, Identification
// and Robustness views, loaded by the page only when needed). Both are on by default (tests, CLI).
#[cfg(feature = "tools")]
pub mod design;
pub mod error;
#[cfg(feature = "tools")]
pub mod ident;
#[cfg_attr(not(feature = "lab"), allow(dead_code))]
pub mod lab;
#[cfg_attr(not(feature = "lab"), allow(dead_code))]
pub mod load;
#[cfg(feature = "tools")]
pub mod map;

#[cfg(feature = "lab")]
use js_sys::{Array, Float64Array};
#[cfg(feature = "lab")]
use lab::{LabRun, NF};
use wasm_bindgen::prelude::*;

/// Logs panics to the browser console (once per module instance).
fn hook() {
    #[cfg(target_arch = "wasm32")]
    {
        static ONCE: std::sync::Once = std::sync::Once::new();
        ONCE.call_once(|| {
            std::panic::set_hook(Box::new(|info| {
                web_sys::console::error_1(&JsValue::from_str(&format!(
                    "sea-wasm panicked: {info}"
                )));
            }));
        });
    }
}

#[cfg(feature = "lab")]
fn err(msg: String) -> JsError {
    JsError::new(&msg)
}

/// Installs the panic hook (also done on first use of any entry point).
#[wasm_bindgen(js_name = installPanicHook)]
pub fn install_panic_hook() {
    hook();
}

/// A running lab: one experiment, one twin (its own law) or two (`compare`: PRC and DFC on the
/// identical disturbance and pushes).
#[cfg(feature = "lab")]
#[wasm_bindgen]
pub struct Lab {
    run: LabRun,
}

#[cfg(feature = "lab")]
#[wasm_bindgen]
impl Lab {
    /// Builds the lab from a config: an experiment JSON (the format of `scenarios/*.json`) plus the
    /// optional lab keys `compare` (bool: PRC and DFC twins), `sweep_twins` (bool: one twin per
    /// bandwidth of the experiment's `sweep`, labelled `g<value>`), `history_s` (s of history kept
    /// for the CSV, within a 48 MiB budget over all twins), `endless` (bool: free play, runs past
    /// `duration_s`), and a free-form `lab` object that is ignored. Throws with a message naming the field.
    #[wasm_bindgen(constructor)]
    pub fn new(config_json: &str) -> Result<Lab, JsError> {
        hook();
        LabRun::from_json(config_json)
            .map(|run| Lab { run })
            .map_err(err)
    }

    /// Advances every twin by up to `n` samples (never past the run's end, at most
    /// [`lab::MAX_BATCH`] = 4096 per call, so the batch buffers stay small); returns how many.
    pub fn step(&mut self, n: u32) -> u32 {
        self.run.step(n)
    }

    /// One field (a name of [`fields`]) of the last batch of twin `twin` ("prc", "dfc" or an index).
    pub fn series(&self, twin: &str, field: &str) -> Result<Float64Array, JsError> {
        let i = self.run.twin_index(twin).map_err(err)?;
        let f = LabRun::field_index(field).map_err(err)?;
        Ok(Float64Array::from(&self.run.series(i, f)[..]))
    }

    /// The whole last batch of twin `twin`, row-major: `n` rows of `fields().length` values.
    pub fn batch(&self, twin: &str) -> Result<Float64Array, JsError> {
        let i = self.run.twin_index(twin).map_err(err)?;
        Ok(Float64Array::from(self.run.batch(i)))
    }

    /// The latest sample of twin `twin` (one value per field).
    pub fn last(&self, twin: &str) -> Result<Float64Array, JsError> {
        let i = self.run.twin_index(twin).map_err(err)?;
        Ok(Float64Array::from(&self.run.last(i)[..]))
    }

    /// Pushes the link of every twin with `torque_nm` for `duration_s` from now (0 ends a push).
    pub fn push(&mut self, torque_nm: f64, duration_s: f64) -> Result<(), JsError> {
        self.run.push(torque_nm, duration_s).map_err(err)
    }

    /// Changes the controller settings live, from the next sample on, in every twin: `json` has
    /// the shape of the experiment's `controller` object (unknown fields refused). PRC/DFC twins
    /// keep their own law, sweep twins their own bandwidth; each continues from its running state.
    /// Throws with a message naming the field (e.g. `controller.poles[2]: ...`); then nothing
    /// changed.
    #[wasm_bindgen(js_name = setController)]
    pub fn set_controller(&mut self, json: &str) -> Result<(), JsError> {
        self.run.set_controller_json(json).map_err(err)
    }

    /// Starts every twin's controller from `state` (`run_started.start.controller` of sea-server:
    /// the rig's run controller as the run began), before the first sample only. Throws with the
    /// reason (wrong length, non-finite value, already stepped); then nothing changed.
    #[wasm_bindgen(js_name = importControllerState)]
    pub fn import_controller_state(&mut self, state: &[f64]) -> Result<(), JsError> {
        self.run.import_controller_state(state).map_err(err)
    }

    /// Changes the reference live in every twin: `json` has the shape of the experiment's
    /// `reference` object. Throws with a message naming the field; then nothing changed.
    #[wasm_bindgen(js_name = setReference)]
    pub fn set_reference(&mut self, json: &str) -> Result<(), JsError> {
        self.run.set_reference_json(json).map_err(err)
    }

    /// The live changes so far as JSON: `[{"at_sample": .., "t_s": .., "what": "controller"}, ..]`.
    pub fn changes(&self) -> String {
        let v: Vec<serde_json::Value> = self
            .run
            .changes()
            .iter()
            .map(|c| serde_json::json!({"at_sample": c.at_sample, "t_s": c.t_s, "what": c.what}))
            .collect();
        serde_json::Value::Array(v).to_string()
    }

    /// Metrics per twin as JSON: `{"prc": Metrics, "dfc": Metrics}` (sea-core's `Metrics`).
    pub fn metrics(&self) -> String {
        self.run.metrics_json()
    }

    /// Stability analysis of this lab's controller, as JSON (see [`analyze`]).
    pub fn analysis(&self) -> Result<String, JsError> {
        lab::analysis_json(self.run.experiment(), true).map_err(err)
    }

    /// The recorded run of twin `twin` as CSV (header = [`fields`]).
    pub fn csv(&self, twin: &str) -> Result<String, JsError> {
        let i = self.run.twin_index(twin).map_err(err)?;
        Ok(self.run.csv(i))
    }

    /// Rows of twin `twin`'s recorded history (what the CSV holds below its header).
    #[wasm_bindgen(js_name = historyRows)]
    pub fn history_rows(&self, twin: &str) -> Result<f64, JsError> {
        let i = self.run.twin_index(twin).map_err(err)?;
        Ok(self.run.history_rows(i) as f64)
    }

    /// Rows `from..from + max_rows` (at most 4096) of twin `twin`'s CSV, with the header when
    /// `from` is 0; empty past the end. The page joins the chunks in a Blob, so an export never
    /// holds the whole file in wasm memory.
    #[wasm_bindgen(js_name = csvChunk)]
    pub fn csv_chunk(&self, twin: &str, from: f64, max_rows: u32) -> Result<String, JsError> {
        let i = self.run.twin_index(twin).map_err(err)?;
        let from = if from.is_finite() && from > 0.0 {
            from as usize
        } else {
            0
        };
        Ok(self.run.csv_chunk(i, from, max_rows as usize))
    }

    /// The experiment as normalised JSON (what the loader reads back identically).
    pub fn experiment(&self) -> String {
        load::to_json(self.run.experiment())
    }

    /// Twin labels, in order.
    pub fn twins(&self) -> Array {
        self.run
            .twins()
            .iter()
            .map(|t| JsValue::from_str(&t.label))
            .collect()
    }

    /// True if twin `twin` left the divergence bound (it then holds zero torque).
    pub fn diverged(&self, twin: &str) -> Result<bool, JsError> {
        let i = self.run.twin_index(twin).map_err(err)?;
        Ok(self.run.diverged(i))
    }

    /// Time of the next sample, s.
    pub fn time(&self) -> f64 {
        self.run.time()
    }

    /// Samples done so far.
    #[wasm_bindgen(js_name = samplesDone)]
    pub fn samples_done(&self) -> f64 {
        self.run.samples_done() as f64
    }

    /// Samples in the whole run.
    #[wasm_bindgen(js_name = totalSamples)]
    pub fn total_samples(&self) -> f64 {
        self.run.total_samples() as f64
    }

    /// Sample time, s.
    #[wasm_bindgen(js_name = sampleTime)]
    pub fn sample_time(&self) -> f64 {
        self.run.experiment().controller.ts_s
    }

    /// True when the run reached its duration.
    pub fn done(&self) -> bool {
        self.run.done()
    }

    /// The built-in scenarios (static: `Lab.scenarios()`), same as [`scenarios`].
    #[wasm_bindgen(js_name = scenarios)]
    pub fn scenarios_static() -> String {
        scenarios()
    }
}

/// Telemetry field names (`sea_core::telemetry::COLUMNS`), in the order of `batch()` rows and
/// of the CSV columns.
#[cfg(feature = "lab")]
#[wasm_bindgen]
pub fn fields() -> Array {
    sea_core::telemetry::NAMES
        .iter()
        .map(|f| JsValue::from_str(f))
        .collect()
}

/// Number of telemetry fields.
#[cfg(feature = "lab")]
#[wasm_bindgen(js_name = fieldCount)]
pub fn field_count() -> usize {
    NF
}

/// The built-in scenarios as JSON: `[{"name": .., "description": ..}, ..]`.
#[cfg(feature = "lab")]
#[wasm_bindgen]
pub fn scenarios() -> String {
    hook();
    let v: Vec<serde_json::Value> = load::builtin_list()
        .into_iter()
        .map(|(n, d)| serde_json::json!({"name": n, "description": d}))
        .collect();
    serde_json::Value::Array(v).to_string()
}

/// The experiment JSON of a built-in scenario (throws for an unknown name).
#[cfg(feature = "lab")]
#[wasm_bindgen]
pub fn scenario(name: &str) -> Result<String, JsError> {
    hook();
    load::builtin_source(name)
        .map(str::to_string)
        .ok_or_else(|| err(format!("no built-in scenario `{name}`")))
}

/// Parses and validates a config (experiment JSON plus lab keys); returns the normalised
/// experiment JSON or throws with a message naming the field.
#[cfg(feature = "lab")]
#[wasm_bindgen]
pub fn validate(config_json: &str) -> Result<String, JsError> {
    hook();
    lab::parse_config(config_json)
        .map(|(e, _)| load::to_json(&e))
        .map_err(err)
}

/// Stability analysis of a config's controller on its nominal model, as JSON: spectral radius and
/// `stable` of the sampled closed loop, the largest stable DOb bandwidth, closed-loop poles
/// (equivalent continuous, rad/s), state-feedback-only sampled poles and the gain K.
#[cfg(feature = "lab")]
#[wasm_bindgen]
pub fn analyze(config_json: &str) -> Result<String, JsError> {
    hook();
    let (e, _) = lab::parse_config(config_json).map_err(err)?;
    lab::analysis_json(&e, true).map_err(err)
}

/// [`analyze`] without the bandwidth scan (`max_stable_bandwidth` is `null`): whether the sampled
/// loop is stable, its spectral radius, poles and K, at a fraction of the cost; the page decides a
/// run's stability with it and scans later.
#[cfg(feature = "lab")]
#[wasm_bindgen]
pub fn stability(config_json: &str) -> Result<String, JsError> {
    hook();
    let (e, _) = lab::parse_config(config_json).map_err(err)?;
    lab::analysis_json(&e, false).map_err(err)
}
