//! The drive state machine and the loop's limits, without sockets: one table of commands per
//! state, one check.

use super::*;
use sea_protocol::gateway::RigKind;
use std::time::Duration;

pub(super) const OP: u64 = 1;
pub(super) const OTHER: u64 = 2;
pub(super) const VIEWER: u64 = 3;

pub(super) fn who(id: u64) -> ClientRef {
    ClientRef {
        id,
        name: format!("c{id}"),
    }
}

pub(super) fn meas(seq: u64, q2_counts: i64) -> Meas {
    Meas {
        seq,
        t_us: seq * 500,
        q1: q2_counts * 2,
        q2: q2_counts,
        applied_nm: 0.0,
        missed: 0,
        late: 0,
        rtt_us: Some(40 + seq % 7),
        device: None,
        link: None,
    }
}

/// A rig with a sim gateway that has sent one measurement, and `c1` holding control.
pub(super) fn rig() -> Rig {
    let mut cfg = Config::new();
    cfg.log_stderr = false;
    let mut c = Rig::new(Arc::new(cfg)).unwrap();
    let rig = sea_test_support::rig_info("t");
    let now = Instant::now();
    c.gateway_connect(
        &GatewayHello {
            protocol: 1,
            token: None,
            rig,
            controller_on_device: false,
            default_mode: None,
        },
        GatewayIdentity::default(),
        now,
    )
    .unwrap();
    c.on_meas(&meas(0, 0), now).unwrap();
    for (id, role) in [
        (OP, Role::Operator),
        (OTHER, Role::Operator),
        (VIEWER, Role::Viewer),
    ] {
        c.add_client(Member {
            who: who(id),
            role,
            token: None,
            user: Some(format!("u{id}")),
        })
        .unwrap();
    }
    c.command(
        &who(OP),
        Role::Operator,
        &UiToServer::Acquire { id: None },
        now,
    )
    .unwrap();
    c
}

pub(super) fn cmd(name: &str) -> UiToServer {
    serde_json::from_value(serde_json::json!({ "type": name })).unwrap()
}

/// Puts the rig in `state` through the public commands (and a limit violation for fault).
pub(super) fn reach(c: &mut Rig, state: DriveState) {
    let now = Instant::now();
    let mut go = |n: &str| c.command(&who(OP), Role::Operator, &cmd(n), now).unwrap();
    match state {
        DriveState::Disabled => {}
        DriveState::Ready => {
            go("arm");
        }
        DriveState::Enabled | DriveState::Fault => {
            go("arm");
            go("enable");
        }
    }
    if state == DriveState::Fault {
        // 3.5 rad on the link: over the 3 rad limit.
        let counts = (3.5 * 4096.0 / (2.0 * std::f64::consts::PI)) as i64;
        let r = c.on_meas(&meas(1, counts), now).unwrap();
        assert_eq!((r.cmd.torque_nm, r.cmd.enable), (0.0, false));
    }
    assert_eq!(c.drive(), state);
}

/// fig4 prepared for the connected rig, asking for run mode `mode`.
pub(super) fn fig4_run(c: &Rig, mode: Option<RunMode>) -> PendingRun {
    let rig = c.rig_info().cloned().unwrap();
    let mut p = crate::runs::prepare_run(
        &c.cfg.clone(),
        &rig,
        &serde_json::json!("fig4"),
        None,
        "c1#1",
    )
    .unwrap();
    p.requested_mode = mode;
    p
}

/// (start state, who, role, command, Ok(new state) or Err(code))
type Case = (
    DriveState,
    u64,
    Role,
    &'static str,
    Result<DriveState, ErrorCode>,
);

