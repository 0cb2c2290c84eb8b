//! Measures the device link against the emulated device over a pseudo-terminal
//! (`docs/device-protocol.md`, "Measured"). Not a test: numbers depend on the machine.
//!
//! ```text
//! cargo run --release -p sea-gateway --example device_link_bench -- rtt [SAMPLES]
//! cargo run --release -p sea-gateway --example device_link_bench -- throughput [SECONDS] [compact]
//! cargo run --release -p sea-gateway --example device_link_bench -- soak [SECONDS]
//! ```
//!
//! - `rtt`: host-in-the-loop round trip per sample (`Tick` sent -> its `Meas` back, through the
//!   serial rig as the gateway's pacing thread uses it), and the controller-on-device round trip
//!   (`Heartbeat` -> its reply, while a run streams telemetry).
//! - `throughput`: controller-on-device with ticks as fast as the link takes them: samples/s
//!   and telemetry bytes/s (`compact`: with compact telemetry).
//! - `soak`: a controller-on-device run of SECONDS (default 600) paced at 2 kHz by the host's
//!   ticks: samples lost (gaps in `k`, the device's ring-buffer drops) must be 0.

use sea_core::Experiment;
use sea_device_protocol::settings::RunSettings;
use sea_device_protocol::{
    Command, DeviceToHost as D, HostToDevice, RunMode, Settings, TelemetryEncoding,
};
use sea_gateway::emulated::{EmuConfig, EmulatedDevice};
use sea_gateway::pacing::{wait_until, Histogram, Schedule};
use sea_gateway::serial::{DeviceEvent, DeviceLink, LinkStats, SerialSpec};
use sea_gateway::{Rig, SerialRig, SerialRigConfig};
use std::sync::atomic::Ordering::Relaxed;
use std::sync::Arc;
use std::time::{Duration, Instant};

fn experiment(seconds: f64) -> Experiment {
    let mut e = sea_experiment::builtin("fig4").expect("fig4");
    e.duration_s = seconds;
    e
}

fn spec(dev: &EmulatedDevice) -> SerialSpec {
    SerialSpec::parse(&format!("serial:{}", dev.path().display())).expect("spec")
}

fn us(d: Duration) -> u128 {
    d.as_micros()
}

fn report(what: &str, h: &Histogram) {
    println!(
        "{what}: n {} p50 {} us p99 {} us p99.9 {} us max {} us",
        h.count(),
        us(h.quantile(0.5)),
        us(h.quantile(0.99)),
        us(h.quantile(0.999)),
        us(h.max())
    );
}

/// Starts a controller-on-device run of `e` on `link`.
fn start_cod(link: &mut DeviceLink, e: &Experiment) {
    start_cod_with(link, e, TelemetryEncoding::Full);
}

fn start_cod_with(link: &mut DeviceLink, e: &Experiment, telemetry: TelemetryEncoding) {
    let json = RunSettings::of(e).to_json().expect("settings");
    link.send(&HostToDevice::Settings(Settings {
        mode: RunMode::ControllerOnDevice,
        samples: e.samples(),
        json: &json,
        telemetry,
    }))
    .expect("send");
    link.send(&HostToDevice::Command(Command::Arm))
        .expect("send");
    link.send(&HostToDevice::Command(Command::Enable))
        .expect("send");
}

fn tmp_link() -> std::path::PathBuf {
    std::env::temp_dir().join(format!("sea-device-bench-{}", std::process::id()))
}

fn rtt(samples: u64) -> anyhow::Result<()> {
    let e = experiment(3600.0);
    let dev = EmulatedDevice::spawn(&e, EmuConfig::default(), &tmp_link())?;
    // Host-in-the-loop through the serial rig, one tick per 500 us as the pacing thread does.
    let mut c = SerialRigConfig::new(spec(&dev));
    c.meas_timeout = Duration::from_secs(1);
    let mut rig = SerialRig::open(c)?;
    rig.enable()?;
    let h = Histogram::new();
    let sched = Schedule::new(Instant::now(), Duration::from_micros(500));
    for seq in 0..samples {
        wait_until(sched.tick(seq));
        let t = Instant::now();
        rig.read_counts(seq)?;
        h.record(t.elapsed());
        rig.write_torque(0.0)?;
    }
    report("host-in-the-loop Tick -> Meas round trip", &h);
    drop(rig);
    drop(dev);

    // Controller-on-device: heartbeat round trip while telemetry streams at 2 kHz.
    let dev = EmulatedDevice::spawn(&e, EmuConfig::default(), &tmp_link())?;
    let mut link = DeviceLink::open(&spec(&dev), Arc::new(LinkStats::default()))?;
    link.handshake(Duration::from_secs(2))?;
    start_cod(&mut link, &e);
    let h = Histogram::new();
    let t0 = Instant::now();
    let sched = Schedule::new(t0, Duration::from_micros(500));
    let mut pending: Option<(u64, Instant)> = None;
    for seq in 0..samples {
        wait_until(sched.tick(seq));
        link.send(&HostToDevice::Tick { seq })?;
        if pending.is_none() && seq % 20 == 0 {
            let host_us = t0.elapsed().as_micros() as u64;
            link.send(&HostToDevice::Heartbeat { host_us })?;
            pending = Some((host_us, Instant::now()));
        }
        while let Some(ev) = link.recv(Duration::ZERO) {
            if let (DeviceEvent::Msg(D::Heartbeat { host_us: echo, .. }), Some((sent, at))) =
                (&ev, pending)
            {
                if *echo == sent {
                    h.record(at.elapsed());
                    pending = None;
                }
            }
        }
    }
    report(
        "controller-on-device Heartbeat round trip (telemetry streaming)",
        &h,
    );
    Ok(())
}

