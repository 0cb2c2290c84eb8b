// The wasm-vs-native golden cases, shared by examples/wasm_goldens.rs (runs them natively) and
// tests/web.rs (runs them through the JS-facing `Lab` in the browser). Included with `include!`.

/// One golden case: a built-in scenario cut to `duration_s`, optionally as PRC/DFC twins, with
/// user pushes `(at_sample, torque_nm, duration_s)`.
struct Case {
    /// Case name.
    name: &'static str,
    /// Built-in scenario.
    scenario: &'static str,
    /// Run length, s.
    duration_s: f64,
    /// PRC and DFC twins.
    compare: bool,
    /// User pushes.
    pushes: &'static [(u64, f64, f64)],
    /// Live settings changes `(at_sample, key, patch)`: before sample `at_sample`, the experiment's
    /// `key` object (`"controller"` or `"reference"`) is merged with the JSON `patch` and applied to
    /// the running simulation (`Simulation::set_controller` / `set_reference`; twins keep their law).
    live: &'static [(u64, &'static str, &'static str)],
}

/// The cases.
const CASES: &[Case] = &[
    // Step at 5 s, friction, encoders, the hand from 11 s cut off; a user push at 5.5 s.
    Case { name: "fig4", scenario: "fig4", duration_s: 6.0, compare: true, pushes: &[(11_000, 3e-3, 0.2)], live: &[] },
    // Force mode in contact (sponge then metal).
    Case { name: "fig7", scenario: "fig7", duration_s: 4.0, compare: false, pushes: &[], live: &[] },
    // Sine tracking with a weight.
    Case { name: "fig6", scenario: "fig6-5hz", duration_s: 3.0, compare: false, pushes: &[(1_000, -2e-3, 0.1)], live: &[] },
    // fig4 as twins, settings changed mid-run: bandwidth and poles, then the observer and the
    // torque limit, then the reference (a bigger step, later).
    Case { name: "live", scenario: "fig4", duration_s: 7.0, compare: true, pushes: &[(9_000, 2e-3, 0.1)], live: &[
        (4_000, "controller", r#"{"dob_bandwidth_rad_s": 300.0, "poles": [-70.0, -70.0, -90.0, -90.0]}"#),
        (10_500, "controller", r#"{"observer": "paper", "torque_limit_nm": 0.05}"#),
        (12_001, "reference", r#"{"t0_s": 6.2, "amplitude": 0.8}"#),
    ] },
];

/// Telemetry fields per sample.
const FIELD_COUNT: usize = sea_core::telemetry::N;

/// Twin labels of a case.
fn laws(c: &Case, own: &str) -> Vec<String> {
    if c.compare { vec!["prc".into(), "dfc".into()] } else { vec![own.to_string()] }
}

/// JSON merge: every key of `patch` replaces the same key of `base` (objects merged recursively).
fn merge(base: &mut serde_json::Value, patch: &serde_json::Value) {
    match (base, patch) {
        (serde_json::Value::Object(b), serde_json::Value::Object(p)) => {
            for (k, v) in p {
                merge(b.entry(k.clone()).or_insert(serde_json::Value::Null), v);
            }
        }
        (b, p) => *b = p.clone(),
    }
}

/// A small robustness map (PRC and DFC), computed natively by examples/wasm_goldens.rs and through
/// the JS-facing `MapJob` in the browser: `(factor, from, to, n)` per axis as `sea map --axis`
/// takes them.
struct MapGolden {
    /// Built-in scenario.
    scenario: &'static str,
    /// Run length, s.
    duration_s: f64,
    /// Axes.
    axes: &'static [(&'static str, f64, f64, usize)],
}

/// The map golden.
const MAP_GOLDEN: MapGolden = MapGolden {
    scenario: "fig4",
    duration_s: 6.0,
    axes: &[("m2", 0.5, 2.0, 3), ("friction", 0.0625, 4.0, 2)],
};