#[test]
fn state_machine_table() {
    use DriveState::*;
    let cases: &[Case] = &[
        (Disabled, OP, Role::Operator, "arm", Ok(Ready)),
        (
            Disabled,
            OP,
            Role::Operator,
            "enable",
            Err(ErrorCode::InvalidState),
        ),
        (
            Disabled,
            OP,
            Role::Operator,
            "reset",
            Err(ErrorCode::InvalidState),
        ),
        (Disabled, OP, Role::Operator, "disable", Ok(Disabled)),
        (Ready, OP, Role::Operator, "enable", Ok(Enabled)),
        (Ready, OP, Role::Operator, "disable", Ok(Disabled)),
        (
            Ready,
            OP,
            Role::Operator,
            "stop_run",
            Err(ErrorCode::InvalidState),
        ),
        (
            Enabled,
            OP,
            Role::Operator,
            "arm",
            Err(ErrorCode::InvalidState),
        ),
        (Enabled, OP, Role::Operator, "disable", Ok(Disabled)),
        (Enabled, OP, Role::Operator, "stop", Ok(Disabled)),
        (Enabled, OTHER, Role::Operator, "stop", Ok(Disabled)),
        (
            Enabled,
            OTHER,
            Role::Operator,
            "disable",
            Err(ErrorCode::Forbidden),
        ),
        (
            Enabled,
            VIEWER,
            Role::Viewer,
            "stop",
            Err(ErrorCode::Forbidden),
        ),
        (
            Fault,
            OP,
            Role::Operator,
            "arm",
            Err(ErrorCode::InvalidState),
        ),
        (
            Fault,
            OP,
            Role::Operator,
            "enable",
            Err(ErrorCode::InvalidState),
        ),
        (
            Fault,
            OP,
            Role::Operator,
            "disable",
            Err(ErrorCode::InvalidState),
        ),
        (Fault, OP, Role::Operator, "stop", Ok(Fault)),
        (Fault, OP, Role::Operator, "reset", Ok(Disabled)),
        (
            Fault,
            VIEWER,
            Role::Viewer,
            "reset",
            Err(ErrorCode::Forbidden),
        ),
        (Disabled, VIEWER, Role::Viewer, "ping", Ok(Disabled)),
    ];
    for (start, id, role, name, want) in cases {
        let mut c = rig();
        reach(&mut c, *start);
        let got = c
            .command(&who(*id), *role, &cmd(name), Instant::now())
            .map(|_| c.drive())
            .map_err(|e| e.code);
        assert_eq!(&got, want, "{start:?} --{name} by c{id}-->");
    }
}

#[test]
fn faults_zero_the_torque_and_need_a_reset() {
    let now = Instant::now();
    // Gap in the gateway's sequence while enabled.
    let mut c = rig();
    reach(&mut c, DriveState::Enabled);
    let r = c.on_meas(&meas(1 + MAX_SEQ_GAP + 1, 0), now).unwrap();
    assert_eq!((c.drive(), r.cmd.torque_nm), (DriveState::Fault, 0.0));
    assert_eq!(c.status().fault.unwrap().code, "stale_measurement");
    // Stale measurement noticed by the supervisor.
    let mut c = rig();
    reach(&mut c, DriveState::Ready);
    c.supervise(now + Duration::from_secs(5));
    assert_eq!(c.status().fault.unwrap().code, "stale_measurement");
    // Gateway lost while enabled; while disabled it is not a fault.
    let mut c = rig();
    reach(&mut c, DriveState::Enabled);
    let s = c.status().gateway.session.unwrap();
    c.gateway_lost(&s);
    assert_eq!(c.status().fault.unwrap().code, "gateway_lost");
    let mut c = rig();
    let s = c.status().gateway.session.unwrap();
    c.gateway_lost(&s);
    assert_eq!(c.drive(), DriveState::Disabled);
    // Not enabled: zero torque, power stage follows ready.
    let mut c = rig();
    reach(&mut c, DriveState::Ready);
    let r = c.on_meas(&meas(1, 0), now).unwrap();
    assert_eq!((r.cmd.torque_nm, r.cmd.enable), (0.0, true));
    // A measurement that does not advance is refused and counted.
    assert_eq!(
        c.on_meas(&meas(1, 0), now).unwrap_err().code,
        ErrorCode::StaleSeq
    );
    assert_eq!(c.status().gateway.server_missed, 1);
    // A rig error reported by the gateway faults the drive from any state.
    for state in [DriveState::Disabled, DriveState::Ready, DriveState::Enabled] {
        let mut c = rig();
        reach(&mut c, state);
        c.rig_fault(&RigFault {
            seq: 1,
            message: "rig: encoder read timed out".into(),
        });
        assert_eq!(c.drive(), DriveState::Fault, "from {state:?}");
        let f = c.status().fault.unwrap();
        assert_eq!(f.code, "rig_fault");
        assert!(f.message.contains("encoder read timed out"));
        let r = c.on_meas(&meas(1, 0), now).unwrap();
        assert_eq!((r.cmd.torque_nm, r.cmd.enable), (0.0, false));
    }
}

