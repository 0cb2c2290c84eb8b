//! A closed-loop run: truth plant + controller + reference + disturbances, one sample at a time.
//! This is what the CLI, the browser and the tests run; the server runs the same controller
//! against a rig instead of a [`TruthPlant`].

use crate::controller::{Controller, Measurement};
use crate::error::CoreError;
use crate::experiment::{external_torque, Disturbance, Experiment};
use crate::model::Params;
use crate::plant::{ExternalTorque, TruthPlant};
use crate::reference::Reference;
use crate::telemetry::{Row, Truth};
use alloc::vec::Vec;

/// A user push on the link: `torque_nm` until sample `until`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Push {
    torque_nm: f64,
    until: u64,
}

/// A closed-loop simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    plant: TruthPlant,
    controller: Controller,
    reference: Reference,
    disturbances: Vec<Disturbance>,
    nominal: Params,
    ts_s: f64,
    k: u64,
    push: Push,
    bound: f64,
    diverged: bool,
}

impl Simulation {
    /// Builds the run described by `e` (validated first).
    pub fn new(e: &Experiment) -> Result<Self, CoreError> {
        e.validate()?;
        let plant = TruthPlant::new(&e.plant)?;
        let mut controller = Controller::new(&e.controller, &e.nominal)?;
        let x = plant.state();
        controller.reset(&Measurement {
            q1: x[0],
            q2: x[2],
            dq1: 0.0,
            dq2: 0.0,
        });
        Ok(Self {
            plant,
            controller,
            reference: e.reference.clone(),
            disturbances: e.disturbances.clone(),
            nominal: e.nominal,
            ts_s: e.controller.ts_s,
            k: 0,
            push: Push::default(),
            bound: e.divergence_bound_rad,
            diverged: false,
        })
    }

    /// Time of the next sample, s.
    pub fn time(&self) -> f64 {
        self.k as f64 * self.ts_s
    }
    /// Samples taken so far.
    pub fn samples_done(&self) -> u64 {
        self.k
    }
    /// True once the state left the divergence bound or became non-finite; the run then holds
    /// zero torque.
    pub fn diverged(&self) -> bool {
        self.diverged
    }
    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }
    /// The truth plant.
    pub fn plant(&self) -> &TruthPlant {
        &self.plant
    }

    /// Changes the controller mid-run (poles, bandwidth, observer, law, mode, torque limit, ...):
    /// the new one continues from the old one's state ([`Controller::continue_from`]). On error
    /// nothing changes.
    pub fn set_controller(
        &mut self,
        cfg: &crate::controller::ControllerConfig,
    ) -> Result<(), CoreError> {
        if cfg.ts_s != self.ts_s {
            return Err(CoreError::OutOfRange {
                what: "ts_s",
                rule: "cannot change during a run",
                value: cfg.ts_s,
            });
        }
        let mut next = Controller::new(cfg, &self.nominal)?;
        next.continue_from(&self.controller);
        self.controller = next;
        Ok(())
    }

    /// Starts the controller from `state` (a [`Controller::state`] of the same settings, e.g. a
    /// rig's run controller as its run began) instead of from rest: before the first sample
    /// only, checked by [`Controller::import_state`]; on error nothing changes.
    pub fn import_controller_state(&mut self, state: &[f64]) -> Result<(), CoreError> {
        if self.k != 0 {
            return Err(CoreError::OutOfRange {
                what: "controller state import",
                rule: "only before the first sample",
                value: self.k as f64,
            });
        }
        self.controller.import_state(state)
    }

    /// Replaces the reference mid-run (validated first; on error nothing changes).
    pub fn set_reference(&mut self, r: &Reference) -> Result<(), CoreError> {
        r.validate()?;
        self.reference = r.clone();
        Ok(())
    }

    /// Applies `torque_nm` to the link for `duration_s` from now (replaces any running push).
    pub fn push_link(&mut self, torque_nm: f64, duration_s: f64) -> Result<(), CoreError> {
        crate::error::finite("push torque_nm", torque_nm)?;
        crate::error::non_negative("push duration_s", duration_s)?;
        let n = crate::math::round(duration_s / self.ts_s) as u64;
        self.push = Push {
            torque_nm,
            until: self.k + n,
        };
        Ok(())
    }

    /// Advances one sample: sense, control, apply torque over the sample.
    pub fn step(&mut self) -> Row {
        let mut row = Row::default();
        self.step_into(&mut row);
        row
    }

    /// [`Simulation::step`] writing the sample into `row` (every column), so that a loop
    /// reuses one row instead of moving a new one out of every step.
    pub fn step_into(&mut self, row: &mut Row) {
        let t = self.time();
        let r = self.reference.eval(t);
        let mut ext: ExternalTorque = external_torque(&self.disturbances, t);
        if self.k < self.push.until {
            ext.link_nm += self.push.torque_nm;
        }
        let x = self.plant.state();
        let sensed = self.plant.sense();
        let m = Measurement {
            q1: sensed.q1,
            q2: sensed.q2,
            dq1: x[1],
            dq2: x[3],
        };
        let out = self.controller.step(&m, &r);
        let u = if self.diverged { 0.0 } else { out.u };
        let spring = self.plant.spring_torque(&x);
        let contact = self.plant.contact_torque(&x);
        let dist = self
            .plant
            .advance_reporting(&self.nominal, u, &ext, self.ts_s);
        let xn = self.plant.state();
        if !(xn[0].abs() <= self.bound
            && xn[2].abs() <= self.bound
            && xn[0].is_finite()
            && xn[1].is_finite()
            && xn[2].is_finite()
            && xn[3].is_finite())
        {
            self.diverged = true;
        }
        self.k += 1;
        let mode = self.controller.config().mode;
        row.set_simulated(
            t,
            mode,
            &m,
            &out,
            u,
            r[0],
            &Truth {
                x: [x[0], x[1], x[2], x[3]],
                tau_m: dist[0],
                tau_mis: dist[1],
                spring_force: spring,
                ext_link: ext.link_nm,
                contact,
            },
        );
    }
}

