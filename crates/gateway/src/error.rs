//! The gateway library's errors: typed, so a caller can tell a lost device from a refused
//! configuration without reading text. The binary turns them into `anyhow` at its edge.

use thiserror::Error;

/// Why a [`crate::Rig`] call failed (as ros2_control's hardware interfaces return a typed
/// result). Every one of them faults the gateway: zero torque, power stage off, `fault` to the
/// server; the message is what the server and the operator see.
#[derive(Debug, Error)]
pub enum RigError {
    /// The link to the hardware is down: the port failed or vanished, the device is not (yet)
    /// reconnected.
    #[error("{0}")]
    Lost(String),
    /// Writing to or reading from the hardware failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done (names the port).
        what: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// No fresh sample from the hardware within its timeout.
    #[error("{0}")]
    Timeout(String),
    /// The hardware latched a fault of its own (a device's fault code, in words).
    #[error("{0}")]
    Faulted(String),
    /// The rig refused its configuration (plant, encoders, sample time, a device's settings or
    /// capabilities).
    #[error("{0}")]
    Config(String),
}

/// Why the gateway could not start.
#[derive(Debug, Error)]
pub enum GatewayError {
    /// The configuration does not fit the rig or names an unusable server.
    #[error("{0}")]
    Config(String),
    /// A thread could not be started.
    #[error("cannot start a gateway thread: {0}")]
    Thread(#[from] std::io::Error),
}

/// Why the emulated device could not start.
#[derive(Debug, Error)]
pub enum EmuError {
    /// The experiment does not fit the emulated device (motor-side disturbances, a plant or
    /// device setting it refuses).
    #[error("{0}")]
    Config(String),
    /// The pseudo-terminal, its symlink or the device's threads.
    #[error("{0}")]
    Pty(String),
}

/// Why one connection attempt to the server failed (logged; the connector retries).
#[derive(Debug, Error)]
pub(crate) enum LinkError {
    /// Resolving, connecting or configuring the socket.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The WebSocket layer (handshake, frames).
    #[error("{0}")]
    Ws(#[from] tokio_tungstenite::tungstenite::Error),
    /// The URL is not a `ws://host[:port]/...` one.
    #[error("{0}")]
    Url(String),
    /// The WebSocket handshake failed.
    #[error("handshake: {0}")]
    Handshake(String),
    /// A frame could not be serialised.
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    /// The server answered the hello with something other than its welcome.
    #[error("{0}")]
    Refused(String),
    /// No connection within the connect timeout.
    #[error("deadline has elapsed")]
    Timeout,
}
