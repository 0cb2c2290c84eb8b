//! The drive state machine and the loop's limits, without sockets: one table of commands per
//! state, one check.

use super::*;
use sea_protocol::gateway::RigKind;
use std::time::Duration;

const OP: u64 = 1;
const OTHER: u64 = 2;
const VIEWER: u64 = 3;

fn who(id: u64) -> ClientRef {
    ClientRef {
        id,
        name: format!("c{id}"),
    }
}

fn meas(seq: u64, q2_counts: i64) -> Meas {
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
    }
}

/// A core with a sim gateway that has sent one measurement, and `c1` holding control.
fn core() -> Core {
    let mut cfg = Config::new();
    cfg.log_stderr = false;
    let mut c = Core::new(Arc::new(cfg)).unwrap();
    let rig = RigInfo {
        name: "t".into(),
        kind: RigKind::Sim,
        motor_counts_per_rev: 8192,
        link_counts_per_rev: 4096,
        ts_s: 5e-4,
        torque_limit_nm: 0.2,
        watchdog_s: 0.01,
    };
    let now = Instant::now();
    c.gateway_connect(
        &GatewayHello {
            protocol: 1,
            token: None,
            rig,
            controller_on_device: false,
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
        let (tx, _rx) = mpsc::channel(8);
        c.add_client(Client {
            who: who(id),
            role,
            tx,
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

fn cmd(name: &str) -> UiToServer {
    serde_json::from_value(serde_json::json!({ "type": name })).unwrap()
}

/// Puts the core in `state` through the public commands (and a limit violation for fault).
fn reach(c: &mut Core, state: DriveState) {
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
        let mut c = core();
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
    let mut c = core();
    reach(&mut c, DriveState::Enabled);
    let r = c.on_meas(&meas(1 + MAX_SEQ_GAP + 1, 0), now).unwrap();
    assert_eq!((c.drive(), r.cmd.torque_nm), (DriveState::Fault, 0.0));
    assert_eq!(c.status().fault.unwrap().code, "stale_measurement");
    // Stale measurement noticed by the supervisor.
    let mut c = core();
    reach(&mut c, DriveState::Ready);
    c.supervise(now + Duration::from_secs(5));
    assert_eq!(c.status().fault.unwrap().code, "stale_measurement");
    // Gateway lost while enabled; while disabled it is not a fault.
    let mut c = core();
    reach(&mut c, DriveState::Enabled);
    let s = c.status().gateway.session.unwrap();
    c.gateway_lost(&s);
    assert_eq!(c.status().fault.unwrap().code, "gateway_lost");
    let mut c = core();
    let s = c.status().gateway.session.unwrap();
    c.gateway_lost(&s);
    assert_eq!(c.drive(), DriveState::Disabled);
    // Not enabled: zero torque, power stage follows ready.
    let mut c = core();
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
        let mut c = core();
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
    let mut c = core();
    reach(&mut c, DriveState::Enabled);
    for k in 1..200 {
        let r = c.on_meas(&meas(k, 0), now).unwrap();
        assert!(r.cmd.enable && r.cmd.torque_nm.abs() <= 0.2);
    }
    assert_eq!(c.drive(), DriveState::Enabled);
    let mut flow = Vec::new();
    c.take_flow(&mut flow);
    let records = flow.iter().filter(|f| matches!(f, Flow::Record(_))).count();
    assert_eq!(records, 200, "every sample leaves the loop");
    c.roll_rtt();
    assert_eq!(
        c.status().gateway.rtt_us,
        Some([43, 46, 46]),
        "round trips reported by the gateway"
    );
}
