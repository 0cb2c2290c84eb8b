//! The `sea` binary end to end: outputs, CSV, and one-line errors with exit code 2.

use std::process::Command;

fn sea(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_sea"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn gains_prints_the_papers_k() {
    let (code, out, _) = sea(&["gains", "--poles=-100,-100,-100,-100"]);
    assert_eq!(code, 0);
    assert!(out.contains("K = [-0.1056 0.0007 0.1119 -0.0006]"), "{out}");
    let (code, out, _) = sea(&["gains", "--poles=-75,-75,-100,-100", "--json"]);
    assert_eq!(code, 0);
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    let k: Vec<f64> = j["K"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let printed = [-0.1345, 0.0006, 0.1380, -0.0006];
    for (a, b) in k.iter().zip(printed) {
        assert_eq!((a * 1e4).round() / 1e4, b);
    }
}

#[test]
fn run_writes_csv_and_json_metrics() {
    let dir = std::env::temp_dir().join(format!("sea-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("run.csv");
    let (code, out, err) = sea(&["run", "nominal", "--json", "--out", csv.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    for key in [
        "rms_error",
        "max_abs_error",
        "steady_state_error",
        "control_effort",
        "u_noise",
        "estimate_error_matched",
        "estimate_error_mismatched",
        "stable",
        "windows",
    ] {
        assert!(j.get(key).is_some(), "missing {key}: {out}");
    }
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), sea_core::telemetry::NAMES.join(","));
    assert_eq!(lines.count(), 10_000, "5 s at 2 kHz");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_is_one_line_and_exit_code_2() {
    let dir = std::env::temp_dir().join(format!("sea-cli-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.json");
    let mut v: serde_json::Value =
        serde_json::from_str(sea_experiment::builtin_source("fig4").unwrap()).unwrap();
    v["controller"]["poles"][2] = 50.0.into();
    std::fs::write(&bad, v.to_string()).unwrap();
    let bad_s = bad.to_str().unwrap().to_string();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["run", "fig99"], "unknown scenario \"fig99\""),
        (
            vec!["gains", "--poles=50,-1,-1,-1"],
            "poles[0]: must be negative, got 50",
        ),
        (vec!["gains", "--poles=nan,-1,-1,-1"], "must be finite"),
        (
            vec!["run", "fig4", "--dob-bandwidth", "NaN"],
            "invalid value 'NaN' for '--dob-bandwidth <G>': must be finite",
        ),
        (
            vec!["run", "fig4", "--controller", "pid"],
            "expected prc or dfc",
        ),
        (
            vec!["check", "/nonexistent/file.json"],
            "cannot read /nonexistent/file.json",
        ),
        (
            vec!["check", &bad_s],
            "controller.poles[2]: must be negative, got 50",
        ),
        (
            vec!["run", "fig4", "--bogus"],
            "unexpected argument '--bogus' found",
        ),
        (vec!["frobnicate"], "unrecognized subcommand 'frobnicate'"),
        (
            vec!["run", "fig4", "--jsn"],
            "a similar argument exists: '--json'",
        ),
    ];
    for (args, want) in cases {
        let (code, out, err) = sea(&args);
        assert_eq!(code, 2, "{args:?}: {out}{err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: want {want:?} in {err:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn compare_and_stability_report() {
    let dir = std::env::temp_dir().join(format!("sea-cli-cmp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let svg = dir.join("fig.svg");
    let (code, out, err) = sea(&["compare", "nominal", "--plot", svg.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("PRC/DFC"), "{out}");
    assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
    let (code, out, _) = sea(&[
        "stability",
        "--observer",
        "paper",
        "--velocity-bandwidth",
        "300",
    ]);
    assert_eq!(code, 0);
    assert!(out.contains("largest stable DOb bandwidth: 184.6"), "{out}");
    let (code, out, _) = sea(&["scenarios"]);
    assert_eq!(code, 0);
    assert_eq!(out.lines().count(), sea_experiment::builtin_names().len());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn committed_schema_is_up_to_date() {
    let (code, out, _) = sea(&["schema"]);
    assert_eq!(code, 0);
    let committed = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../schema/experiment.schema.json"
    ))
    .unwrap();
    assert!(
        out == committed,
        "schema/experiment.schema.json is stale: run `cargo run -q -p sea-cli --bin sea -- schema > schema/experiment.schema.json`"
    );
}

#[test]
fn bode_and_locus_report_json_and_svg_and_refuse_bad_input() {
    let (code, out, err) = sea(&["bode", "fig4", "--json", "--points", "7", "--matrices"]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["frequencies_rad_s"].as_array().unwrap().len(), 7);
    let r = &j["responses"]["link_disturbance_to_error"];
    let (p, d) = (
        r["prc"]["magnitude"][0].as_f64().unwrap(),
        r["dfc"]["magnitude"][0].as_f64().unwrap(),
    );
    assert!(p < 0.01 * d, "PRC {p} vs DFC {d} at 1 rad/s");
    assert!(j["matrices"]["prc"]["M"].as_array().unwrap().len() > 4);
    let (code, out, err) = sea(&["locus", "fig4", "--json", "--law", "prc", "--points", "12"]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["prc"]["points"].as_array().unwrap().len(), 12);
    let g = j["prc"]["crossings"][0]["g_rad_s"].as_f64().unwrap();
    assert!((1000.0..1200.0).contains(&g), "crossing at {g}");
    let dir = std::env::temp_dir().join(format!("sea-cli-bode-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let svg = dir.join("bode.svg");
    let (code, _, err) = sea(&[
        "bode",
        "fig4",
        "--points",
        "20",
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    for bad in [
        &["bode", "fig4", "--to", "1e5"][..],
        &["bode", "fig4", "--law", "pid"],
        &["bode", "fig4", "--points", "1"],
        &["bode", "fig4", "--responses", "nope"],
        &["locus", "fig4", "--from", "0"],
        &["locus", "fig4", "--from", "100", "--to", "10"],
    ] {
        let (code, _, err) = sea(bad);
        assert_eq!(code, 2, "{bad:?}");
        assert_eq!(err.lines().count(), 1, "{bad:?}: {err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `sea identify` end to end: design a file, run it with `sea run --file`, fit the run, write the
/// fitted nominal into an experiment that `sea gains --file` uses.
#[test]
fn design_run_fit_and_use_the_fitted_nominal() {
    let dir = std::env::temp_dir().join(format!("sea-identify-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = |n: &str| dir.join(n).to_string_lossy().into_owned();
    let (design, csv, svg, fitted) = (p("ident.json"), p("run.csv"), p("ident.svg"), p("fit.json"));
    let (code, _, err) = sea(&["identify", "design", "--periods", "4", "--out", &design]);
    assert_eq!(code, 0, "{err}");
    let (code, out, _) = sea(&["check", &design]);
    assert_eq!(code, 0, "{out}");
    let (code, _, err) = sea(&["run", "--file", &design, "--out", &csv, "--json"]);
    assert_eq!(code, 0, "{err}");
    let (code, out, err) = sea(&[
        "identify",
        &csv,
        "--experiment",
        &design,
        "--json",
        "--plot",
        &svg,
        "--write",
        &fitted,
    ]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    // The designed file's truth plant (sea-ident's default_truth).
    let e: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&design).unwrap()).unwrap();
    for name in ["m1", "m2", "k"] {
        let truth = e["plant"]["params"][name].as_f64().unwrap();
        let v = j[name]["value"].as_f64().unwrap();
        let ci = j[name]["ci95"].as_array().unwrap();
        assert!((v / truth - 1.0).abs() < 0.02, "{name}: {v} vs {truth}");
        assert!(ci[0].as_f64().unwrap() < v && v < ci[1].as_f64().unwrap());
    }
    assert!(j["frf"]["points"].as_array().unwrap().len() > 20);
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    let f: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&fitted).unwrap()).unwrap();
    assert_eq!(f["nominal"]["m2"], j["m2"]["value"]);
    let (code, out, err) = sea(&["gains", "--poles=-100,-100,-100,-100", "--file", &fitted]);
    assert_eq!(code, 0, "{err}");
    assert!(
        !out.contains("K = [-0.1056 0.0007 0.1119 -0.0006]"),
        "{out}"
    );
    // Bad input: one-line errors, exit code 2.
    let (code, _, err) = sea(&["identify", &design]);
    assert_eq!(code, 2);
    assert!(err.starts_with("sea: error:"), "{err}");
    let (code, _, err) = sea(&["identify", &csv, "--experiment", &csv]);
    assert_eq!(code, 2, "{err}");
    let (code, _, err) = sea(&["identify", "design", "--link-range", "-1"]);
    assert_eq!(code, 2);
    assert!(err.contains("link_range_rad"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
