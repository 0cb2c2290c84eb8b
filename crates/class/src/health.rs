//! The class side of the health check: a rig's state from the pool and the store, when a check
//! is due, and the verdict of a check run against the rig's reference fit (the physics is
//! `sea_ident::health`'s).

use std::collections::HashMap;
use std::sync::Mutex;

use sea_core::Experiment;
use sea_ident::health::{self as ih, RigShape};
use sea_ident::RunData;

use crate::model::{RigState, Verdict};
use crate::pool::CheckRun;

/// A rig's state: offline > suspended > in session (or checking) > the latest verdict > unknown.
pub fn rig_state(
    connected: bool,
    suspended: bool,
    busy: bool,
    latest: Option<Verdict>,
) -> RigState {
    if !connected {
        RigState::Offline
    } else if suspended {
        RigState::Suspended
    } else if busy {
        RigState::InSession
    } else {
        match latest {
            Some(Verdict::Healthy) => RigState::Healthy,
            Some(Verdict::Degraded) => RigState::Degraded,
            Some(Verdict::Unhealthy) => RigState::Unhealthy,
            None => RigState::Unknown,
        }
    }
}

/// When a rig's next check runs: on connect, after each session, when an admin asks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CheckPlan {
    /// A check must run before the rig is handed out again.
    pub due: bool,
    /// A check runs now.
    pub running: bool,
    /// The rig was connected at the last look (a connect is the change to `true`).
    pub connected: bool,
}

impl CheckPlan {
    /// Notes whether the rig is connected now; a connect makes a check due.
    pub fn observe(&mut self, connected: bool) {
        if connected && !self.connected {
            self.due = true;
        }
        self.connected = connected;
    }

    /// True if the check should start now (due, connected, not running, not out of the pool,
    /// nobody bound to the rig).
    pub fn should_start(&self, suspended: bool, in_session: bool) -> bool {
        self.due && self.connected && !self.running && !suspended && !in_session
    }
}

/// The shape of the rig its identity (the `RigInfo` JSON, at the top or under `rig`/`info`)
/// tells; `None` if it tells none.
pub fn shape(identity: &serde_json::Value) -> Option<RigShape> {
    let info = [identity, &identity["rig"], &identity["info"]]
        .into_iter()
        .find(|v| v.get("ts_s").is_some())?;
    let counts = |k: &str| info[k].as_u64().and_then(|c| u32::try_from(c).ok());
    Some(RigShape {
        ts_s: info["ts_s"].as_f64()?,
        torque_limit_nm: info["torque_limit_nm"].as_f64()?,
        motor_counts_per_rev: counts("motor_counts_per_rev")?,
        link_counts_per_rev: counts("link_counts_per_rev")?,
    })
}

/// The check's experiment for a rig, and the experiment as the JSON [`crate::pool::RigPool::check_run`]
/// takes.
pub fn experiment(identity: &serde_json::Value) -> Result<(Experiment, serde_json::Value), String> {
    let shape = shape(identity)
        .ok_or("the rig's identity tells no sample time, torque limit or encoder resolution")?;
    let e = ih::check_experiment(&shape).map_err(|e| e.to_string())?;
    let json = serde_json::from_str(&sea_experiment::to_json(&e)).map_err(|e| e.to_string())?;
    Ok((e, json))
}

/// The fits of nominal simulated rigs, by the check experiment's JSON: the same design gives the
/// same fit, so it is simulated and fitted once per rig shape, not once per check.
#[derive(Debug, Default)]
pub struct SimReferences(Mutex<HashMap<String, ih::Fit>>);

impl SimReferences {
    fn get(&self, e: &Experiment, key: &str) -> Result<ih::Fit, String> {
        let cached = self
            .0
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(key)
            .copied();
        if let Some(f) = cached {
            return Ok(f);
        }
        // Fitted without the lock: two checks at once may both fit; the results are equal.
        let f = ih::sim_reference(e).map_err(|e| e.to_string())?;
        let mut map = self.0.lock().unwrap_or_else(|p| p.into_inner());
        map.insert(key.to_string(), f);
        Ok(f)
    }
}

/// The reference fit a rig's check of `e` (`key`: its JSON) is judged against: the store's
/// (`stored`, a health record's fit JSON); without one, a simulated rig's is the fit of the
/// nominal truth plant run through the check; a hardware rig has none until an admin sets it
/// (`Ok(None)`).
pub fn reference(
    kind: &str,
    stored: Option<&serde_json::Value>,
    e: &Experiment,
    key: &str,
    sims: &SimReferences,
) -> Result<Option<ih::Fit>, String> {
    match stored {
        Some(v) => ih::Fit::from_json(v).map(Some).map_err(|e| e.to_string()),
        None if kind == "sim" => sims.get(e, key).map(Some),
        None => Ok(None),
    }
}

/// What a check concluded.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The verdict; `None` when the rig has no reference to judge against (the fit is kept for
    /// an admin to make it the reference).
    pub verdict: Option<Verdict>,
    /// Why, in a sentence.
    pub reason: String,
    /// The fit as a health record keeps it (`null` when the run gave none).
    pub fit: serde_json::Value,
}

fn verdict(v: ih::Verdict) -> Verdict {
    match v {
        ih::Verdict::Healthy => Verdict::Healthy,
        ih::Verdict::Degraded => Verdict::Degraded,
        ih::Verdict::Unhealthy => Verdict::Unhealthy,
    }
}

/// The outcome of a check that could not run or be fitted: unhealthy, with why.
pub fn failed(reason: &str) -> Outcome {
    let a = ih::assess_fault(reason);
    Outcome {
        verdict: Some(verdict(a.verdict)),
        reason: a.reason,
        fit: serde_json::Value::Null,
    }
}

