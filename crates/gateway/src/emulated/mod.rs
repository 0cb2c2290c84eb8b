//! The emulated device: a rig's firmware logic with the core's truth plant as its board, behind
//! a pseudo-terminal, speaking the device protocol (`docs/device-protocol.md`). It is what the
//! tests and `sea-gateway --rig emulated` use to run the whole chain page -> server -> gateway ->
//! serial -> device without hardware.
//!
//! It is host-clocked (capability `HOST_CLOCKED`): the plant advances one sample per `Tick`, so a
//! stall of this machine is a stall of the simulated world and runs are deterministic (as the
//! gateway's `SimRig`). The pseudo-terminal's slave is reachable at a stable path (a symlink),
//! so [`EmulatedDevice::unplug`] / [`EmulatedDevice::replug`] behave like a USB cable: the
//! gateway's port fails, and the same path works again after the replug.

mod firmware;
mod stats;

pub use crate::error::EmuError;
use firmware::Firmware;
pub use firmware::{emulated_firmware_version, EmuConfig};
use sea_core::Experiment;
use serialport::{SerialPort, TTYPort};
pub use stats::EmuStats;
use std::io::{ErrorKind, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// A running emulated device.
pub struct EmulatedDevice {
    path: PathBuf,
    stats: Arc<EmuStats>,
    plugged: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl EmulatedDevice {
    /// Starts the device for experiment `e` (plant, disturbances, encoders, Ts, torque limit)
    /// with its pseudo-terminal reachable at `link` (a symlink, replaced if it exists).
    pub fn spawn(e: &Experiment, cfg: EmuConfig, link: &Path) -> Result<Self, EmuError> {
        let fw = Firmware::new(e, cfg)?;
        let stats = Arc::new(EmuStats::default());
        let plugged = Arc::new(AtomicBool::new(true));
        let stop = Arc::new(AtomicBool::new(false));
        let port = plug(link)?;
        stats.plugs.fetch_add(1, Relaxed);
        let thread = {
            let (stats, plugged, stop, link) = (
                stats.clone(),
                plugged.clone(),
                stop.clone(),
                link.to_path_buf(),
            );
            std::thread::Builder::new()
                .name("sea-device-emu".into())
                .spawn(move || run(fw, port, link, stats, plugged, stop))
                .map_err(|e| EmuError::Pty(format!("device thread: {e}")))?
        };
        Ok(Self {
            path: link.to_path_buf(),
            stats,
            plugged,
            stop,
            thread: Some(thread),
        })
    }

    /// The stable path of the device's serial port.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Counters.
    pub fn stats(&self) -> &Arc<EmuStats> {
        &self.stats
    }

    /// Pulls the cable: the pseudo-terminal closes (the gateway's port fails) and the path
    /// disappears. The device keeps its state; its watchdog then trips.
    pub fn unplug(&self) {
        self.plugged.store(false, Relaxed);
    }

    /// Stops (true) or resumes answering the host (a device that hangs).
    pub fn set_mute(&self, mute: bool) {
        self.stats.mute.store(mute, Relaxed);
    }

    /// Makes the device write `frames` extra telemetry frames per loop (about 1 ms).
    pub fn set_flood(&self, frames: u32) {
        self.stats.flood.store(frames, Relaxed);
    }

    /// Plugs the cable back in: a new pseudo-terminal at the same path. Returns once the path
    /// exists (bounded: 5 s).
    pub fn replug(&self) {
        let before = self.stats.plugs.load(Relaxed);
        self.plugged.store(true, Relaxed);
        let end = std::time::Instant::now() + Duration::from_secs(5);
        while self.stats.plugs.load(Relaxed) == before && std::time::Instant::now() < end {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for EmulatedDevice {
    fn drop(&mut self) {
        self.stop.store(true, Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        let _ = std::fs::remove_file(&self.path);
    }
}

/// The device's end of a cable: the pty master, and the slave kept open so that the master
/// does not read EIO before the gateway opened the path. Writes go through a writer thread and
/// a bounded queue, so that a host that stops reading (a full pty) never blocks the device's
/// loop and its watchdog: what does not fit is dropped, as a USB device's IN data is when the
/// host stops polling.
struct Cable {
    master: TTYPort,
    _slave: TTYPort,
    tx: std::sync::mpsc::SyncSender<Vec<u8>>,
    alive: Arc<AtomicBool>,
}

impl Drop for Cable {
    fn drop(&mut self) {
        self.alive.store(false, Relaxed);
    }
}

fn plug(link: &Path) -> Result<Cable, EmuError> {
    let pty = |what: &str, e: &dyn std::fmt::Display| EmuError::Pty(format!("{what}: {e}"));
    let (mut master, slave) = TTYPort::pair().map_err(|e| pty("openpty", &e))?;
    master
        .set_timeout(Duration::from_millis(1))
        .map_err(|e| pty("pty timeout", &e))?;
    let name = slave
        .name()
        .ok_or_else(|| EmuError::Pty("the pseudo-terminal has no name".into()))?;
    let _ = std::fs::remove_file(link);
    std::os::unix::fs::symlink(&name, link)
        .map_err(|e| pty(&format!("symlink {} -> {name}", link.display()), &e))?;
    let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<u8>>(256);
    let mut w = master
        .try_clone_native()
        .map_err(|e| pty("pty clone", &e))?;
    let alive = Arc::new(AtomicBool::new(true));
    let still = alive.clone();
    // Not joined: it ends when the cable is unplugged (its queue closes or `alive` drops; it
    // holds a handle of the master, which must then close for the host to see the hangup).
    std::thread::Builder::new()
        .name("sea-device-emu-tx".into())
        .spawn(move || {
            while let Ok(bytes) = rx.recv() {
                let mut off = 0;
                while off < bytes.len() {
                    if !still.load(Relaxed) {
                        return;
                    }
                    match w.write(&bytes[off..]) {
                        Ok(0) => return,
                        Ok(n) => off += n,
                        // A full pty (the host reads slowly): wait for room.
                        Err(e)
                            if matches!(
                                e.kind(),
                                ErrorKind::TimedOut
                                    | ErrorKind::WouldBlock
                                    | ErrorKind::Interrupted
                            ) => {}
                        Err(_) => return,
                    }
                }
            }
        })
        .map_err(|e| pty("writer thread", &e))?;
    Ok(Cable {
        master,
        _slave: slave,
        tx,
        alive,
    })
}

fn run(
    mut fw: Firmware,
    cable: Cable,
    link: PathBuf,
    stats: Arc<EmuStats>,
    plugged: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
) {
    let mut cable = Some(cable);
    let mut buf = [0u8; 4096];
    let mut out: Vec<u8> = Vec::with_capacity(64 * 1024);
    let flood_frame = flood_frame();
    while !stop.load(Relaxed) {
        match (&mut cable, plugged.load(Relaxed)) {
            (Some(_), false) => {
                cable = None;
                let _ = std::fs::remove_file(&link);
            }
            (None, true) => match plug(&link) {
                Ok(c) => {
                    cable = Some(c);
                    stats.plugs.fetch_add(1, Relaxed);
                }
                Err(e) => {
                    eprintln!("sea-device-emu: replug failed: {e:#}");
                    std::thread::sleep(Duration::from_millis(50));
                }
            },
            _ => {}
        }
        let Some(c) = cable.as_mut() else {
            // Unplugged, a free-running device goes on ticking; what it sends is lost.
            out.clear();
            fw.free_run(&mut out, &stats);
            fw.idle(&stats);
            std::thread::sleep(Duration::from_millis(1));
            continue;
        };
        let n = match c.master.read(&mut buf) {
            Ok(n) => n,
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => 0,
            Err(e) if e.kind() == ErrorKind::Interrupted => 0,
            Err(_) => {
                std::thread::sleep(Duration::from_millis(1));
                0
            }
        };
        out.clear();
        fw.feed(&buf[..n], &mut out, &stats);
        fw.free_run(&mut out, &stats);
        fw.idle(&stats);
        fw.drain(&mut out);
        if stats.mute.load(Relaxed) {
            out.clear();
        }
        for _ in 0..stats.flood.load(Relaxed) {
            out.extend_from_slice(&flood_frame);
        }
        if !out.is_empty() && c.tx.try_send(out.clone()).is_err() {
            stats.tx_dropped.fetch_add(1, Relaxed);
        }
    }
}

/// A full telemetry frame of zero samples, for the flood knob.
fn flood_frame() -> Vec<u8> {
    use sea_device_protocol::{Batch, DeviceToHost, Encoder, TelemetrySample};
    let mut b = Batch::new();
    while b.push(TelemetrySample::default()).is_ok() {}
    let mut enc = Encoder::new();
    enc.encode(&DeviceToHost::Telemetry(b))
        .map(|f| f.to_vec())
        .unwrap_or_default()
}
