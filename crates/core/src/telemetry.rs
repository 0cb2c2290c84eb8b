//! The one telemetry row: what every sample of every run records, wherever it runs (the CLI's
//! simulation, the browser's, the server's loop against a rig), and its one column list
//! ([`COLUMNS`]) used by every CSV, batch, MCAP channel and the page.
//!
//! Names say where a value comes from: `_meas` is a sensor reading, `_est` / `_hat` an estimate
//! the controller made, `_ref` a reference, `_true` the simulator's truth. True quantities exist
//! only in simulation; a row from a rig holds NaN there ("absent"), which a CSV writes as an empty
//! cell ([`write_csv_row`]). Likewise the rig's raw columns (`seq`, `t_gateway_us`,
//! `q1_counts`, `q2_counts`) are absent in simulation. So a CSV has the same header wherever it was made.
//!
//! The row is built by one function, [`Row::from_control`], from the measurement, the
//! controller's output and the reference; it owns the definition of the tracking error
//! ([`tracking_error`]). A simulation then adds its truth with [`Row::with_truth`]; its loop
//! does both in place with [`Row::set_simulated`] (the same control columns, one shared
//! function).

use crate::controller::{Measurement, Mode, Output};
use core::fmt;

/// Where a column's value comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// Time and sample number.
    Clock,
    /// A sensor reading (quantised encoder angles, raw counts).
    Measured,
    /// Computed by the controller from measurements (estimates, references, commands).
    Controller,
    /// The simulator's truth: absent (NaN, an empty CSV cell) on a rig.
    True,
    /// Raw values only a rig has (gateway clock, encoder counts): absent in simulation.
    Rig,
}

/// One column of the telemetry row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Column {
    /// Column name (CSV header, batch key, JSON field).
    pub name: &'static str,
    /// SI unit (`"rad | N m"` where it follows the control mode, `""` for counts and numbers).
    pub unit: &'static str,
    /// Where the value comes from.
    pub source: Source,
    /// One-line description.
    pub doc: &'static str,
}

const fn col(name: &'static str, unit: &'static str, source: Source, doc: &'static str) -> Column {
    Column {
        name,
        unit,
        source,
        doc,
    }
}

/// Number of telemetry columns.
pub const N: usize = 29;

/// The first `N_SIM` columns are those a simulation fills; the rest ([`Source::Rig`]) only a
/// rig has, so a simulation's history may keep just these (a test checks the order).
pub const N_SIM: usize = 25;

/// The telemetry columns, in the order of [`Row::values`] and of every CSV.
pub const COLUMNS: [Column; N] = [
    col("t", "s", Source::Clock, "run time (seq * ts outside a run)"),
    col("r", "rad | N m", Source::Controller, "reference: link angle q2_des (position mode) or spring force F_des (force mode)"),
    col("q1_meas", "rad", Source::Measured, "measured motor angle"),
    col("q2_meas", "rad", Source::Measured, "measured link angle"),
    col("dq1_est", "rad/s", Source::Controller, "motor velocity the controller used (its estimate, or the measured velocity if configured so)"),
    col("dq2_est", "rad/s", Source::Controller, "link velocity the controller used"),
    col("q1_ref", "rad", Source::Controller, "state reference of q1 (eq. 33)"),
    col("q2_ref", "rad", Source::Controller, "state reference of q2 (eq. 33)"),
    col("u", "N m", Source::Controller, "torque command after saturation"),
    col("u_ref", "N m", Source::Controller, "feed-forward torque (eq. 34)"),
    col("tau_m_hat", "N m", Source::Controller, "estimated matched disturbance"),
    col("tau_mis_hat", "N m", Source::Controller, "estimated mismatched disturbance"),
    col("spring_force_meas", "N m", Source::Measured, "spring force from the measurement, k (q1_meas - q2_meas)"),
    col("y", "rad", Source::Controller, "flat output"),
    col("error", "rad | N m", Source::Controller, "tracking error from the measurement: q2_meas - r or spring_force_meas - r"),
    col("q1_true", "rad", Source::True, "true motor angle"),
    col("dq1_true", "rad/s", Source::True, "true motor velocity"),
    col("q2_true", "rad", Source::True, "true link angle"),
    col("dq2_true", "rad/s", Source::True, "true link velocity"),
    col("tau_m_true", "N m", Source::True, "true matched disturbance"),
    col("tau_mis_true", "N m", Source::True, "true mismatched disturbance"),
    col("spring_force_true", "N m", Source::True, "true spring force"),
    col("ext_link_true", "N m", Source::True, "external torque on the link (disturbance profiles and pushes)"),
    col("contact_true", "N m", Source::True, "environment (contact) torque on the link"),
    col("error_true", "rad | N m", Source::True, "tracking error of the true state: q2_true - r or spring_force_true - r"),
    col("seq", "", Source::Rig, "the gateway's sample number (a simulation's is t / ts)"),
    col("t_gateway_us", "us", Source::Rig, "gateway clock at the measurement"),
    col("q1_counts", "", Source::Rig, "raw motor encoder counts"),
    col("q2_counts", "", Source::Rig, "raw link encoder counts"),
];

