//! Identification in the browser (crate sea-ident): design the identification experiment for a
//! truth plant the user sets, run it on the simulator, fit it, and report fitted against true;
//! or fit a recorded run (CSV text, e.g. a rig run's recording) of a given experiment.
//!
//! ```js
//! import { identDesign, identSimulate, identCsv } from './pkg/sea_wasm.js';
//! const e = identDesign(JSON.stringify({ plant }));         // experiment JSON (a normal file)
//! const r = JSON.parse(identSimulate(e));                   // {report, truth, true_frf}
//! const f = JSON.parse(identCsv(csvText, e));               // report of a recorded run
//! ```

use crate::error::InputError;
use sea_core::plant::PlantConfig;
use sea_ident::design::{design, DesignSpec};
use sea_ident::report::{identify, Report};
use sea_ident::RunData;
use wasm_bindgen::prelude::*;

/// What the page may set for the identification experiment; everything else is the CLI's
/// default.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ExperimentIn {
    #[serde(default)]
    plant: Option<PlantConfig>,
    #[serde(default)]
    nominal: Option<sea_core::model::Params>,
    #[serde(default)]
    periods: Option<u32>,
    #[serde(default)]
    seed: Option<u64>,
}

/// Designs the identification experiment (JSON in: optional `plant`, `nominal`, `periods`,
/// `seed`); returns the experiment file's JSON. (The identification experiment, not the
/// controller design of [`crate::design`].)
pub fn experiment_json(json: &str) -> Result<String, InputError> {
    let d: ExperimentIn = serde_json::from_str(json).map_err(InputError::whole)?;
    let mut s = DesignSpec::default();
    if let Some(p) = d.plant {
        s.plant = p;
    }
    if let Some(n) = d.nominal {
        s.nominal = n;
    }
    if let Some(p) = d.periods {
        s.periods = p;
    }
    if let Some(seed) = d.seed {
        s.phase_seed = seed;
    }
    let e = design(&s).map_err(InputError::whole)?;
    Ok(sea_experiment::to_json(&e.experiment))
}

/// The truth of the simulated plant in the report's terms.
#[derive(serde::Serialize)]
struct Truth {
    m1: f64,
    m2: f64,
    k: f64,
    b1: f64,
    b2: f64,
    coulomb1_nm: f64,
    coulomb2_nm: f64,
}

#[derive(serde::Serialize)]
struct Simulated {
    report: Report,
    truth: Truth,
    /// The true plant's linear response at every FRF frequency: `[f_hz, q1 re, q1 im, q2 re, q2 im]`.
    true_frf: Vec<[f64; 5]>,
}

/// Runs the identification experiment `json` on its truth plant and fits it.
pub fn simulate_json(json: &str) -> Result<String, InputError> {
    let e = sea_experiment::from_json(json)?;
    let mut run = RunData {
        ts_s: e.controller.ts_s,
        ..RunData::default()
    };
    let m = sea_core::sim::run(&e, |s| run.push(s.u, s.q1_meas, s.q2_meas))?;
    if !m.stable {
        return Err(InputError::whole(
            "the identification run diverged (lower the link range or check the plant)",
        ));
    }
    let (fit, frf) = identify(&run, Some(&e)).map_err(InputError::whole)?;
    let report = Report::new(&fit, frf.as_ref(), run.ts_s).map_err(InputError::whole)?;
    let p = &e.plant;
    let mut true_frf = Vec::new();
    for pt in report.frf.iter().flat_map(|r| &r.points) {
        let (a, b) = sea_ident::frf::model(&p.params, run.ts_s, pt.measured.f_hz)
            .map_err(InputError::whole)?;
        true_frf.push([pt.measured.f_hz, a[0], a[1], b[0], b[1]]);
    }
    let out = Simulated {
        truth: Truth {
            m1: p.params.m1,
            m2: p.params.m2,
            k: p.params.k,
            b1: p.params.b1,
            b2: p.params.b2,
            coulomb1_nm: p.motor_friction.coulomb_nm,
            coulomb2_nm: p.link_friction.coulomb_nm,
        },
        report,
        true_frf,
    };
    serde_json::to_string(&out).map_err(InputError::whole)
}

/// Fits a recorded run (CSV text) of the experiment `experiment_json` (empty: no experiment).
pub fn csv_json(csv: &str, experiment_json: &str) -> Result<String, InputError> {
    let run = sea_ident::csv::parse(csv).map_err(|e| InputError::at("csv", e))?;
    let e = if experiment_json.trim().is_empty() {
        None
    } else {
        Some(sea_experiment::from_json(experiment_json)?)
    };
    let (fit, frf) = identify(&run, e.as_ref()).map_err(InputError::whole)?;
    let report = Report::new(&fit, frf.as_ref(), run.ts_s).map_err(InputError::whole)?;
    serde_json::to_string(&report).map_err(InputError::whole)
}

/// `identDesign(json)`: the identification experiment, see [`experiment_json`].
#[wasm_bindgen(js_name = identDesign)]
pub fn ident_design(json: &str) -> Result<String, InputError> {
    crate::install_panic_hook();
    experiment_json(json)
}

/// `identSimulate(experimentJson)`: see [`simulate_json`].
#[wasm_bindgen(js_name = identSimulate)]
pub fn ident_simulate(json: &str) -> Result<String, InputError> {
    crate::install_panic_hook();
    simulate_json(json)
}

/// `identCsv(csvText, experimentJson)`: see [`csv_json`].
#[wasm_bindgen(js_name = identCsv)]
pub fn ident_csv(csv: &str, experiment_json: &str) -> Result<String, InputError> {
    crate::install_panic_hook();
    csv_json(csv, experiment_json)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn designs_simulates_and_fits_a_user_truth() {
        let mut plant = sea_ident::design::default_truth();
        plant.params.m2 = 5.0e-6;
        plant.params.k = 0.12;
        let req = serde_json::json!({"plant": plant_json(&plant), "periods": 3}).to_string();
        let e = experiment_json(&req).unwrap();
        let out: serde_json::Value = serde_json::from_str(&simulate_json(&e).unwrap()).unwrap();
        for n in ["m1", "m2", "k"] {
            let v = out["report"][n]["value"].as_f64().unwrap();
            let t = out["truth"][n].as_f64().unwrap();
            assert!((v / t - 1.0).abs() < 0.02, "{n}: {v} vs {t}");
        }
        assert_eq!(
            out["true_frf"].as_array().unwrap().len(),
            out["report"]["frf"]["points"].as_array().unwrap().len()
        );
        assert!(experiment_json(r#"{"bogus": 1}"#).is_err());
        assert!(simulate_json("{}").is_err());
        assert_eq!(csv_json("t,u\n", "").unwrap_err().field, "csv");
        let bad_e = e.replace("\"duration_s\": ", "\"duration_s\": -");
        assert_eq!(simulate_json(&bad_e).unwrap_err().field, "duration_s");
    }

    fn plant_json(p: &PlantConfig) -> serde_json::Value {
        serde_json::to_value(p).unwrap()
    }
}
