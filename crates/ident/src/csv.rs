//! Reads a run's CSV: any CSV of the one telemetry layout (`sea_core::telemetry::COLUMNS`: `sea
//! run --out` files, the page's downloads and sea-server's recordings) by the columns `t`, `u`,
//! `q1_meas`, `q2_meas`, and recordings of older servers (`q1`, `q2` were the encoder positions
//! there). Only the measured positions are used, never the simulator's true state.

use crate::{IdentError, RunData};

/// Largest accepted CSV, bytes (an hour at 2 kHz of the widest format is ~1.5 GB; identification
/// runs are seconds long).
pub const MAX_CSV_BYTES: usize = 256 << 20;

/// Parses a run CSV with a header line. The sample time is the median spacing of `t`.
pub fn parse(text: &str) -> Result<RunData, IdentError> {
    if text.len() > MAX_CSV_BYTES {
        return Err(IdentError::Data(format!(
            "CSV is {} bytes, at most {MAX_CSV_BYTES} accepted",
            text.len()
        )));
    }
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| IdentError::Data("empty CSV".into()))?
        .split(',')
        .map(str::trim)
        .collect();
    let col = |names: &[&str]| -> Result<usize, IdentError> {
        names
            .iter()
            .find_map(|n| header.iter().position(|h| h == n))
            .ok_or_else(|| IdentError::Data(format!("CSV has no column {}", names.join(" or "))))
    };
    // `q1`/`q2` only in recordings made before the one telemetry layout (encoder positions).
    let (it, iu, i1, i2) = (
        col(&["t"])?,
        col(&["u"])?,
        col(&["q1_meas", "q1"])?,
        col(&["q2_meas", "q2"])?,
    );
    let mut t = Vec::new();
    let mut run = RunData::default();
    for (n, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != header.len() {
            return Err(IdentError::Data(format!(
                "CSV line {}: {} fields, header has {}",
                n + 2,
                f.len(),
                header.len()
            )));
        }
        let num = |i: usize| -> Result<f64, IdentError> {
            f[i].trim().parse::<f64>().map_err(|_| {
                IdentError::Data(format!(
                    "CSV line {}: column {} is not a number: {:?}",
                    n + 2,
                    header[i],
                    f[i]
                ))
            })
        };
        t.push(num(it)?);
        run.push(num(iu)?, num(i1)?, num(i2)?);
    }
    if t.len() < 3 {
        return Err(IdentError::Data("CSV has fewer than 3 samples".into()));
    }
    let mut dt: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    dt.sort_by(f64::total_cmp);
    run.ts_s = dt[dt.len() / 2];
    let irregular = t
        .windows(2)
        .filter(|w| ((w[1] - w[0]) / run.ts_s - 1.0).abs() > 0.01)
        .count();
    if irregular > 0 {
        return Err(IdentError::Data(format!(
            "CSV time column is not uniformly sampled ({irregular} gaps differ from the median {} s by more than 1 %)",
            run.ts_s
        )));
    }
    run.validate()?;
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_both_formats_and_refuses_bad_ones() {
        let sim =
            "t,u,q1,q1_meas,q2,q2_meas\n0,0.1,9,1,9,2\n0.0005,0.2,9,1.5,9,2.5\n0.001,0.3,9,2,9,3\n";
        let r = parse(sim).unwrap();
        assert_eq!(r.q1, vec![1.0, 1.5, 2.0]);
        assert_eq!(r.q2, vec![2.0, 2.5, 3.0]);
        assert!((r.ts_s - 5e-4).abs() < 1e-15);
        let rig = "seq,t,q1,q2,u\n0,0,1,2,0.1\n1,0.0005,1,2,0.1\n2,0.001,1,2,0.1\n";
        assert_eq!(parse(rig).unwrap().u, vec![0.1; 3]);
        assert!(parse("t,u,q1\n0,0,0\n").is_err());
        assert!(parse("t,u,q1,q2\n0,0,0,0\n0.1,x,0,0\n0.2,0,0,0\n").is_err());
        assert!(parse("t,u,q1,q2\n0,0,0,0\n0.1,0,0,0\n0.5,0,0,0\n0.6,0,0,0\n").is_err());
        assert!(parse("t,u,q1,q2\n0,0,0,0\n0.1,NaN,0,0\n0.2,0,0,0\n").is_err());
    }
}
