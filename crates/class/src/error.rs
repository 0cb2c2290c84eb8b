//! Why the class service refused or failed a request: a status class, a machine code and a
//! sentence (the routes answer `{"error": {"code", "message"}}`).

use crate::store::StoreError;

/// The kind of refusal, which the routes map to an HTTP status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// The request is malformed or out of range (400).
    BadRequest,
    /// No caller (401).
    Unauthorized,
    /// The caller may not do this (403).
    Forbidden,
    /// No such rig, booking or place (404).
    NotFound,
    /// The request conflicts with the state (409): in a session, booked out, no check yet.
    Conflict,
    /// Too large (413).
    TooLarge,
    /// The queue is full (503).
    Unavailable,
    /// The store failed (500).
    Internal,
}

/// A refused or failed request.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{code}: {message}")]
pub struct ClassError {
    /// Its status class.
    pub status: Status,
    /// A machine code (`bad_request`, `in_session`, `full`, ...).
    pub code: &'static str,
    /// Why, for the user.
    pub message: String,
}

impl ClassError {
    /// A refusal.
    pub fn new(status: Status, code: &'static str, message: impl Into<String>) -> Self {
        Self {
            status,
            code,
            message: message.into(),
        }
    }

    /// A malformed or out-of-range request.
    pub fn bad(message: impl Into<String>) -> Self {
        Self::new(Status::BadRequest, "bad_request", message)
    }

    /// Something named that does not exist.
    pub fn not_found(code: &'static str, message: impl Into<String>) -> Self {
        Self::new(Status::NotFound, code, message)
    }
}

impl From<StoreError> for ClassError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::Invalid { .. } => Self::bad(e.to_string()),
            _ => Self::new(Status::Internal, "store", e.to_string()),
        }
    }
}
