//! `sea-gateway --rig serial:PATH --check`: the encoder and torque-sign check of a rig before
//! its first run (docs/device.md, "Checking the wiring").
//!
//! With the power on and host-in-the-loop, the rig gets zero torque, `+tau` for a pulse, zero,
//! `-tau` for a pulse, zero, then the power goes off. The motor and link count changes over
//! each pulse decide ([`judge`], a pure function): positive torque must make the motor counts
//! rise (by at least [`MIN_COUNTS`]) and the link counts follow them through the spring.
//! Which sign is wrong follows from which counter disagrees: motor counts against the torque
//! with the link's along it is the motor encoder; both against it, the torque (or both
//! encoders, which the controller cannot tell apart either); link against motor, the link
//! encoder. The result is kept in a state file ([`state_path`]) that `--require-check` asks for.

use crate::rig::{Counts, Rig, RigError};
use std::path::{Path, PathBuf};

/// The smallest count change a pulse must give to count as "moved" (a few counts: more than
/// encoder noise and a count's quantisation).
pub const MIN_COUNTS: i64 = 3;
/// The default pulse torque is this share of the device's torque limit...
pub const DEFAULT_TORQUE_SHARE: f64 = 0.1;
/// ...and at most this, N m: a check must not swing a real link far.
pub const DEFAULT_TORQUE_CAP_NM: f64 = 0.5;
/// The default pulse length, ms.
pub const DEFAULT_PULSE_MS: f64 = 100.0;

/// The count changes over one pulse, end minus start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Delta {
    /// Motor encoder, counts.
    pub motor: i64,
    /// Link encoder, counts.
    pub link: i64,
}

/// How a counter moved over both pulses, relative to the torque's sign.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dir {
    /// In the torque's direction in both pulses.
    With,
    /// Against the torque in both pulses.
    Against,
    /// Less than [`MIN_COUNTS`] in a pulse.
    Still,
    /// One way in one pulse and the other way in the other (both the same way in counts: a
    /// drift or something pushing the rig).
    Mixed,
}

/// One line of the check's output.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Finding {
    /// What was checked ("motor encoder", "link encoder", "torque sign").
    pub name: &'static str,
    /// It passed.
    pub ok: bool,
    /// Why, in words.
    pub detail: String,
}

/// The verdict over both pulses.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Verdict {
    /// One finding per check, in output order.
    pub findings: Vec<Finding>,
}

impl Verdict {
    /// Every check passed.
    pub fn pass(&self) -> bool {
        self.findings.iter().all(|f| f.ok)
    }

    /// The verdict line: PASS, or FAIL naming what failed.
    pub fn line(&self) -> String {
        let bad: Vec<_> = self
            .findings
            .iter()
            .filter(|f| !f.ok)
            .map(|f| f.name)
            .collect();
        if bad.is_empty() {
            "PASS: the motor and link counts follow the torque's sign".into()
        } else {
            format!("FAIL: {}", bad.join(", "))
        }
    }
}

fn dir(plus: i64, minus: i64) -> Dir {
    // Normalised to the torque's sign: +tau's change as is, -tau's negated.
    let one = |x: i64| {
        if x >= MIN_COUNTS {
            1
        } else if x <= -MIN_COUNTS {
            -1
        } else {
            0
        }
    };
    match (one(plus), one(-minus)) {
        (1, 1) => Dir::With,
        (-1, -1) => Dir::Against,
        (a, b) if a == 0 || b == 0 => Dir::Still,
        _ => Dir::Mixed,
    }
}

