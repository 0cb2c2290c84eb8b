//! # sea-protocol
//!
//! Must never: let a message through that it has not bounded (lengths, counts and numbers are
//! checked on parse, before any handler sees it), or change a message's meaning without a new
//! [`PROTOCOL_VERSION`].
//!
//! The sea-lab wire protocol, version [`PROTOCOL_VERSION`]: the messages between the gateway and
//! the server ([`gateway`]) and between browsers and the server ([`ui`]), as serde types, with
//! their validation and the size and rate limits every endpoint enforces. `docs/protocol.md` is the
//! prose version of this crate; the tests parse its examples.
//!
//! ```
//! use sea_protocol::{gateway::GatewayToServer, parse, MAX_GATEWAY_FRAME};
//! let m: GatewayToServer = parse(
//!     r#"{"type":"meas","seq":1,"t_us":500,"q1":3,"q2":-2,"applied_nm":0.0,"missed":0,"late":0}"#,
//!     MAX_GATEWAY_FRAME,
//! ).unwrap();
//! assert!(matches!(m, GatewayToServer::Meas(_)));
//! ```

pub mod error;
pub mod gateway;
pub mod limits;
pub mod status;
pub mod ui;

pub use error::{ErrorCode, ErrorMsg, ProtoError};
pub use limits::{parse, RateLimiter, Validate};

/// The protocol version this crate speaks; `hello.protocol` must equal it.
pub const PROTOCOL_VERSION: u32 = 1;
/// Checks a `hello`'s protocol version (`version` error otherwise); both endpoints use it.
pub fn check_version(protocol: u32) -> Result<(), ProtoError> {
    if protocol == PROTOCOL_VERSION {
        Ok(())
    } else {
        Err(ProtoError::new(
            ErrorCode::Version,
            format!("protocol {protocol} not supported (server speaks {PROTOCOL_VERSION})"),
        ))
    }
}

/// Largest browser frame accepted, bytes (larger gets `too_large`).
pub const MAX_UI_FRAME: usize = 64 * 1024;
/// Largest gateway frame accepted, bytes (larger gets `too_large`).
pub const MAX_GATEWAY_FRAME: usize = 4 * 1024;
/// Transport limit: a frame larger than this closes the connection.
pub const MAX_TRANSPORT_FRAME: usize = 1 << 20;
/// Samples per telemetry batch.
pub const BATCH_LEN: usize = 50;
/// Longest token in a hello, bytes (a signed per-user token is ~200-300).
pub const MAX_TOKEN: usize = 1024;
