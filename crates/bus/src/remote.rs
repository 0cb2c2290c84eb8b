//! Operators on an edge server: the messages between an edge and a rig's server.
//!
//! An edge (`sea-server --edge`) serves viewers from the bus alone. An operator's connection is
//! also a client of the rig's server, at a distance:
//!
//! - the edge sends a [`Request`] on the rig's `cmd` subject (`sea.<lab>.<rig>.cmd`, NATS
//!   request/reply) and the rig's server answers with a [`Reply`]: [`Op::Join`] when the browser's
//!   hello arrives, [`Op::Frame`] for every frame it sends after, [`Op::Keepalive`] every
//!   [`KEEPALIVE_EVERY`] while it stays, [`Op::Leave`] when it goes;
//! - the rig's server checks the token of **every** request itself, as it checks a browser's
//!   hello: a request is never trusted because it came from an edge, and one without a valid
//!   operator token is refused and logged;
//! - a remote client not heard from for [`REMOTE_EXPIRY`] is removed, as a closed WebSocket is
//!   (its operator lock is released, the deadman runs);
//! - what the rig's server sends to that one client (a hand-over request, a session warning, a
//!   kick) goes on the rig's `direct` subject with the [`TO_HEADER`] header `<edge>/<client>`;
//! - every rig's server announces each rig it holds on the rig's `presence` subject every
//!   [`PRESENCE_EVERY`] ([`Presence`]): an edge's list of rigs, and where its recorded runs are.

use serde::{Deserialize, Serialize};
use std::time::Duration;

/// How often an edge says an operator's connection is still there.
pub const KEEPALIVE_EVERY: Duration = Duration::from_secs(5);
/// A remote client silent this long is gone (three keepalives and a NATS restart's worth).
pub const REMOTE_EXPIRY: Duration = Duration::from_secs(20);
/// How often a rig's server announces each rig it holds.
pub const PRESENCE_EVERY: Duration = Duration::from_secs(2);
/// A rig whose presence an edge has not heard for this long is offline there.
pub const PRESENCE_EXPIRY: Duration = Duration::from_secs(10);
/// How long an edge waits for a [`Reply`] (a `start_run` prepares the run first).
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(15);
/// The header of a [`crate::Kind::Direct`] message: `<edge>/<client>`.
pub const TO_HEADER: &str = "Sea-To";
/// The header of a [`crate::Kind::Direct`] message that also closes the browser's connection
/// (a kick): its value is the close reason.
pub const CLOSE_HEADER: &str = "Sea-Close";
/// Largest [`Request`] a rig's server reads, bytes (a UI frame and its envelope).
pub const MAX_REQUEST: usize = 64 * 1024;

/// An edge's request about one browser connection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Request {
    /// The edge's name (`--edge-name`; one token of `[A-Za-z0-9_-]`, 1..32 characters, unique
    /// among a lab's edges).
    pub edge: String,
    /// The edge's id of the browser connection (unique while the edge runs).
    pub client: u64,
    /// The token of the browser's hello, as it sent it: the rig's server checks it.
    #[serde(default)]
    pub token: Option<String>,
    /// The name the browser's hello declared (a signed token names its holder instead).
    #[serde(default)]
    pub name: Option<String>,
    /// What the edge asks.
    #[serde(flatten)]
    pub op: Op,
}

/// What an edge asks about a browser connection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case")]
pub enum Op {
    /// The browser's hello arrived with an operator's token: make it a client of the rig.
    /// Answered with [`Reply::Joined`] or [`Reply::Refused`].
    Join,
    /// A frame the browser sent after its hello (`UiToServer` JSON, as received; the rig's
    /// server parses and bounds it as its own WebSocket does). Answered with [`Reply::Frames`].
    Frame {
        /// The frame.
        text: String,
    },
    /// The connection is still there. Answered with [`Reply::Ok`] (or [`Reply::Refused`] when
    /// the rig's server no longer knows it: the edge joins again).
    Keepalive,
    /// The browser went away. Answered with [`Reply::Ok`].
    Leave,
}

/// The rig server's answer to a [`Request`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "reply", rename_all = "snake_case")]
pub enum Reply {
    /// Joined: the `welcome` frame to send to the browser (`ServerToUi::Welcome` JSON; its
    /// `client_id` is the rig server's id of this client, the one hand-over names).
    Joined {
        /// The welcome frame.
        welcome: String,
    },
    /// The frames to send to the browser, in order (a command's `ack` or `error`).
    Frames {
        /// The frames.
        frames: Vec<String>,
    },
    /// Refused: the `error` frame to send to the browser (`ServerToUi::Error` JSON); the
    /// connection stays an edge viewer.
    Refused {
        /// The error frame.
        error: String,
    },
    /// Done.
    Ok,
}

/// A rig's presence ([`crate::Kind::Presence`]): sent by the server that holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Presence {
    /// The rig's pool entry as `GET /api/rigs` lists it on its server (JSON).
    pub rig: serde_json::Value,
    /// The name of the server that holds it (its NATS connection name).
    pub server: String,
    /// Where that server serves its REST API (`--public-url`), for the edge to send run
    /// downloads to; `None`: not announced, the edge answers run requests with 404.
    #[serde(default)]
    pub url: Option<String>,
}

/// The [`TO_HEADER`] value for connection `client` of edge `edge`.
pub fn to_header(edge: &str, client: u64) -> String {
    format!("{edge}/{client}")
}

/// The edge and connection of a [`TO_HEADER`] value.
pub fn parse_to_header(v: &str) -> Option<(&str, u64)> {
    let (edge, client) = v.split_once('/')?;
    Some((edge, client.parse().ok()?))
}

/// True if `name` can be an edge's name (one subject-safe token of 1..32 characters).
pub fn valid_edge_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 32
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_and_replies_have_one_json_shape() {
        let r = Request {
            edge: "edge-1".into(),
            client: 7,
            token: Some("t".into()),
            name: None,
            op: Op::Frame {
                text: r#"{"type":"arm","id":1}"#.into(),
            },
        };
        let j = serde_json::to_value(&r).unwrap();
        assert_eq!(j["op"], "frame");
        assert_eq!(j["edge"], "edge-1");
        assert_eq!(serde_json::from_value::<Request>(j).unwrap(), r);
        let k: Request =
            serde_json::from_str(r#"{"edge":"e","client":1,"op":"keepalive"}"#).unwrap();
        assert_eq!(k.op, Op::Keepalive);
        assert_eq!(k.token, None);
        assert!(serde_json::from_str::<Request>(r#"{"edge":"e","client":1,"op":"x"}"#).is_err());
        let ok = serde_json::to_string(&Reply::Ok).unwrap();
        assert_eq!(ok, r#"{"reply":"ok"}"#);
        assert_eq!(serde_json::from_str::<Reply>(&ok).unwrap(), Reply::Ok);
    }

    #[test]
    fn the_to_header_round_trips_and_edge_names_are_tokens() {
        assert_eq!(
            parse_to_header(&to_header("edge-2", 41)),
            Some(("edge-2", 41))
        );
        assert_eq!(parse_to_header("edge"), None);
        assert_eq!(parse_to_header("edge/x"), None);
        assert!(valid_edge_name("edge_1-b"));
        for bad in ["", "a.b", "a b", "a/b", &"x".repeat(33)] {
            assert!(!valid_edge_name(bad), "{bad}");
        }
    }
}
