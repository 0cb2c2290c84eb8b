//! Native per-sample cost of the lab, to compare with the same code in wasm
//! (`scripts/bench-web.sh` runs both). `cargo run --release -p sea-wasm --example bench`.

use sea_wasm::lab::LabRun;
use std::time::Instant;

fn main() {
    let fig4 = sea_wasm::load::builtin_source("fig4").expect("fig4");
    let mut out = Vec::new();
    for compare in [false, true] {
        let mut v: serde_json::Value = serde_json::from_str(fig4).expect("json");
        v["compare"] = compare.into();
        let cfg = v.to_string();
        let mut best = f64::INFINITY;
        for _ in 0..3 {
            let mut lab = LabRun::from_json(&cfg).expect("lab");
            let t = Instant::now();
            while lab.step(1000) > 0 {}
            let us = t.elapsed().as_secs_f64() * 1e6 / lab.total_samples() as f64;
            best = best.min(us);
        }
        out.push(format!(
            "\"{}\": {best:.3}",
            if compare {
                "prc_and_dfc_us_per_sample"
            } else {
                "prc_us_per_sample"
            }
        ));
    }
    println!(
        "{{\"target\": \"native\", \"scenario\": \"fig4\", {}}}",
        out.join(", ")
    );
}
