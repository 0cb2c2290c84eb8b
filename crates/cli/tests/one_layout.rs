//! One telemetry layout everywhere: the CSV of the same experiment from the CLI (`sea run --out`),
//! from the browser's lab (sea-wasm's `LabRun`, natively) and from the server's recorder has
//! the same header, `sea_core::telemetry::COLUMNS`; the CLI's and the lab's files are identical.

use std::process::Command;

#[test]
fn cli_wasm_and_server_csv_have_one_header() {
    let dir = std::env::temp_dir().join(format!("sea-cli-layout-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("run.csv");
    let out = Command::new(env!("CARGO_BIN_EXE_sea"))
        .args(["run", "nominal", "--out", csv.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cli = std::fs::read_to_string(&csv).unwrap();
    std::fs::remove_dir_all(&dir).ok();

    let e = sea_experiment::builtin("nominal").unwrap();
    let mut lab = sea_wasm::lab::LabRun::from_json(&sea_experiment::to_json(&e)).unwrap();
    while lab.step(4096) > 0 {}
    let wasm = lab.csv(0);

    let server = sea_server::run_files::csv_columns().join(",");
    let names = sea_core::telemetry::NAMES.join(",");
    let header = |t: &str| t.lines().next().unwrap().to_string();
    assert_eq!(header(&cli), names);
    assert_eq!(header(&wasm), names);
    assert_eq!(server, names);
    // the same experiment gives the same file, value for value
    assert_eq!(cli.lines().count(), 10_001);
    assert!(cli == wasm, "CLI and wasm CSV differ");
}

#[test]
fn mcap_run_holds_every_sample_of_the_csv() {
    let dir = std::env::temp_dir().join(format!("sea-cli-mcap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (csv, mcap) = (dir.join("run.csv"), dir.join("run.mcap"));
    for out in [&csv, &mcap] {
        let o = Command::new(env!("CARGO_BIN_EXE_sea"))
            .args(["run", "fig7", "--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (h, rows) = sea_telemetry::parse_csv(&std::fs::read_to_string(&csv).unwrap()).unwrap();
    let bytes = std::fs::read(&mcap).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    let (msgs, complete) = sea_telemetry::read_messages(&bytes).unwrap();
    assert!(complete, "finalised");
    let samples: Vec<_> = msgs
        .iter()
        .filter(|m| m.topic == sea_telemetry::TOPIC_SAMPLE)
        .collect();
    assert_eq!(samples.len(), rows.len(), "every sample");
    for (k, (m, r)) in samples.iter().zip(&rows).enumerate() {
        let got = sea_telemetry::parse_sample_json(&m.data).unwrap().values();
        for (i, name) in h.iter().enumerate() {
            assert_eq!(got[i].to_bits(), r[i].to_bits(), "sample {k} {name}");
        }
        assert_eq!(m.log_time_ns, (r[0] * 1e9).round() as u64);
    }
    let runs: Vec<serde_json::Value> = msgs
        .iter()
        .filter(|m| m.topic == sea_telemetry::TOPIC_RUN)
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[0]["event"], "start");
    assert_eq!(runs[0]["experiment"]["name"], "fig7");
    assert_eq!(runs[1]["samples"], rows.len());
    assert!(runs[1]["metrics"]["rms_error"].is_number());
}
