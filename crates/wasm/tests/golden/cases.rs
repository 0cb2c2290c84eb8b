// The wasm-vs-native golden cases, shared by build.rs (runs them natively on the host) and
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
}

/// The cases.
const CASES: &[Case] = &[
    // Step at 5 s, friction, encoders, the hand from 11 s cut off; a user push at 5.5 s.
    Case { name: "fig4", scenario: "fig4", duration_s: 6.0, compare: true, pushes: &[(11_000, 3e-3, 0.2)] },
    // Force mode in contact (sponge then metal).
    Case { name: "fig7", scenario: "fig7", duration_s: 4.0, compare: false, pushes: &[] },
    // Sine tracking with a weight.
    Case { name: "fig6", scenario: "fig6-5hz", duration_s: 3.0, compare: false, pushes: &[(1_000, -2e-3, 0.1)] },
];

/// Telemetry fields per sample.
const FIELD_COUNT: usize = 23;

/// Twin labels of a case.
fn laws(c: &Case, own: &str) -> Vec<String> {
    if c.compare { vec!["prc".into(), "dfc".into()] } else { vec![own.to_string()] }
}