#[test]
fn enabled_holds_position_with_the_controller() {
    let now = Instant::now();
    let mut c = rig();
    reach(&mut c, DriveState::Enabled);
    for k in 1..200 {
        let r = c.on_meas(&meas(k, 0), now).unwrap();
        assert!(r.cmd.enable && r.cmd.torque_nm.abs() <= 0.2);
    }
    assert_eq!(c.drive(), DriveState::Enabled);
    let mut flow = Vec::new();
    c.take_flow(&mut flow);
    let records = flow.iter().filter(|f| matches!(f, Flow::Sample(_))).count();
    assert_eq!(records, 200, "every sample leaves the loop");
    c.roll_rtt();
    assert_eq!(
        c.status().gateway.rtt_us,
        Some([43, 46, 46]),
        "round trips reported by the gateway"
    );
}

/// The deadman: nobody in control while enabled -> after the grace the run stops and the drive
/// is disabled; an unattended run goes on.
#[test]
fn deadman_stops_and_disables_unless_unattended() {
    let now = Instant::now();
    let grace = Config::new().deadman_grace.as_secs_f64();
    let later = |s: f64| now + Duration::from_secs_f64(s);
    // A measurement then the supervisor at time `t` (sample `k`).
    let tick = |c: &mut Rig, k: u64, t: f64| {
        c.on_meas(&meas(k, 0), later(t)).unwrap();
        c.supervise(later(t));
    };
    // The operator disconnects while enabled.
    let mut c = rig();
    reach(&mut c, DriveState::Enabled);
    c.remove_client(OP);
    tick(&mut c, 1, 0.1);
    assert!(c.status().deadman_s.is_some(), "counting");
    tick(&mut c, 2, 0.1 + grace / 2.0);
    assert_eq!(c.drive(), DriveState::Enabled, "within the grace");
    tick(&mut c, 3, 0.2 + grace);
    assert_eq!(c.drive(), DriveState::Disabled);
    assert!(c.status().deadman_s.is_none());
    let (events, _) = c.take_events();
    assert!(events
        .iter()
        .any(|e| matches!(e, ServerToUi::Log(l) if l.cmd == "deadman")));
    // Control comes back within the grace: nothing happens.
    let mut c = rig();
    reach(&mut c, DriveState::Ready);
    let op = UiToServer::Release { id: None };
    c.command(&who(OP), Role::Operator, &op, now).unwrap();
    tick(&mut c, 1, 0.1);
    let acq = UiToServer::Acquire { id: None };
    c.command(&who(OP), Role::Operator, &acq, later(0.2))
        .unwrap();
    tick(&mut c, 2, 0.3 + grace);
    assert_eq!(c.drive(), DriveState::Ready);
    // An unattended run goes on without anyone in control.
    let mut c = rig();
    reach(&mut c, DriveState::Enabled);
    let mut p = fig4_run(&c, None);
    p.unattended = true;
    c.start_run(&who(OP), Role::Operator, p, now).unwrap();
    c.on_meas(&meas(1, 0), now).unwrap();
    assert!(c.status().run.is_some_and(|r| r.unattended));
    c.remove_client(OP);
    for k in 2..10 {
        tick(&mut c, k, k as f64 * grace);
    }
    assert_eq!(c.drive(), DriveState::Enabled);
    assert!(c.status().run.is_some(), "the unattended run goes on");
}

