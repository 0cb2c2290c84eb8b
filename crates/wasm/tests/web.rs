//! In the browser (headless Chromium): the wasm build gives the telemetry of the native build
//! bit for bit (goldens computed natively by examples/wasm_goldens.rs), and the JS-facing API
//! refuses bad configs with messages. Run as scripts/test-web.sh does: `cargo run -p sea-wasm
//! --example wasm_goldens -- DIR`, then `SEA_WASM_GOLDEN_DIR=DIR cargo test -p sea-wasm --target
//! wasm32-unknown-unknown` (runner in .cargo/config.toml).
#![cfg(target_arch = "wasm32")]

use sea_wasm::map::MapJob;
use sea_wasm::{analyze, fields, scenario, scenarios, validate, Lab};
use serde_json::Value;
use wasm_bindgen::{JsCast, JsValue};
use wasm_bindgen_test::*;

wasm_bindgen_test_configure!(run_in_browser);

include!("golden/cases.rs");
include!("mc/case.rs");

fn golden(name: &str, law: &str) -> &'static [u8] {
    macro_rules! g {
        ($($n:literal / $l:literal),*) => {
            match (name, law) {
                $(($n, $l) => include_bytes!(concat!(env!("SEA_WASM_GOLDEN_DIR", "SEA_WASM_GOLDEN_DIR: the native goldens (scripts/test-web.sh: cargo run -p sea-wasm --example wasm_goldens -- DIR)"), "/golden_", $n, "_", $l, ".bin")).as_slice(),)*
                _ => panic!("no golden {name}/{law}"),
            }
        };
    }
    g!(
        "fig4" / "prc",
        "fig4" / "dfc",
        "fig7" / "prc",
        "fig6" / "prc",
        "live" / "prc",
        "live" / "dfc"
    )
}

fn message(e: impl Into<JsValue>) -> String {
    let v: JsValue = e.into();
    let e: js_sys::Error = v.dyn_into().expect("a JS Error");
    e.message().into()
}

fn config(c: &Case) -> String {
    let mut v: Value =
        serde_json::from_str(&scenario(c.scenario).map_err(message).unwrap()).unwrap();
    v["duration_s"] = c.duration_s.into();
    if c.compare {
        v["compare"] = true.into();
    }
    v.to_string()
}

