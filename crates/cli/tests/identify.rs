//! `sea identify` end to end: design a file, run it with `sea run --file`, fit the run, write the
//! fitted nominal into an experiment that `sea gains --file` uses.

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