/// The limit checks as a pure table: input -> fault code (or none).
#[test]
fn limit_checks_table() {
    let limits = Config::new().limits;
    let ok = LimitInput {
        controller_fault: false,
        u_unsat: 0.1,
        values_finite: true,
        q2: 0.5,
        velocities: (10.0, -10.0),
        over_torque: 0,
    };
    let cases: &[(LimitInput, Option<&str>)] = &[
        (ok, None),
        (
            LimitInput {
                controller_fault: true,
                ..ok
            },
            Some("not_finite"),
        ),
        (
            LimitInput {
                u_unsat: f64::NAN,
                ..ok
            },
            Some("not_finite"),
        ),
        (
            LimitInput {
                values_finite: false,
                ..ok
            },
            Some("not_finite"),
        ),
        (LimitInput { q2: -3.5, ..ok }, Some("link_limit")),
        (
            LimitInput {
                velocities: (0.0, 301.0),
                ..ok
            },
            Some("velocity_limit"),
        ),
        (
            LimitInput {
                velocities: (-301.0, 0.0),
                ..ok
            },
            Some("velocity_limit"),
        ),
        (
            LimitInput {
                over_torque: OVER_TORQUE_SAMPLES - 1,
                ..ok
            },
            None,
        ),
        (
            LimitInput {
                over_torque: OVER_TORQUE_SAMPLES,
                ..ok
            },
            Some("torque_limit"),
        ),
        // The first violated, in order.
        (
            LimitInput {
                q2: 9.0,
                velocities: (999.0, 0.0),
                ..ok
            },
            Some("link_limit"),
        ),
    ];
    for (i, want) in cases {
        assert_eq!(check_limits(i, &limits).map(|f| f.0), *want, "{i:?}");
    }
}

/// The run mode is chosen per run, against what the gateway offers: a host-only rig refuses
/// `on_device` with a clear error; an on-device rig runs either, and the run's mode is in
/// `run_started`, the status and the recorded meta.
#[test]
fn run_mode_is_chosen_per_run_and_checked_against_the_rig() {
    let now = Instant::now();
    let fig4 = fig4_run;
    // The sim rig: host-in-the-loop only.
    let mut c = rig();
    reach(&mut c, DriveState::Enabled);
    let st = c.status().gateway;
    assert_eq!(st.run_modes, vec![RunMode::HostInTheLoop]);
    assert_eq!(st.default_run_mode, Some(RunMode::HostInTheLoop));
    let p = fig4(&c, Some(RunMode::OnDevice));
    let e = c.start_run(&who(OP), Role::Operator, p, now).unwrap_err();
    assert_eq!(e.code, ErrorCode::InvalidSettings);
    assert!(e.message.contains("host_in_the_loop only"), "{}", e.message);
    let p = fig4(&c, None);
    c.start_run(&who(OP), Role::Operator, p, now).unwrap();
    c.take_events();
    c.on_meas(&meas(1, 0), now).unwrap();
    assert_eq!(
        c.status().run.map(|r| r.run_mode),
        Some(RunMode::HostInTheLoop)
    );
    let (events, _) = c.take_events();
    assert!(events.iter().any(|e| matches!(
        e,
        ServerToUi::RunStarted {
            run_mode: RunMode::HostInTheLoop,
            ..
        }
    )));
    let mut flow = Vec::new();
    c.take_flow(&mut flow);
    assert!(flow.iter().any(|f| matches!(
        f,
        Flow::RunStart(m) if m.run_mode == Some(RunMode::HostInTheLoop)
    )));

    // A rig that offers on-device runs, defaulting to them.
    let mut c = rig();
    c.gateway_lost("g1");
    let info = RigInfo {
        name: "dev".into(),
        kind: RigKind::Hardware,
        motor_counts_per_rev: 8192,
        link_counts_per_rev: 4096,
        ts_s: 5e-4,
        torque_limit_nm: 0.2,
        watchdog_s: 0.01,
        firmware: None,
    };
    c.gateway_connect(
        &GatewayHello {
            protocol: 1,
            token: None,
            rig: info,
            controller_on_device: true,
            default_mode: None,
        },
        GatewayIdentity::default(),
        now,
    )
    .unwrap();
    c.on_meas(&meas(0, 0), now).unwrap();
    reach(&mut c, DriveState::Enabled);
    let st = c.status().gateway;
    assert_eq!(
        st.run_modes,
        vec![RunMode::HostInTheLoop, RunMode::OnDevice]
    );
    assert_eq!(st.default_run_mode, Some(RunMode::OnDevice));
    // Host-in-the-loop chosen: starts at once, no settings for the device.
    let p = fig4(&c, Some(RunMode::HostInTheLoop));
    c.start_run(&who(OP), Role::Operator, p, now).unwrap();
    let r = c.on_meas(&meas(1, 0), now).unwrap();
    assert!(r
        .run
        .is_some_and(|i| i.run_id.is_some() && i.device.is_none()));
    c.command(&who(OP), Role::Operator, &cmd("stop_run"), now)
        .unwrap();
    // The default (on-device): the device is sent the settings first.
    let p = fig4(&c, None);
    c.start_run(&who(OP), Role::Operator, p, now).unwrap();
    let r = c.on_meas(&meas(2, 0), now).unwrap();
    assert!(r.run.is_some_and(|i| i.device.is_some()));
    assert!(
        c.status().run.is_none(),
        "waits for the device's first sample"
    );
}

