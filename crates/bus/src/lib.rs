//! # sea-bus
//!
//! ## What this crate must never do
//!
//! - block or slow its caller: [`Publisher::publish`] is a `try_send` into a bounded queue; a
//!   full queue drops the message and counts it ([`BusStatus::dropped`]), NATS being slow, down
//!   or restarting is the background task's problem, never the rig loop's;
//! - put a credential on a command line or in a log line ([`Auth`] is read from a file or the
//!   environment, and its `Debug` hides secrets);
//! - publish on a subject outside the documented scheme ([`subjects`]).
//!
//! The telemetry bus of a lab that outgrows one server: a rig's server publishes what its viewers
//! get (telemetry batches, drive-state changes, run start/end, audit lines) on NATS subjects of
//! one scheme, `sea.<lab>.<rig>.<kind>` ([`subjects`]), each message with a per-subject sequence
//! number in the `Sea-Seq` header so a subscriber sees a gap as a gap. [`Publisher`] is the
//! rig server's side; [`Feed`] a subscriber's (an edge server's, a test's).
//! Protocol and deployment: `docs/scale.md`.

pub mod auth;
pub mod feed;
pub mod publisher;
pub mod remote;
pub mod subjects;

/// The NATS client this crate speaks through (its types are in this crate's API).
pub use async_nats;
pub use auth::Auth;
pub use feed::{Feed, FeedMessage};
pub use publisher::{BusConfig, BusStatus, Publisher};
pub use subjects::{Kind, Subjects};

use thiserror::Error;

/// The header that carries a message's sequence number on its subject (1, 2, ...).
pub const SEQ_HEADER: &str = "Sea-Seq";

/// Why the bus refused something.
#[derive(Debug, Error)]
pub enum BusError {
    /// A lab or rig name that cannot be a subject token, an unknown kind.
    #[error("{0}")]
    Name(String),
    /// A credentials file that cannot be read or parsed.
    #[error("NATS credentials: {0}")]
    Credentials(String),
    /// Connecting or subscribing failed.
    #[error("NATS: {0}")]
    Nats(String),
}