/// Judges a check run of `e` (or why it did not run) against `reference`: a run that failed,
/// faulted or cannot be fitted is unhealthy; otherwise `sea_ident::health::assess` decides.
pub fn judge(
    e: &Experiment,
    run: Result<CheckRun, String>,
    reference: Result<Option<ih::Fit>, String>,
) -> Outcome {
    let run = match run {
        Ok(r) => r,
        Err(why) => return failed(&why),
    };
    if let Some(why) = &run.fault {
        return failed(why);
    }
    let data = RunData {
        ts_s: run.ts_s,
        u: run.u,
        q1: run.q1,
        q2: run.q2,
    };
    let now = match ih::fit_check(e, &data) {
        Ok(f) => f,
        Err(why) => return failed(&why.to_string()),
    };
    let fit = ih::fit_json(&now);
    match reference {
        Ok(Some(r)) => {
            let a = ih::assess(&r, &now, &ih::Limits::default());
            Outcome {
                verdict: Some(verdict(a.verdict)),
                reason: a.reason,
                fit,
            }
        }
        Ok(None) => Outcome {
            verdict: None,
            reason: "no reference fit: an admin makes a check the reference".into(),
            fit,
        },
        Err(why) => Outcome {
            verdict: None,
            reason: format!("the reference fit is unusable: {why}"),
            fit,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_state_is_the_first_that_holds() {
        use RigState as S;
        let h = Some(Verdict::Healthy);
        // (connected, suspended, busy, latest) -> state
        let rows = [
            ((false, true, true, h), S::Offline),
            ((true, true, true, h), S::Suspended),
            ((true, false, true, Some(Verdict::Unhealthy)), S::InSession),
            ((true, false, false, h), S::Healthy),
            ((true, false, false, Some(Verdict::Degraded)), S::Degraded),
            ((true, false, false, Some(Verdict::Unhealthy)), S::Unhealthy),
            ((true, false, false, None), S::Unknown),
        ];
        for ((c, s, b, l), want) in rows {
            assert_eq!(rig_state(c, s, b, l), want, "{c} {s} {b} {l:?}");
        }
    }

    #[test]
    fn a_check_is_due_on_connect_and_waits_for_a_free_rig() {
        let mut p = CheckPlan::default();
        assert!(!p.should_start(false, false));
        p.observe(true);
        assert!(p.due && p.should_start(false, false));
        assert!(!p.should_start(true, false) && !p.should_start(false, true));
        p.due = false;
        p.observe(true); // still connected: no new check
        assert!(!p.due);
        p.observe(false);
        p.observe(true); // reconnected
        assert!(p.due);
        p.running = true;
        assert!(!p.should_start(false, false));
    }

    fn identity() -> serde_json::Value {
        serde_json::json!({"rig": {"name": "sim-1", "kind": "sim", "ts_s": 0.001,
            "torque_limit_nm": 1.0, "motor_counts_per_rev": 4096, "link_counts_per_rev": 4096,
            "watchdog_s": 0.05}, "session": "abc"})
    }

    #[test]
    fn the_shape_is_read_from_the_identity() {
        let s = shape(&identity()).unwrap();
        assert_eq!((s.ts_s, s.motor_counts_per_rev), (0.001, 4096));
        assert_eq!(shape(&identity()["rig"]), Some(s));
        assert_eq!(shape(&serde_json::json!({"name": "x"})), None);
        let mut bad = identity();
        bad["rig"]["link_counts_per_rev"] = serde_json::json!(-1);
        assert_eq!(shape(&bad), None);
    }

    #[test]
    fn failed_or_faulted_runs_are_unhealthy_and_a_hardware_rig_has_no_reference() {
        let (e, json) = experiment(&identity()).unwrap();
        assert_eq!(json["name"], "health-check");
        let o = judge(&e, Err("gateway left".into()), Ok(None));
        assert_eq!(o.verdict, Some(Verdict::Unhealthy));
        assert!(o.reason.contains("gateway left"), "{}", o.reason);
        let cut = CheckRun {
            ts_s: e.controller.ts_s,
            u: vec![0.0; 10],
            q1: vec![0.0; 10],
            q2: vec![0.0; 10],
            fault: None,
        };
        let o = judge(&e, Ok(cut.clone()), Ok(None));
        assert_eq!(o.verdict, Some(Verdict::Unhealthy), "{}", o.reason);
        let faulted = CheckRun {
            fault: Some("over-torque".into()),
            ..cut
        };
        assert!(judge(&e, Ok(faulted), Ok(None))
            .reason
            .contains("over-torque"));
        let sims = SimReferences::default();
        assert_eq!(reference("hardware", None, &e, "x", &sims), Ok(None));
        let bad = serde_json::json!({"k": 1});
        assert!(reference("sim", Some(&bad), &e, "x", &sims).is_err());
    }

    #[test]
    fn a_nominal_sim_run_is_healthy_against_the_sim_reference() {
        let (e, _) = experiment(&identity()).unwrap();
        let run = ih::simulate(&e).unwrap();
        let check = CheckRun {
            ts_s: run.ts_s,
            u: run.u,
            q1: run.q1,
            q2: run.q2,
            fault: None,
        };
        let sims = SimReferences::default();
        let r = reference("sim", None, &e, "k", &sims);
        assert_eq!(reference("sim", None, &e, "k", &sims), r, "cached");
        let o = judge(&e, Ok(check.clone()), r);
        assert_eq!(o.verdict, Some(Verdict::Healthy), "{}", o.reason);
        assert!(o.fit["k"]["value"].as_f64().unwrap() > 0.0);
        // Without a reference (hardware): no verdict, the fit kept.
        let o = judge(&e, Ok(check), Ok(None));
        assert_eq!(o.verdict, None);
        assert!(o.fit["k"]["half_width"].is_number());
    }
}
