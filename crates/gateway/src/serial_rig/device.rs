//! What the serial rig says to the device, by the device's state machine
//! (docs/device-protocol.md): every frame through one `send` that tracks the power stage, the
//! way to `idle`, the device's reports, heartbeats, and handing a run to the device and back.

use super::SerialRig;
use crate::rig::RigError;
use crate::serial::DeviceEvent;
use sea_device_protocol::{
    caps, Command, DeviceState, DeviceToHost as D, HostToDevice, RunMode, Settings,
    TelemetryEncoding,
};
use sea_protocol::gateway::DeviceRun;
use std::sync::atomic::Ordering::Relaxed;
use std::time::Instant;

impl SerialRig {
    pub(super) fn send(&mut self, m: &HostToDevice<'_>) -> Result<(), RigError> {
        let Some(l) = self.link.as_mut() else {
            return Err(RigError::Lost(format!(
                "device on {} not connected",
                self.cfg.spec.path
            )));
        };
        if let Err(e) = l.send(m) {
            self.lose("write failed");
            return Err(RigError::Lost(format!(
                "write to {}: {e}",
                self.cfg.spec.path
            )));
        }
        self.last_tx = Instant::now();
        match m {
            HostToDevice::Command(Command::Arm | Command::Enable) => self.off = None,
            HostToDevice::Command(Command::Disable) => self.off = Some((self.last_tx, false)),
            _ => {}
        }
        Ok(())
    }

    /// Host-in-the-loop settings for a device in `idle`.
    pub(super) fn host_settings(&mut self) -> Result<(), RigError> {
        self.send(&HostToDevice::Settings(Settings {
            mode: RunMode::HostInTheLoop,
            samples: 0,
            json: &[],
            telemetry: TelemetryEncoding::Full,
        }))
    }

    /// To `idle` by the state machine's arrows (`Reset` from `fault`, else `Disable`), then
    /// host-in-the-loop settings.
    pub(super) fn go_idle(&mut self) -> Result<(), RigError> {
        if self.state == DeviceState::Fault {
            self.send(&HostToDevice::Command(Command::Reset))?;
            // Reset leaves the power stage off, as the fault did.
            self.off = Some((Instant::now(), true));
        } else if self.off.is_none() {
            self.send(&HostToDevice::Command(Command::Disable))?;
        }
        self.state = DeviceState::Idle;
        self.host_settings()
    }

    /// A frame from the device that is not a sample: state, faults, run end, loss.
    pub(super) fn on_event(&mut self, ev: DeviceEvent) -> Result<(), RigError> {
        match ev {
            DeviceEvent::Msg(D::State { state, .. }) => self.reported(state),
            DeviceEvent::Msg(D::Fault { code, .. }) => {
                self.health.device_faults.fetch_add(1, Relaxed);
                self.reported(DeviceState::Fault);
                return Err(RigError::Faulted(format!("the device faulted: {code:?}")));
            }
            DeviceEvent::Msg(D::RunEnd {
                fault: Some(code), ..
            }) if self.cod => {
                // The device's `Fault` follows; leaving `fault` takes an operator's reset.
                self.cod = false;
                self.samples.clear();
                self.reported(DeviceState::Fault);
                return Err(RigError::Faulted(format!(
                    "the device's run ended with a fault: {code:?}"
                )));
            }
            DeviceEvent::Msg(D::RunEnd { .. }) if self.cod => self.back_to_host()?,
            DeviceEvent::Msg(D::BlackBox(c)) => self.blackbox_chunk(c),
            DeviceEvent::Lost(why) => {
                self.lose(&why);
                return Err(RigError::Lost(format!(
                    "device on {} lost: {why}",
                    self.cfg.spec.path
                )));
            }
            _ => {}
        }
        Ok(())
    }

    /// The device reported state `s`: a power-off after our `Disable` is confirmed by idle or
    /// fault (and withdrawn by a later report of the power stage on).
    pub(super) fn reported(&mut self, s: DeviceState) {
        self.state = s;
        if let Some((_, confirmed)) = &mut self.off {
            *confirmed = matches!(s, DeviceState::Idle | DeviceState::Fault);
        }
    }

    /// Sends a heartbeat if nothing went to the device for [`Self::heartbeat_every`].
    pub(super) fn heartbeat_if_due(&mut self) -> Result<(), RigError> {
        if self.last_tx.elapsed() < self.heartbeat_every() {
            return Ok(());
        }
        // The host's clock since the rig opened (echoed back by the device).
        let host_us = self.opened.elapsed().as_micros() as u64;
        self.send(&HostToDevice::Heartbeat { host_us })
    }

    /// Hands the run to the device: its settings, then arm and enable; the device's first
    /// sample (k = 0) comes with the next tick.
    pub(super) fn start_on_device(&mut self, d: &DeviceRun) -> Result<(), RigError> {
        let json = serde_json::to_vec(&d.settings).map_err(|e| RigError::Config(e.to_string()))?;
        self.send(&HostToDevice::Command(Command::Disable))?;
        self.send(&HostToDevice::Settings(Settings {
            mode: RunMode::ControllerOnDevice,
            samples: d.samples,
            json: &json,
            telemetry: self.telemetry(),
        }))?;
        self.send(&HostToDevice::Command(Command::Arm))?;
        self.send(&HostToDevice::Command(Command::Enable))?;
        self.cod = true;
        self.samples.clear();
        self.newest = None;
        Ok(())
    }

    /// The telemetry encoding of this device's controller-on-device runs: what the port's spec
    /// asks for (`telemetry=`, or by baud), if the device offers it.
    pub fn telemetry(&self) -> TelemetryEncoding {
        match self.cfg.spec.telemetry {
            TelemetryEncoding::Compact if self.dev.has(caps::COMPACT_TELEMETRY) => {
                TelemetryEncoding::Compact
            }
            _ => TelemetryEncoding::Full,
        }
    }

    /// The device's run ended: back to host-in-the-loop (holding with the server's loop).
    pub(super) fn back_to_host(&mut self) -> Result<(), RigError> {
        self.cod = false;
        // The device's measurements numbered on during its run: a fresh start, none skipped.
        self.dev_seq_known = false;
        self.newest = None;
        self.go_idle()?;
        if self.enabled {
            self.power_on()?;
        }
        Ok(())
    }

    pub(super) fn power_on(&mut self) -> Result<(), RigError> {
        if self.state == DeviceState::Fault {
            self.go_idle()?;
        }
        self.send(&HostToDevice::Command(Command::Arm))?;
        self.send(&HostToDevice::Command(Command::Enable))?;
        Ok(())
    }
}
