//! The QEMU firmware as a rig, checked through the gateway's own link code (`DeviceLink`: the
//! serial port, the reader thread, the handshake) over QEMU's UART pty. Run by
//! scripts/test-firmware.sh after scripts/qemu-rig.sh started the firmware:
//!
//! ```text
//! cargo run -p sea-gateway --example qemu_chain -- check /path/to/pty [seconds]
//! ```
//!
//! 1. the hello (firmware version, build id, capabilities);
//! 2. line noise, a bad CRC, a truncated frame and a frame of another version: each counted by
//!    the firmware (its heartbeat reply's `rx_errors`), no fault, the next frame decodes;
//! 3. fig4 controller-on-device for `seconds` (default 12): every sample arrives, numbered
//!    consecutively, and equals the offline simulation bit for bit;
//! 4. a gateway process (this program, `hold`) killed mid-run: after reconnecting, the firmware
//!    says it is latched in `fault` (its watchdog tripped; the firmware's own report of the time
//!    is on QEMU's semihosting output, which the script checks), and `Reset` brings it to `idle`.

use anyhow::{bail, Context};
use sea_device_protocol::settings::RunSettings;
use sea_device_protocol::{
    Command, DeviceState, DeviceToHost as D, Encoder, HostToDevice, RunMode, Settings,
    TelemetryEncoding, TelemetrySample, VERSION,
};
use sea_gateway::serial::{DeviceEvent, DeviceLink, LinkStats, SerialSpec};
use std::io::{BufRead, BufReader};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(2)
        .context("usage: qemu_chain check|hold PTY [seconds]")?;
    match args[1].as_str() {
        "check" => {
            let seconds = args.get(3).map_or(Ok(12.0), |s| s.parse())?;
            check(path, seconds)
        }
        "hold" => hold(path),
        other => bail!("unknown command {other:?}"),
    }
}

fn open(path: &str) -> anyhow::Result<(DeviceLink, sea_gateway::serial::DeviceInfo)> {
    let spec = SerialSpec::parse(&format!("serial:{path}"))?;
    let mut link = DeviceLink::open(&spec, Arc::new(LinkStats::default()))?;
    // A bound for a loaded machine (QEMU starts and answers slower), not a measurement.
    let info = link.handshake(Duration::from_secs(30))?;
    Ok((link, info))
}

/// fig4 for `seconds`, with the firmware's truth plant: fig4's in every value but its integrator
/// (the firmware's world integrates with RK4 x10, as its golden case does:
/// `crates/device/tests/qemu_case.rs`). The settings sent to the device do not depend on it.
fn fig4(seconds: f64) -> sea_core::Experiment {
    let mut e = sea_experiment::builtin("fig4").expect("fig4");
    e.duration_s = seconds;
    e.plant.integrator = sea_core::plant::Integrator::Rk4;
    e.plant.substeps = 10;
    e
}

/// Waits for an event `f` accepts (other events are skipped; a fault is an error).
fn wait<T>(
    link: &DeviceLink,
    secs: u64,
    what: &str,
    mut f: impl FnMut(&DeviceEvent) -> Option<T>,
) -> anyhow::Result<T> {
    let end = Instant::now() + Duration::from_secs(secs);
    while Instant::now() < end {
        if let Some(ev) = link.recv(Duration::from_millis(20)) {
            if let Some(t) = f(&ev) {
                return Ok(t);
            }
            if let DeviceEvent::Msg(D::Fault { code: c, tick }) = ev {
                bail!("the firmware faulted ({c:?} at tick {tick}) waiting for {what}");
            }
        }
    }
    bail!("no {what} within {secs} s")
}

fn rx_errors(link: &mut DeviceLink, host_us: u64) -> anyhow::Result<u32> {
    link.send(&HostToDevice::Heartbeat { host_us })?;
    wait(link, 5, "the heartbeat reply", |ev| match ev {
        DeviceEvent::Msg(D::Heartbeat {
            host_us: h,
            rx_errors: e,
        }) if *h == host_us => Some(*e),
        _ => None,
    })
}