#[wasm_bindgen_test]
fn wasm_telemetry_equals_native() {
    assert_eq!(fields().length() as usize, FIELD_COUNT);
    for c in CASES {
        let mut lab = Lab::new(&config(c)).map_err(message).unwrap();
        let labels: Vec<String> = lab.twins().iter().map(|v| v.as_string().unwrap()).collect();
        let own = labels[0].clone();
        assert_eq!(labels, laws(c, &own), "{}", c.name);
        let total = lab.total_samples() as u64;
        let mut got: Vec<Vec<f64>> = vec![Vec::new(); labels.len()];
        let mut done = 0u64;
        // Uneven chunks so that batching cannot matter; pushes at their exact sample.
        let mut chunk = 1u32;
        while done < total {
            let next_push = c
                .pushes
                .iter()
                .map(|p| p.0)
                .chain(c.live.iter().map(|l| l.0))
                .filter(|&a| a >= done)
                .min();
            for &(_, key, patch) in c.live.iter().filter(|l| l.0 == done) {
                // What the page does: the current settings object with the changed fields.
                let mut v: Value = serde_json::from_str(&lab.experiment()).unwrap();
                merge(&mut v[key], &serde_json::from_str(patch).unwrap());
                let json = v[key].to_string();
                if key == "controller" {
                    lab.set_controller(&json).map_err(message).unwrap();
                } else {
                    lab.set_reference(&json).map_err(message).unwrap();
                }
            }
            if let Some(&(_, torque, dur)) = c.pushes.iter().find(|p| p.0 == done) {
                lab.push(torque, dur).map_err(message).unwrap();
            }
            let mut n = chunk as u64;
            if let Some(a) = next_push.filter(|&a| a > done) {
                n = n.min(a - done);
            }
            let k = lab.step(n as u32) as u64;
            assert!(k > 0);
            for (i, l) in labels.iter().enumerate() {
                got[i].extend(lab.batch(l).map_err(message).unwrap().to_vec());
            }
            done += k;
            chunk = (chunk * 3 + 1) % 997 + 1;
        }
        assert!(lab.done());
        let changes: Value = serde_json::from_str(&lab.changes()).unwrap();
        assert_eq!(
            changes.as_array().unwrap().len(),
            c.live.len(),
            "{}",
            c.name
        );
        for (ch, l) in changes.as_array().unwrap().iter().zip(c.live) {
            assert_eq!(ch["at_sample"], l.0);
            assert_eq!(ch["what"], l.1);
        }
        for (i, l) in labels.iter().enumerate() {
            let g = golden(c.name, l);
            assert_eq!(g.len(), got[i].len() * 8, "{}/{l}: length", c.name);
            let native: Vec<f64> = g
                .chunks_exact(8)
                .map(|w| f64::from_le_bytes(w.try_into().unwrap()))
                .collect();
            let mut scale = [0f64; FIELD_COUNT];
            for (j, v) in native.iter().enumerate() {
                scale[j % FIELD_COUNT] = scale[j % FIELD_COUNT].max(v.abs());
            }
            let mut first = None;
            let mut worst = [0f64; FIELD_COUNT];
            for j in 0..native.len() {
                if native[j].to_bits() != got[i][j].to_bits() && first.is_none() {
                    first = Some(j / FIELD_COUNT);
                }
                let f = j % FIELD_COUNT;
                worst[f] = worst[f].max((native[j] - got[i][j]).abs() / scale[f].max(1e-300));
            }
            let (wf, wv) =
                worst
                    .iter()
                    .enumerate()
                    .fold((0, 0.0), |a, (f, &v)| if v > a.1 { (f, v) } else { a });
            let rows = native.len() / FIELD_COUNT;
            web_sys::console::log_1(
                &format!(
                    "{}/{l}: {} of {rows} samples bit-identical before the first difference; worst relative difference {wv:.2e} ({})",
                    c.name,
                    first.unwrap_or(rows),
                    sea_core::telemetry::NAMES[wf]
                )
                .into(),
            );
            // sea-core uses libm and fixed-size matrices, so nothing may differ, not even a bit.
            assert!(
                first.is_none(),
                "{}/{l}: sample {} differs from native (worst {wv:e} of scale, field {})",
                c.name,
                first.unwrap_or(0),
                sea_core::telemetry::NAMES[wf]
            );
        }
    }
}

#[wasm_bindgen_test]
fn bad_configs_throw_errors_with_the_field() {
    let fig4: Value = serde_json::from_str(&scenario("fig4").map_err(message).unwrap()).unwrap();
    let with = |f: &dyn Fn(&mut Value)| {
        let mut v = fig4.clone();
        f(&mut v);
        v.to_string()
    };
    let cases: Vec<(String, &str)> = vec![
        ("not json".into(), "JSON"),
        ("[1, 2]".into(), "object"),
        (
            with(&|v| v["controller"]["poles"][2] = 50.0.into()),
            "controller.poles[2]",
        ),
        (
            with(&|v| v["controller"]["dob_bandwidth_rad_s"] = (-1.0).into()),
            "dob_bandwidth_rad_s",
        ),
        (with(&|v| v["duration_s"] = "long".into()), "duration_s"),
        (with(&|v| v["controller"]["typo"] = 1.into()), "typo"),
        (with(&|v| v["compare"] = "yes".into()), "compare"),
        (with(&|v| v["sweep_twins"] = true.into()), "sweep"),
        (with(&|v| v["history_s"] = (-1.0).into()), "history_s"),
    ];
    for (cfg, needle) in cases {
        let e = message(
            Lab::new(&cfg)
                .err()
                .unwrap_or_else(|| panic!("accepted: {needle}")),
        );
        assert!(e.contains(needle), "message `{e}` should name `{needle}`");
        assert!(validate(&cfg).is_err());
        assert!(analyze(&cfg).is_err());
    }
    assert!(scenario("fig99").is_err());
    let mut lab = Lab::new(&fig4.to_string()).map_err(message).unwrap();
    assert!(message(lab.push(f64::NAN, 0.1).unwrap_err()).contains("torque"));
    assert!(message(lab.series("prc", "nope").unwrap_err()).contains("nope"));
    assert!(message(lab.series("dfc", "q2").unwrap_err()).contains("dfc"));
    // live changes: refused with the field named, nothing changed
    let ctl = fig4["controller"].clone();
    let bad: Vec<(Value, &str)> = vec![
        (
            {
                let mut c = ctl.clone();
                c["poles"][1] = 5.0.into();
                c
            },
            "controller.poles[1]",
        ),
        (
            {
                let mut c = ctl.clone();
                c["typo"] = 1.into();
                c
            },
            "typo",
        ),
        (
            {
                let mut c = ctl.clone();
                c["dob_bandwidth_rad_s"] = "fast".into();
                c
            },
            "dob_bandwidth_rad_s",
        ),
        (
            {
                let mut c = ctl.clone();
                c["ts_s"] = 1e-3.into();
                c
            },
            "ts_s",
        ),
        (Value::from(3), "object"),
    ];
    lab.step(100);
    let before = lab.experiment();
    for (c, needle) in bad {
        let e = message(lab.set_controller(&c.to_string()).unwrap_err());
        assert!(e.contains(needle), "message `{e}` should name `{needle}`");
    }
    let e = message(lab.set_reference("{\"kind\":\"sine\"}").unwrap_err());
    assert!(e.contains("reference"), "{e}");
    assert!(message(lab.set_controller("{").unwrap_err()).contains("JSON"));
    assert_eq!(lab.experiment(), before);
    assert_eq!(lab.changes(), "[]");
}

