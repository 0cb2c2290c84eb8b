//! `Controller::step` must not allocate: counted with a global allocator wrapper.
// A counting allocator is the one place this project needs `unsafe`: it only forwards to System.
#![allow(unsafe_code)]

use sea_core::controller::{ControllerConfig, Measurement, Mode};
use sea_core::model::Params;
use sea_core::observer::ObserverKind;
use sea_core::Controller;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Only the test's own thread counts (the harness's threads allocate when they like).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTING.with(|c| c.get()) {
            ALLOCS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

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
            let before = ALLOCS.load(Ordering::SeqCst);
            COUNTING.with(|c| c.set(true));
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
            COUNTING.with(|c| c.set(false));
            let after = ALLOCS.load(Ordering::SeqCst);
            assert_eq!(after - before, 0, "{observer:?} {mode:?} allocated");
        }
    }
}
