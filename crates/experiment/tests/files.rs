//! Experiment files: every scenario loads and runs, bad files name the field, round trip is
//! identity, and mutated inputs never panic the loader.

use sea_core::rng::Rng;
use sea_experiment::{builtin, builtin_names, builtin_source, from_json, to_json};

#[test]
fn every_scenario_file_loads_and_runs_stably() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios");
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert_eq!(
        files.len(),
        builtin_names().len(),
        "every file in scenarios/ is built in"
    );
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let e = from_json(&text).unwrap_or_else(|err| panic!("{}: {err}", f.display()));
        assert_eq!(
            builtin(&e.name).as_ref(),
            Some(&e),
            "{} is the built-in of that name",
            f.display()
        );
        let m = sea_core::sim::run(&e, |_| {}).unwrap();
        assert!(m.stable, "{} diverged", e.name);
        assert_eq!(m.samples, e.samples());
    }
}

#[test]
fn round_trip_is_identity() {
    for name in builtin_names() {
        let e = builtin(name).unwrap();
        let text = to_json(&e);
        let back = from_json(&text).unwrap();
        assert_eq!(back, e, "{name}");
        assert_eq!(to_json(&back), text, "{name}: serialisation is stable");
    }
}

/// One table of bad files: (edit applied to fig4, expected message).
#[test]
fn bad_files_name_the_field() {
    let base: serde_json::Value = serde_json::from_str(builtin_source("fig4").unwrap()).unwrap();
    type Edit = fn(&mut serde_json::Value);
    let cases: Vec<(Edit, &str)> = vec![
        (
            |v| v["controller"]["poles"][2] = 50.0.into(),
            "controller.poles[2]: must be negative, got 50",
        ),
        (
            |v| v["controller"]["poles"] = serde_json::json!([-1, -2, -3]),
            "controller.poles: must hold 4 poles, got 3",
        ),
        (
            |v| v["controller"]["poles"][0] = serde_json::json!({"re": -1, "im": 2}),
            "controller: complex poles must come in conjugate pairs",
        ),
        (
            |v| v["controller"]["dob_bandwidth_rad_s"] = (-5.0).into(),
            "controller.dob_bandwidth_rad_s: must be positive, got -5",
        ),
        (
            |v| v["controller"]["torque_limit_nm"] = 0.0.into(),
            "controller.torque_limit_nm: must be positive, got 0",
        ),
        (
            |v| v["controller"]["velocity"]["bandwidth_rad_s"] = 0.0.into(),
            "controller.velocity.bandwidth_rad_s: must be positive, got 0",
        ),
        (
            |v| v["duration_s"] = 0.0.into(),
            "duration_s: must be positive, got 0",
        ),
        (
            |v| v["duration_s"] = 1e6.into(),
            "duration_s: must be at most 3600, got 1000000",
        ),
        (
            |v| v["nominal"]["m1"] = (-1.0).into(),
            "nominal.m1: must be positive, got -1",
        ),
        (
            |v| v["plant"]["params"]["k"] = 0.0.into(),
            "plant.params.k: must be positive, got 0",
        ),
        (
            |v| v["plant"]["motor_friction"]["coulomb_nm"] = (-1e-3).into(),
            "plant.motor_friction.coulomb_nm: must not be negative, got -0.001",
        ),
        (
            |v| v["plant"]["substeps"] = 0.into(),
            "plant.substeps: must be 1..=1000, got 0",
        ),
        (
            |v| v["reference"]["prefilter_rad_s"] = 0.0.into(),
            "reference.prefilter_rad_s: must be positive, got 0",
        ),
        (
            |v| v["controller"]["poles"][1] = serde_json::json!({"re": 3, "im": 0}),
            "controller.poles[1]: must be negative, got 3",
        ),
        (
            |v| {
                v["reference"] = serde_json::json!({"kind": "staircase", "prefilter_rad_s": 50,
                    "steps": [[0, 0.1], [0.5, 0.2], [0.5, 0.3]]})
            },
            "reference.steps[2].time_s: must increase, got 0.5",
        ),
        (
            |v| {
                let stair = serde_json::json!({"kind": "staircase", "prefilter_rad_s": 50,
                    "steps": [[-1, 0.1]]});
                v["reference"] = serde_json::json!({"kind": "sum",
                    "parts": [{"kind": "constant", "value": 0}, stair]})
            },
            "reference.parts[1].steps[0].time_s: must not be negative, got -1",
        ),
        (
            |v| v["disturbances"][0]["profile"]["t1_s"] = 1.0.into(),
            "disturbances[0].profile.t1_s: must be after t0_s, got 1",
        ),
        (
            |v| v["windows"][1]["t1_s"] = 0.0.into(),
            "windows[1]: needs 0 <= t0_s < t1_s, got [11, 0]",
        ),
        (
            |v| v["controller"]["polse"] = 1.into(),
            "controller.polse: unknown field `polse`",
        ),
        (
            |v| v["controller"]["law"] = "pid".into(),
            "controller.law: unknown variant `pid`",
        ),
        (
            |v| v["reference"]["kind"] = "square".into(),
            "reference.kind: unknown variant `square`",
        ),
        (
            |v| v["controller"]["dob_bandwidth_rad_s"] = "fast".into(),
            "controller.dob_bandwidth_rad_s: invalid type: string \"fast\", expected f64",
        ),
        (
            |v| {
                v.as_object_mut().unwrap().remove("controller");
            },
            ".: missing field `controller`",
        ),
    ];
    for (edit, want) in cases {
        let mut v = base.clone();
        edit(&mut v);
        let err = from_json(&v.to_string()).unwrap_err().to_string();
        assert!(err.starts_with(want), "want {want:?}\n got {err:?}");
    }
    assert!(from_json("not json")
        .unwrap_err()
        .to_string()
        .starts_with(".: expected ident"));
    let big = " ".repeat(sea_experiment::MAX_FILE_BYTES + 1);
    assert!(from_json(&big).unwrap_err().to_string().contains("at most"));
}

