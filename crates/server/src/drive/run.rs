//! A run's lifecycle on the rig: the run accepted and built ([`PendingRun`]), started on a sample
//! (bumpless from the controller holding the link), every sample recorded into the flow and the
//! crash journal, and its end. Which of these may happen when is [`super::machine`]'s; this
//! module carries them out. It must never start a run the machine did not let start, nor record a
//! sample outside the flow's loop order.

use super::*;

/// A run validated and built, waiting for its first sample.
#[derive(Debug, Clone)]
pub struct PendingRun {
    /// Meta (seq0 filled in at start).
    pub meta: RunMeta,
    /// The run's controller.
    pub controller: Controller,
    /// The run's reference.
    pub reference: Reference,
    /// External torques (sent to a sim rig).
    pub disturbances: Vec<sea_core::experiment::Disturbance>,
    /// Length in samples.
    pub duration_samples: u64,
    /// Goes on without an operator in control (no deadman).
    pub unattended: bool,
    /// The mode the operator asked for (`None`: the gateway's default); `Rig::start_run`
    /// resolves it into `meta.run_mode`.
    pub requested_mode: Option<RunMode>,
}

#[derive(Debug, Clone)]
pub(super) struct ActiveRun {
    pub(super) id: String,
    pub(super) experiment: String,
    pub(super) seq0: u64,
    pub(super) duration_samples: u64,
    pub(super) samples: u64,
    pub(super) mode: Mode,
    pub(super) unattended: bool,
    pub(super) run_mode: RunMode,
}

/// `run_started.start`: the first sample's measured positions and the state `c` (the run's
/// controller, before its first step) starts from, for the page's twin.
fn run_start(seq: u64, m: &Measurement, c: &Controller) -> sea_protocol::ui::RunStart {
    let mut state = vec![0.0; c.state_len()];
    c.state(&mut state);
    let [dq1, dq2] = c.filtered_velocities();
    sea_protocol::ui::RunStart {
        seq,
        q1_rad: m.q1,
        q2_rad: m.q2,
        dq1_rad_s: dq1,
        dq2_rad_s: dq2,
        held_torque_nm: c.last_torque(),
        controller: state,
    }
}

impl Rig {
    /// Starts the pending run on this sample if the drive is enabled; its `run` message.
    pub(super) fn start_pending_run(&mut self, seq: u64, meas: &Measurement) -> Option<RunInfo> {
        let Step::Go(
            _,
            Effects {
                begin_run: true, ..
            },
        ) = machine::transition(self.phase(), Event::FirstSample)
        else {
            return None;
        };
        let mut p = *self.pending.take()?;
        let run_mode = p.meta.run_mode.unwrap_or(RunMode::HostInTheLoop);
        let start = match (&self.ctl, run_mode) {
            // Bumpless: the run's controller continues from the one holding the link (its
            // torque, observer and velocity filters); restarting from zero estimates and zero
            // torque made the link dip by up to ~0.05 rad in the first 0.05 s.
            (Some(held), RunMode::HostInTheLoop) => {
                p.controller.continue_from(held);
                Some(run_start(seq, meas, &p.controller))
            }
            (None, RunMode::HostInTheLoop) => {
                p.controller.reset(meas);
                Some(run_start(seq, meas, &p.controller))
            }
            // The device's controller runs; the server's copy never steps.
            (_, RunMode::OnDevice) => {
                p.controller.reset(meas);
                None
            }
        };
        p.meta.seq0 = Some(seq);
        let id = p.meta.id.clone();
        self.run = Some(ActiveRun {
            id: id.clone(),
            experiment: p.meta.experiment.clone(),
            seq0: seq,
            duration_samples: p.duration_samples,
            samples: 0,
            mode: p.controller.config().mode,
            unattended: p.unattended,
            run_mode: p.meta.run_mode.unwrap_or(RunMode::HostInTheLoop),
        });
        let info = RunInfo {
            run_id: Some(id.clone()),
            seq0: seq,
            disturbances: p.disturbances,
            device: None,
        };
        self.ctl = Some(p.controller);
        self.reference = p.reference;
        self.over_torque = 0;
        let who = p.meta.operator.clone();
        self.outbox.push(ServerToUi::RunStarted {
            run_id: id.clone(),
            experiment: p.meta.experiment_json.clone(),
            run_mode,
            start,
        });
        self.journal.begin(&id);
        self.flow.push(Flow::RunStart(Box::new(p.meta)));
        self.log(
            &who,
            "run_start",
            &format!("{id} at seq {seq} ({})", run_mode.name()),
        );
        self.changed = true;
        Some(info)
    }

    pub(super) fn record(&mut self, m: &Meas, mut row: Row) {
        self.note_drive();
        row.seq = m.seq as f64;
        row.t_gateway_us = m.t_us as f64;
        row.q1_counts = m.q1 as f64;
        row.q2_counts = m.q2 as f64;
        let rec = LoopSample { seq: m.seq, row };
        // The run stops rather than record what a kill could lose or the disk cannot take.
        let stop = self.run.is_some().then(|| self.journal.must_stop());
        if let Some(why) = stop.flatten() {
            let _ = self.fire(Event::RunDone(why));
        }
        if let Some(r) = self.run.as_mut() {
            self.journal.push(r.samples, &rec);
            r.samples += 1;
        }
        self.flow.push(Flow::Sample(rec));
    }

    pub(super) fn hold_last_reference(&mut self) {
        self.reference = Reference::Constant { value: self.last_r };
    }

    pub(super) fn end_run(&mut self, reason: &str) {
        self.pending = None;
        self.device.asked_at = None;
        if std::mem::take(&mut self.device.running) {
            // The device's controller ran this run; the server's copy never stepped, so it
            // must not take over (torque zero until the next run).
            self.ctl = None;
        }
        if let Some(r) = self.run.take() {
            self.note_drive();
            let end = Flow::RunEnd {
                id: r.id.clone(),
                reason: reason.into(),
                samples: r.samples,
            };
            self.gw_run_msg = Some(RunInfo {
                run_id: None,
                seq0: r.seq0,
                disturbances: Vec::new(),
                device: None,
            });
            self.log(
                "server",
                "run_end",
                &format!(
                    "{} {reason} after {} samples ({:?} mode)",
                    r.id, r.samples, r.mode
                ),
            );
            // after its audit line, so that a recording holds the line
            self.flow.push(end);
            self.changed = true;
        }
    }
}
