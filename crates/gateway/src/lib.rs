//! # sea-gateway
//!
//! The process next to the actuator. It paces the sampling at the rig's `Ts` on its own thread,
//! reads the encoders, sends each measurement to the server over WebSocket (protocol v1,
//! `docs/protocol.md`) and applies the torque command that comes back, enforcing its own safety
//! whatever the server does:
//!
//! - every torque is clamped to the rig's limit, a non-finite torque is zero;
//! - a command that misses its sample: the previous torque is held for that one sample, then zero;
//! - watchdog: no valid command for `watchdog_s` (default 10 ms) -> zero torque, rig disabled;
//! - connection lost -> zero torque, rig disabled, reconnect with backoff.
//!
//! Hardware plugs in through the [`Rig`] trait ([`rig`]); [`SimRig`] is the simulated one, built on
//! the core's truth plant. A device behind a serial port (`docs/device-protocol.md`) is
//! [`SerialRig`] ([`serial`]); [`emulated`] runs an emulated one behind a pseudo-terminal.

/// The old name of [`pacing_loop`] (kept so that `sea_gateway::client::...` paths still work).
pub mod client {
    pub use crate::pacing_loop::*;
}
mod direct;
pub mod emulated;
mod emulated_fw;
pub mod pacing;
pub mod pacing_loop;
pub mod rig;
pub mod safety;
pub mod serial;
pub mod serial_cli;
pub mod serial_rig;
mod threaded;

pub use pacing_loop::{spawn, CommandWait, Gateway, GatewayConfig, Stats, Transport};
pub use rig::{Counts, Overrun, Rig, SimRig};
pub use serial_rig::{SerialRig, SerialRigConfig};
