//! A run against the offline simulation of its experiment, sample by sample and bit for bit:
//! what shows that the device, the link and the server changed nothing.

use sea_core::plant::counts_to_rad;
use sea_core::{Experiment, Simulation};
use sea_device_protocol::TelemetrySample;

/// Compares a controller-on-device run's telemetry with the offline simulation of `e`: every
/// sample, numbered from 0; the encoder counts converted to radians are the simulation's
/// quantised angles exactly; every other value equals `sent(offline value)` bit for bit (`sent`:
/// the identity for full telemetry, rounding to f32 for compact telemetry).
///
/// `Ok`: how many values differ from the unrounded offline ones (zero for full telemetry).
/// `Err`: the first difference, in words.
pub fn telemetry_vs_offline(
    e: &Experiment,
    got: &[TelemetrySample],
    sent: impl Fn(f64) -> f64,
) -> Result<usize, String> {
    if got.len() as u64 != e.samples() {
        return Err(format!("{} samples, expected {}", got.len(), e.samples()));
    }
    let mut sim = Simulation::new(e).map_err(|e| format!("offline simulation: {e}"))?;
    let cpr = [e.plant.motor_counts_per_rev, e.plant.link_counts_per_rev];
    let mut rounded = 0;
    for (k, s) in got.iter().enumerate() {
        let o = sim.step();
        if s.k != k as u64 {
            return Err(format!("sample {k} numbered {}", s.k));
        }
        for (name, got, want) in [
            ("q1", counts_to_rad(s.q1, cpr[0]), o.q1_meas),
            ("q2", counts_to_rad(s.q2, cpr[1]), o.q2_meas),
        ] {
            if got.to_bits() != want.to_bits() {
                return Err(format!(
                    "{name} at sample {k}: device {got:e}, offline {want:e}"
                ));
            }
        }
        for (name, got, want) in [
            ("u", s.u, o.u),
            ("u_ref", s.u_ref, o.u_ref),
            ("dq1_est", s.dq1_est, o.dq1_est),
            ("dq2_est", s.dq2_est, o.dq2_est),
            ("tau_m_hat", s.tau_m_hat, o.tau_m_hat),
            ("tau_mis_hat", s.tau_mis_hat, o.tau_mis_hat),
            ("q1_ref", s.q1_ref, o.q1_ref),
            ("q2_ref", s.q2_ref, o.q2_ref),
            ("flat", s.flat, o.y),
        ] {
            if got.to_bits() != sent(want).to_bits() {
                return Err(format!(
                    "{name} at sample {k}: device {got:e}, offline {want:e}"
                ));
            }
            rounded += usize::from(got != want);
        }
    }
    Ok(rounded)
}

/// Asserts that the rows a server recorded for a run of `e` (`header`: the CSV's column names)
/// are the offline simulation's: every sample, consecutive; the tracking error bit for bit;
/// the torque, estimates and references equal to `sent(offline value)` bit for bit (`sent` as in
/// [`telemetry_vs_offline`]); and the run moved the actuator.
pub fn assert_rows_match_offline(
    e: &Experiment,
    header: &[String],
    rows: &[Vec<f64>],
    sent: impl Fn(f64) -> f64,
) {
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    };
    assert_eq!(rows.len() as u64, e.samples(), "every sample recorded");
    let cs = col("seq");
    for w in rows.windows(2) {
        assert_eq!(w[1][cs], w[0][cs] + 1.0, "consecutive samples");
    }
    let mut sim = Simulation::new(e).unwrap();
    let (ce, cu) = (col("error"), col("u"));
    for (k, row) in rows.iter().enumerate() {
        let s = sim.step();
        let err = s.q2_meas - s.r;
        assert_eq!(
            row[ce].to_bits(),
            err.to_bits(),
            "error at sample {k}: {} vs {err}",
            row[ce]
        );
        for (name, want) in [
            ("u", s.u),
            ("dq1_est", s.dq1_est),
            ("dq2_est", s.dq2_est),
            ("q1_ref", s.q1_ref),
            ("q2_ref", s.q2_ref),
            ("u_ref", s.u_ref),
            ("tau_m_hat", s.tau_m_hat),
            ("tau_mis_hat", s.tau_mis_hat),
            ("y", s.y),
        ] {
            let got = row[col(name)];
            assert_eq!(
                got.to_bits(),
                sent(want).to_bits(),
                "{name} at sample {k}: {got} vs {want}"
            );
        }
    }
    assert!(
        rows.iter().any(|r| r[cu].abs() > 1e-3),
        "the run did something"
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn short() -> Experiment {
        let mut e = sea_experiment::builtin("fig4").unwrap();
        e.duration_s = 0.01;
        e
    }

    /// The offline run itself, as the device would send it, passes; one flipped bit fails.
    #[test]
    fn the_offline_run_matches_itself_and_a_flipped_bit_does_not() {
        let e = short();
        let mut sim = Simulation::new(&e).unwrap();
        let cpr = [e.plant.motor_counts_per_rev, e.plant.link_counts_per_rev];
        let to_counts = |q: f64, n: u32| sea_core::plant::rad_to_counts(q, n);
        let mut got: Vec<TelemetrySample> = (0..e.samples())
            .map(|k| {
                let o = sim.step();
                TelemetrySample {
                    k,
                    q1: to_counts(o.q1_meas, cpr[0]),
                    q2: to_counts(o.q2_meas, cpr[1]),
                    u: o.u,
                    u_ref: o.u_ref,
                    dq1_est: o.dq1_est,
                    dq2_est: o.dq2_est,
                    tau_m_hat: o.tau_m_hat,
                    tau_mis_hat: o.tau_mis_hat,
                    q1_ref: o.q1_ref,
                    q2_ref: o.q2_ref,
                    flat: o.y,
                    ..TelemetrySample::default()
                }
            })
            .collect();
        assert_eq!(telemetry_vs_offline(&e, &got, |x| x), Ok(0));
        let last = got.len() - 1;
        got[last].u = f64::from_bits(got[last].u.to_bits() ^ 1);
        let err = telemetry_vs_offline(&e, &got, |x| x).unwrap_err();
        assert!(err.starts_with(&format!("u at sample {last}")), "{err}");
        got.pop();
        assert!(
            telemetry_vs_offline(&e, &got, |x| x).is_err(),
            "a sample short"
        );
    }
}