fn check(path: &str, seconds: f64) -> anyhow::Result<()> {
    let (mut link, info) = open(path)?;
    println!(
        "hello: {} firmware {} capabilities {:#x} ts {} s watchdog {} s",
        info.device_id,
        info.firmware_version(),
        info.capabilities,
        info.ts_s,
        info.watchdog_s
    );
    link.send(&HostToDevice::Command(Command::Reset))?;

    // 2. Line noise of four kinds, each followed by a delimiter.
    let before = rx_errors(&mut link, 1)?;
    let good = Encoder::new()
        .encode(&HostToDevice::Heartbeat { host_us: 2 })
        .map_err(|e| anyhow::anyhow!("{e:?}"))?
        .to_vec();
    let mut noise: Vec<u8> = (0..200u32).map(|i| (i * 37 % 251) as u8 + 1).collect();
    noise.push(0);
    let mut bad_crc = good.clone();
    // One flipped bit that leaves no zero inside the frame.
    bad_crc[2] ^= if bad_crc[2] == 0x04 { 0x08 } else { 0x04 };
    let truncated = [&good[..good.len() - 3], &[0][..]].concat();
    let mut body = [0u8; 64];
    let b = postcard::to_slice(&HostToDevice::Heartbeat { host_us: 2 }, &mut body)?;
    let (mut s, mut o) = ([0u8; 64], [0u8; 80]);
    let n = sea_device_protocol::frame_into(VERSION + 1, b, &mut s, &mut o)
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    for junk in [&noise[..], &bad_crc, &truncated, &o[..n]] {
        link.send_raw(junk)?;
    }
    let after = rx_errors(&mut link, 3)?;
    if after - before != 4 {
        bail!("the firmware counted {} bad frames, not 4", after - before);
    }
    println!("line noise: 4 bad frames counted by the firmware ({before} -> {after}), no fault, the next frame decoded");

    // 3. fig4 controller-on-device.
    let e = fig4(seconds);
    let n = e.samples();
    let json = RunSettings::of(&e)
        .to_json()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    link.send(&HostToDevice::Settings(Settings {
        mode: RunMode::ControllerOnDevice,
        samples: n,
        json: &json,
        telemetry: TelemetryEncoding::Full,
    }))?;
    link.send(&HostToDevice::Command(Command::Arm))?;
    link.send(&HostToDevice::Command(Command::Enable))?;
    let t0 = Instant::now();
    let mut got: Vec<TelemetrySample> = Vec::with_capacity(n as usize);
    let mut last_beat = Instant::now();
    let ended = loop {
        if t0.elapsed() > Duration::from_secs(150) {
            bail!("the run did not end ({} of {n} samples)", got.len());
        }
        // The device's clock paces the run: the host only keeps its watchdog fed.
        if last_beat.elapsed() > Duration::from_millis(20) {
            link.send(&HostToDevice::Heartbeat { host_us: 0 })?;
            last_beat = Instant::now();
        }
        match link.recv(Duration::from_millis(5)) {
            Some(DeviceEvent::Msg(D::Telemetry(b))) => got.extend_from_slice(b.as_slice()),
            Some(DeviceEvent::Msg(D::RunEnd {
                samples,
                dropped,
                fault,
            })) => break (samples, dropped, fault),
            Some(DeviceEvent::Msg(D::Refused { code: c, detail: d })) => {
                bail!("refused {c:?} {d:#x}")
            }
            Some(DeviceEvent::Msg(D::Fault { code: c, tick: t })) => {
                bail!("fault {c:?} at tick {t}")
            }
            Some(DeviceEvent::Lost(why)) => bail!("link lost: {why}"),
            _ => {}
        }
    };
    let wall = t0.elapsed().as_secs_f64();
    if ended != (n, 0, None) {
        bail!("run ended {ended:?}, expected ({n}, 0, None)");
    }
    // Every sample equal to the offline simulation's, bit for bit.
    sea_test_support::telemetry_vs_offline(&e, &got, |x| x).map_err(anyhow::Error::msg)?;
    println!(
        "fig4 on-device {seconds} s: {n} samples over the UART in {wall:.1} s, consecutive, \
         bit-identical to the offline simulation (q1, q2, u, u_ref, estimates, references)"
    );
    link.send(&HostToDevice::Command(Command::Disable))?;
    drop(link);

    // 4. A gateway killed mid-run.
    let exe = std::env::current_exe()?;
    let mut child = std::process::Command::new(exe)
        .args(["hold", path])
        .stdout(std::process::Stdio::piped())
        .spawn()?;
    let mut line = String::new();
    BufReader::new(child.stdout.take().context("stdout")?).read_line(&mut line)?;
    if !line.starts_with("running") {
        let _ = child.kill();
        bail!("the holding gateway said {line:?}");
    }
    std::thread::sleep(Duration::from_millis(300));
    child.kill()?;
    child.wait()?;
    let killed = Instant::now();
    std::thread::sleep(Duration::from_millis(500));
    let (mut link, _) = open(path)?;
    let st = wait(
        &link,
        5,
        "the device's state after the hello",
        |ev| match ev {
            DeviceEvent::Msg(D::State { state: s, tick: t }) => Some((*s, *t)),
            _ => None,
        },
    )?;
    if st.0 != DeviceState::Fault {
        bail!("after the kill the device is {st:?}, not in fault");
    }
    println!(
        "gateway killed mid-run: the device reports fault after reconnecting ({:.1} s later; state tick {})",
        killed.elapsed().as_secs_f64(),
        st.1
    );
    link.send(&HostToDevice::Command(Command::Reset))?;
    wait(&link, 5, "idle after reset", |ev| match ev {
        DeviceEvent::Msg(D::State {
            state: DeviceState::Idle,
            ..
        }) => Some(()),
        _ => None,
    })?;
    println!("reset: idle");
    Ok(())
}

/// A gateway in the middle of a run: starts fig4 on the device, feeds the watchdog, says
/// `running` at the first sample, and goes on until it is killed.
fn hold(path: &str) -> anyhow::Result<()> {
    let (mut link, _) = open(path)?;
    let e = fig4(25.0);
    let json = RunSettings::of(&e)
        .to_json()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    link.send(&HostToDevice::Command(Command::Reset))?;
    link.send(&HostToDevice::Settings(Settings {
        mode: RunMode::ControllerOnDevice,
        samples: e.samples(),
        json: &json,
        telemetry: TelemetryEncoding::Full,
    }))?;
    link.send(&HostToDevice::Command(Command::Arm))?;
    link.send(&HostToDevice::Command(Command::Enable))?;
    let mut said = false;
    loop {
        link.send(&HostToDevice::Heartbeat { host_us: 0 })?;
        if let Some(DeviceEvent::Msg(D::Telemetry(_))) = link.recv(Duration::from_millis(10)) {
            if !said {
                println!("running");
                said = true;
            }
        }
    }
}