/// A run starts where the hold controller is (bumpless: its torque, observer and velocity
/// filters carry on), and `run_started.start` carries that state: a twin controller importing
/// it (through the JSON the page gets) computes the run's first torque bit for bit.
#[test]
fn a_run_continues_the_held_state_and_run_started_carries_it() {
    let now = Instant::now();
    let mut c = rig();
    reach(&mut c, DriveState::Enabled);
    // Hold with the spring deflected (motor 24 counts ahead of the link): a non-zero torque.
    let at = |seq: u64| Meas {
        q1: 2 * 100 + 24 + (seq % 3) as i64,
        ..meas(seq, 100)
    };
    let mut held = 0.0;
    for seq in 1..400 {
        held = c.on_meas(&at(seq), now).unwrap().cmd.torque_nm;
    }
    assert!(held.abs() > 1e-4, "the hold controller pushes: {held}");
    let p = fig4_run(&c, None);
    c.start_run(&who(OP), Role::Operator, p, now).unwrap();
    c.take_events();
    let first = c.on_meas(&at(400), now).unwrap().cmd.torque_nm;
    let (events, _) = c.take_events();
    let started = events
        .iter()
        .find(|e| matches!(e, ServerToUi::RunStarted { .. }))
        .expect("run_started");
    // What the page gets: the JSON text.
    let v: serde_json::Value =
        serde_json::from_str(&serde_json::to_string(started).unwrap()).unwrap();
    let start: sea_protocol::ui::RunStart = serde_json::from_value(v["start"].clone()).unwrap();
    assert_eq!(start.seq, 400);
    assert_eq!(
        start.held_torque_nm.to_bits(),
        held.to_bits(),
        "the held torque"
    );
    let e = sea_experiment::from_json(&v["experiment"].to_string()).unwrap();
    let mut twin = Controller::new(&e.controller, &e.nominal).unwrap();
    twin.import_state(&start.controller).unwrap();
    let m = Measurement {
        q1: start.q1_rad,
        q2: start.q2_rad,
        dq1: 0.0,
        dq2: 0.0,
    };
    let u = twin.step(&m, &e.reference.eval(0.0)).u;
    assert_eq!(u.to_bits(), first.to_bits(), "the twin's first torque");
    // A fresh start (zero estimates, zero torque) would not have continued the hold.
    let mut fresh = Controller::new(&e.controller, &e.nominal).unwrap();
    fresh.reset(&m);
    let u_fresh = fresh.step(&m, &e.reference.eval(0.0)).u;
    assert!(
        (first - held).abs() < (u_fresh - held).abs(),
        "bumpless: first {first}, held {held}, a fresh start {u_fresh}"
    );
}