#[wasm_bindgen_test]
fn scenarios_metrics_and_analysis_answer() {
    let list: Value = serde_json::from_str(&scenarios()).unwrap();
    assert_eq!(Lab::scenarios_static(), scenarios());
    let names: Vec<&str> = list
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    for n in [
        "fig4", "fig5", "fig6-1hz", "fig6-5hz", "fig7", "fig8-1hz", "fig8-5hz",
    ] {
        assert!(names.contains(&n), "{n} in {names:?}");
    }
    let mut v: Value = serde_json::from_str(&scenario("fig4").map_err(message).unwrap()).unwrap();
    v["duration_s"] = 0.5.into();
    v["compare"] = true.into();
    let mut lab = Lab::new(&v.to_string()).map_err(message).unwrap();
    while lab.step(333) > 0 {}
    let m: Value = serde_json::from_str(&lab.metrics()).unwrap();
    assert_eq!(m["prc"]["samples"], 1000);
    assert_eq!(m["dfc"]["samples"], 1000);
    let a: Value = serde_json::from_str(&lab.analysis().map_err(message).unwrap()).unwrap();
    assert_eq!(a["stable"], true);
    assert!(a["max_stable_bandwidth"]["max_stable"].as_f64().unwrap() > 700.0);
    assert!(!a["closed_loop_poles"].as_array().unwrap().is_empty());
    let csv = lab.csv("dfc").map_err(message).unwrap();
    // one twin per bandwidth of the sweep
    let mut v: Value = serde_json::from_str(&scenario("fig7").map_err(message).unwrap()).unwrap();
    v["duration_s"] = 0.05.into();
    v["sweep_twins"] = true.into();
    let mut sw = Lab::new(&v.to_string()).map_err(message).unwrap();
    let labels: Vec<String> = sw.twins().iter().map(|x| x.as_string().unwrap()).collect();
    assert_eq!(labels, ["g100", "g200", "g350", "g500", "g750"]);
    assert_eq!(sw.step(1000), 100);
    let m: Value = serde_json::from_str(&sw.metrics()).unwrap();
    assert_eq!(m["g750"]["samples"], 100);
    assert_eq!(
        csv.lines().next().unwrap(),
        sea_core::telemetry::NAMES.join(",")
    );
    assert_eq!(csv.lines().count(), 1001);
}

/// The built-in scenario `name` as JSON, shortened to `duration_s` (the map cases).
fn shortened(name: &str, duration_s: f64) -> Value {
    let mut v: Value = serde_json::from_str(&scenario(name).map_err(message).unwrap()).unwrap();
    v["duration_s"] = duration_s.into();
    v
}

/// Every cell of `job` computed in chunks of `chunk`, last chunk first, as the page's workers
/// may return them (the order of computation must not matter): each cell's line, in cell
/// order, and its first value.
fn cells_last_chunk_first(job: &MapJob, chunk: usize) -> (Vec<String>, Vec<f64>) {
    let n = job.cell_count();
    let cols = job.columns().length() as usize;
    let mut lines = vec![String::new(); n];
    let mut first = vec![0.0; n];
    for from in (0..n).step_by(chunk).rev() {
        let to = (from + chunk).min(n);
        let c = job.compute(from, to).map_err(message).unwrap();
        assert_eq!(c.values.length() as usize, (to - from) * cols);
        for (k, l) in c.lines.split('\n').enumerate() {
            lines[from + k] = l.to_string();
            first[from + k] = c.values.get_index((k * cols) as u32);
        }
    }
    (lines, first)
}

