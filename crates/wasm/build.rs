//! Runs the golden cases natively on the build host (tests/golden/cases.rs) with sea-core's
//! `Simulation`, and writes their telemetry as little-endian f64 to OUT_DIR; the wasm tests compare
//! the browser's run against these bit for bit.

use std::io::Write;

include!("tests/golden/cases.rs");
include!("tests/mc/case.rs");

fn main() {
    println!("cargo:rerun-if-changed=tests/golden/cases.rs");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=tests/mc/case.rs");
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR"));
    for c in CASES {
        let mut e = sea_experiment::builtin(c.scenario).expect("golden scenario exists");
        e.duration_s = c.duration_s;
        for law in laws(c, e.controller.law.name()) {
            let mut e = e.clone();
            e.controller.law = if law == "dfc" {
                sea_core::Law::Dfc
            } else {
                sea_core::Law::Prc
            };
            let mut sim = sea_core::Simulation::new(&e).expect("golden scenario builds");
            let n = e.samples();
            let mut bytes = Vec::with_capacity(n as usize * FIELD_COUNT * 8);
            let mut cur = e.clone();
            for k in 0..n {
                for &(at, key, patch) in c.live {
                    if at == k {
                        let mut v: serde_json::Value =
                            serde_json::from_str(&sea_experiment::to_json(&cur)).expect("json");
                        merge(&mut v[key], &serde_json::from_str(patch).expect("patch"));
                        cur = sea_experiment::from_json(&v.to_string()).expect("live change valid");
                        if key == "controller" {
                            if c.compare {
                                cur.controller.law = e.controller.law;
                            }
                            sim.set_controller(&cur.controller).expect("set_controller");
                        } else {
                            sim.set_reference(&cur.reference).expect("set_reference");
                        }
                    }
                }
                for &(at, torque, dur) in c.pushes {
                    if at == k {
                        sim.push_link(torque, dur).expect("push");
                    }
                }
                for v in sim.step().values() {
                    bytes.extend_from_slice(&v.to_le_bytes());
                }
            }
            let p = out.join(format!("golden_{}_{}.bin", c.name, law));
            std::fs::File::create(&p)
                .and_then(|mut f| f.write_all(&bytes))
                .expect("write golden");
        }
    }
    map_golden(&out);
    mc_golden(&out);
}

/// The robustness map of [`MAP_GOLDEN`] computed natively, as the `sea map --out` file.
fn map_golden(out: &std::path::Path) {
    use sea_core::map::{grid, Axis, Factor, GridSpec};
    let mut e = sea_experiment::builtin(MAP_GOLDEN.scenario).expect("map golden scenario");
    e.duration_s = MAP_GOLDEN.duration_s;
    let axes = MAP_GOLDEN
        .axes
        .iter()
        .map(|&(f, a, b, n)| {
            Axis::linspace(Factor::parse(f).expect("factor"), a, b, n).expect("axis")
        })
        .collect();
    let spec = GridSpec {
        axes,
        laws: vec![sea_core::Law::Prc, sea_core::Law::Dfc],
    };
    let lines: Vec<String> = grid(&e, &spec)
        .expect("map golden runs")
        .iter()
        .map(sea_experiment::map_file::cell_line)
        .collect();
    let header = sea_experiment::map_file::grid_header(&e, &spec);
    std::fs::write(
        out.join("map_golden.json"),
        sea_experiment::map_file::text(&header, None, true, &lines),
    )
    .expect("write map golden");
}

/// The Monte Carlo study of [`MC_CASE`] computed natively: the `sea map --out` file
/// (`mc_golden.json`) and the summary `sea map` prints for rms_error (`mc_summary.txt`).
fn mc_golden(out: &std::path::Path) {
    use sea_core::map::{monte_carlo_cell, Dist, Factor, MonteCarloSpec};
    use sea_experiment::map_file::{self, Study};
    let mut e = sea_experiment::builtin(MC_CASE.scenario).expect("mc scenario");
    e.duration_s = MC_CASE.duration_s;
    let factors = MC_CASE
        .dists
        .iter()
        .map(|&(f, kind, a, b)| {
            let d = Dist::from_kind(kind, a, b).expect("distribution kind");
            (Factor::parse(f).expect("factor"), d)
        })
        .collect();
    let spec = MonteCarloSpec {
        samples: MC_CASE.samples,
        seed: MC_CASE.seed,
        factors,
        laws: vec![sea_core::Law::Prc, sea_core::Law::Dfc],
    };
    let cells: Vec<_> = (0..spec.cell_count())
        .map(|i| monte_carlo_cell(&e, &spec, i).expect("mc cell runs"))
        .collect();
    let lines: Vec<String> = cells.iter().map(map_file::cell_line).collect();
    let header = map_file::monte_carlo_header(&e, &spec);
    std::fs::write(
        out.join("mc_golden.json"),
        map_file::text(&header, None, true, &lines),
    )
    .expect("write mc golden");
    let summary = map_file::summary_text(&Study::MonteCarlo(spec), &cells, "rms_error");
    std::fs::write(out.join("mc_summary.txt"), summary).expect("write mc summary");
}
