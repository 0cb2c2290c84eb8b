//! # sea-class
//!
//! Must never: touch a rig except through [`pool::RigPool`], hold a lock across an await, read a
//! clock outside [`service`] (the scheduling modules `queue`, `session`, `booking` and `health`
//! take the time as `now_ms`), or trust a route's input (every name, kind and time is checked).
//!
//! A lab that serves a class: several rigs in a pool, a fair first-come queue that binds a user
//! to a rig only when one is free (late binding), sessions of a set length, bookings under
//! per-group policies, health states from the checks between sessions, and the store that keeps
//! what was acknowledged (SQLite by default). The server implements [`pool::RigPool`] for its
//! rigs and mounts this crate's routes; the scheduling itself is plain data and functions of the
//! time it is given.
//!
//! - [`model`]: the records the store keeps and the routes show.
//! - [`pool`]: the boundary to the server's rigs.
//! - [`queue`], [`session`], [`booking`], [`health`]: the decisions, pure functions of their
//!   inputs and `now_ms` (who gets which free rig, a session's transitions, the booking policy
//!   and the rigs booked slots take or hold, a rig's state and a check's verdict).
//! - [`service`]: the 250 ms ticker that gathers those inputs from the pool and the store and
//!   applies the answers; [`ops`] and [`admin`]: what the routes ask of it.
//! - [`http`]: the REST routes; [`error`]: their refusals.
//! - [`store`]: SQLite (docs/store.md).

pub mod admin;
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
