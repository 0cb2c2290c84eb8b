//! The class service's sessions on one rig ([`super::session`]), without sockets: who may take
//! the lock under each gate, what a session's end leaves, the server's own run.

use super::session::Gate;
use super::tests::{cmd, fig4_run, meas, reach, rig, who, OP, OTHER};
use super::*;

fn op(c: &mut Rig, id: u64, name: &str) -> Result<String, ProtoError> {
    c.command(&who(id), Role::Operator, &cmd(name), Instant::now())
}

#[test]
fn a_bound_rig_takes_only_its_users_clients() {
    let mut c = rig(); // u1's client c1 holds the lock, gate open
    assert_eq!(c.gate(), &Gate::Open);
    c.bind_session("u2", 1_000);
    // The holder was not u2's: it lost the lock.
    assert!(c.lock.holder().is_none());
    let e = op(&mut c, OP, "acquire").unwrap_err();
    assert_eq!(e.code, ErrorCode::Forbidden, "{e:?}");
    assert!(e.message.contains("another user's session"), "{e:?}");
    assert_eq!(op(&mut c, OTHER, "acquire").unwrap(), "granted");
    // The lock works as before inside the session: arm, enable, a run.
    op(&mut c, OTHER, "arm").unwrap();
    op(&mut c, OTHER, "enable").unwrap();
    // Hand-over only to the same user's clients.
    let to = |id| UiToServer::Handover { id: None, to: id };
    let e = c
        .command(&who(OTHER), Role::Operator, &to(OP), Instant::now())
        .unwrap_err();
    assert_eq!(e.code, ErrorCode::Forbidden);
    assert!(c.lock.is_holder(OTHER));
    // A holder of the bound user keeps the lock when bound again.
    c.bind_session("u2", 2_000);
    assert!(c.lock.is_holder(OTHER));
    assert_eq!(
        c.gate(),
        &Gate::Bound {
            user: "u2".into(),
            until_ms: 2_000
        }
    );
}

#[test]
fn a_session_end_stops_the_run_disables_releases_and_closes() {
    let mut c = rig();
    c.bind_session("u1", 1_000);
    assert!(
        c.lock.is_holder(OP),
        "the bound user's holder keeps the lock"
    );
    reach(&mut c, DriveState::Enabled);
    let p = fig4_run(&c, None);
    c.start_run(&who(OP), Role::Operator, p, Instant::now())
        .unwrap();
    c.on_meas(&meas(1, 0), Instant::now()).unwrap();
    assert!(c.status().run.is_some());
    c.end_session("session_over");
    assert_eq!(c.drive(), DriveState::Disabled);
    assert!(c.status().run.is_none());
    assert!(c.lock.holder().is_none());
    assert_eq!(c.gate(), &Gate::Closed);
    // The next measurement gets zero torque, not enabled.
    let r = c.on_meas(&meas(2, 0), Instant::now()).unwrap();
    assert_eq!((r.cmd.torque_nm, r.cmd.enable), (0.0, false));
    let e = op(&mut c, OP, "acquire").unwrap_err();
    assert!(e.message.contains("between sessions"), "{e:?}");
    // In fault the session's end leaves the fault (and zero torque) for an explicit reset.
    let mut f = rig();
    reach(&mut f, DriveState::Fault);
    f.end_session("session_over");
    assert_eq!(f.drive(), DriveState::Fault);
    assert_eq!(f.gate(), &Gate::Closed);
}

#[test]
fn notices_reach_only_the_users_clients() {
    let mut c = rig();
    let _ = c.take_to_clients();
    c.notify_user("u2", "1 min left");
    let sent = c.take_to_clients();
    assert_eq!(sent.len(), 1, "{sent:?}");
    match &sent[0] {
        ToClient::Send(id, ServerToUi::Log(e)) => {
            assert_eq!((*id, e.detail.as_str()), (OTHER, "1 min left"));
        }
        m => panic!("{m:?}"),
    }
    c.notify_user("nobody", "x");
    assert!(c.take_to_clients().is_empty());
}

#[test]
fn the_servers_own_run_needs_an_unbound_unheld_rig() {
    let mut c = rig();
    let p = fig4_run(&c, None);
    let e = c.start_server_run(p).unwrap_err();
    assert_eq!(e.code, ErrorCode::Busy, "c1 holds the lock");
    op(&mut c, OP, "release").unwrap();
    c.bind_session("u1", 1);
    let e = c.start_server_run(fig4_run(&c, None)).unwrap_err();
    assert_eq!(e.code, ErrorCode::Busy, "bound");
    c.end_session("over");
    let id = c.start_server_run(fig4_run(&c, None)).unwrap();
    assert_eq!(
        c.drive(),
        DriveState::Enabled,
        "armed and enabled by the server"
    );
    c.on_meas(&meas(1, 0), Instant::now()).unwrap();
    let run = c.status().run.unwrap();
    assert_eq!(run.id, id);
    assert!(run.unattended, "no deadman: nobody is in control");
    // Nobody may take the lock meanwhile: the gate is closed.
    assert!(op(&mut c, OP, "acquire").is_err());
}
