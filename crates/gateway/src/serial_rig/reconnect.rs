//! Losing the device and finding it again: the rig's side (`lose`, `take_reconnected`), a
//! thread that reopens the path until the same device says hello, and the connection itself
//! (open, handshake, settle in `idle`).

use super::{set_error, SerialHealth, SerialRig, RECONNECT_EVERY};
use crate::serial::{DeviceInfo, DeviceLink, LinkStats, SerialSpec, HELLO_TIMEOUT};
use sea_device_protocol::DeviceState;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::{mpsc, Arc};
use std::time::Instant;

/// Looks for the device every [`RECONNECT_EVERY`] on its own thread (a handshake may take up to
/// [`HELLO_TIMEOUT`]; the pacing thread must not wait for it). A device with other encoders or
/// another sample time is refused.
pub(super) fn spawn_reconnector(
    spec: SerialSpec,
    was: DeviceInfo,
    stats: Arc<LinkStats>,
    health: Arc<SerialHealth>,
    stop: Arc<AtomicBool>,
) -> mpsc::Receiver<(DeviceLink, DeviceInfo)> {
    let (tx, rx) = mpsc::channel();
    let h = health.clone();
    let spawned = std::thread::Builder::new()
        .name("sea-gw-reconnect".into())
        .spawn(move || {
            while !stop.load(Relaxed) {
                std::thread::sleep(RECONNECT_EVERY);
                let err = match connect(&spec, &stats) {
                    Ok((link, dev)) => {
                        if dev.motor_counts_per_rev == was.motor_counts_per_rev
                            && dev.link_counts_per_rev == was.link_counts_per_rev
                            && dev.ts_s == was.ts_s
                        {
                            let _ = tx.send((link, dev));
                            return;
                        }
                        format!("another device answered on {}: {dev:?}", spec.path)
                    }
                    Err(e) => format!("{e:#}"),
                };
                set_error(&health, err);
            }
        });
    if let Err(e) = spawned {
        set_error(&h, e.to_string());
    }
    rx
}

/// Opens the port, shakes hands and brings the device to `idle`.
pub(super) fn connect(
    spec: &SerialSpec,
    stats: &Arc<LinkStats>,
) -> anyhow::Result<(DeviceLink, DeviceInfo)> {
    let mut link = DeviceLink::open(spec, stats.clone())?;
    let dev = link.handshake(HELLO_TIMEOUT)?;
    link.settle(HELLO_TIMEOUT)?;
    Ok((link, dev))
}

impl SerialRig {
    pub(super) fn lose(&mut self, why: &str) {
        if self.link.take().is_some() {
            self.health.lost.fetch_add(1, Relaxed);
            eprintln!("sea-gateway: device on {} lost: {why}", self.cfg.spec.path);
        }
        set_error(&self.health, why.to_string());
        self.health.connected.store(false, Relaxed);
        if !self.cfg.reconnect {
            self.health.gone.store(true, Relaxed);
        } else if self.reconnector.is_none() {
            self.reconnector = Some(spawn_reconnector(
                self.cfg.spec.clone(),
                self.dev.clone(),
                self.stats.clone(),
                self.health.clone(),
                self.stop.clone(),
            ));
        }
    }

    /// Takes a link the reconnector found, if any.
    pub(super) fn take_reconnected(&mut self) {
        let Some(rx) = &self.reconnector else {
            return;
        };
        match rx.try_recv() {
            Ok((link, dev)) => {
                eprintln!(
                    "sea-gateway: device {} back on {}",
                    dev.device_id, self.cfg.spec.path
                );
                self.reconnector = None;
                self.link = Some(link);
                self.take_early_blackbox();
                self.health.connected.store(true, Relaxed);
                // The server saw the rig fault; it enables again after an operator's reset.
                self.enabled = false;
                self.cod = false;
                self.samples.clear();
                self.newest = None;
                self.dev_seq_known = false;
                self.fresh_at = Instant::now();
                // The reconnector settled the device in idle.
                self.state = DeviceState::Idle;
                self.off = Some((self.fresh_at, true));
                if self.host_settings().is_err() {
                    self.lose("write failed after reconnection");
                }
            }
            Err(mpsc::TryRecvError::Empty) => {}
            Err(mpsc::TryRecvError::Disconnected) => self.reconnector = None,
        }
    }
}
