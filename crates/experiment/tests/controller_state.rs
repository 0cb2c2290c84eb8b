//! `Controller::state` / `Controller::import_state`: a running controller's state moved to
//! another controller of the same settings, bit for bit (what a rig's run hands its twin).

use sea_core::controller::{Controller, Measurement};
use sea_core::Simulation;

/// fig4 run for a while (through the step), its controller's state exported and imported into a
/// fresh controller of the same settings: both then compute the same torques bit for bit, and
/// the imported state reads back unchanged.
#[test]
fn state_moves_to_another_controller_bit_for_bit() {
    let e = sea_experiment::builtin("fig4").unwrap();
    let mut sim = Simulation::new(&e).unwrap();
    for _ in 0..11_000 {
        sim.step();
    }
    let running = sim.controller().clone();
    let mut state = vec![0.0; running.state_len()];
    running.state(&mut state);
    assert!(
        state.iter().any(|v| *v != 0.0),
        "a running controller has state"
    );
    let mut twin = Controller::new(&e.controller, &e.nominal).unwrap();
    twin.import_state(&state).unwrap();
    let mut back = vec![0.0; twin.state_len()];
    twin.state(&mut back);
    assert_eq!(
        state.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        back.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    let mut a = running;
    for k in 0..2000 {
        let t = 5.5 + k as f64 * e.controller.ts_s;
        let m = Measurement {
            q1: 0.3 + 1e-3 * (k as f64 * 0.01).sin(),
            q2: 0.31,
            dq1: 0.0,
            dq2: 0.0,
        };
        let r = e.reference.eval(t);
        let (ua, ub) = (a.step(&m, &r).u, twin.step(&m, &r).u);
        assert_eq!(ua.to_bits(), ub.to_bits(), "sample {k}");
    }
}

/// The named accessors read the state's velocity-filter estimates and last torque: the last torque
/// is the command the last step returned.
#[test]
fn accessors_read_the_filtered_velocities_and_the_last_torque() {
    let e = sea_experiment::builtin("fig4").unwrap();
    let mut c = Controller::new(&e.controller, &e.nominal).unwrap();
    let mut state = vec![0.0; c.state_len()];
    for k in 0..300 {
        let m = Measurement {
            q1: 1e-3 * k as f64,
            q2: 0.5e-3 * k as f64,
            dq1: 0.0,
            dq2: 0.0,
        };
        let u = c
            .step(&m, &e.reference.eval(k as f64 * e.controller.ts_s))
            .u;
        c.state(&mut state);
        assert_eq!(c.filtered_velocities(), [state[1], state[3]]);
        assert_eq!(c.last_torque().to_bits(), u.to_bits());
        assert_eq!(c.last_torque().to_bits(), state[state.len() - 1].to_bits());
    }
    // 1 mrad and 0.5 mrad per 0.5 ms sample: the filters settle on 2 and 1 rad/s.
    let [v1, v2] = c.filtered_velocities();
    assert!(
        (v1 - 2.0).abs() < 1e-6 && (v2 - 1.0).abs() < 1e-6,
        "{v1} {v2}"
    );
}

/// A state of the wrong length or with a non-finite value is refused, and nothing changes.
#[test]
fn bad_states_are_refused_and_change_nothing() {
    let e = sea_experiment::builtin("fig4").unwrap();
    let mut c = Controller::new(&e.controller, &e.nominal).unwrap();
    let n = c.state_len();
    let before = {
        let mut s = vec![0.0; n];
        c.state(&mut s);
        s
    };
    let mut nan = vec![1.0; n];
    nan[n - 1] = f64::NAN;
    for bad in [vec![1.0; n - 1], vec![1.0; n + 1], vec![], nan] {
        assert!(c.import_state(&bad).is_err(), "{bad:?}");
        let mut s = vec![0.0; n];
        c.state(&mut s);
        assert_eq!(s, before);
    }
}