/// The column names of [`COLUMNS`], in order.
pub const NAMES: [&str; N] = {
    let mut n = [""; N];
    let mut i = 0;
    while i < N {
        n[i] = COLUMNS[i].name;
        i += 1;
    }
    n
};

/// Index of column `name` in [`COLUMNS`].
pub fn index(name: &str) -> Option<usize> {
    NAMES.iter().position(|n| *n == name)
}

/// The tracking error of a sample: `q2 - r` in position mode, `spring_force - r` in force mode
/// (rad or N m). The one definition: measured and true errors both come from here.
pub fn tracking_error(mode: Mode, q2: f64, spring_force: f64, r: f64) -> f64 {
    match mode {
        Mode::Position => q2 - r,
        Mode::Force => spring_force - r,
    }
}

/// The simulator's truth of one sample (all SI; see the `_true` columns of [`COLUMNS`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// True state `[q1, q1', q2, q2']` at the sample (rad, rad/s).
    pub x: [f64; 4],
    /// True matched disturbance, N m.
    pub tau_m: f64,
    /// True mismatched disturbance, N m.
    pub tau_mis: f64,
    /// True spring force, N m.
    pub spring_force: f64,
    /// External torque on the link, N m.
    pub ext_link: f64,
    /// Contact torque on the link, N m.
    pub contact: f64,
}

/// One telemetry row (SI units; each field's column in [`COLUMNS`] has its unit and source).
/// Absent values are NaN. Rows compare bit for bit (so absent equals absent, and determinism
/// tests compare exactly).
#[derive(Debug, Clone, Copy)]
#[allow(missing_docs)] // each field is documented by its entry in COLUMNS (same name)
pub struct Row {
    pub t: f64,
    pub r: f64,
    pub q1_meas: f64,
    pub q2_meas: f64,
    pub dq1_est: f64,
    pub dq2_est: f64,
    pub q1_ref: f64,
    pub q2_ref: f64,
    pub u: f64,
    pub u_ref: f64,
    pub tau_m_hat: f64,
    pub tau_mis_hat: f64,
    pub spring_force_meas: f64,
    pub y: f64,
    pub error: f64,
    pub q1_true: f64,
    pub dq1_true: f64,
    pub q2_true: f64,
    pub dq2_true: f64,
    pub tau_m_true: f64,
    pub tau_mis_true: f64,
    pub spring_force_true: f64,
    pub ext_link_true: f64,
    pub contact_true: f64,
    pub error_true: f64,
    pub seq: f64,
    pub t_gateway_us: f64,
    pub q1_counts: f64,
    pub q2_counts: f64,
}

impl PartialEq for Row {
    fn eq(&self, other: &Self) -> bool {
        self.values()
            .iter()
            .zip(other.values().iter())
            .all(|(a, b)| a.to_bits() == b.to_bits())
    }
}

impl Default for Row {
    /// Every value absent (NaN).
    fn default() -> Self {
        Self::from_values(&[f64::NAN; N])
    }
}

impl Row {
    /// A row of a sample with only a measurement (no controller ran): the measured columns
    /// and the spring force from them (`k_spring` in N m/rad); controller columns zero, true and
    /// raw rig columns absent.
    pub fn measured(t: f64, m: &Measurement, k_spring: f64) -> Self {
        let mut v = [0.0; N];
        for (x, c) in v.iter_mut().zip(COLUMNS.iter()) {
            if matches!(c.source, Source::True | Source::Rig) {
                *x = f64::NAN;
            }
        }
        let mut row = Self::from_values(&v);
        row.t = t;
        row.q1_meas = m.q1;
        row.q2_meas = m.q2;
        row.spring_force_meas = k_spring * (m.q1 - m.q2);
        row
    }

    /// The row of one control step: time `t` (s), the measurement the controller got, its output `out` and the reference value `r` (rad or N m, by `mode`).
    /// `u` is the command actually applied (the caller may have zeroed `out.u`). The tracking
    /// error is [`tracking_error`] of the measurement. True and raw rig columns are absent.
    pub fn from_control(t: f64, mode: Mode, m: &Measurement, out: &Output, u: f64, r: f64) -> Self {
        let mut row = Self::default();
        row.set_control_columns(t, mode, m, out, u, r);
        row
    }

