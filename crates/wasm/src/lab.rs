//! The lab without any JavaScript: one or two [`Simulation`]s of the same experiment, their
//! metrics, telemetry buffers and CSV. Pure Rust so it is tested natively and in the browser alike;
//! `lib.rs` only wraps it for wasm-bindgen.

use sea_core::analysis::{
    closed_loop_poles, max_stable_bandwidth, sampled_state_feedback_poles, spectral_radius,
};
use sea_core::controller::{ControllerConfig, Law};
use sea_core::metrics::MetricsAccumulator;
use sea_core::{Experiment, Row, Simulation};
use serde_json::{json, Map, Value};

/// Number of telemetry fields per sample.
pub const NF: usize = sea_core::telemetry::N;

/// Fields per history row: the columns a simulation fills (`sea_core::telemetry::N_SIM`); the
/// rig's raw columns are always absent here, so the history does not spend memory on them and
/// the CSV writes them as empty cells.
pub const HF: usize = sea_core::telemetry::N_SIM;

/// Keys of the lab config that are not part of the experiment JSON.
pub const LAB_KEYS: [&str; 5] = ["compare", "sweep_twins", "history_s", "endless", "lab"];

/// Default cap on the recorded history (for the CSV), s.
pub const DEFAULT_HISTORY_S: f64 = 120.0;

/// Bytes of recorded history a lab keeps over all its twins together (48 MiB). With the batch
/// buffers ([`MAX_BATCH`]) and one CSV chunk ([`MAX_CSV_CHUNK_ROWS`]) this bounds what a lab holds
/// in wasm memory, however long it runs (docs/browser.md states the page's bound).
pub const MAX_HISTORY_BYTES: usize = 48 << 20;

/// Most history rows kept over all twins together: [`MAX_HISTORY_BYTES`] / ([`HF`] f64 per row).
pub const MAX_HISTORY_ROWS: u64 = (MAX_HISTORY_BYTES / (HF * 8)) as u64;

/// Most samples one [`LabRun::step`] call advances (bounds the batch buffers: 4096 rows of [`NF`]
/// f64 = 950 KB per twin); callers loop.
pub const MAX_BATCH: u32 = 4096;

/// Most rows [`LabRun::csv_chunk`] formats at once (a chunk is at most ~1.7 MB of text), so that a
/// CSV export never needs the whole file in wasm memory: the page streams the chunks into a Blob.
pub const MAX_CSV_CHUNK_ROWS: usize = 4096;

/// Scan range of the stable-bandwidth analysis, rad/s.
pub const SCAN_FROM: f64 = 1.0;
/// Upper end of the scan, rad/s.
pub const SCAN_TO: f64 = 5000.0;

/// Lab options found beside the experiment in the config JSON.
#[derive(Debug, Clone, PartialEq)]
pub struct LabOptions {
    /// Run PRC and DFC twins on the identical disturbance.
    pub compare: bool,
    /// Run one twin per DOb bandwidth of the experiment's `sweep` (its own law), labelled `g<value>`.
    pub sweep_twins: bool,
    /// Longest history kept for the CSV, s.
    pub history_s: f64,
    /// Never ends (free play): the run goes on past `duration_s`; metrics cover `duration_s`.
    pub endless: bool,
}

impl Default for LabOptions {
    fn default() -> Self {
        Self {
            compare: false,
            sweep_twins: false,
            history_s: DEFAULT_HISTORY_S,
            endless: false,
        }
    }
}

/// Parses an experiment JSON with the project's loader (the same one the CLI uses).
pub fn parse_experiment(json: &str) -> Result<Experiment, String> {
    crate::load::from_json(json)
}

/// Splits a lab config (experiment JSON plus lab keys) into the experiment and the options.
pub fn parse_config(json: &str) -> Result<(Experiment, LabOptions), String> {
    if json.len() > 2 * sea_experiment::MAX_FILE_BYTES {
        return Err(format!(
            "config is {} bytes, at most {} accepted",
            json.len(),
            2 * sea_experiment::MAX_FILE_BYTES
        ));
    }
    let v: Value =
        serde_json::from_str(json).map_err(|e| format!("config is not valid JSON: {e}"))?;
    let Value::Object(mut obj) = v else {
        return Err("config must be a JSON object (an experiment)".into());
    };
    let mut opt = LabOptions::default();
    if let Some(c) = obj.remove("compare") {
        opt.compare = c
            .as_bool()
            .ok_or_else(|| format!("compare: must be true or false, got {c}"))?;
    }
    if let Some(c) = obj.remove("sweep_twins") {
        opt.sweep_twins = c
            .as_bool()
            .ok_or_else(|| format!("sweep_twins: must be true or false, got {c}"))?;
    }
    if opt.compare && opt.sweep_twins {
        return Err("compare and sweep_twins: choose one".into());
    }
    if let Some(h) = obj.remove("history_s") {
        let x = h.as_f64().filter(|x| x.is_finite() && *x > 0.0);
        opt.history_s =
            x.ok_or_else(|| format!("history_s: must be a positive number, got {h}"))?;
    }
    if let Some(c) = obj.remove("endless") {
        opt.endless = c
            .as_bool()
            .ok_or_else(|| format!("endless: must be true or false, got {c}"))?;
    }
    obj.remove("lab"); // free-form page state (ignored here, kept by the page)
    let e = parse_experiment(&Value::Object(obj).to_string())?;
    sweep_bandwidths(&e, &opt)?;
    Ok((e, opt))
}

