// A tiny Monte Carlo study shared by examples/wasm_goldens.rs (computed natively, written to the
// directory tests/web.rs includes from) and tests/web.rs (the same study through the wasm
// `MapJob` in headless Chromium): the browser's cells and summary must equal the native ones byte
// for byte. No number is pinned here but the study's inputs.

/// The inputs of one Monte Carlo study: `sea map SCENARIO --monte-carlo SAMPLES --seed SEED
/// --dist FACTOR=KIND:A:B ...` with the scenario shortened to `duration_s`.
#[allow(dead_code)]
struct McCase {
    scenario: &'static str,
    duration_s: f64,
    samples: usize,
    seed: u64,
    /// (factor, kind, a, b): kinds `uniform` (lo, hi), `normal` (mean, sd), `lognormal`
    /// (median, sigma).
    dists: &'static [(&'static str, &'static str, f64, f64)],
}

/// 3 draws of m2, k and friction, PRC and DFC: 6 runs of the first 6 s of fig4 (its step is at 5 s).
#[allow(dead_code)]
const MC_CASE: McCase = McCase {
    scenario: "fig4",
    duration_s: 6.0,
    samples: 3,
    seed: 20261215,
    dists: &[
        ("m2", "uniform", 0.7, 1.4),
        ("k", "normal", 1.0, 0.15),
        ("friction", "lognormal", 1.0, 0.5),
    ],
};