    /// [`Row::from_control`] then [`Row::set_truth`], written into this row field by field (a
    /// simulation's loop: no row is built and then copied; every column is written).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn set_simulated(
        &mut self,
        t: f64,
        mode: Mode,
        m: &Measurement,
        out: &Output,
        u: f64,
        r: f64,
        tr: &Truth,
    ) {
        self.set_control_columns(t, mode, m, out, u, r);
        self.seq = f64::NAN;
        self.t_gateway_us = f64::NAN;
        self.q1_counts = f64::NAN;
        self.q2_counts = f64::NAN;
        self.set_truth(mode, tr);
    }

    /// The columns [`Row::from_control`] fills.
    #[inline]
    fn set_control_columns(
        &mut self,
        t: f64,
        mode: Mode,
        m: &Measurement,
        out: &Output,
        u: f64,
        r: f64,
    ) {
        self.t = t;
        self.r = r;
        self.q1_meas = m.q1;
        self.q2_meas = m.q2;
        self.dq1_est = out.x[1];
        self.dq2_est = out.x[3];
        self.q1_ref = out.x_ref[0];
        self.q2_ref = out.x_ref[2];
        self.u = u;
        self.u_ref = out.u_ref;
        self.tau_m_hat = out.estimate.matched[0];
        self.tau_mis_hat = out.estimate.mismatched[0];
        self.spring_force_meas = out.spring_force;
        self.y = out.flat[0];
        self.error = tracking_error(mode, m.q2, out.spring_force, r);
    }

    /// This row with the simulator's truth `tr` filled in, and the true tracking error
    /// ([`tracking_error`] of the true state) for `mode`.
    pub fn with_truth(mut self, mode: Mode, tr: &Truth) -> Self {
        self.set_truth(mode, tr);
        self
    }

    /// [`Row::with_truth`] in place (what a simulation's loop uses, so that the row is not
    /// moved once more).
    #[inline]
    pub fn set_truth(&mut self, mode: Mode, tr: &Truth) {
        self.q1_true = tr.x[0];
        self.dq1_true = tr.x[1];
        self.q2_true = tr.x[2];
        self.dq2_true = tr.x[3];
        self.tau_m_true = tr.tau_m;
        self.tau_mis_true = tr.tau_mis;
        self.spring_force_true = tr.spring_force;
        self.ext_link_true = tr.ext_link;
        self.contact_true = tr.contact;
        self.error_true = tracking_error(mode, tr.x[2], tr.spring_force, self.r);
    }

    /// The tracking error metrics use: the true one where the row has it (simulation), else the
    /// measured one (rig).
    pub fn best_error(&self) -> f64 {
        if self.error_true.is_nan() {
            self.error
        } else {
            self.error_true
        }
    }

    /// True if every value a rig has (clock, measured and controller columns) is finite.
    pub fn rig_values_finite(&self) -> bool {
        self.values()
            .iter()
            .zip(COLUMNS.iter())
            .filter(|(_, c)| !matches!(c.source, Source::True | Source::Rig))
            .all(|(v, _)| v.is_finite())
    }

    /// This row with every non-finite clock, measured or controller value replaced by zero
    /// (what a faulted sample records); true and raw rig columns are left as they are.
    pub fn zero_non_finite(self) -> Self {
        let mut v = self.values();
        for (x, c) in v.iter_mut().zip(COLUMNS.iter()) {
            if !matches!(c.source, Source::True | Source::Rig) && !x.is_finite() {
                *x = 0.0;
            }
        }
        Self::from_values(&v)
    }

    /// The values in the order of [`COLUMNS`].
    pub fn values(&self) -> [f64; N] {
        [
            self.t,
            self.r,
            self.q1_meas,
            self.q2_meas,
            self.dq1_est,
            self.dq2_est,
            self.q1_ref,
            self.q2_ref,
            self.u,
            self.u_ref,
            self.tau_m_hat,
            self.tau_mis_hat,
            self.spring_force_meas,
            self.y,
            self.error,
            self.q1_true,
            self.dq1_true,
            self.q2_true,
            self.dq2_true,
            self.tau_m_true,
            self.tau_mis_true,
            self.spring_force_true,
            self.ext_link_true,
            self.contact_true,
            self.error_true,
            self.seq,
            self.t_gateway_us,
            self.q1_counts,
            self.q2_counts,
        ]
    }

    /// The row of values in the order of [`COLUMNS`] (inverse of [`Row::values`]).
    pub fn from_values(v: &[f64; N]) -> Self {
        Self {
            t: v[0],
            r: v[1],
            q1_meas: v[2],
            q2_meas: v[3],
            dq1_est: v[4],
            dq2_est: v[5],
            q1_ref: v[6],
            q2_ref: v[7],
            u: v[8],
            u_ref: v[9],
            tau_m_hat: v[10],
            tau_mis_hat: v[11],
            spring_force_meas: v[12],
            y: v[13],
            error: v[14],
            q1_true: v[15],
            dq1_true: v[16],
            q2_true: v[17],
            dq2_true: v[18],
            tau_m_true: v[19],
            tau_mis_true: v[20],
            spring_force_true: v[21],
            ext_link_true: v[22],
            contact_true: v[23],
            error_true: v[24],
            seq: v[25],
            t_gateway_us: v[26],
            q1_counts: v[27],
            q2_counts: v[28],
        }
    }
}