/// The bandwidths of the sweep twins (empty unless `sweep_twins`); errors if there are none.
fn sweep_bandwidths(e: &Experiment, opt: &LabOptions) -> Result<Vec<f64>, String> {
    if !opt.sweep_twins {
        return Ok(Vec::new());
    }
    let gs = e
        .sweep
        .as_ref()
        .map(|s| s.dob_bandwidths_rad_s.clone())
        .unwrap_or_default();
    if gs.is_empty() {
        return Err("sweep_twins: the experiment has no sweep.dob_bandwidths_rad_s".into());
    }
    if gs.len() > 8 {
        return Err(format!(
            "sweep_twins: at most 8 bandwidths, got {}",
            gs.len()
        ));
    }
    Ok(gs)
}

/// What a twin keeps of its own when the lab's controller settings change live.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pin {
    /// Nothing: the twin runs the lab's controller as given.
    None,
    /// Its law (PRC/DFC twins of `compare`).
    Law(Law),
    /// Its DOb bandwidth, rad/s (sweep twins).
    Bandwidth(f64),
}

impl Pin {
    fn apply(self, cfg: &mut ControllerConfig) {
        match self {
            Pin::None => {}
            Pin::Law(l) => cfg.law = l,
            Pin::Bandwidth(g) => cfg.dob_bandwidth_rad_s = g,
        }
    }
}

/// A live settings change applied by [`LabRun::set_controller_json`] or
/// [`LabRun::set_reference_json`]: at which sample and what.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveChange {
    /// Samples done when the change took effect (it applies from this sample on).
    pub at_sample: u64,
    /// Run time of that sample, s.
    pub t_s: f64,
    /// `"controller"` or `"reference"`.
    pub what: &'static str,
}

/// One simulated plant + controller with its metrics and buffers.
#[derive(Debug, Clone)]
pub struct Twin {
    /// "prc" or "dfc".
    pub label: String,
    /// What this twin keeps of its own across live controller changes.
    pub pin: Pin,
    sim: Simulation,
    acc: MetricsAccumulator,
    /// The last batch, row-major `[n][NF]`.
    batch: Vec<f64>,
    /// Recorded history: a ring of at most `cap` rows, allocated once, oldest overwritten first.
    history: HistoryRing,
    /// Samples over which metrics are accumulated (the experiment's duration).
    metric_samples: u64,
    last: [f64; NF],
    /// Metrics stopped (the run diverged).
    frozen: bool,
}

impl Twin {
    fn new(e: &Experiment, label: &str, pin: Pin, cap: usize) -> Result<Self, String> {
        let sim = Simulation::new(e).map_err(|err| err.to_string())?;
        let history = HistoryRing::new(cap)?;
        Ok(Self {
            label: label.to_string(),
            pin,
            sim,
            acc: MetricsAccumulator::new(e.duration_s, &e.windows),
            batch: Vec::new(),
            history,
            metric_samples: e.samples(),
            last: [0.0; NF],
            frozen: false,
        })
    }

    /// One sample. Metrics are accumulated exactly as `sea_core::sim::run` does (which the CLI
    /// uses): up to and including the sample where the run diverges, then frozen. The simulation
    /// itself keeps going (zero torque) so that the page can show what happens.
    fn step(&mut self) -> Row {
        let s = self.sim.step();
        if !self.frozen && self.sim.samples_done() <= self.metric_samples {
            self.acc.push(&s);
            if self.sim.diverged() {
                self.acc.mark_unstable();
                self.frozen = true;
            }
        }
        s
    }

    /// Appends one row to the history ring (overwrites the oldest when full); keeps its first
    /// [`HF`] fields.
    fn record(&mut self, v: &[f64; NF]) {
        self.history.push(&v[..HF]);
    }

    /// Rows in the history.
    fn rows(&self) -> usize {
        self.history.len
    }

    /// Row `k` of the history, oldest first ([`HF`] fields).
    fn row(&self, k: usize) -> &[f64] {
        self.history.row(k)
    }
}

/// Rows per block of a history ring (4096 rows of [`HF`] f64, 800 KB).
pub const HISTORY_BLOCK_ROWS: usize = 4096;

/// A ring of at most `cap` rows of [`HF`] f64, made of equal blocks of [`HISTORY_BLOCK_ROWS`]
/// rows (the last one shorter), all reserved at the start and never grown. Equal blocks because
/// wasm memory never shrinks: one contiguous ring per lab left a hole the next, longer, lab
/// could not use (fig4's 20 MB, then free play's 50 MB on top: 68.9 MiB, issue 24); the blocks
/// a freed lab leaves are reused by the next one whatever its length.
#[derive(Debug, Clone)]
struct HistoryRing {
    blocks: Vec<Vec<f64>>,
    /// Rows held.
    len: usize,
    /// The row of the oldest sample once the ring is full.
    head: usize,
    cap: usize,
    /// Rows overwritten (dropped from the front of the history) so far.
    dropped: u64,
}

