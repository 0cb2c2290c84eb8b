//! The class's records: what the store keeps and the routes show. Times are milliseconds since
//! the Unix epoch (`u64`), durations seconds, unless a name says otherwise.

use serde::{Deserialize, Serialize};

/// A rig's state as the pool shows it (the most important that holds, in this order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RigState {
    /// Its gateway is not connected.
    Offline,
    /// An admin took it out of the pool.
    Suspended,
    /// Bound to a user's session (or running its health check).
    InSession,
    /// The last health check failed or faulted: quarantined, not handed out.
    Unhealthy,
    /// The last health check drifted from the reference: handed out, flagged.
    Degraded,
    /// The last health check is within limits.
    Healthy,
    /// Connected, not checked yet.
    Unknown,
}

/// The outcome of one health check.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Every parameter within limits of the reference.
    Healthy,
    /// Drifted, still usable.
    Degraded,
    /// Far off, or the run faulted.
    Unhealthy,
}

/// A user group's policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Group {
    /// Name, 1..64 characters of `[A-Za-z0-9_.-]`.
    pub name: String,
    /// Length of a session (and of a booked slot), s.
    pub session_s: u64,
    /// Most bookings a user of the group may hold starting on one UTC day.
    pub bookings_per_day: u32,
    /// How far ahead a slot may be booked, s.
    pub book_ahead_s: u64,
    /// Most hours of sessions a user of the group may use in total (booked and queued).
    pub total_hours: f64,
}

/// A booked slot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Booking {
    /// Id (the store's).
    pub id: i64,
    /// Who booked.
    pub user: String,
    /// The user's group.
    pub group: String,
    /// Any rig of this kind ...
    pub kind: String,
    /// ... or this rig.
    pub rig: Option<String>,
    /// Slot start, ms.
    pub start_ms: u64,
    /// Slot end, ms.
    pub end_ms: u64,
    /// Cancelled by the user or an admin.
    pub cancelled: bool,
}

/// A place in the queue.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ticket {
    /// Id (the store's), increasing in the order places were given: the queue's order.
    pub id: i64,
    /// Who waits.
    pub user: String,
    /// The user's group.
    pub group: String,
    /// Any rig of this kind ...
    pub kind: String,
    /// ... or this rig.
    pub rig: Option<String>,
    /// When the place was given, ms.
    pub joined_ms: u64,
}

/// A session: a user bound to a rig, as the usage record keeps it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Session {
    /// Id (the store's).
    pub id: i64,
    /// Who.
    pub user: String,
    /// The user's group.
    pub group: String,
    /// Which rig.
    pub rig: String,
    /// Bound at, ms.
    pub start_ms: u64,
    /// Ends (or ended) at, ms.
    pub end_ms: u64,
    /// Why it ended (`time_up`, `no_show`, `released`, `rig_offline`, `admin`), `None` while it
    /// runs.
    pub ended: Option<String>,
    /// The booking it came from, if any.
    pub booking: Option<i64>,
}

/// One health check of a rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HealthRecord {
    /// Id (the store's).
    pub id: i64,
    /// Which rig.
    pub rig: String,
    /// When it ended, ms.
    pub at_ms: u64,
    /// The outcome.
    pub verdict: Verdict,
    /// Why, in a sentence (the parameters that drifted, the fault).
    pub reason: String,
    /// The fitted parameters with their 95 % half-widths, as the identification reports them:
    /// `{"k": {"value": .., "half_width": ..}, "m1": .., ...}`.
    pub fit: serde_json::Value,
}