/// Runs `e` to the end, calling `on_sample` for every sample, and returns the metrics.
/// A run that diverges stops early and is reported with `stable = false`.
pub fn run(
    e: &Experiment,
    mut on_sample: impl FnMut(&Row),
) -> Result<crate::metrics::Metrics, CoreError> {
    let mut sim = Simulation::new(e)?;
    let mut acc = crate::metrics::MetricsAccumulator::new(e.duration_s, &e.windows);
    let mut s = Row::default();
    for _ in 0..e.samples() {
        sim.step_into(&mut s);
        acc.push(&s);
        on_sample(&s);
        if sim.diverged() {
            acc.mark_unstable();
            break;
        }
    }
    Ok(acc.finish())
}

/// `e` with the control law replaced (for PRC/DFC comparisons on the identical disturbance).
pub fn with_law(e: &Experiment, law: crate::controller::Law) -> Experiment {
    let mut e = e.clone();
    e.controller.law = law;
    e
}

/// Shared test fixtures of the crate.
#[cfg(test)]
pub(crate) mod tests_support {
    use super::*;
    use crate::controller::ControllerConfig;
    use crate::reference::Reference;
    use alloc::{string::String, vec};

    /// A 2 s step on the default plant (no friction, exact sensors).
    pub(crate) fn step_experiment() -> Experiment {
        Experiment {
            schema: None,
            name: "t".into(),
            description: String::new(),
            notes: String::new(),
            duration_s: 2.0,
            nominal: Params::paper(),
            plant: crate::plant::PlantConfig::default(),
            controller: ControllerConfig::default(),
            reference: Reference::Step {
                t0_s: 0.1,
                amplitude: 0.2,
                prefilter_rad_s: 20.0,
            },
            disturbances: vec![],
            windows: vec![],
            sweep: None,
            divergence_bound_rad: 20.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::Law;
    use alloc::vec;
    use tests_support::step_experiment;

    #[test]
    fn settings_change_mid_run_without_a_jump_and_bad_ones_are_refused() {
        let e = step_experiment();
        let mut a = Simulation::new(&e).unwrap();
        let mut b = Simulation::new(&e).unwrap();
        for _ in 0..1000 {
            a.step();
            b.step();
        }
        // Same settings again: the run continues exactly as if nothing happened.
        b.set_controller(&e.controller).unwrap();
        for _ in 0..1000 {
            assert_eq!(a.step(), b.step());
        }
        // New poles and bandwidth: torque stays continuous (no restart transient).
        let mut cfg = e.controller.clone();
        cfg.dob_bandwidth_rad_s = 300.0;
        cfg.poles = vec![crate::gains::Pole::real(-80.0); 4];
        let before = b.step().u;
        b.set_controller(&cfg).unwrap();
        let after = b.step().u;
        assert!((after - before).abs() < 1e-3, "{before} -> {after}");
        let mut bad = cfg.clone();
        bad.poles[0] = crate::gains::Pole::real(5.0);
        assert!(b.set_controller(&bad).is_err());
        assert_eq!(b.controller().config(), &cfg);
        cfg.law = Law::Dfc;
        cfg.ts_s = 1e-3;
        assert!(b.set_controller(&cfg).is_err());
    }
}
