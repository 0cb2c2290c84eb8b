//! The boundary to the server: what sea-class needs from the rigs it schedules. The server
//! implements [`RigPool`] over its rig slots; sea-class never touches a rig any other way.

use serde::Serialize;

/// A boxed future the trait's async method returns (the trait stays object safe).
pub type BoxFuture<T> = std::pin::Pin<Box<dyn std::future::Future<Output = T> + Send>>;

/// One rig as the server sees it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoolRig {
    /// The gateway's `RigInfo.name`, 1..64 characters of `[A-Za-z0-9_.-]`.
    pub id: String,
    /// `"sim"` or `"hardware"` (`RigInfo.kind` as on the wire).
    pub kind: String,
    /// Its gateway is connected now.
    pub connected: bool,
    /// The `RigInfo` JSON (and the gateway session) as the Rig tab shows it.
    pub identity: serde_json::Value,
    /// Name of the user holding the operator lock now, if any.
    pub holder: Option<String>,
    /// A run is in progress.
    pub running: bool,
    /// The drive state, e.g. `"disabled"`, `"fault"`.
    pub drive: String,
}

/// What a health-check run recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckRun {
    /// Sample time, s.
    pub ts_s: f64,
    /// Motor torque command per sample, N m (as `sea_ident::RunData` wants it).
    pub u: Vec<f64>,
    /// Measured motor angle per sample, rad.
    pub q1: Vec<f64>,
    /// Measured link angle per sample, rad.
    pub q2: Vec<f64>,
    /// The run faulted or was cut: why.
    pub fault: Option<String>,
}

/// The rigs of one server, as the class service drives them.
pub trait RigPool: Send + Sync + 'static {
    /// Every rig the pool knows (connected or not), in any order.
    fn rigs(&self) -> Vec<PoolRig>;
    /// From now until `until_ms`, only `user` may acquire the rig's operator lock (the existing
    /// lock, hand-over and deadman keep working inside; hand-over only to the same user's clients).
    fn bind(&self, rig: &str, user: &str, until_ms: u64) -> Result<(), String>;
    /// A notice to `user`'s clients on `rig` (a `log` entry they see; e.g. "1 min left").
    fn notify(&self, rig: &str, user: &str, text: &str);
    /// End the binding: stop any run, disable the drive, release the lock, nobody may acquire
    /// until the next bind. `reason` goes to the audit log.
    fn unbind(&self, rig: &str, reason: &str);
    /// Run `experiment` (a sea-core experiment as JSON, the health-check multisine) on an unbound
    /// rig as the server itself (no operator), recording as a normal run; resolves when it ends.
    fn check_run(
        &self,
        rig: &str,
        experiment: serde_json::Value,
    ) -> BoxFuture<Result<CheckRun, String>>;
}
