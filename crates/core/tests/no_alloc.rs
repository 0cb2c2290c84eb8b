//! `Controller::step` must not allocate: counted with a global allocator wrapper.
#![allow(clippy::disallowed_methods)]
// std's f64 methods build the test signal (clippy.toml)
// A counting allocator is the one place this project needs `unsafe`: it only forwards to System.
#![allow(unsafe_code)]

use sea_core::controller::{ControllerConfig, Measurement, Mode};
use sea_core::model::Params;
use sea_core::observer::ObserverKind;
use sea_core::Controller;
#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::counted;

#[test]
fn controller_step_does_not_allocate() {
    for observer in [
        ObserverKind::Paper,
        ObserverKind::Digital,
        ObserverKind::Encoder,
    ] {
        for mode in [Mode::Position, Mode::Force] {
            let cfg = ControllerConfig {
                observer,
                mode,
                ..ControllerConfig::default()
            };
            let mut c = Controller::new(&cfg, &Params::paper()).unwrap();
            let n = counted(|| {
                for i in 0..10_000 {
                    let q = (i as f64 * 1e-3).sin() * 0.1;
                    let m = Measurement {
                        q1: q,
                        q2: 0.9 * q,
                        dq1: 0.0,
                        dq2: 0.0,
                    };
                    std::hint::black_box(c.step(&m, &[0.01, 0.0, 0.0, 0.0, 0.0]));
                }
            });
            assert_eq!(n, 0, "{observer:?} {mode:?} allocated");
        }
    }
}
