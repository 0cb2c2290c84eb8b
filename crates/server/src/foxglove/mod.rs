//! `/ws/foxglove`: the live lab for Foxglove and PlotJuggler, the Foxglove WebSocket protocol
//! (`foxglove.websocket.v1`, server side): `serverInfo`, `advertise` of `/sea/sample`,
//! `/sea/drive` and `/sea/log` with their JSON schemas (sea-telemetry), `subscribe` /
//! `unsubscribe`, and binary message-data frames. Read-only: no client publishing, services or
//! parameters are offered, and nothing a client sends reaches the loop. Behind the viewer token
//! like the REST data routes (`Authorization: Bearer` or `?token=`).
//!
//! Fan-out never slows the loop: the telemetry task JSON-encodes each batch once (only while a
//! Foxglove client is connected) and publishes it on a bounded broadcast channel; each client's
//! writer drains it. State (drive, log) has its own channel and is sent first. A client that lags
//! behind the sample channel, or does not take a frame within [`SEND_TIMEOUT`], or lets more than
//! [`MAX_SEND_QUEUE`] bytes queue up, is told so and dropped (the close itself is bounded by
//! [`SEND_TIMEOUT`]).
//!
//! A Foxglove connection is a viewer like a `/ws/ui` one: it counts in `max_clients` (so the
//! operators' reserve holds), is listed by name, and is dropped within a second when its signed
//! token expires or is revoked. What it sends is bounded: frames of at most [`MAX_CLIENT_FRAME`]
//! bytes and [`CLIENT_RATE`] a second ([`Inbound`]). The connection itself is in `conn.rs`; a client that keeps going over is closed.
//! Every close carries a code and a reason.

use axum::extract::ws::Message;
use sea_protocol::ui::LoopSample;
use sea_telemetry::{topics, write_sample_json, TOPIC_DRIVE, TOPIC_LOG, TOPIC_SAMPLE};
use serde_json::{json, Value};
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::broadcast;

mod conn;
pub use conn::{handler, Admit, Inbound};

/// The WebSocket subprotocol.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Largest frame a client may send (subscribe lists: 16 subscriptions take under 1 KiB), bytes.
pub const MAX_CLIENT_FRAME: usize = 16 << 10;
/// Frames a client may send a second ...
pub const CLIENT_RATE: f64 = 10.0;
/// ... in bursts of this many.
pub const CLIENT_BURST: f64 = 20.0;
/// Frames refused for the rate before the client is closed.
pub const CLIENT_REFUSALS: u64 = 50;
/// Bytes the WebSocket may hold for a client that does not read (beyond the kernel's buffer).
pub const MAX_SEND_QUEUE: usize = 1 << 20;
/// Most subscriptions a client may hold.
pub const MAX_SUBSCRIPTIONS: usize = 16;
/// A frame not taken by the client within this time drops it.
pub const SEND_TIMEOUT: Duration = Duration::from_secs(2);
/// Batches the sample channel holds per client before it lags (at 2 kHz and 10-sample batches
/// 256 batches are ~1.3 s).
pub const SAMPLE_CAPACITY: usize = 256;

/// Channel ids as advertised.
pub(crate) const CH_SAMPLE: u64 = 1;
const CH_DRIVE: u64 = 2;
const CH_LOG: u64 = 3;

/// One encoded message: log time (ns since the Unix epoch) and JSON payload.
pub type Encoded = (u64, Vec<u8>);

/// The fan-out of the live topics to Foxglove clients.
#[derive(Debug, Clone)]
pub struct Hub {
    /// Batches of encoded `/sea/sample` messages.
    pub samples: broadcast::Sender<Arc<Vec<Encoded>>>,
    /// `(channel id, message)` of `/sea/drive` and `/sea/log`.
    pub state: broadcast::Sender<Arc<(u64, Encoded)>>,
    /// Log time of the last sample published, ns (sample log times never go back).
    last_ns: Arc<std::sync::atomic::AtomicU64>,
}

impl Default for Hub {
    fn default() -> Self {
        Self {
            samples: broadcast::channel(SAMPLE_CAPACITY).0,
            state: broadcast::channel(1024).0,
            last_ns: Arc::default(),
        }
    }
}

impl Hub {
    /// Publishes a batch of samples (encoded once, only if a client listens). `now_ns` is the
    /// wall clock at the batch's last sample; earlier samples get their run-time offsets.
    pub fn publish_samples(&self, batch: &[LoopSample], now_ns: u64) {
        if self.samples.receiver_count() == 0 || batch.is_empty() {
            return;
        }
        use std::sync::atomic::Ordering::Relaxed;
        let t_last = batch[batch.len() - 1].row.t;
        let mut last = self.last_ns.load(Relaxed);
        let msgs = batch
            .iter()
            .map(|s| {
                let back = ((t_last - s.row.t).max(0.0) * 1e9).round() as u64;
                let mut b = Vec::with_capacity(512);
                write_sample_json(&s.row, &mut b);
                // wall clock of the sample, but never before the one published last
                last = now_ns.saturating_sub(back).max(last + 1);
                (last, b)
            })
            .collect();
        self.last_ns.store(last, Relaxed);
        let _ = self.samples.send(Arc::new(msgs));
    }

    /// Publishes a drive state change.
    pub fn publish_drive(&self, msg: &Value, now_ns: u64) {
        if self.state.receiver_count() > 0 {
            let b = serde_json::to_vec(msg).unwrap_or_default();
            let _ = self.state.send(Arc::new((CH_DRIVE, (now_ns, b))));
        }
    }

