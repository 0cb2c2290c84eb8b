//! The rig's messages on the NATS bus (`--nats`, [`sea_bus`], `docs/scale.md`): what the rig's
//! viewers get, taken from the same broadcast channels the WebSocket viewers read (so NATS is as
//! far from the loop as a viewer is), published without waiting
//! ([`sea_bus::Publisher::publish`]). Telemetry batches go to `.sample`, status to `.status`,
//! log lines to `.log`, run start and end to `.run`, drive-state changes (from the flow) to
//! `.drive`. A viewer's lag is the bus's loss: counted as dropped. The bus being slow, down or
//! restarting never reaches the rig: at worst this task's receivers lag.

use crate::clients::Frame;
use bytes::Bytes;
use sea_bus::{Kind, Publisher};
use std::sync::Arc;
use tokio::sync::broadcast::{self, error::RecvError};

/// The bus subject kind of an event frame, by its `type` tag (which serde writes first); `None`
/// for what is not the bus's (replies to single clients never reach these channels).
pub fn kind_of(frame: &str) -> Option<Kind> {
    let rest = frame.strip_prefix("{\"type\":\"")?;
    let tag = &rest[..rest.find('"')?];
    match tag {
        "telemetry" => Some(Kind::Sample),
        "status" => Some(Kind::Status),
        "log" => Some(Kind::Log),
        "run_started" | "run_ended" => Some(Kind::Run),
        _ => None,
    }
}

/// Publishes a rig's telemetry and events until both channels close (the rig is gone), under
/// the id `rig` gives (`None`: no rig to name, e.g. no gateway connected: nothing to publish).
pub async fn forward(
    bus: Arc<Publisher>,
    rig: impl Fn() -> Option<String>,
    mut telemetry: broadcast::Receiver<Frame>,
    mut events: broadcast::Receiver<Frame>,
) {
    let (mut t_open, mut e_open) = (true, true);
    while t_open || e_open {
        let (got, open) = tokio::select! {
            r = telemetry.recv(), if t_open => (r, &mut t_open),
            r = events.recv(), if e_open => (r, &mut e_open),
        };
        match got {
            Ok(f) => {
                if let (Some(kind), Some(rig)) = (kind_of(f.as_str()), rig()) {
                    bus.publish(&rig, kind, Bytes::copy_from_slice(f.as_bytes()));
                }
            }
            Err(RecvError::Lagged(n)) => bus.count_dropped(n),
            Err(RecvError::Closed) => *open = false,
        }
    }
}

/// Publishes a drive-state change of rig `rig` (`{"state": .., "fault": ..}`, as Foxglove's
/// `/drive` topic carries it).
pub fn publish_drive(bus: &Publisher, rig: &str, msg: &serde_json::Value) {
    bus.publish(rig, Kind::Drive, Bytes::from(msg.to_string()));
}

#[cfg(test)]
mod tests {
    use super::*;
    use sea_protocol::ui::ServerToUi;

    #[test]
    fn event_frames_map_to_their_subjects() {
        let log = ServerToUi::Log(sea_protocol::ui::LogEntry {
            t_unix_ms: 1,
            who: "server".into(),
            cmd: "x".into(),
            detail: "y".into(),
        });
        let ended = ServerToUi::RunEnded {
            run_id: "r".into(),
            reason: "completed".into(),
            samples: 3,
        };
        assert_eq!(
            kind_of(&serde_json::to_string(&log).unwrap()),
            Some(Kind::Log)
        );
        assert_eq!(
            kind_of(&serde_json::to_string(&ended).unwrap()),
            Some(Kind::Run)
        );
        assert_eq!(kind_of(r#"{"type":"telemetry","n":0}"#), Some(Kind::Sample));
        assert_eq!(kind_of(r#"{"type":"status"}"#), Some(Kind::Status));
        assert_eq!(kind_of(r#"{"type":"ack","id":1}"#), None);
        assert_eq!(kind_of(r#"{"id":1,"type":"log"}"#), None);
        assert_eq!(kind_of("not json"), None);
    }
}