#[wasm_bindgen_test]
fn map_cells_in_the_browser_equal_native_byte_for_byte() {
    let v = shortened(MAP_GOLDEN.scenario, MAP_GOLDEN.duration_s);
    let axes: Vec<Value> = MAP_GOLDEN
        .axes
        .iter()
        .map(|(f, a, b, n)| serde_json::json!({"factor": f, "from": a, "to": b, "n": n}))
        .collect();
    let spec = serde_json::json!({"axes": axes, "laws": ["prc", "dfc"]}).to_string();
    let job = MapJob::new(&v.to_string(), &spec).map_err(message).unwrap();
    let n = job.cell_count();
    assert_eq!(n, 12);
    // A grid cell's first value is its bounded flag (the run did not diverge).
    let (lines, stable) = cells_last_chunk_first(&job, 5);
    let text = job.file_text(&lines.join("\n"), true);
    assert_eq!(
        text,
        include_str!(concat!(env!("SEA_WASM_GOLDEN_DIR", "SEA_WASM_GOLDEN_DIR: the native goldens (scripts/test-web.sh: cargo run -p sea-wasm --example wasm_goldens -- DIR)"), "/map_golden.json")),
        "the browser's map file differs from the native one"
    );
    assert!(stable.iter().all(|s| *s == 0.0 || *s == 1.0));
    let x: Value =
        serde_json::from_str(&job.cell_experiment(11).map_err(message).unwrap()).unwrap();
    assert_eq!(x["controller"]["law"], "dfc");
    assert!(job.compute(0, n + 1).is_err());
    let bad = MapJob::new(&v.to_string(), r#"{"axes": [], "laws": ["prc"]}"#);
    assert!(message(bad.err().unwrap()).contains("map axes"));
    // The thrown Error carries the field at fault apart from its message.
    let bad = r#"{"axes": [{"factor": "mass", "from": 1, "to": 2, "n": 2}], "laws": ["prc"]}"#;
    let thrown: JsValue = MapJob::new(&v.to_string(), bad).err().unwrap().into();
    let field = js_sys::Reflect::get(&thrown, &"field".into()).unwrap();
    assert_eq!(field.as_string().as_deref(), Some("axes[0].factor"));
}

#[wasm_bindgen_test]
fn monte_carlo_cells_and_summary_in_the_browser_equal_native_byte_for_byte() {
    let v = shortened(MC_CASE.scenario, MC_CASE.duration_s);
    let dists: Vec<Value> = MC_CASE
        .dists
        .iter()
        .map(|(f, k, a, b)| serde_json::json!({"factor": f, "kind": k, "a": a, "b": b}))
        .collect();
    let spec = serde_json::json!({"monte_carlo": {"samples": MC_CASE.samples, "seed": MC_CASE.seed,
        "dists": dists}, "laws": ["prc", "dfc"]})
    .to_string();
    let job = MapJob::new(&v.to_string(), &spec).map_err(message).unwrap();
    let n = job.cell_count();
    assert_eq!(n, 2 * MC_CASE.samples);
    let lines = cells_last_chunk_first(&job, 4).0.join("\n");
    assert_eq!(
        job.file_text(&lines, true),
        include_str!(concat!(env!("SEA_WASM_GOLDEN_DIR", "SEA_WASM_GOLDEN_DIR: the native goldens (scripts/test-web.sh: cargo run -p sea-wasm --example wasm_goldens -- DIR)"), "/mc_golden.json")),
        "the browser's Monte Carlo file differs from the native one"
    );
    let sum: Value =
        serde_json::from_str(&job.summary(&lines, "rms_error").map_err(message).unwrap()).unwrap();
    assert_eq!(
        sum["text"].as_str().unwrap(),
        include_str!(concat!(env!("SEA_WASM_GOLDEN_DIR", "SEA_WASM_GOLDEN_DIR: the native goldens (scripts/test-web.sh: cargo run -p sea-wasm --example wasm_goldens -- DIR)"), "/mc_summary.txt")),
        "the browser's Monte Carlo summary differs from the native one"
    );
    // The opened file is the same study: its cells are the computed ones.
    let opened = MapJob::open_file(&job.file_text(&lines, true))
        .map_err(message)
        .unwrap();
    assert_eq!(opened.spec(), job.spec());
    assert_eq!(opened.opened().lines, lines);
}