    /// Publishes an audit-log line (a JSON `LogEntry`).
    pub fn publish_log(&self, line: &str, now_ns: u64) {
        if self.state.receiver_count() > 0 {
            let _ = self
                .state
                .send(Arc::new((CH_LOG, (now_ns, line.as_bytes().to_vec()))));
        }
    }
}

/// `serverInfo` and `advertise`, the first two frames.
pub fn hello_frames() -> [String; 2] {
    let info = json!({
        "op": "serverInfo",
        "name": format!("sea-server {}", env!("CARGO_PKG_VERSION")),
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": {},
        "sessionId": format!("{}", crate::clock::unix_ms()),
    });
    let ids = [
        (TOPIC_SAMPLE, CH_SAMPLE),
        (TOPIC_DRIVE, CH_DRIVE),
        (TOPIC_LOG, CH_LOG),
    ];
    let channels: Vec<Value> = topics()
        .into_iter()
        .filter_map(|t| {
            let id = ids.iter().find(|(n, _)| *n == t.topic)?.1;
            Some(json!({
                "id": id,
                "topic": t.topic,
                "encoding": "json",
                "schemaName": t.schema_name,
                "schema": t.schema.to_string(),
                "schemaEncoding": "jsonschema",
            }))
        })
        .collect();
    [
        info.to_string(),
        json!({"op": "advertise", "channels": channels}).to_string(),
    ]
}

/// A `messageData` frame: opcode 1, subscription id (u32 LE), log time (u64 LE), payload.
pub fn message_data(sub: u32, log_time_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut f = Vec::with_capacity(13 + payload.len());
    f.push(1);
    f.extend_from_slice(&sub.to_le_bytes());
    f.extend_from_slice(&log_time_ns.to_le_bytes());
    f.extend_from_slice(payload);
    f
}

pub(crate) fn status(level: u8, message: &str) -> Message {
    Message::Text(
        json!({"op": "status", "level": level, "message": message})
            .to_string()
            .into(),
    )
}

/// Applies one client text frame to `subs` (subscription id -> channel id); a `status`
/// warning for what is refused.
pub fn apply_client_op(text: &str, subs: &mut HashMap<u32, u64>) -> Option<String> {
    let v: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(_) => return Some("not JSON".into()),
    };
    match v["op"].as_str() {
        Some("subscribe") => {
            for s in v["subscriptions"].as_array().into_iter().flatten() {
                let (Some(id), Some(ch)) = (s["id"].as_u64(), s["channelId"].as_u64()) else {
                    return Some("subscribe: id and channelId must be integers".into());
                };
                if ![CH_SAMPLE, CH_DRIVE, CH_LOG].contains(&ch) {
                    return Some(format!("subscribe: no channel {ch}"));
                }
                let Ok(id) = u32::try_from(id) else {
                    return Some("subscribe: id must fit in 32 bits".into());
                };
                if subs.len() >= MAX_SUBSCRIPTIONS && !subs.contains_key(&id) {
                    return Some(format!("at most {MAX_SUBSCRIPTIONS} subscriptions"));
                }
                subs.insert(id, ch);
            }
            None
        }
        Some("unsubscribe") => {
            for id in v["subscriptionIds"].as_array().into_iter().flatten() {
                if let Some(id) = id.as_u64().and_then(|i| u32::try_from(i).ok()) {
                    subs.remove(&id);
                }
            }
            None
        }
        Some(op) => Some(format!("{op}: not offered (this server is read-only)")),
        None => Some("no op".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn client_ops_are_bounded_and_read_only() {
        let mut subs = HashMap::new();
        assert!(apply_client_op(
            r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":1},{"id":8,"channelId":2}]}"#,
            &mut subs
        )
        .is_none());
        assert_eq!(subs.get(&7), Some(&CH_SAMPLE));
        assert!(apply_client_op(
            r#"{"op":"subscribe","subscriptions":[{"id":9,"channelId":99}]}"#,
            &mut subs
        )
        .is_some());
        assert!(
            apply_client_op(r#"{"op":"unsubscribe","subscriptionIds":[7]}"#, &mut subs).is_none()
        );
        assert!(!subs.contains_key(&7));
        for op in ["advertise", "publish", "setParameters", "callService"] {
            let w = apply_client_op(&format!(r#"{{"op":"{op}"}}"#), &mut subs).unwrap();
            assert!(w.contains("read-only"), "{w}");
        }
        assert!(apply_client_op("nope", &mut subs).is_some());
        for i in 0..40 {
            let _ = apply_client_op(
                &format!(
                    r#"{{"op":"subscribe","subscriptions":[{{"id":{},"channelId":3}}]}}"#,
                    100 + i
                ),
                &mut subs,
            );
        }
        assert_eq!(subs.len(), MAX_SUBSCRIPTIONS);
        let f = message_data(5, 0x0102, b"{}");
        assert_eq!(&f[..5], &[1, 5, 0, 0, 0]);
        assert_eq!(&f[5..13], &0x0102u64.to_le_bytes());
        let [info, adv] = hello_frames();
        assert!(info.contains("serverInfo") && !info.contains("clientPublish"));
        let adv: Value = serde_json::from_str(&adv).unwrap();
        assert_eq!(adv["channels"].as_array().unwrap().len(), 3);
        assert_eq!(adv["channels"][0]["topic"], TOPIC_SAMPLE);
    }
}
