//! The native side of the wasm-vs-native goldens: runs the golden cases of tests/golden/cases.rs,
//! the map golden and the Monte Carlo study of tests/mc/case.rs natively with sea-core, and writes
//! their telemetry (little-endian f64) and map files into the directory given as the argument.
//! `tests/web.rs` (in headless Chromium) includes them from `SEA_WASM_GOLDEN_DIR` at compile time
//! and compares the browser's runs bit for bit. scripts/test-web.sh runs both:
//!
//! ```text
//! cargo run -p sea-wasm --example wasm_goldens -- target/wasm-golden
//! SEA_WASM_GOLDEN_DIR=$PWD/target/wasm-golden cargo test -p sea-wasm --target wasm32-unknown-unknown
//! ```
//!
//! A test step rather than a build script, so that building the page computes nothing.

use std::io::Write;

include!("../tests/golden/cases.rs");
include!("../tests/mc/case.rs");

fn main() {
    let Some(dir) = std::env::args_os().nth(1) else {
        eprintln!("usage: wasm_goldens OUT_DIR");
        std::process::exit(2);
    };
    let out = std::path::PathBuf::from(dir);
    std::fs::create_dir_all(&out).expect("create the output directory");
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
    let summary = map_file::summary_text(
        &Study::MonteCarlo(spec),
        sea_core::map::reference_span(&e),
        &cells,
        "rms_error",
    );
    std::fs::write(out.join("mc_summary.txt"), summary).expect("write mc summary");
}
