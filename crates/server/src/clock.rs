//! The wall clock, in one place: milliseconds since the Unix epoch for logs, run files and
//! status. The loop itself runs on the `Instant`s its callers pass in.

/// Milliseconds since the Unix epoch.
pub fn unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default()
        .as_millis() as u64
}
