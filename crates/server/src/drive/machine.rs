//! The drive state machine and the run lifecycle as one pure transition function:
//! [`transition`] maps a [`Phase`] (drive state, run phase) and an [`Event`] to a [`Step`]: stay,
//! refuse, or go to the next phase with its [`Effects`]. It owns which transitions exist and what
//! each one must do to the run and the controller; the rig ([`super::Rig`]) owns the data checks
//! (a gateway connected, a measurement to hold) and carries the effects out. It must never read
//! a clock, hold data or do IO: the table test in `tests.rs` covers every phase x event.

use sea_protocol::ui::DriveState;
use sea_protocol::{ErrorCode, ProtoError};

/// Where a run is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunPhase {
    /// No run.
    Idle,
    /// A run was accepted and waits for its first sample.
    Pending,
    /// A run is recording.
    Running,
}

/// The machine's state: the drive state and the run's phase (a run only exists while enabled).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Phase {
    /// CiA 402-like drive state.
    pub drive: DriveState,
    /// The run.
    pub run: RunPhase,
}

/// What can happen to the drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// An operator's `arm`.
    Arm,
    /// An operator's `enable` (the hold controller takes the link where it is).
    Enable,
    /// An operator's `disable`.
    Disable,
    /// Anyone's `stop`: the run ends and the drive is disabled unless it is in fault.
    Stop,
    /// An operator's `reset` (the only way out of fault).
    Reset,
    /// A fault from the rig, the limits or the controller, with the run's end reason.
    Fault(&'static str),
    /// The gateway's link was lost or went stale, with the run's end reason: a fault only while
    /// the drive is armed (a disabled drive has nothing to lose).
    LinkLost(&'static str),
    /// Nobody held control for the deadman's grace.
    Deadman,
    /// The server stops.
    Shutdown,
    /// An operator's `start_run` (validated outside the lock).
    StartRun,
    /// A sample came while a run is pending: it starts.
    FirstSample,
    /// An operator's `stop_run`.
    StopRun,
    /// The run ended by itself, with the reason (`completed`, or the journal's or recorder's).
    RunDone(&'static str),
}

/// What a transition does besides changing the phase, carried out in this order by the rig:
/// the run ends (before the drive state changes, except when entering fault: then the state
/// first, so that the run's recording ends with the fault), the reference holds its last value,
/// the controller is dropped, the fault is cleared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Effects {
    /// End the run (and drop a pending one) with this reason.
    pub end_run: Option<&'static str>,
    /// The reference holds its last value (the link stays where the run left it).
    pub hold_last: bool,
    /// No controller: zero torque until the next `enable`.
    pub drop_controller: bool,
    /// The fault is cleared.
    pub clear_fault: bool,
    /// The hold controller starts at the measured link angle.
    pub start_hold: bool,
    /// The pending run starts on this sample.
    pub begin_run: bool,
}

/// The outcome of one event.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// Nothing changes (e.g. `arm` when ready): accepted, no status change.
    Stay,
    /// Not allowed in this phase.
    Refuse(ProtoError),
    /// The next phase and what to do.
    Go(Phase, Effects),
}

/// The one transition function of the drive and its run.
pub fn transition(p: Phase, ev: Event) -> Step {
    use DriveState::*;
    use RunPhase::*;
    let armed = matches!(p.drive, Ready | Enabled);
    let go = |drive, run, fx| Step::Go(Phase { drive, run }, fx);
    let off = |why| Effects {
        end_run: Some(why),
        drop_controller: true,
        ..Effects::default()
    };
    let refuse = |what: &str| {
        Step::Refuse(ProtoError::new(
            ErrorCode::InvalidState,
            format!("{what} not allowed in state {:?}", p.drive),
        ))
    };
    let run_over = |why| Effects {
        end_run: Some(why),
        hold_last: true,
        ..Effects::default()
    };
    match ev {
        Event::Arm => match p.drive {
            Disabled => go(Ready, Idle, Effects::default()),
            Ready => Step::Stay,
            _ => refuse("arm"),
        },
        Event::Enable => match p.drive {
            Ready => go(
                Enabled,
                Idle,
                Effects {
                    start_hold: true,
                    ..Effects::default()
                },
            ),
            Enabled => Step::Stay,
            _ => refuse("enable"),
        },
        Event::Disable => match p.drive {
            Ready | Enabled => go(Disabled, Idle, off("disabled")),
            Disabled => Step::Stay,
            Fault => refuse("disable"),
        },
        Event::Stop => match p.drive {
            Fault => go(
                Fault,
                Idle,
                Effects {
                    end_run: Some("stopped"),
                    ..Effects::default()
                },
            ),
            _ => go(Disabled, Idle, off("stopped")),
        },
        Event::Reset => match p.drive {
            Fault => go(
                Disabled,
                Idle,
                Effects {
                    clear_fault: true,
                    ..Effects::default()
                },
            ),
            _ => refuse("reset"),
        },
        Event::Fault(why) => match p.drive {
            Fault => Step::Stay,
            _ => go(Fault, Idle, off(why)),
        },
        Event::LinkLost(why) if armed => go(Fault, Idle, off(why)),
        Event::LinkLost(_) => Step::Stay,
        Event::Deadman if armed => go(Disabled, Idle, off("operator_lost")),
        Event::Deadman => Step::Stay,
        Event::Shutdown => match p.drive {
            Fault => go(Fault, Idle, off("server_stopped")),
            _ => go(Disabled, Idle, off("server_stopped")),
        },
        Event::StartRun => match (p.drive, p.run) {
            (Enabled, Idle) => go(Enabled, Pending, Effects::default()),
            (Enabled, _) => Step::Refuse(ProtoError::new(
                ErrorCode::InvalidState,
                "a run is already going; stop_run first",
            )),
            (d, _) => Step::Refuse(ProtoError::new(
                ErrorCode::InvalidState,
                format!("start_run needs drive enabled (is {d:?})"),
            )),
        },
        Event::FirstSample => match (p.drive, p.run) {
            (Enabled, Pending) => go(
                Enabled,
                Running,
                Effects {
                    begin_run: true,
                    ..Effects::default()
                },
            ),
            _ => Step::Stay,
        },
        Event::StopRun => match p.run {
            Idle => Step::Refuse(ProtoError::new(ErrorCode::InvalidState, "no run is going")),
            _ => go(p.drive, Idle, run_over("stopped")),
        },
        Event::RunDone(why) => match p.run {
            Running => go(p.drive, Idle, run_over(why)),
            _ => Step::Stay,
        },
    }
}
