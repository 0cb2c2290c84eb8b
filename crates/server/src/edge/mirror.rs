//! The edge's copy of every rig it hears on the bus: per rig a [`Mirror`] with the same two
//! broadcast channels a rig server's slot has (telemetry batches; status, log and run events),
//! so an edge viewer's writer is the rig server's ([`crate::ws_ui::writer`]), plus the last
//! status (a viewer's welcome) and the last presence (the edge's list of rigs, where runs are
//! downloaded). What reaches a channel is the rig server's frame, byte for byte, once its subject
//! and its `type` agree: nothing on the bus is trusted to be what its subject says.

use crate::clients::Frame;
use bytes::Bytes;
use sea_bus::remote::{Presence, CLOSE_HEADER, PRESENCE_EXPIRY, TO_HEADER};
use sea_bus::Kind;
use sea_protocol::ui::{ServerToUi, Status};
use sea_protocol::{ErrorCode, ProtoError, MAX_TRANSPORT_FRAME};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex, RwLock};
use std::time::Instant;
use tokio::sync::broadcast;

/// Most rigs an edge mirrors: a publisher inventing rig ids cannot grow the edge without bound.
pub const MAX_RIGS: usize = 1024;
/// Event frames buffered per viewer before it counts as lagging (as a rig server's slot).
pub const EVENTS_CAPACITY: usize = 1024;

/// A mirror's telemetry channel holds at least this many batches: after a NATS outage the rig
/// server's publisher sends what it queued at once, and a viewer must not be dropped as lagging
/// for the bus's own burst (it gets that backlog, then the live batches). 1024 batches of 50
/// samples are 25 s of a 2 kHz rig: a longer outage's backlog still drops the edge's viewers
/// (they are told `lagged` and reconnect). About 5 KB a batch, held once per rig (a broadcast
/// channel keeps its last `capacity` values), shared by every viewer.
pub const BURST: usize = 1024;

/// One rig as the edge knows it from the bus.
pub struct Mirror {
    /// The rig's id.
    pub id: String,
    /// Its telemetry batches (`telemetry` frames), as its server broadcasts them.
    pub telemetry: broadcast::Sender<Frame>,
    /// Its events: `status`, `log`, `run_started`, `run_ended`.
    pub events: broadcast::Sender<Frame>,
    seen: Mutex<Seen>,
}

#[derive(Default)]
struct Seen {
    status: Option<Status>,
    presence: Option<(Presence, Instant)>,
    /// Listed when the last sweep looked (for the log's "appeared" and "gone").
    listed: bool,
}

impl Mirror {
    fn new(id: &str, telemetry_capacity: usize) -> Self {
        Self {
            id: id.to_string(),
            telemetry: broadcast::channel(telemetry_capacity.max(BURST)).0,
            events: broadcast::channel(EVENTS_CAPACITY).0,
            seen: Mutex::default(),
        }
    }

    fn seen(&self) -> std::sync::MutexGuard<'_, Seen> {
        self.seen.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The last status its server published.
    pub fn status(&self) -> Option<Status> {
        self.seen().status.clone()
    }

    /// Its last presence, if younger than [`PRESENCE_EXPIRY`] at `now`.
    pub fn presence(&self, now: Instant) -> Option<Presence> {
        match &self.seen().presence {
            Some((p, at)) if now.saturating_duration_since(*at) < PRESENCE_EXPIRY => {
                Some(p.clone())
            }
            _ => None,
        }
    }

    /// Whether the edge lists it at `now` (its presence is fresh).
    pub fn listed(&self, now: Instant) -> bool {
        self.presence(now).is_some()
    }
}

/// A frame of a rig's server for one connection of this edge ([`Kind::Direct`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Direct {
    /// The edge's id of the connection.
    pub client: u64,
    /// The frame for the browser, if the message carries one.
    pub frame: Option<Frame>,
    /// Close the connection with this reason ([`CLOSE_HEADER`]).
    pub close: Option<String>,
}

/// What became of one bus message.
#[derive(Debug, Clone, PartialEq)]
pub enum Routed {
    /// Into a mirror (its channels, its status or presence).
    Mirrored,
    /// For one of this edge's connections.
    Direct(Direct),
    /// Not for this edge or not what its subject says: ignored (and counted).
    Ignored,
}

/// Every rig the edge heard of, by id.
pub struct Mirrors {
    /// This edge's name (the edge part of [`TO_HEADER`]).
    edge: String,
    map: RwLock<BTreeMap<String, Arc<Mirror>>>,
    telemetry_capacity: usize,
    messages: AtomicU64,
    ignored: AtomicU64,
}

