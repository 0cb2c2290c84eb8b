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

//!
//! The gateway must never apply a torque the server did not confirm for more than one sample,
//! never leave the rig enabled without a connection, and never block the pacing thread on the
//! network longer than one sample (the direct transport polls, the threaded one hands off).
//!
//! Modules, leaves first (no module imports one that imports it): [`error`], [`config`],
//! [`stats`], [`pacing`], [`rig`], [`safety`]; `fault` (the rig-fault latch); `link` (the
//! server connection: one handshake, two transports); [`pacing_loop`] (the loop over all of
//! them); [`emulated`], [`serial`], [`serial_rig`], [`serial_cli`] (the device side).

pub mod config;
pub mod emulated;
pub mod error;
mod fault;
mod link;
pub mod pacing;
pub mod pacing_loop;
pub mod rig;
pub mod safety;
pub mod serial;
pub mod serial_cli;
pub mod serial_rig;
pub mod stats;

pub use config::{CommandWait, GatewayConfig, Transport, LOCKSTEP_WAIT};
pub use error::{EmuError, GatewayError, RigError};
pub use pacing_loop::{spawn, Gateway};
pub use rig::{Counts, Overrun, Rig, SimRig};
pub use serial_rig::{SerialRig, SerialRigConfig};
pub use stats::Stats;