/// The transition table, every reachable phase x every event: `.` stays, `!` refuses, else the
/// next phase (`D`isabled, `R`eady, `E`nabled, `F`ault; run `-` idle, `p`ending, `r`unning) and the
/// effects (`end:REASON`, `hold`, `drop`, `clear`, `start_hold`, `begin`).
#[test]
fn the_transition_table() {
    use super::machine::{transition, Event, Phase, RunPhase, Step};
    use DriveState::*;
    use RunPhase::*;
    let phases = [
        (Disabled, Idle),
        (Ready, Idle),
        (Enabled, Idle),
        (Enabled, Pending),
        (Enabled, Running),
        (Fault, Idle),
    ];
    let events = [
        Event::Arm,
        Event::Enable,
        Event::Disable,
        Event::Stop,
        Event::Reset,
        Event::Fault("fault"),
        Event::LinkLost("gateway_lost"),
        Event::Deadman,
        Event::Shutdown,
        Event::StartRun,
        Event::FirstSample,
        Event::StopRun,
        Event::RunDone("completed"),
    ];
    let show = |s: Step| -> String {
        let Step::Go(p, fx) = s else {
            return if s == Step::Stay {
                ".".into()
            } else {
                "!".into()
            };
        };
        let d = match p.drive {
            Disabled => 'D',
            Ready => 'R',
            Enabled => 'E',
            Fault => 'F',
        };
        let r = match p.run {
            Idle => '-',
            Pending => 'p',
            Running => 'r',
        };
        let mut out = format!("{d}{r}");
        if let Some(why) = fx.end_run {
            out += &format!(" end:{why}");
        }
        for (on, name) in [
            (fx.hold_last, "hold"),
            (fx.drop_controller, "drop"),
            (fx.clear_fault, "clear"),
            (fx.start_hold, "start_hold"),
            (fx.begin_run, "begin"),
        ] {
            if on {
                out += &format!(" {name}");
            }
        }
        out
    };
    #[rustfmt::skip]
    let want: [[&str; 13]; 6] = [
        // Arm, Enable, Disable, Stop, Reset, Fault, LinkLost, Deadman, Shutdown, StartRun, FirstSample, StopRun, RunDone
        ["R-", "!", ".", "D- end:stopped drop", "!", "F- end:fault drop", ".", ".", "D- end:server_stopped drop", "!", ".", "!", "."],
        [".", "E- start_hold", "D- end:disabled drop", "D- end:stopped drop", "!", "F- end:fault drop", "F- end:gateway_lost drop", "D- end:operator_lost drop", "D- end:server_stopped drop", "!", ".", "!", "."],
        ["!", ".", "D- end:disabled drop", "D- end:stopped drop", "!", "F- end:fault drop", "F- end:gateway_lost drop", "D- end:operator_lost drop", "D- end:server_stopped drop", "Ep", ".", "!", "."],
        ["!", ".", "D- end:disabled drop", "D- end:stopped drop", "!", "F- end:fault drop", "F- end:gateway_lost drop", "D- end:operator_lost drop", "D- end:server_stopped drop", "!", "Er begin", "E- end:stopped hold", "."],
        ["!", ".", "D- end:disabled drop", "D- end:stopped drop", "!", "F- end:fault drop", "F- end:gateway_lost drop", "D- end:operator_lost drop", "D- end:server_stopped drop", "!", ".", "E- end:stopped hold", "E- end:completed hold"],
        ["!", "!", "!", "F- end:stopped", "D- clear", ".", ".", ".", "F- end:server_stopped drop", "!", ".", "!", "."],
    ];
    for (i, &(drive, run)) in phases.iter().enumerate() {
        for (j, &ev) in events.iter().enumerate() {
            let got = show(transition(Phase { drive, run }, ev));
            assert_eq!(got, want[i][j], "{drive:?}/{run:?} on {ev:?}");
        }
    }
}