/// A change in the edge's list of rigs, for the log.
#[derive(Debug, Clone, PartialEq)]
pub enum Listing {
    /// The rig's presence arrived: it is listed, held by `server`.
    Appeared {
        /// The rig.
        rig: String,
        /// The server that holds it.
        server: String,
    },
    /// No presence for [`PRESENCE_EXPIRY`]: no longer listed.
    Gone {
        /// The rig.
        rig: String,
    },
}

impl Mirrors {
    /// No rig yet; `edge` is this edge's name, `telemetry_capacity` each viewer's telemetry
    /// buffer (`Config::telemetry_capacity`).
    pub fn new(edge: &str, telemetry_capacity: usize) -> Self {
        Self {
            edge: edge.to_string(),
            map: RwLock::default(),
            telemetry_capacity,
            messages: AtomicU64::new(0),
            ignored: AtomicU64::new(0),
        }
    }

    fn read(&self) -> std::sync::RwLockReadGuard<'_, BTreeMap<String, Arc<Mirror>>> {
        self.map.read().unwrap_or_else(|p| p.into_inner())
    }

    /// The mirror of rig `id`, if the edge heard of it.
    pub fn get(&self, id: &str) -> Option<Arc<Mirror>> {
        self.read().get(id).cloned()
    }

    /// Every mirror, in id order.
    pub fn all(&self) -> Vec<Arc<Mirror>> {
        self.read().values().cloned().collect()
    }

    /// Bus messages taken so far, and of them those ignored.
    pub fn counts(&self) -> (u64, u64) {
        (self.messages.load(Relaxed), self.ignored.load(Relaxed))
    }

    fn get_or_add(&self, id: &str) -> Option<Arc<Mirror>> {
        if let Some(m) = self.get(id) {
            return Some(m);
        }
        let mut map = self.map.write().unwrap_or_else(|p| p.into_inner());
        if map.len() >= MAX_RIGS && !map.contains_key(id) {
            return None;
        }
        let m = map
            .entry(id.to_string())
            .or_insert_with(|| Arc::new(Mirror::new(id, self.telemetry_capacity)));
        Some(m.clone())
    }

    /// The rig a connection or request names with `?rig=ID` (one whose status the edge has:
    /// a welcome needs it); without one, as [`crate::pool::Pool::resolve`]: the only rig, else
    /// the first listed one in id order. Anything else: `not_found`, saying why.
    pub fn resolve(&self, rig: Option<&str>, now: Instant) -> Result<Arc<Mirror>, ProtoError> {
        let known = |m: &Arc<Mirror>| m.status().is_some();
        if let Some(id) = rig {
            return self.get(id).filter(known).ok_or_else(|| {
                ProtoError::new(
                    ErrorCode::NotFound,
                    format!("no rig {id:?} on the bus (no presence or status heard)"),
                )
            });
        }
        let rigs: Vec<_> = self.all().into_iter().filter(known).collect();
        if rigs.len() == 1 {
            return Ok(rigs[0].clone());
        }
        if let Some(m) = rigs.iter().find(|m| m.listed(now)) {
            return Ok(m.clone());
        }
        Err(ProtoError::new(
            ErrorCode::NotFound,
            if rigs.is_empty() {
                "no rig on the bus yet (no status heard)".to_string()
            } else {
                format!(
                    "{} rigs, none online: name one with ?rig=ID (GET /api/rigs)",
                    rigs.len()
                )
            },
        ))
    }

    /// Takes one bus message of rig `rig` and `kind` (never [`Kind::Cmd`]: those are the rig
    /// servers'): telemetry to the rig's telemetry channel; status, log and run frames to its
    /// events (a status also kept); presence kept; a direct frame addressed to this edge handed
    /// back; drive-state changes are Foxglove's, which an edge does not serve.
    pub fn take(
        &self,
        rig: &str,
        kind: Kind,
        headers: Option<&sea_bus::async_nats::HeaderMap>,
        payload: &Bytes,
        now: Instant,
    ) -> Routed {
        self.messages.fetch_add(1, Relaxed);
        let r = self.route(rig, kind, headers, payload, now);
        if r == Routed::Ignored {
            self.ignored.fetch_add(1, Relaxed);
        }
        r
    }

    fn route(
        &self,
        rig: &str,
        kind: Kind,
        headers: Option<&sea_bus::async_nats::HeaderMap>,
        payload: &Bytes,
        now: Instant,
    ) -> Routed {
        if payload.len() > MAX_TRANSPORT_FRAME {
            return Routed::Ignored;
        }
        let Ok(text) = std::str::from_utf8(payload) else {
            return Routed::Ignored;
        };
        if kind == Kind::Direct {
            return self.direct(headers, text);
        }
        if !matches!(
            kind,
            Kind::Sample | Kind::Status | Kind::Log | Kind::Run | Kind::Presence
        ) {
            return Routed::Ignored;
        }
        if kind == Kind::Presence {
            return match serde_json::from_str::<Presence>(text) {
                Ok(p) if p.rig.get("id").and_then(|v| v.as_str()) == Some(rig) => {
                    let Some(m) = self.get_or_add(rig) else {
                        return Routed::Ignored;
                    };
                    m.seen().presence = Some((p, now));
                    Routed::Mirrored
                }
                _ => Routed::Ignored,
            };
        }
        // A frame whose `type` is not its subject's is not passed on.
        if crate::bus_link::kind_of(text) != Some(kind) {
            return Routed::Ignored;
        }
        let status = if kind == Kind::Status {
            match serde_json::from_str::<ServerToUi>(text) {
                Ok(ServerToUi::Status(s)) => Some(s),
                _ => return Routed::Ignored,
            }
        } else {
            None
        };
        let Some(m) = self.get_or_add(rig) else {
            return Routed::Ignored;
        };
        if let Some(s) = status {
            m.seen().status = Some(s);
        }
        let frame = Frame::from(text);
        // No receiver (no viewer of this rig) is not an error.
        let _ = match kind {
            Kind::Sample => m.telemetry.send(frame),
            _ => m.events.send(frame),
        };
        Routed::Mirrored
    }

    fn direct(&self, headers: Option<&sea_bus::async_nats::HeaderMap>, text: &str) -> Routed {
        let header = |k: &str| {
            headers
                .and_then(|h| h.get(k))
                .map(|v| v.as_str().to_string())
        };
        let Some(to) = header(TO_HEADER) else {
            return Routed::Ignored;
        };
        let Some((edge, client)) = sea_bus::remote::parse_to_header(&to) else {
            return Routed::Ignored;
        };
        if edge != self.edge {
            // Another edge's connection: not an error, not ours.
            return Routed::Ignored;
        }
        // Only a frame of the browser protocol goes to the browser (a close may come bare).
        let frame = serde_json::from_str::<ServerToUi>(text)
            .is_ok()
            .then(|| Frame::from(text));
        let close = header(CLOSE_HEADER);
        if frame.is_none() && close.is_none() {
            return Routed::Ignored;
        }
        Routed::Direct(Direct {
            client,
            frame,
            close,
        })
    }

    /// The changes in the list of rigs since the last sweep, at `now`.
    pub fn sweep(&self, now: Instant) -> Vec<Listing> {
        let mut out = Vec::new();
        for m in self.all() {
            let mut s = m.seen();
            let fresh = match &s.presence {
                Some((p, at)) if now.saturating_duration_since(*at) < PRESENCE_EXPIRY => {
                    Some(p.server.clone())
                }
                _ => None,
            };
            match (s.listed, fresh) {
                (false, Some(server)) => out.push(Listing::Appeared {
                    rig: m.id.clone(),
                    server,
                }),
                (true, None) => out.push(Listing::Gone { rig: m.id.clone() }),
                _ => {}
            }
            s.listed = s
                .presence
                .as_ref()
                .is_some_and(|(_, at)| now.saturating_duration_since(*at) < PRESENCE_EXPIRY);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sea_bus::async_nats::HeaderMap;
    use std::time::Duration;

    fn status_frame() -> String {
        let st: Status = serde_json::from_value(serde_json::json!({
            "drive": "disabled", "fault": null,
            "gateway": {"connected": true},
            "control": {}, "run": null,
            "settings": sea_experiment::builtin("fig4").unwrap().controller,
            "limits": {"torque_nm": 0.2, "link_rad": 3.0, "velocity_rad_s": 300.0},
            "viewers": 0
        }))
        .expect("a status");
        serde_json::to_string(&ServerToUi::Status(st)).unwrap()
    }

    fn presence(rig: &str) -> Bytes {
        let p = Presence {
            rig: serde_json::json!({"id": rig, "kind": "sim", "state": "unknown"}),
            server: "srv-a".into(),
            url: None,
        };
        Bytes::from(serde_json::to_vec(&p).unwrap())
    }

    #[test]
    fn frames_reach_their_channels_only_when_subject_and_type_agree() {
        let m = Mirrors::new("edge-1", 8);
        let t0 = Instant::now();
        let b = |s: &str| Bytes::from(s.to_string());
        let status = status_frame();
        assert_eq!(
            m.take("sim-1", Kind::Status, None, &b(&status), t0),
            Routed::Mirrored
        );
        let rig = m.get("sim-1").unwrap();
        let (mut tel, mut ev) = (rig.telemetry.subscribe(), rig.events.subscribe());
        let batch = r#"{"type":"telemetry","n":0}"#;
        assert_eq!(
            m.take("sim-1", Kind::Sample, None, &b(batch), t0),
            Routed::Mirrored
        );
        assert_eq!(tel.try_recv().unwrap().as_str(), batch);
        let log = r#"{"type":"log","t_unix_ms":1,"who":"a","cmd":"b","detail":"c"}"#;
        for (kind, text) in [
            (Kind::Sample, log),   // a log frame on the sample subject
            (Kind::Log, batch),    // a batch on the log subject
            (Kind::Status, batch), // not a status
            (Kind::Drive, r#"{"state":"enabled","fault":null}"#),
            (Kind::Log, "\u{0}{"),
        ] {
            assert_eq!(
                m.take("sim-1", kind, None, &b(text), t0),
                Routed::Ignored,
                "{kind:?} {text}"
            );
        }
        assert!(tel.try_recv().is_err());
        assert_eq!(
            m.take("sim-1", Kind::Log, None, &b(log), t0),
            Routed::Mirrored
        );
        assert_eq!(ev.try_recv().unwrap().as_str(), log);
        assert_eq!(m.counts(), (8, 5));
        // Telemetry alone does not make a rig one may connect to: a welcome needs a status.
        m.take("sim-2", Kind::Sample, None, &b(batch), t0);
        assert!(m.resolve(Some("sim-2"), t0).is_err());
        assert_eq!(m.resolve(None, t0).unwrap().id, "sim-1");
        assert_eq!(m.resolve(Some("sim-1"), t0).unwrap().id, "sim-1");
        assert!(m.resolve(Some("nope"), t0).is_err());
    }

    #[test]
    fn a_rig_is_listed_while_its_presence_is_fresh() {
        let m = Mirrors::new("edge-1", 8);
        let t0 = Instant::now();
        assert_eq!(
            m.take("sim-1", Kind::Presence, None, &presence("sim-1"), t0),
            Routed::Mirrored
        );
        // A presence that names another rig than its subject's is not believed.
        assert_eq!(
            m.take("sim-2", Kind::Presence, None, &presence("sim-1"), t0),
            Routed::Ignored
        );
        assert_eq!(
            m.sweep(t0),
            vec![Listing::Appeared {
                rig: "sim-1".into(),
                server: "srv-a".into()
            }]
        );
        assert_eq!(m.sweep(t0), vec![]);
        let rig = m.get("sim-1").unwrap();
        let later = t0 + PRESENCE_EXPIRY - Duration::from_millis(1);
        assert!(rig.listed(later));
        assert!(!rig.listed(t0 + PRESENCE_EXPIRY));
        assert_eq!(
            m.sweep(t0 + PRESENCE_EXPIRY),
            vec![Listing::Gone {
                rig: "sim-1".into()
            }]
        );
    }

    #[test]
    fn direct_frames_are_taken_only_for_this_edge() {
        let m = Mirrors::new("edge-1", 8);
        let t0 = Instant::now();
        let ack = Bytes::from(r#"{"type":"ack","id":3,"cmd":"arm","message":""}"#);
        let with = |to: &str, close: Option<&str>| {
            let mut h = HeaderMap::new();
            h.insert(TO_HEADER, to);
            if let Some(c) = close {
                h.insert(CLOSE_HEADER, c);
            }
            h
        };
        assert_eq!(
            m.take(
                "sim-1",
                Kind::Direct,
                Some(&with("edge-1/7", None)),
                &ack,
                t0
            ),
            Routed::Direct(Direct {
                client: 7,
                frame: Some(Frame::from(
                    r#"{"type":"ack","id":3,"cmd":"arm","message":""}"#
                )),
                close: None
            })
        );
        assert_eq!(
            m.take(
                "sim-1",
                Kind::Direct,
                Some(&with("edge-1/7", Some("expired"))),
                &Bytes::new(),
                t0
            ),
            Routed::Direct(Direct {
                client: 7,
                frame: None,
                close: Some("expired".into())
            })
        );
        for h in [
            with("edge-2/7", None),
            with("edge-1", None),
            HeaderMap::new(),
        ] {
            assert_eq!(
                m.take("sim-1", Kind::Direct, Some(&h), &ack, t0),
                Routed::Ignored
            );
        }
        assert_eq!(
            m.take(
                "sim-1",
                Kind::Direct,
                Some(&with("edge-1/7", None)),
                &Bytes::from("x"),
                t0
            ),
            Routed::Ignored
        );
        assert!(m.get("sim-1").is_none(), "a direct frame makes no mirror");
    }
}
