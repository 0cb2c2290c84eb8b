//! # sea-core
//!
//! Must never: do IO, read a clock, spawn threads, depend on tokio, axum, serde_json,
//! wasm-bindgen or web-sys, allocate in `Controller::step`, or panic on bad numbers (numerics
//! return `Result`/`Option`). `scripts/test.sh` checks the dependency tree and greps the source.
//!
//! The one implementation of the unified robust motion controller for series elastic actuators
//! (E. Sariyildiz, G. Chen, H. Yu, "A Unified Robust Motion Controller Design for Series Elastic
//! Actuators"), and a truth plant to test it against.
//!
//! Pure: no IO, no clock, no threads, no allocation in [`Controller::step`]. Every numeric entry
//! point returns `Result`/`Option` on bad input instead of panicking.
//!
//! Data flows one way: measurement -> velocity estimate -> disturbance observer -> flatness
//! references -> state feedback -> torque.
//!
//! ```
//! use sea_core::{model::Params, gains::{acker_continuous, Pole}};
//! let p = Params::paper();
//! let k = acker_continuous(&p.a(), &p.b(), &[Pole::real(-100.0); 4]).unwrap();
//! assert!((k[0] + 0.1056).abs() < 5e-5);
//! ```

#![no_std]

extern crate alloc;
#[cfg(any(feature = "std", test))]
extern crate std;

pub mod analysis;
pub mod controller;
pub mod error;
pub mod experiment;
pub mod expm;
pub mod flatness;
pub mod frequency;
pub mod gains;
pub mod linalg;
pub mod locus;
pub mod map;
pub mod math;
pub mod metrics;
pub mod model;
pub mod names;
pub mod observer;
pub mod plant;
pub mod reference;
pub mod rng;
pub mod sim;
pub mod telemetry;
pub mod velocity;

pub use controller::{Controller, ControllerConfig, Law, Measurement, Mode, Output};
pub use error::CoreError;
pub use experiment::Experiment;
/// Re-exported so users name the same matrix types.
pub use nalgebra;
pub use sim::Simulation;
pub use telemetry::Row;