impl HistoryRing {
    fn new(cap: usize) -> Result<Self, String> {
        let nb = cap.div_ceil(HISTORY_BLOCK_ROWS);
        let mut blocks = Vec::new();
        blocks
            .try_reserve_exact(nb)
            .map_err(|_| format!("cannot allocate {cap} rows of history"))?;
        for b in 0..nb {
            let rows = HISTORY_BLOCK_ROWS.min(cap - b * HISTORY_BLOCK_ROWS);
            let mut v = Vec::new();
            v.try_reserve_exact(rows * HF)
                .map_err(|_| format!("cannot allocate {cap} rows of history"))?;
            blocks.push(v);
        }
        Ok(Self {
            blocks,
            len: 0,
            head: 0,
            cap,
            dropped: 0,
        })
    }

    fn slot(&mut self, r: usize) -> &mut [f64] {
        let at = (r % HISTORY_BLOCK_ROWS) * HF;
        &mut self.blocks[r / HISTORY_BLOCK_ROWS][at..at + HF]
    }

    fn push(&mut self, v: &[f64]) {
        if self.len < self.cap {
            self.blocks[self.len / HISTORY_BLOCK_ROWS].extend_from_slice(v);
            self.len += 1;
        } else {
            let head = self.head;
            self.slot(head).copy_from_slice(v);
            self.head = (self.head + 1) % self.cap;
            self.dropped += 1;
        }
    }

    fn row(&self, k: usize) -> &[f64] {
        let r = if self.len < self.cap {
            k
        } else {
            (self.head + k) % self.cap
        };
        let at = (r % HISTORY_BLOCK_ROWS) * HF;
        &self.blocks[r / HISTORY_BLOCK_ROWS][at..at + HF]
    }

    fn bytes(&self) -> usize {
        self.blocks.iter().map(|b| b.capacity() * 8).sum()
    }
}

/// One run of the browser lab: the experiment and its twins (PRC/DFC or a sweep), stepped in
/// lockstep, with their history rings, live changes and metrics (the JS `Lab` wraps it).
#[derive(Debug, Clone)]
pub struct LabRun {
    experiment: Experiment,
    options: LabOptions,
    twins: Vec<Twin>,
    total: u64,
    changes: Vec<LiveChange>,
}

impl LabRun {
    /// Builds the lab from a config JSON (experiment + lab keys).
    pub fn from_json(json: &str) -> Result<Self, String> {
        let (e, o) = parse_config(json)?;
        Self::new(e, o)
    }

    /// Builds the lab from an experiment and options.
    pub fn new(experiment: Experiment, options: LabOptions) -> Result<Self, String> {
        let total = if options.endless {
            u64::MAX
        } else {
            experiment.samples()
        };
        let n_twins = if options.sweep_twins {
            sweep_bandwidths(&experiment, &options)?.len()
        } else if options.compare {
            2
        } else {
            1
        } as u64;
        // History rows per twin: history_s, at most the run, at most the byte budget shared.
        let cap = ((options.history_s / experiment.controller.ts_s).round() as u64).max(1);
        let run = if options.endless {
            u64::MAX
        } else {
            experiment.samples().max(1)
        };
        let cap = cap.min(run).min(MAX_HISTORY_ROWS / n_twins) as usize;
        let mut twins = Vec::new();
        if options.sweep_twins {
            let gs = sweep_bandwidths(&experiment, &options)?;
            for g in gs {
                let mut e = experiment.clone();
                e.controller.dob_bandwidth_rad_s = g;
                twins.push(Twin::new(&e, &format!("g{g}"), Pin::Bandwidth(g), cap)?);
            }
        } else if options.compare {
            for law in [Law::Prc, Law::Dfc] {
                let mut e = experiment.clone();
                e.controller.law = law;
                twins.push(Twin::new(&e, law.name(), Pin::Law(law), cap)?);
            }
        } else {
            twins.push(Twin::new(
                &experiment,
                experiment.controller.law.name(),
                Pin::None,
                cap,
            )?);
        }
        if twins.is_empty() {
            return Err("no twin to run".into());
        }
        Ok(Self {
            experiment,
            options,
            twins,
            total,
            changes: Vec::new(),
        })
    }

    /// The experiment as parsed.
    pub fn experiment(&self) -> &Experiment {
        &self.experiment
    }
    /// The lab options.
    pub fn options(&self) -> &LabOptions {
        &self.options
    }
    /// The twins.
    pub fn twins(&self) -> &[Twin] {
        &self.twins
    }
    /// Samples in the whole run (`u64::MAX` for an endless lab).
    pub fn total_samples(&self) -> u64 {
        self.total
    }
    /// Samples done so far.
    pub fn samples_done(&self) -> u64 {
        self.twins[0].sim.samples_done()
    }
    /// True when the run has reached its duration.
    pub fn done(&self) -> bool {
        self.samples_done() >= self.total
    }
    /// Time of the next sample, s.
    pub fn time(&self) -> f64 {
        self.twins[0].sim.time()
    }

    /// Advances every twin by up to `n` samples (never past the run's end, at most [`MAX_BATCH`]
    /// per call); returns how many.
    pub fn step(&mut self, n: u32) -> u32 {
        let left = self.total.saturating_sub(self.samples_done());
        let n = (n.min(MAX_BATCH) as u64).min(left) as usize;
        for tw in &mut self.twins {
            tw.batch.clear();
            tw.batch.reserve_exact(n * NF); // at most MAX_BATCH rows: the batch stays bounded
            for _ in 0..n {
                let v = tw.step().values();
                tw.batch.extend_from_slice(&v);
                tw.record(&v);
                tw.last = v;
            }
        }
        n as u32
    }