/// Judges the count changes over the `+tau` pulse (`plus`) and the `-tau` pulse (`minus`).
pub fn judge(plus: Delta, minus: Delta) -> Verdict {
    let m = dir(plus.motor, minus.motor);
    let l = dir(plus.link, minus.link);
    let f = |name, ok, detail: &str| Finding {
        name,
        ok,
        detail: detail.to_string(),
    };
    let not_judged = "not judged (the motor did not follow the torque)";
    let findings = match (m, l) {
        (Dir::With, Dir::With) => vec![
            f("motor encoder", true, "counts rise with positive torque"),
            f("link encoder", true, "follows the motor through the spring"),
            f("torque sign", true, "positive torque turns the motor forward"),
        ],
        (Dir::Against, Dir::With) => vec![
            f(
                "motor encoder",
                false,
                "counts fall with positive torque while the link's rise: its sign is reversed (swap A/B or negate it in the firmware)",
            ),
            f("link encoder", true, "rises with positive torque"),
            f("torque sign", true, "the link moves the torque's way"),
        ],
        (Dir::Against, Dir::Against) => vec![
            f("motor encoder", true, "agrees with the link encoder"),
            f("link encoder", true, "agrees with the motor encoder"),
            f(
                "torque sign",
                false,
                "both counters move against the torque: the board applies -u (or both encoders are reversed)",
            ),
        ],
        (Dir::With, Dir::Against) => vec![
            f("motor encoder", true, "counts rise with positive torque"),
            f(
                "link encoder",
                false,
                "moves against the motor: its sign is reversed",
            ),
            f("torque sign", true, "positive torque turns the motor forward"),
        ],
        (Dir::With, _) => vec![
            f("motor encoder", true, "counts rise with positive torque"),
            f(
                "link encoder",
                false,
                if l == Dir::Still {
                    "did not move: the spring, the link or its encoder is not connected"
                } else {
                    "moved the same way for both pulses: the link is pushed or its encoder drifts"
                },
            ),
            f("torque sign", true, "positive torque turns the motor forward"),
        ],
        (Dir::Against, _) => vec![
            f(
                "motor encoder",
                false,
                "counts fall with positive torque and the link does not confirm the motion",
            ),
            f("link encoder", false, "did not follow the motor"),
            f("torque sign", false, "the motor or the torque sign is reversed"),
        ],
        (Dir::Still, _) => vec![
            f(
                "motor encoder",
                false,
                "did not move: the power stage is off, the amplifier is not wired, or the torque is too small (--check-torque)",
            ),
            f("link encoder", false, not_judged),
            f("torque sign", false, not_judged),
        ],
        (Dir::Mixed, _) => vec![
            f(
                "motor encoder",
                false,
                "moved the same way for both pulses: the motor is pushed, or the torque is too small against friction",
            ),
            f("link encoder", false, not_judged),
            f("torque sign", false, not_judged),
        ],
    };
    Verdict { findings }
}

/// The pulse sequence, in samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// Pulse torque, N m (`+torque_nm`, then `-torque_nm`).
    pub torque_nm: f64,
    /// Samples per phase (each zero phase and each pulse).
    pub samples: u64,
}

impl Plan {
    /// `torque_nm` (default [`DEFAULT_TORQUE_SHARE`] of `limit_nm`, at most
    /// [`DEFAULT_TORQUE_CAP_NM`]) for `pulse_ms` at sample time `ts_s`. Errors: a torque not
    /// within (0, limit], a pulse under one sample or over 10 s.
    pub fn new(
        torque_nm: Option<f64>,
        pulse_ms: f64,
        limit_nm: f64,
        ts_s: f64,
    ) -> Result<Self, String> {
        let t = torque_nm.unwrap_or((DEFAULT_TORQUE_SHARE * limit_nm).min(DEFAULT_TORQUE_CAP_NM));
        if !(t.is_finite() && t > 0.0 && t <= limit_nm) {
            return Err(format!(
                "--check-torque must be within (0, {limit_nm}] N m (the device's limit), got {t}"
            ));
        }
        let n = pulse_ms / 1000.0 / ts_s;
        if !(n.is_finite() && n >= 1.0 && pulse_ms <= 10_000.0) {
            return Err(format!(
                "--check-ms must be at least one sample ({} ms) and at most 10000, got {pulse_ms}",
                ts_s * 1000.0
            ));
        }
        Ok(Self {
            torque_nm: t,
            samples: n.round() as u64,
        })
    }

    /// The torque of sample `k`, or `None` after the sequence: zero, +tau, zero, -tau, zero.
    pub fn torque(&self, k: u64) -> Option<f64> {
        match k / self.samples {
            1 => Some(self.torque_nm),
            3 => Some(-self.torque_nm),
            0 | 2 | 4 => Some(0.0),
            _ => None,
        }
    }
}

/// Runs `plan` on `rig` with the power on and returns the count changes over the `+tau` and
/// `-tau` pulses. The power goes off at the end and on every error.
pub fn pulses(rig: &mut dyn Rig, plan: &Plan) -> Result<(Delta, Delta), RigError> {
    let r = run_pulses(rig, plan);
    let off = rig.write_torque(0.0).and_then(|_| rig.disable());
    let d = r?;
    off?;
    Ok(d)
}