/// Mutation fuzzing with a fixed seed: byte flips, deletions and splices of the scenario files
/// must give `Ok` or `Err`, never a panic, and anything accepted must build a simulation.
#[test]
fn mutated_inputs_never_panic() {
    let mut rng = Rng::new(42);
    let sources: Vec<&str> = builtin_names()
        .iter()
        .map(|n| builtin_source(n).unwrap())
        .collect();
    let junk: &[&[u8]] = &[
        b"-",
        b"1e309",
        b"NaN",
        b"null",
        b"[]",
        b"{}",
        b"\"",
        b"0",
        b"-0.0",
        b"1e-320",
        b"99999999999999999999",
    ];
    let mut accepted = 0;
    for i in 0..3000 {
        let src = sources[i % sources.len()].as_bytes();
        let mut b = src.to_vec();
        for _ in 0..1 + rng.next_u64() % 3 {
            let pos = (rng.next_u64() as usize) % b.len();
            match rng.next_u64() % 3 {
                0 => b[pos] = (rng.next_u64() % 128) as u8,
                1 => {
                    let end = (pos + (rng.next_u64() % 8) as usize).min(b.len());
                    b.drain(pos..end);
                }
                _ => {
                    let j = junk[(rng.next_u64() as usize) % junk.len()];
                    b.splice(pos..pos, j.iter().copied());
                }
            }
            if b.is_empty() {
                b.push(b'{');
            }
        }
        let text = String::from_utf8_lossy(&b);
        if let Ok(e) = from_json(&text) {
            accepted += 1;
            sea_core::Simulation::new(&e).expect("a validated experiment builds");
        }
    }
    assert!(
        accepted > 0,
        "some mutations (e.g. in numbers or text) stay valid"
    );
}
