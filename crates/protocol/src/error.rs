//! Error replies: codes and the `error` message.

use serde::{Deserialize, Serialize};

/// Machine-readable error code (see `docs/protocol.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// Not JSON, unknown type, missing/unknown/mistyped field.
    Malformed,
    /// Frame over the size limit.
    TooLarge,
    /// Unsupported protocol version.
    Version,
    /// First message was not `hello`, or a second `hello`.
    HelloRequired,
    /// Wrong or missing token.
    Unauthorized,
    /// Role or control lock does not allow this command.
    Forbidden,
    /// A number is NaN or infinite.
    NotFinite,
    /// A number is outside its documented range.
    OutOfRange,
    /// Command not allowed in the current drive state.
    InvalidState,
    /// Settings rejected by validation.
    InvalidSettings,
    /// The sampled closed loop of these settings is unstable.
    Unstable,
    /// The command needs a connected gateway.
    NoGateway,
    /// A second gateway tried to connect.
    Busy,
    /// Measurement sequence number did not increase.
    StaleSeq,
    /// Too many messages.
    RateLimited,
    /// The client did not keep up with telemetry.
    Lagged,
    /// Server bug.
    Internal,
    /// The rig (or other thing) a request names does not exist.
    NotFound,
    /// A request the server cannot use as it is (e.g. a rig name that is no safe id).
    BadRequest,
}

/// A protocol-level failure: what to reply.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{code:?}: {message}")]
pub struct ProtoError {
    /// The code.
    pub code: ErrorCode,
    /// Human-readable message (names the field where there is one).
    pub message: String,
}

impl ProtoError {
    /// A new error.
    pub fn new(code: ErrorCode, message: impl Into<String>) -> Self {
        Self {
            code,
            message: message.into(),
        }
    }
}

/// The `error` message, sent to gateways and browsers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorMsg {
    /// The command's `id`, if it had one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<u64>,
    /// The measurement's `seq`, if the error concerns one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seq: Option<u64>,
    /// The code.
    pub code: ErrorCode,
    /// Human-readable message.
    pub message: String,
}

impl ErrorMsg {
    /// An error reply from a [`ProtoError`].
    pub fn from_error(e: &ProtoError, id: Option<u64>, seq: Option<u64>) -> Self {
        Self {
            id,
            seq,
            code: e.code,
            message: e.message.clone(),
        }
    }
}
