//! Finding the device again: a thread that reopens the path until the same device says hello,
//! and the connection itself (open, handshake, settle in `idle`).

use super::{set_error, SerialHealth, RECONNECT_EVERY};
use crate::serial::{DeviceInfo, DeviceLink, LinkStats, SerialSpec, HELLO_TIMEOUT};
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::{mpsc, Arc};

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
