//! JSON of the design views, shared by `sea bode`/`sea locus --json` (CLI) and the page's design
//! view (sea-wasm), so both write a locus or a matrix the same way.

use sea_core::controller::Law;
use sea_core::locus::Locus;
use sea_core::nalgebra::DMatrix;
use sea_core::Experiment;
use serde_json::{json, Value};

/// `e` with its controller's law set to `law` (the same plant, observer and poles).
pub fn with_law(e: &Experiment, law: Law) -> Experiment {
    let mut e = e.clone();
    e.controller.law = law;
    e
}

/// A matrix as an array of rows.
pub fn matrix(m: &DMatrix<f64>) -> Value {
    Value::Array(
        (0..m.nrows())
            .map(|i| Value::Array((0..m.ncols()).map(|j| json!(m[(i, j)])).collect()))
            .collect(),
    )
}

/// A DOb root locus: `{points: [{g_rad_s, spectral_radius, <eigen_key>: [[re, im], ..]}],
/// crossings: [{g_rad_s, loses_stability}]}` (the CLI names the eigenvalues `eigenvalues`, the
/// page `z`).
pub fn locus(l: &Locus, eigen_key: &str) -> Value {
    let pts: Vec<Value> = l
        .points
        .iter()
        .map(|p| {
            let mut v = json!({"g_rad_s": p.g_rad_s, "spectral_radius": p.spectral_radius});
            v[eigen_key] = p.eigenvalues.iter().map(|z| json!([z.re, z.im])).collect();
            v
        })
        .collect();
    let cr: Vec<Value> = l
        .crossings
        .iter()
        .map(|c| json!({"g_rad_s": c.g_rad_s, "loses_stability": c.loses_stability}))
        .collect();
    json!({"points": pts, "crossings": cr})
}
