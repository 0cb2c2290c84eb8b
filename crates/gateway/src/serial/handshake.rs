//! Connecting to a device: the hello exchange with its version check, and bringing the device
//! to `idle` by its state machine's own arrows.

use super::event::check_info;
use super::{DeviceEvent, DeviceInfo, DeviceLink};
use anyhow::{bail, Context};
use sea_device_protocol::{
    BlackBoxChunk, Command, DeviceState, DeviceToHost, FaultCode, HostToDevice, VERSION,
};
use std::io::Write;
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

impl DeviceLink {
    /// Sends hello and waits for the device's; refuses another protocol version.
    pub fn handshake(&mut self, timeout: Duration) -> anyhow::Result<DeviceInfo> {
        // A leading delimiter ends whatever partial frame the device holds.
        self.port.write_all(&[0]).context("write")?;
        self.send(&HostToDevice::Hello { protocol: VERSION })
            .context("send hello")?;
        let end = Instant::now() + timeout;
        loop {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                bail!("no hello from the device within {} ms", timeout.as_millis());
            }
            match self.recv(left) {
                Some(DeviceEvent::Hello(v, info)) => {
                    if v != VERSION {
                        bail!(
                            "the device speaks device protocol v{v}, this gateway v{VERSION}: \
                             update the firmware or the gateway"
                        );
                    }
                    check_info(&info)?;
                    self.stats.connects.fetch_add(1, Relaxed);
                    return Ok(info);
                }
                Some(DeviceEvent::OtherVersion(v)) => bail!(
                    "the device speaks device protocol v{v}, this gateway v{VERSION}: \
                     update the firmware or the gateway"
                ),
                Some(DeviceEvent::Lost(why)) => bail!("device lost during handshake: {why}"),
                Some(DeviceEvent::Msg(DeviceToHost::BlackBox(c))) => self.early.push(c),
                Some(_) | None => {}
            }
        }
    }

    /// Brings the device to `idle` by the state machine's own arrows: `Disable` (from idle,
    /// armed or running), and `Reset` only if the device refuses that because it is in `fault`.
    /// Waits for the device's `State` answers, at most `timeout` in all. A latched device's
    /// black box is received whole before the `Reset` (which clears it on the device).
    pub fn settle(&mut self, timeout: Duration) -> anyhow::Result<()> {
        let end = Instant::now() + timeout;
        self.send(&HostToDevice::Command(Command::Disable))
            .context("send disable")?;
        let mut reset = false;
        // The device refused `Disable` (it is in `fault`) while its black box was coming.
        let mut reset_due = false;
        let blackbox_coming =
            |e: &[BlackBoxChunk]| e.last().is_some_and(|c| c.index + 1 < c.chunks);
        loop {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                bail!(
                    "the device did not answer disable{} within {} ms",
                    if reset { " and reset" } else { "" },
                    timeout.as_millis()
                );
            }
            match self.recv(left) {
                Some(DeviceEvent::Msg(DeviceToHost::State {
                    state: DeviceState::Idle,
                    ..
                })) => return Ok(()),
                Some(DeviceEvent::Msg(DeviceToHost::Refused {
                    code: FaultCode::BadState,
                    ..
                })) if !reset => {
                    // Only `fault` refuses `Disable`: leave it the one way the diagram shows.
                    reset_due = true;
                }
                Some(DeviceEvent::Msg(DeviceToHost::BlackBox(c))) => self.early.push(c),
                Some(DeviceEvent::Lost(why)) => bail!("device lost while settling: {why}"),
                Some(_) | None => {}
            }
            if reset_due && !reset && !blackbox_coming(&self.early) {
                self.send(&HostToDevice::Command(Command::Reset))
                    .context("send reset")?;
                reset = true;
            }
        }
    }
}