    /// The live settings changes so far, in order.
    pub fn changes(&self) -> &[LiveChange] {
        &self.changes
    }

    /// The experiment with one top-level key (`controller` or `reference`) replaced by `json`,
    /// parsed and validated by the project's loader (errors name the field, e.g.
    /// `controller.poles[2]: ...`; unknown fields are refused).
    fn with_replaced(&self, key: &str, json: &str) -> Result<Experiment, String> {
        if json.len() > sea_experiment::MAX_FILE_BYTES {
            return Err(format!("{key}: {} bytes, too large", json.len()));
        }
        let v: Value =
            serde_json::from_str(json).map_err(|e| format!("{key}: not valid JSON: {e}"))?;
        if !v.is_object() {
            return Err(format!("{key}: must be a JSON object, got {v}"));
        }
        let mut whole: Value = serde_json::from_str(&crate::load::to_json(&self.experiment))
            .map_err(|e| format!("internal: experiment does not round-trip: {e}"))?;
        whole[key] = v;
        parse_experiment(&whole.to_string())
    }

    /// Changes the controller settings of every twin mid-run (poles, DOb bandwidth, observer,
    /// torque limit, gain design, velocity source, mode): `json` has the shape of the experiment's
    /// `controller` object. PRC/DFC twins keep their own law and sweep twins their own bandwidth.
    /// Each twin continues from its running state (`sea_core::Simulation::set_controller`). On any
    /// error (message naming the field) nothing changes in any twin.
    pub fn set_controller_json(&mut self, json: &str) -> Result<(), String> {
        let e = self.with_replaced("controller", json)?;
        if e.controller.ts_s != self.experiment.controller.ts_s {
            return Err(format!(
                "controller.ts_s: cannot change during a run (is {}, got {})",
                self.experiment.controller.ts_s, e.controller.ts_s
            ));
        }
        self.apply_all(|tw| {
            let mut c = e.controller.clone();
            tw.pin.apply(&mut c);
            tw.sim
                .set_controller(&c)
                .map_err(|err| format!("controller: {err}"))
        })?;
        self.experiment.controller = e.controller;
        self.note("controller");
        Ok(())
    }

    /// Starts every twin's controller from `state` (`sea_core::Controller::state` of a rig's run
    /// controller as its run began, `run_started.start.controller`), before the first sample
    /// only. On error nothing changes in any twin.
    pub fn import_controller_state(&mut self, state: &[f64]) -> Result<(), String> {
        self.apply_all(|tw| {
            tw.sim
                .import_controller_state(state)
                .map_err(|err| format!("controller state: {err}"))
        })
    }

    /// Changes the reference of every twin mid-run: `json` has the shape of the experiment's
    /// `reference` object (`{"kind": "step", ...}`). On error nothing changes.
    pub fn set_reference_json(&mut self, json: &str) -> Result<(), String> {
        let e = self.with_replaced("reference", json)?;
        self.apply_all(|tw| {
            tw.sim
                .set_reference(&e.reference)
                .map_err(|err| format!("reference: {err}"))
        })?;
        self.experiment.reference = e.reference;
        self.note("reference");
        Ok(())
    }

    /// Runs `f` on every twin; if one fails, every twin's simulation is put back as it was.
    fn apply_all(
        &mut self,
        mut f: impl FnMut(&mut Twin) -> Result<(), String>,
    ) -> Result<(), String> {
        let saved: Vec<Simulation> = self.twins.iter().map(|t| t.sim.clone()).collect();
        for i in 0..self.twins.len() {
            if let Err(e) = f(&mut self.twins[i]) {
                for (tw, s) in self.twins.iter_mut().zip(saved) {
                    tw.sim = s;
                }
                return Err(e);
            }
        }
        Ok(())
    }

    fn note(&mut self, what: &'static str) {
        self.changes.push(LiveChange {
            at_sample: self.samples_done(),
            t_s: self.time(),
            what,
        });
    }