fn run_pulses(rig: &mut dyn Rig, plan: &Plan) -> Result<(Delta, Delta), RigError> {
    rig.enable()?;
    let n = plan.samples;
    // Counts read at the start of each phase (the sample whose torque is the phase's first).
    let mut at = [Counts::default(); 5];
    let mut seq = 0u64;
    let mut k = 0u64;
    while let Some(u) = plan.torque(k) {
        let c = rig.read_counts(seq)?;
        seq += 1 + rig.take_skipped();
        if k.is_multiple_of(n) {
            at[(k / n) as usize] = c;
        }
        rig.write_torque(u)?;
        k += 1;
    }
    let delta = |a: Counts, b: Counts| Delta {
        motor: b.q1 - a.q1,
        link: b.q2 - a.q2,
    };
    Ok((delta(at[1], at[2]), delta(at[3], at[4])))
}

/// The whole check on an opened rig of device `device_id` (firmware `firmware`): runs `plan`,
/// prints one line per finding with the measured changes and the verdict line (stdout), and
/// writes the state file into `state_dir`. Returns the verdict; an error of the rig or the
/// state file is an error (the power is off by then).
pub fn run(
    rig: &mut dyn Rig,
    device_id: &str,
    firmware: &str,
    plan: &Plan,
    state_dir: &Path,
) -> anyhow::Result<Verdict> {
    use anyhow::Context;
    let ts = rig.info().ts_s;
    println!(
        "sea-gateway check: device {device_id} firmware {firmware}: pulses of +-{:.4} N m for {} samples ({} ms) with the power on",
        plan.torque_nm,
        plan.samples,
        plan.samples as f64 * ts * 1000.0
    );
    let (plus, minus) = pulses(rig, plan).context("the check's pulses (the drive is off)")?;
    println!(
        "sea-gateway check: +tau: motor {:+} counts, link {:+} counts; -tau: motor {:+} counts, link {:+} counts",
        plus.motor, plus.link, minus.motor, minus.link
    );
    let v = judge(plus, minus);
    for f in &v.findings {
        println!(
            "sea-gateway check: {}: {} ({})",
            f.name,
            if f.ok { "ok" } else { "FAIL" },
            f.detail
        );
    }
    println!("sea-gateway check: {}", v.line());
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let path = state_path(state_dir, device_id);
    std::fs::create_dir_all(state_dir)
        .with_context(|| format!("state dir {}", state_dir.display()))?;
    let rec = record(device_id, firmware, plan, plus, minus, &v, now);
    std::fs::write(&path, format!("{rec:#}\n"))
        .with_context(|| format!("write {}", path.display()))?;
    println!("sea-gateway check: result in {}", path.display());
    Ok(v)
}

/// `DIR/check-<id>.json`, the id kept to letters, digits, `-`, `_` and `.` (others become `_`).
pub fn state_path(dir: &Path, device_id: &str) -> PathBuf {
    let id: String = device_id
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    dir.join(format!("check-{id}.json"))
}

/// The state file's contents for a check of device `device_id` with firmware `firmware`.
pub fn record(
    device_id: &str,
    firmware: &str,
    plan: &Plan,
    plus: Delta,
    minus: Delta,
    v: &Verdict,
    time_unix_s: u64,
) -> serde_json::Value {
    let d = |x: Delta| serde_json::json!({ "motor_counts": x.motor, "link_counts": x.link });
    serde_json::json!({
        "device_id": device_id,
        "firmware": firmware,
        "pass": v.pass(),
        "verdict": v.line(),
        "torque_nm": plan.torque_nm,
        "samples_per_pulse": plan.samples,
        "plus": d(plus),
        "minus": d(minus),
        "findings": v.findings.iter().map(|f| serde_json::json!({
            "name": f.name, "ok": f.ok, "detail": f.detail,
        })).collect::<Vec<_>>(),
        "time_unix_s": time_unix_s,
    })
}