/// Writes the CSV header line (the names of [`COLUMNS`], comma-separated, then `\n`).
pub fn write_csv_header(w: &mut impl fmt::Write) -> fmt::Result {
    for (i, n) in NAMES.iter().enumerate() {
        if i > 0 {
            w.write_char(',')?;
        }
        w.write_str(n)?;
    }
    w.write_char('\n')
}

/// Writes one CSV line of `values` (in the order of [`COLUMNS`]), then `\n`: each value in
/// the shortest text that parses back to the same f64; NaN (absent) as an empty cell.
pub fn write_csv_row(values: &[f64], w: &mut impl fmt::Write) -> fmt::Result {
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            w.write_char(',')?;
        }
        if !v.is_nan() {
            write!(w, "{v}")?;
        }
    }
    w.write_char('\n')
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::string::String;

    #[test]
    fn simulation_columns_come_first() {
        for (i, c) in COLUMNS.iter().enumerate() {
            assert_eq!(c.source == Source::Rig, i >= N_SIM, "{}", c.name);
        }
    }

    #[test]
    fn names_are_unique_and_values_round_trip() {
        for (i, a) in NAMES.iter().enumerate() {
            assert_eq!(index(a), Some(i), "{a} duplicated");
        }
        let mut v = [0.0; N];
        for (i, x) in v.iter_mut().enumerate() {
            *x = i as f64 + 0.5;
        }
        let r = Row::from_values(&v);
        assert_eq!(r.values(), v);
        // every field lands in its named column
        assert_eq!(r.q2_meas, v[index("q2_meas").unwrap()]);
        assert_eq!(r.error_true, v[index("error_true").unwrap()]);
        assert_eq!(r.q2_counts, v[index("q2_counts").unwrap()]);
    }

    #[test]
    fn one_error_definition_for_measured_and_true() {
        let m = Measurement {
            q1: 0.3,
            q2: 0.25,
            dq1: 0.0,
            dq2: 0.0,
        };
        let out = Output {
            spring_force: 2.0,
            ..Output::default()
        };
        let p = Row::from_control(1.0, Mode::Position, &m, &out, 0.1, 0.2);
        assert!((p.error - 0.05).abs() < 1e-15);
        assert!(p.error_true.is_nan() && p.q1_true.is_nan() && p.seq.is_nan());
        assert_eq!(p.best_error(), p.error);
        let f = Row::from_control(1.0, Mode::Force, &m, &out, 0.1, 1.5);
        assert!((f.error - 0.5).abs() < 1e-15);
        let tr = Truth {
            x: [0.3, 0.0, 0.26, 0.0],
            spring_force: 1.0,
            ..Truth::default()
        };
        let pt = p.with_truth(Mode::Position, &tr);
        assert!((pt.error_true - 0.06).abs() < 1e-15);
        assert_eq!(pt.best_error(), pt.error_true);
        assert!((f.with_truth(Mode::Force, &tr).error_true + 0.5).abs() < 1e-15);
        let mut bad = p;
        bad.u = f64::INFINITY;
        assert!(p.rig_values_finite() && !bad.rig_values_finite());
        let z = bad.zero_non_finite();
        assert_eq!(z.u, 0.0);
        assert!(z.q1_true.is_nan() && z.rig_values_finite());
    }

    #[test]
    fn csv_writes_absent_values_as_empty_cells() {
        let mut s = String::new();
        write_csv_header(&mut s).unwrap();
        assert!(s.starts_with("t,r,q1_meas,"));
        assert_eq!(s.matches(',').count(), N - 1);
        let mut line = String::new();
        write_csv_row(&[0.1, f64::NAN, -2.0, f64::INFINITY], &mut line).unwrap();
        assert_eq!(line, "0.1,,-2,inf\n");
    }
}