    /// Applies a push on the link of every twin: `torque_nm` for `duration_s` from now.
    pub fn push(&mut self, torque_nm: f64, duration_s: f64) -> Result<(), String> {
        for tw in &mut self.twins {
            tw.sim
                .push_link(torque_nm, duration_s)
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    /// Index of the twin `label` or a numeric index.
    pub fn twin_index(&self, which: &str) -> Result<usize, String> {
        if let Some(i) = self.twins.iter().position(|t| t.label == which) {
            return Ok(i);
        }
        match which.parse::<usize>() {
            Ok(i) if i < self.twins.len() => Ok(i),
            _ => Err(format!(
                "no twin `{which}`; twins are {}",
                self.twins
                    .iter()
                    .map(|t| t.label.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
        }
    }

    /// Index of a field of [`sea_core::telemetry::COLUMNS`].
    pub fn field_index(field: &str) -> Result<usize, String> {
        sea_core::telemetry::NAMES
            .iter()
            .position(|f| *f == field)
            .ok_or_else(|| {
                format!(
                    "no field `{field}`; fields are {}",
                    sea_core::telemetry::NAMES.join(", ")
                )
            })
    }

    /// One field of the last batch of twin `i`.
    pub fn series(&self, i: usize, field: usize) -> Vec<f64> {
        self.twins[i]
            .batch
            .chunks_exact(NF)
            .map(|r| r[field])
            .collect()
    }

    /// The last batch of twin `i`, row-major `[n][NF]`.
    pub fn batch(&self, i: usize) -> &[f64] {
        &self.twins[i].batch
    }

    /// The latest sample of twin `i`.
    pub fn last(&self, i: usize) -> [f64; NF] {
        self.twins[i].last
    }

    /// Rows in the recorded history of twin `i`.
    pub fn history_rows(&self, i: usize) -> usize {
        self.twins[i].rows()
    }

    /// Row `k` (0 = oldest kept) of the recorded history of twin `i`: its first [`HF`] fields.
    pub fn history_row(&self, i: usize, k: usize) -> &[f64] {
        self.twins[i].row(k)
    }

    /// Bytes the history of twin `i` holds (allocated once, at the lab's start).
    pub fn history_bytes(&self, i: usize) -> usize {
        self.twins[i].history.bytes()
    }

    /// Rows dropped from the front of the history of twin `i` (history longer than the cap).
    pub fn dropped(&self, i: usize) -> u64 {
        self.twins[i].history.dropped
    }

    /// True if twin `i` left the divergence bound.
    pub fn diverged(&self, i: usize) -> bool {
        self.twins[i].sim.diverged()
    }

    /// Metrics of every twin as a JSON object keyed by twin label.
    pub fn metrics_json(&self) -> String {
        let mut m = Map::new();
        for tw in &self.twins {
            m.insert(
                tw.label.clone(),
                serde_json::to_value(tw.acc.finish()).unwrap_or(Value::Null),
            );
        }
        Value::Object(m).to_string()
    }

    /// The recorded history of twin `i` as CSV, header = [`sea_core::telemetry::COLUMNS`] (the whole file at
    /// once, for tests and small runs; the page streams [`Self::csv_chunk`]s instead).
    pub fn csv(&self, i: usize) -> String {
        let mut s = String::new();
        let mut k = 0;
        loop {
            let c = self.csv_chunk(i, k, MAX_CSV_CHUNK_ROWS);
            if c.is_empty() {
                return s;
            }
            s.push_str(&c);
            k += MAX_CSV_CHUNK_ROWS;
        }
    }

    /// Rows `from..from + max_rows` (at most [`MAX_CSV_CHUNK_ROWS`]) of the history of twin `i`
    /// as CSV text, preceded by the header when `from == 0`; empty past the end. Concatenated in
    /// order, the chunks are the whole CSV.
    pub fn csv_chunk(&self, i: usize, from: usize, max_rows: usize) -> String {
        let tw = &self.twins[i];
        let to = tw
            .rows()
            .min(from.saturating_add(max_rows.min(MAX_CSV_CHUNK_ROWS)));
        // NF values of up to ~20 characters a row: reserved once, so the text never reallocates.
        let mut s = String::with_capacity((to.saturating_sub(from) + 1) * NF * 24);
        if from == 0 {
            let _ = sea_core::telemetry::write_csv_header(&mut s);
        }
        let mut full = [f64::NAN; NF];
        for k in from..to {
            full[..HF].copy_from_slice(tw.row(k));
            // Shortest representation that round-trips; absent (NaN) as an empty cell.
            let _ = sea_core::telemetry::write_csv_row(&full, &mut s);
        }
        s
    }
}

/// Stability analysis of an experiment's controller on its nominal model, as JSON: the spectral
/// radius and the equivalent continuous poles of the sampled closed loop, the state-feedback-only
/// poles, and with `scan` the largest stable DOb bandwidth (from [`SCAN_FROM`] to [`SCAN_TO`];
/// `null` without). The scan is most of the cost (many eigenvalue problems), so the page decides
/// stability without it and scans once the first samples are plotted.
pub fn analysis_json(e: &Experiment, scan: bool) -> Result<String, String> {
    let cfg = &e.controller;
    let nom = &e.nominal;
    let err = |x: sea_core::CoreError| x.to_string();
    let range = if scan {
        Some(max_stable_bandwidth(cfg, nom, SCAN_FROM, SCAN_TO).map_err(err)?)
    } else {
        None
    };
    let rho = spectral_radius(cfg, nom).map_err(err)?;
    let poles = closed_loop_poles(cfg, nom).map_err(err)?;
    let sf = sampled_state_feedback_poles(cfg, nom).map_err(err)?;
    let gain = sea_core::Controller::new(cfg, nom).map_err(err)?.gain();
    let p = |v: &[sea_core::gains::Pole]| -> Vec<Value> {
        v.iter().map(|p| json!({"re": p.re, "im": p.im})).collect()
    };
    Ok(json!({
        "observer": cfg.observer.name(),
        "dob_bandwidth_rad_s": cfg.dob_bandwidth_rad_s,
        "ts_s": cfg.ts_s,
        "spectral_radius": rho,
        "stable": rho < 1.0,
        "max_stable_bandwidth": range.map(|range| json!({
            "scanned_from": range.scanned_from,
            "scanned_to": range.scanned_to,
            "max_stable": range.max_stable,
            "beyond_range": range.beyond_range,
        })),
        "closed_loop_poles": p(&poles),
        "state_feedback_poles": p(&sf),
        "gain": [gain[0], gain[1], gain[2], gain[3]],
        "note": "sampled closed loop on the nominal model, position-mode loop, exact linear analysis; \
                 encoder quantisation, friction and saturation are not part of it",
    })
    .to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values as bits: rows hold NaN for absent columns, which `==` on f64 never matches.
    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    fn base() -> String {
        crate::load::builtin_source("fig4").unwrap().to_string()
    }

    use sea_core::reference::Reference;

    /// The Rig tab's twin of a run started "from here" (the link left near 0.32 rad by a fig4
    /// run, then held for 2 s: a friction limit cycle, the motor moving at ~3 rad/s): the rig's
    /// run controller continues from the hold controller (sea-server's bumpless start), and the
    /// twin, started from `run_started.start` (measured positions, velocity estimates, the
    /// controller's state imported), predicts the first 0.1 s as well as the rest of the first
    /// second. A twin started at rest with a fresh controller (what the page did before) dips
    /// away from the rig at once.
    #[test]
    fn a_twin_started_from_the_rigs_state_predicts_the_first_samples() {
        let mut e = sea_experiment::builtin("fig4").unwrap();
        e.duration_s = 60.0;
        // The rig: fig4 for 6 s, then the hold controller keeps the last reference for 2 s.
        let mut rig = Simulation::new(&e).unwrap();
        for _ in 0..12_000 {
            rig.step();
        }
        let r_last = e.reference.eval(rig.time())[0];
        rig.set_reference(&Reference::Constant { value: r_last })
            .unwrap();
        for _ in 0..4_000 {
            rig.step();
        }
        // The first sample's measurement (what the server's loop sees at the run's start).
        let first = rig.clone().step();
        let (q1, q2) = (first.q1_meas, first.q2_meas);
        // The second run (2 s: the fig4 step at 5 s is never reached), from where the link is.
        let mut e2 = e.clone();
        e2.duration_s = 2.0;
        e2.reference = Reference::Sum {
            parts: vec![Reference::Constant { value: q2 }, e.reference.clone()],
        };
        rig.set_controller(&e2.controller).unwrap(); // continues from the hold controller
        rig.set_reference(&Reference::Constant { value: q2 })
            .unwrap();
        let mut state = vec![0.0; rig.controller().state_len()];
        rig.controller().state(&mut state);
        // The twin from run_started.start, and the old twin (at rest, fresh controller).
        let mut e_twin = e2.clone();
        let [dq1, dq2] = rig.controller().filtered_velocities();
        e_twin.plant.initial_state = [q1, dq1, q2, dq2];
        let mut twin = LabRun::new(e_twin, LabOptions::default()).unwrap();
        twin.import_controller_state(&state).unwrap();
        let mut e_old = e2.clone();
        e_old.plant.initial_state = [q1, 0.0, q2, 0.0];
        let mut old = LabRun::new(e_old, LabOptions::default()).unwrap();
        let n = 2000;
        let rig_q2: Vec<f64> = (0..n).map(|_| rig.step().q2_meas).collect();
        assert_eq!(twin.step(n as u32), n as u32);
        assert_eq!(old.step(n as u32), n as u32);
        let f = LabRun::field_index("q2_meas").unwrap();
        let rms = |twin: &[f64], a: usize, b: usize| {
            let s: f64 = (a..b).map(|k| (rig_q2[k] - twin[k]).powi(2)).sum();
            (s / (b - a) as f64).sqrt()
        };
        let (tw, ol) = (twin.series(0, f), old.series(0, f));
        let (first_new, later_new) = (rms(&tw, 0, 200), rms(&tw, 200, n));
        let (first_old, later_old) = (rms(&ol, 0, 200), rms(&ol, 200, n));
        eprintln!(
            "twin from the rig's state: rms q2 error {first_new:.2e} rad in the first 0.1 s, \
             {later_new:.2e} rad in 0.1-1 s; fresh twin at rest: {first_old:.2e}, {later_old:.2e} rad"
        );
        // One link count is 1.5e-3 rad: the twin and the rig may differ by a count at once.
        assert!(
            first_new <= later_new.max(1.6e-3),
            "first 0.1 s {first_new} vs later {later_new}"
        );
        assert!(
            first_old > 3.0 * first_new.max(1.6e-3),
            "the fresh twin dips: {first_old}"
        );
        // Only before the first sample, and only a state of the right length.
        assert!(twin.import_controller_state(&state).is_err());
        let mut again = LabRun::new(e2, LabOptions::default()).unwrap();
        assert!(again.import_controller_state(&state[1..]).is_err());
    }

    #[test]
    fn compare_twins_share_the_disturbance_and_differ_in_law() {
        let mut cfg: Value = serde_json::from_str(&base()).unwrap();
        cfg["compare"] = Value::Bool(true);
        let mut lab = LabRun::from_json(&cfg.to_string()).unwrap();
        assert_eq!(lab.twins().len(), 2);
        lab.step(100);
        lab.push(1e-3, 0.05).unwrap();
        let n = lab.step(200);
        assert_eq!(n, 200);
        let ext = LabRun::field_index("ext_link_true").unwrap();
        assert_eq!(lab.series(0, ext), lab.series(1, ext));
        assert!(lab.series(0, ext).iter().any(|v| *v != 0.0));
        let m: Value = serde_json::from_str(&lab.metrics_json()).unwrap();
        assert!(m["prc"]["rms_error"].is_number() && m["dfc"]["rms_error"].is_number());
        let csv = lab.csv(1);
        assert!(csv.starts_with("t,r,q1_meas,q2_meas,"));
        // the rig's raw columns (seq, gateway clock, counts) are empty cells in a simulation
        let row1 = csv.lines().nth(1).unwrap();
        assert_eq!(row1.split(',').count(), NF);
        assert!(row1.ends_with(",,,,") && !row1.ends_with(",,,,,"), "{row1}");
        assert_eq!(csv.lines().count(), 301);
    }

    #[test]
    fn sweep_twins_run_one_bandwidth_each() {
        let mut cfg: Value =
            serde_json::from_str(crate::load::builtin_source("fig5").unwrap()).unwrap();
        cfg["sweep_twins"] = Value::Bool(true);
        cfg["duration_s"] = json!(0.1);
        let mut lab = LabRun::from_json(&cfg.to_string()).unwrap();
        let labels: Vec<&str> = lab.twins().iter().map(|t| t.label.as_str()).collect();
        assert_eq!(labels, ["g50", "g100", "g200", "g400", "g700"]);
        assert_eq!(lab.step(1000), 200);
        cfg["compare"] = Value::Bool(true);
        assert!(LabRun::from_json(&cfg.to_string())
            .unwrap_err()
            .contains("choose one"));
        let mut cfg: Value = serde_json::from_str(&base()).unwrap();
        cfg["sweep_twins"] = Value::Bool(true);
        assert!(LabRun::from_json(&cfg.to_string())
            .unwrap_err()
            .contains("no sweep"));
    }

    #[test]
    fn bad_configs_are_refused_with_a_message() {
        assert!(LabRun::from_json("not json").unwrap_err().contains("JSON"));
        assert!(LabRun::from_json("[1]").unwrap_err().contains("object"));
        let mut cfg: Value = serde_json::from_str(&base()).unwrap();
        cfg["controller"]["poles"][2] = json!(50.0);
        let e = LabRun::from_json(&cfg.to_string()).unwrap_err();
        assert!(e.contains("pole") || e.contains("negative"), "{e}");
        let mut cfg: Value = serde_json::from_str(&base()).unwrap();
        cfg["compare"] = json!("yes");
        assert!(LabRun::from_json(&cfg.to_string())
            .unwrap_err()
            .contains("compare"));
    }

    #[test]
    fn live_controller_change_equals_native_set_controller_and_keeps_pins() {
        let mut cfg: Value = serde_json::from_str(&base()).unwrap();
        cfg["duration_s"] = json!(6.0);
        cfg["compare"] = Value::Bool(true);
        let mut lab = LabRun::from_json(&cfg.to_string()).unwrap();
        let e = lab.experiment().clone();
        let mut natives: Vec<Simulation> = [Law::Prc, Law::Dfc]
            .iter()
            .map(|&l| {
                let mut e = e.clone();
                e.controller.law = l;
                Simulation::new(&e).unwrap()
            })
            .collect();
        let mut done = 0;
        while done < 10_400 {
            done += lab.step(10_400 - done); // mid-step (the step is at 5 s); at most MAX_BATCH a call
        }
        for s in &mut natives {
            for _ in 0..10_400 {
                s.step();
            }
        }
        let mut c = serde_json::to_value(&e.controller).unwrap();
        c["dob_bandwidth_rad_s"] = json!(250.0);
        c["torque_limit_nm"] = json!(0.04);
        c["law"] = json!("dfc"); // ignored: twins keep their law
        lab.set_controller_json(&c.to_string()).unwrap();
        assert_eq!(lab.changes()[0].at_sample, 10_400);
        for (s, l) in natives.iter_mut().zip([Law::Prc, Law::Dfc]) {
            let mut cc: sea_core::ControllerConfig = serde_json::from_value(c.clone()).unwrap();
            cc.law = l;
            s.set_controller(&cc).unwrap();
        }
        lab.step(300);
        let t = LabRun::field_index("u").unwrap();
        for (i, s) in natives.iter_mut().enumerate() {
            let mut last = [0.0; NF];
            for _ in 0..300 {
                last = s.step().values();
            }
            assert_eq!(lab.last(i)[t].to_bits(), last[t].to_bits());
            assert_eq!(bits(&lab.last(i)), bits(&last));
        }
        // and the change matters: the same twin without it ends elsewhere
        let mut plain = e.clone();
        plain.controller.law = Law::Prc;
        let mut plain = Simulation::new(&plain).unwrap();
        let mut last = [0.0; NF];
        for _ in 0..10_700 {
            last = plain.step().values();
        }
        assert_eq!(lab.last(0)[0], last[0], "same sample time");
        let u = LabRun::field_index("u").unwrap();
        assert_ne!(lab.last(0)[u], last[u]);
        assert_eq!(lab.experiment().controller.dob_bandwidth_rad_s, 250.0);
        // refused: nothing changes
        c["poles"][0] = json!(3.0);
        let err = lab.set_controller_json(&c.to_string()).unwrap_err();
        assert!(err.contains("controller.poles[0]"), "{err}");
        assert_eq!(lab.changes().len(), 1);
        // sweep twins keep their bandwidth
        let mut cfg: Value =
            serde_json::from_str(crate::load::builtin_source("fig5").unwrap()).unwrap();
        cfg["sweep_twins"] = Value::Bool(true);
        let mut sw = LabRun::from_json(&cfg.to_string()).unwrap();
        sw.step(10);
        let mut c = serde_json::to_value(&sw.experiment().controller).unwrap();
        c["torque_limit_nm"] = json!(0.05);
        sw.set_controller_json(&c.to_string()).unwrap();
        let gs: Vec<f64> = sw
            .twins()
            .iter()
            .map(|t| t.sim.controller().config().dob_bandwidth_rad_s)
            .collect();
        assert_eq!(gs, [50.0, 100.0, 200.0, 400.0, 700.0]);
        let mut r = serde_json::to_value(&sw.experiment().reference).unwrap();
        r["kind"] = json!("nope");
        assert!(sw
            .set_reference_json(&r.to_string())
            .unwrap_err()
            .contains("reference"));
    }

    #[test]
    fn history_is_a_bounded_ring_and_the_csv_chunks_make_the_whole_file() {
        let mut cfg: Value = serde_json::from_str(&base()).unwrap();
        cfg["compare"] = Value::Bool(true);
        cfg["duration_s"] = json!(1.0);
        cfg["history_s"] = json!(0.1); // 200 rows per twin
        let mut lab = LabRun::from_json(&cfg.to_string()).unwrap();
        let mut all = Vec::new();
        while lab.step(37) > 0 {
            all.extend_from_slice(lab.batch(0));
        }
        assert_eq!(lab.history_rows(0), 200);
        assert_eq!(lab.dropped(0), 1800);
        assert_eq!(
            lab.history_bytes(0),
            200 * HF * 8,
            "allocated once, never grown"
        );
        // the ring holds exactly the last 200 samples, oldest first
        for k in 0..200 {
            assert_eq!(
                bits(lab.history_row(0, k)),
                bits(&all[(1800 + k) * NF..(1800 + k) * NF + HF])
            );
        }
        let whole = lab.csv(0);
        let mut chunks = String::new();
        let mut from = 0;
        loop {
            let c = lab.csv_chunk(0, from, 33);
            if c.is_empty() {
                break;
            }
            chunks.push_str(&c);
            from += 33;
        }
        assert_eq!(whole, chunks);
        assert_eq!(whole.lines().count(), 201);
        let first: f64 = whole
            .lines()
            .nth(1)
            .unwrap()
            .split(',')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(first, 1800.0 * 0.0005);
    }

    #[test]
    fn history_stays_within_the_byte_budget_for_every_shape() {
        for (key, twins) in [("compare", 2usize), ("sweep_twins", 5), ("", 1)] {
            let mut cfg: Value =
                serde_json::from_str(crate::load::builtin_source("fig5").unwrap()).unwrap();
            if !key.is_empty() {
                cfg[key] = Value::Bool(true);
            }
            cfg["endless"] = Value::Bool(true);
            cfg["history_s"] = json!(1e9);
            let lab = LabRun::from_json(&cfg.to_string()).unwrap();
            assert_eq!(lab.twins().len(), twins);
            let bytes: usize = (0..twins).map(|i| lab.history_bytes(i)).sum();
            assert!(bytes <= MAX_HISTORY_BYTES, "{key}: {bytes} bytes");
            assert!(
                bytes > MAX_HISTORY_BYTES - twins * HF * 8,
                "{key}: the budget is used"
            );
        }
    }

    #[test]
    fn an_endless_lab_runs_past_its_duration_with_the_metrics_of_the_duration() {
        let mut cfg: Value = serde_json::from_str(&base()).unwrap();
        cfg["duration_s"] = json!(0.5);
        let mut plain = LabRun::from_json(&cfg.to_string()).unwrap();
        while plain.step(4096) > 0 {}
        cfg["endless"] = Value::Bool(true);
        let mut free = LabRun::from_json(&cfg.to_string()).unwrap();
        for _ in 0..3 {
            assert_eq!(free.step(1000), 1000);
        }
        assert!(!free.done());
        assert_eq!(free.samples_done(), 3000);
        assert_eq!(free.metrics_json(), plain.metrics_json());
        cfg["endless"] = json!("yes");
        assert!(LabRun::from_json(&cfg.to_string())
            .unwrap_err()
            .contains("endless"));
    }

    #[test]
    fn run_stops_at_the_duration_and_analysis_answers() {
        let mut cfg: Value = serde_json::from_str(&base()).unwrap();
        cfg["duration_s"] = json!(0.01);
        let mut lab = LabRun::from_json(&cfg.to_string()).unwrap();
        assert_eq!(lab.step(1000), 20);
        assert!(lab.done());
        assert_eq!(lab.step(10), 0);
        let a: Value =
            serde_json::from_str(&analysis_json(lab.experiment(), true).unwrap()).unwrap();
        assert!(a["spectral_radius"].as_f64().unwrap() > 0.0);
        assert_eq!(a["gain"].as_array().unwrap().len(), 4);
        assert!(a["max_stable_bandwidth"]["max_stable"].as_f64().unwrap() > 0.0);
        // Without the scan: the same verdict and loop, no bandwidth range.
        let q: Value =
            serde_json::from_str(&analysis_json(lab.experiment(), false).unwrap()).unwrap();
        assert!(q["max_stable_bandwidth"].is_null());
        for k in ["spectral_radius", "stable", "gain", "closed_loop_poles"] {
            assert_eq!(q[k], a[k], "{k}");
        }
    }
}