fn throughput(seconds: f64, telemetry: TelemetryEncoding) -> anyhow::Result<()> {
    let e = experiment(3600.0);
    let dev = EmulatedDevice::spawn(&e, EmuConfig::default(), &tmp_link())?;
    let stats = Arc::new(LinkStats::default());
    let mut link = DeviceLink::open(&spec(&dev), stats.clone())?;
    link.handshake(Duration::from_secs(2))?;
    start_cod_with(&mut link, &e, telemetry);
    let (mut seq, mut got) = (0u64, 0u64);
    let b0 = stats.rx_bytes.load(Relaxed);
    let t0 = Instant::now();
    let end = t0 + Duration::from_secs_f64(seconds);
    while Instant::now() < end {
        // Keep at most 64 samples in flight, so the measure is the link's, not a queue's.
        while seq < got + 64 {
            link.send(&HostToDevice::Tick { seq })?;
            seq += 1;
        }
        if let Some(DeviceEvent::Msg(D::Telemetry(b))) = link.recv(Duration::from_millis(10)) {
            got += b.len() as u64;
        }
    }
    let dt = t0.elapsed().as_secs_f64();
    let bytes = stats.rx_bytes.load(Relaxed) - b0;
    println!(
        "controller-on-device {telemetry:?} telemetry over the pty: {got} samples in {dt:.1} s = {:.0} samples/s, {:.0} kB/s ({:.1} B/sample); rx errors {} dropped {}",
        got as f64 / dt,
        bytes as f64 / dt / 1e3,
        bytes as f64 / got.max(1) as f64,
        stats.rx_errors.load(Relaxed),
        stats.rx_dropped.load(Relaxed),
    );
    Ok(())
}

fn soak(seconds: f64) -> anyhow::Result<()> {
    let e = experiment(seconds);
    let n = e.samples();
    // The soak measures the link: the device's watchdog is off (allowed for controller-on-device
    // runs), so that a stall of a loaded machine's host loop (> 1 s seen here) does not end it.
    let emu = EmuConfig {
        watchdog: Duration::ZERO,
        ..EmuConfig::default()
    };
    let dev = EmulatedDevice::spawn(&e, emu, &tmp_link())?;
    let stats = Arc::new(LinkStats::default());
    let mut link = DeviceLink::open(&spec(&dev), stats.clone())?;
    link.handshake(Duration::from_secs(2))?;
    start_cod(&mut link, &e);
    let sched = Schedule::new(Instant::now(), Duration::from_micros(500));
    let (mut seq, mut next_k, mut gaps, mut late) = (0u64, 0u64, 0u64, 0u64);
    let mut end = None;
    let t0 = Instant::now();
    while end.is_none() {
        if t0.elapsed() > Duration::from_secs_f64(seconds * 4.0 + 600.0) {
            anyhow::bail!("the run did not end");
        }
        let deadline = sched.tick(seq);
        wait_until(deadline);
        if Instant::now() > deadline + Duration::from_micros(250) {
            late += 1;
        }
        // A device that lags (this VM is shared) fills the pty: wait for room, bounded.
        let mut tries = 0;
        while let Err(e) = link.send(&HostToDevice::Tick { seq }) {
            tries += 1;
            if tries > 250 || e.kind() != std::io::ErrorKind::TimedOut {
                anyhow::bail!("tick {seq}: {e}");
            }
        }
        seq += 1;
        while let Some(ev) = link.recv(Duration::ZERO) {
            match ev {
                DeviceEvent::Msg(D::Telemetry(b)) => {
                    for s in b.as_slice() {
                        if s.k != next_k {
                            gaps += s.k.abs_diff(next_k);
                        }
                        next_k = s.k + 1;
                    }
                }
                DeviceEvent::Msg(D::RunEnd {
                    samples, dropped, ..
                }) => end = Some((samples, dropped)),
                DeviceEvent::Msg(D::Fault { code: c, .. }) => anyhow::bail!("device fault {c:?}"),
                DeviceEvent::Lost(why) => anyhow::bail!("link lost at sample {next_k}: {why}"),
                _ => {}
            }
        }
        if seq % 120_000 == 0 {
            println!(
                "{:.0} s: {next_k} samples received, gaps {gaps}",
                t0.elapsed().as_secs_f64()
            );
        }
    }
    let (samples, dropped) = end.unwrap_or_default();
    println!(
        "controller-on-device soak: {seconds} s run in {:.0} s wall time, {n} samples expected, device produced {samples}, received {next_k}, gaps {gaps}, device ring drops {dropped}, host ticks late > 250 us {late}, rx errors {}, queue drops {}",
        t0.elapsed().as_secs_f64(),
        stats.rx_errors.load(Relaxed),
        stats.rx_dropped.load(Relaxed)
    );
    let lost = n - next_k.min(n) + gaps + dropped;
    println!("samples lost: {lost}");
    if lost != 0 {
        anyhow::bail!("{lost} samples lost");
    }
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let what = args.next().unwrap_or_else(|| "rtt".into());
    let arg: Option<f64> = args.next().map(|s| s.parse()).transpose()?;
    let telemetry = match args.next().as_deref() {
        Some("compact") => TelemetryEncoding::Compact,
        None | Some("full") => TelemetryEncoding::Full,
        Some(other) => anyhow::bail!("full | compact, got {other:?}"),
    };
    match what.as_str() {
        "rtt" => rtt(arg.unwrap_or(20_000.0) as u64),
        "throughput" => throughput(arg.unwrap_or(10.0), telemetry),
        "soak" => soak(arg.unwrap_or(600.0)),
        other => anyhow::bail!("rtt | throughput | soak, got {other:?}"),
    }
}