/// Whether `dir` holds a passing check of device `device_id` with firmware `firmware`.
pub fn has_passed(dir: &Path, device_id: &str, firmware: &str) -> bool {
    let Ok(text) = std::fs::read_to_string(state_path(dir, device_id)) else {
        return false;
    };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
        return false;
    };
    v["pass"] == true && v["device_id"] == device_id && v["firmware"] == firmware
}

#[cfg(test)]
mod tests {
    use super::*;

    fn d(motor: i64, link: i64) -> Delta {
        Delta { motor, link }
    }

    #[test]
    fn verdicts_table() {
        // (plus, minus, the names that fail)
        let table: &[(Delta, Delta, &[&str])] = &[
            (d(40, 12), d(-38, -11), &[]),
            (d(-40, 12), d(38, -11), &["motor encoder"]),
            (d(-40, -12), d(38, 11), &["torque sign"]),
            (d(40, -12), d(-38, 11), &["link encoder"]),
            (d(40, 0), d(-38, 1), &["link encoder"]),
            (d(40, 5), d(-38, 5), &["link encoder"]),
            (
                d(2, 0),
                d(-2, 0),
                &["motor encoder", "link encoder", "torque sign"],
            ),
            (
                d(40, 12),
                d(40, 12),
                &["motor encoder", "link encoder", "torque sign"],
            ),
            (
                d(-40, 0),
                d(38, 0),
                &["motor encoder", "link encoder", "torque sign"],
            ),
            // Exactly MIN_COUNTS moves; one less does not.
            (d(3, 3), d(-3, -3), &[]),
            (
                d(3, 3),
                d(-2, -3),
                &["motor encoder", "link encoder", "torque sign"],
            ),
        ];
        for (plus, minus, bad) in table {
            let v = judge(*plus, *minus);
            let got: Vec<_> = v
                .findings
                .iter()
                .filter(|f| !f.ok)
                .map(|f| f.name)
                .collect();
            assert_eq!(&got, bad, "{plus:?} {minus:?}");
            assert_eq!(v.pass(), bad.is_empty());
            assert_eq!(v.findings.len(), 3);
            assert!(v
                .line()
                .starts_with(if bad.is_empty() { "PASS" } else { "FAIL" }));
            for b in *bad {
                assert!(v.line().contains(b), "{}", v.line());
            }
        }
    }

    #[test]
    fn plan_defaults_and_limits() {
        let p = Plan::new(None, 100.0, 2.0, 5e-4).unwrap();
        assert_eq!((p.torque_nm, p.samples), (0.2, 200));
        let p = Plan::new(None, 100.0, 20.0, 5e-4).unwrap();
        assert_eq!(p.torque_nm, DEFAULT_TORQUE_CAP_NM);
        assert_eq!(p.torque(0), Some(0.0));
        assert_eq!(p.torque(200), Some(0.5));
        assert_eq!(p.torque(599), Some(0.0));
        assert_eq!(p.torque(600), Some(-0.5));
        assert_eq!(p.torque(999), Some(0.0));
        assert_eq!(p.torque(1000), None);
        for (t, ms) in [
            (Some(0.0), 100.0),
            (Some(3.0), 100.0),
            (Some(f64::NAN), 100.0),
            (None, 0.1),
            (None, 20_000.0),
        ] {
            assert!(Plan::new(t, ms, 2.0, 5e-4).is_err(), "{t:?} {ms}");
        }
    }

    #[test]
    fn state_file_names_and_reads() {
        let dir = std::env::temp_dir().join(format!("sea-check-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = state_path(&dir, "board/7 x");
        assert_eq!(p.file_name().unwrap(), "check-board_7_x.json");
        assert!(!has_passed(&dir, "board/7 x", "1.0.0"));
        let plan = Plan::new(None, 100.0, 2.0, 5e-4).unwrap();
        let (a, b) = (d(40, 12), d(-40, -12));
        let rec = record("board/7 x", "1.0.0", &plan, a, b, &judge(a, b), 1);
        std::fs::write(&p, rec.to_string()).unwrap();
        assert!(has_passed(&dir, "board/7 x", "1.0.0"));
        assert!(!has_passed(&dir, "board/7 x", "1.0.1"), "another firmware");
        let rec = record("board/7 x", "1.0.0", &plan, a, a, &judge(a, a), 1);
        std::fs::write(&p, rec.to_string()).unwrap();
        assert!(!has_passed(&dir, "board/7 x", "1.0.0"), "a failed check");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
