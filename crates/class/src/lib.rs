//! # sea-class
//!
//! A lab that serves a class: several rigs in a pool, a fair first-come queue that binds a user
//! to a rig only when one is free (late binding), sessions of a set length, bookings under
//! per-group policies, health states from the checks between sessions, and the store that keeps
//! what was acknowledged (SQLite by default). The server implements [`pool::RigPool`] for its
//! rigs and mounts this crate's routes; the scheduling itself is plain data and functions of the
//! time it is given.

pub mod booking;
pub mod error;
pub mod health;
pub mod http;
pub mod model;
pub mod ops;
pub mod pool;
pub mod queue;
pub mod service;
pub mod session;
pub mod store;

pub use error::ClassError;
pub use service::{ClassConfig, Service};
