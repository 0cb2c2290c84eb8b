//! # sea-device
//!
//! The firmware logic of a sea-lab rig, independent of any board, `#![no_std]`: the fourth place
//! the one control law runs (after the browser, the server and the CLI), on a microcontroller.
//!
//! - [`Board`]: what a board must provide (two encoder counters, a torque output, the power
//!   stage, a monotonic µs clock), every call fallible.
//! - [`Device`]: one [`Device::tick`] per sample. It reads the encoders and either steps
//!   `sea_core::Controller` (controller-on-device mode) or settles the torque the host sends for
//!   the sample (host-in-the-loop mode, [`Device::host_torque`]); it enforces its own torque,
//!   position and velocity limits and a heartbeat watchdog (no valid host frame for
//!   [`DeviceConfig::heartbeat_timeout_s`] -> power off, torque zero), and records every sample
//!   in a fixed-capacity [`TelemetryRing`] for the host to drain.
//! - [`firmware::Firmware`]: the device side of the device protocol around a [`Device`]: bytes
//!   from the host in, frames out, driven by the board's timer or the host's ticks. Every
//!   firmware (the gateway's emulated device, the QEMU firmware, a real board's) is this code.
//! - [`sim::SimBoard`] (feature `sim`): a board backed by the core's truth plant, for tests, the
//!   emulated device behind the serial gateway, and the QEMU firmware.
//!
//! What the tick must never do: allocate (everything that allocates is built by the `start_*`
//! calls), block, or format a string (errors are codes: [`Fault::code`], [`DeviceError::code`]).
//!
//! ```
//! # #[cfg(feature = "sim")] {
//! use sea_core::{controller::ControllerConfig, model::Params, plant::PlantConfig};
//! use sea_core::reference::Reference;
//! use sea_device::{sim::SimBoard, Device, DeviceConfig, State};
//!
//! let plant = PlantConfig { motor_counts_per_rev: 8192, link_counts_per_rev: 4096, ..PlantConfig::default() };
//! let board = SimBoard::new(&plant, &[], 5e-4).unwrap();
//! let cfg = DeviceConfig { heartbeat_timeout_s: 0.0, ..DeviceConfig::default() };
//! let mut dev: Device<SimBoard, 64> = Device::new(board, cfg).unwrap();
//! let step = Reference::Step { t0_s: 0.0, amplitude: 0.1, prefilter_rad_s: 20.0 };
//! dev.start_on_device(&ControllerConfig::default(), &Params::paper(), &step).unwrap();
//! for _ in 0..2000 {
//!     dev.tick().unwrap();
//!     dev.board_mut().advance();
//! }
//! assert_eq!(dev.state(), State::OnDevice);
//! let last = (0..).map_while(|_| dev.telemetry().pop()).last().unwrap();
//! assert!((last.q2 - 0.1).abs() < 0.01);
//! # }
//! ```

#![no_std]

extern crate alloc;

pub mod board;
pub mod device;
pub mod error;
pub mod firmware;
#[cfg(feature = "sim")]
pub mod sim;
pub mod telemetry;

pub use board::{Board, Counts};
pub use device::{rad_per_count, Device, DeviceConfig, State, Stats};
pub use error::{BoardError, DeviceError, Fault, Setting};
pub use firmware::{Firmware, FirmwareConfig, Sink};
pub use telemetry::{Digest, Record, TelemetryRing};
