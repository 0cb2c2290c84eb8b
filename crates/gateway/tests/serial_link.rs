//! The serial rig's side of the link against a scripted device on a raw pseudo-terminal: the
//! test writes the device's frames itself (sample numbers, bursts, repeats, faults), and the
//! fake answers commands by the state machine of docs/device-protocol.md and records every host
//! frame. No assertion depends on how fast this machine is: bursts are counted in before a read,
//! and the only times are the rig's own configured thresholds, driven on purpose.

use sea_device_protocol::{
    caps, Batch, Command, Decoder, DeviceHello, DeviceState, DeviceToHost, Encoder, FaultCode,
    HostToDevice, Meas, TelemetrySample, VERSION,
};
use sea_gateway::serial::SerialSpec;
use sea_gateway::{Counts, Overrun, Rig, RigError, SerialRig, SerialRigConfig};
use sea_protocol::gateway::{DeviceRun, RigInfo, RunInfo};
use sea_test_support::wait_for;
use serialport::{SerialPort, TTYPort};
use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A host frame as the fake device received it, with the device's state at that moment.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Got {
    Command(Command, DeviceState),
    Heartbeat,
    Tick(u64),
    Torque(u64),
    Other,
}

/// A device written from the docs: strict state machine, free-running unless `host_clocked`
/// (it does not echo heartbeats).
struct Fake {
    w: Arc<Mutex<TTYPort>>,
    _slave: TTYPort,
    path: String,
    got: Arc<Mutex<Vec<Got>>>,
    state: Arc<Mutex<DeviceState>>,
    mute: Arc<AtomicBool>,
    rx: Arc<AtomicU64>,
    /// Frames written to the rig (answers and the test's).
    sent: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
}

impl Drop for Fake {
    fn drop(&mut self) {
        self.stop.store(true, Relaxed);
    }
}

fn encode(m: &DeviceToHost<'_>) -> Vec<u8> {
    Encoder::new().encode(m).unwrap().to_vec()
}

impl Fake {
    fn start(host_clocked: bool, watchdog_ms: u32, initial: DeviceState) -> Self {
        let (mut master, slave) = TTYPort::pair().unwrap();
        master.set_timeout(Duration::from_millis(1)).unwrap();
        let path = slave.name().unwrap();
        let w = Arc::new(Mutex::new(master.try_clone_native().unwrap()));
        let got = Arc::new(Mutex::new(Vec::new()));
        let state = Arc::new(Mutex::new(initial));
        let (mute, rx, sent, stop) = (
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicU64::new(0)),
            Arc::new(AtomicU64::new(0)),
            Arc::new(AtomicBool::new(false)),
        );
        {
            let (w, got, state, mute, rx, sent, stop) = (
                w.clone(),
                got.clone(),
                state.clone(),
                mute.clone(),
                rx.clone(),
                sent.clone(),
                stop.clone(),
            );
            std::thread::spawn(move || {
                let mut dec = Box::new(Decoder::new());
                let mut buf = [0u8; 1024];
                while !stop.load(Relaxed) {
                    let n = master.read(&mut buf).unwrap_or(0);
                    for &b in &buf[..n] {
                        let Some(Ok(m)) = dec.push_msg::<HostToDevice>(b) else {
                            continue;
                        };
                        let mut s = state.lock().unwrap();
                        let (g, reply) = answer(&m, &mut s, host_clocked, watchdog_ms);
                        got.lock().unwrap().push(g);
                        rx.fetch_add(1, Relaxed);
                        if let Some(r) = reply.filter(|_| !mute.load(Relaxed)) {
                            w.lock().unwrap().write_all(&r).unwrap();
                            sent.fetch_add(1, Relaxed);
                        }
                    }
                }
            });
        }
        Self {
            w,
            _slave: slave,
            path,
            got,
            state,
            mute,
            rx,
            sent,
            stop,
        }
    }

    fn send(&self, m: &DeviceToHost<'_>) {
        self.w.lock().unwrap().write_all(&encode(m)).unwrap();
        self.sent.fetch_add(1, Relaxed);
    }

    /// Waits until the rig's link has decoded every frame the fake wrote.
    fn delivered(&self, rig: &SerialRig) {
        let s = rig.link_stats().clone();
        wait_for("the device's frames", 20, || {
            s.rx_frames.load(Relaxed) >= self.sent.load(Relaxed)
        });
    }

    fn meas(&self, seq: u64) {
        self.send(&DeviceToHost::Meas(Meas {
            seq,
            q1: seq as i64,
            q2: 0,
            applied_bits: 0,
        }));
    }

    /// The device faults (its watchdog, say): power off, a `Fault` frame.
    fn fault(&self) {
        *self.state.lock().unwrap() = DeviceState::Fault;
        self.send(&DeviceToHost::Fault {
            code: FaultCode::Watchdog,
            tick: 0,
        });
    }

    fn got(&self) -> Vec<Got> {
        self.got.lock().unwrap().clone()
    }

    /// Waits until the fake has decoded every frame the rig sent.
    fn caught_up(&self, rig: &SerialRig) {
        let sent = rig.link_stats().tx_frames.load(Relaxed);
        wait_for("the fake read every host frame", 20, || {
            self.rx.load(Relaxed) >= sent
        });
    }
}

/// The fake's answer to one host frame, by the state diagram of docs/device-protocol.md.
fn answer(
    m: &HostToDevice<'_>,
    s: &mut DeviceState,
    host_clocked: bool,
    watchdog_ms: u32,
) -> (Got, Option<Vec<u8>>) {
    use DeviceState::*;
    let state = |st: DeviceState| Some(encode(&DeviceToHost::State { state: st, tick: 0 }));
    match *m {
        HostToDevice::Hello { .. } => {
            let h = DeviceHello {
                protocol: VERSION,
                device_id: "fake",
                firmware: [0, 1, 0],
                capabilities: caps::HOST_IN_THE_LOOP
                    | caps::CONTROLLER_ON_DEVICE
                    | if host_clocked { caps::HOST_CLOCKED } else { 0 },
                ts_ns: 500_000,
                motor_counts_per_rev: 8192,
                link_counts_per_rev: 4096,
                torque_limit_nm: 0.2,
                watchdog_ms,
            };
            (Got::Other, Some(encode(&DeviceToHost::Hello(h))))
        }
        HostToDevice::Settings(_) if *s == Idle => (Got::Other, state(Idle)),
        HostToDevice::Command(c) => {
            let was = *s;
            let next = match (c, was) {
                (Command::Arm, Idle) => Some(Armed),
                (Command::Enable, Armed) => Some(Running),
                (Command::Disable, Idle | Armed | Running) => Some(Idle),
                (Command::Stop, Running) => Some(Armed),
                (Command::Reset, Fault) => Some(Idle),
                _ => None,
            };
            let reply = match next {
                Some(n) => {
                    *s = n;
                    state(n)
                }
                None => Some(encode(&DeviceToHost::Refused {
                    code: FaultCode::BadState,
                    detail: c as u32,
                })),
            };
            (Got::Command(c, was), reply)
        }
        // Not echoed: every frame the rig counts in is one the test wrote or a command's answer.
        HostToDevice::Heartbeat { .. } => (Got::Heartbeat, None),
        HostToDevice::Tick { seq } => {
            let meas = DeviceToHost::Meas(Meas {
                seq,
                q1: seq as i64,
                q2: 0,
                applied_bits: 0,
            });
            (Got::Tick(seq), host_clocked.then(|| encode(&meas)))
        }
        HostToDevice::Torque { seq, .. } => (Got::Torque(seq), None),
        _ => (Got::Other, None),
    }
}

fn rig_for(fake: &Fake, timeout_ms: u64) -> SerialRig {
    let spec = SerialSpec::parse(&format!("serial:{},timeout_ms={timeout_ms}", fake.path)).unwrap();
    let mut c = SerialRigConfig::new(spec);
    c.reconnect = false;
    SerialRig::open(c).unwrap()
}

fn commands(got: &[Got], c: Command) -> Vec<DeviceState> {
    got.iter()
        .filter_map(|g| match g {
            Got::Command(x, s) if *x == c => Some(*s),
            _ => None,
        })
        .collect()
}

/// Behind a free-running device (a burst of 50 samples queued before the read), the rig acts
/// on the newest, counts the 49 it passed over, answers the device's own number, and its
/// counters say so.
#[test]
fn behind_a_free_running_device_the_rig_takes_the_newest_and_counts_the_skipped() {
    let fake = Fake::start(false, 1000, DeviceState::Idle);
    let mut rig = rig_for(&fake, 10_000);
    assert_eq!(rig.overrun(), Overrun::RigClock);
    fake.meas(100);
    assert_eq!(rig.read_counts(0).unwrap(), Counts { q1: 100, q2: 0 });
    assert_eq!(rig.take_skipped(), 0);
    for seq in 101..=150 {
        fake.meas(seq);
    }
    fake.delivered(&rig);
    assert_eq!(rig.read_counts(1).unwrap(), Counts { q1: 150, q2: 0 });
    assert_eq!(rig.take_skipped(), 49, "101..=149 passed over");
    assert_eq!(rig.take_skipped(), 0, "taken once");
    assert_eq!(rig.health().skipped.load(Relaxed), 49);
    assert_eq!(rig.counters().skipped, 49);
    assert_eq!(rig.counters().timeout_ms, 10_000);
    rig.write_torque(0.0).unwrap();
    fake.caught_up(&rig);
    assert_eq!(
        fake.got()
            .iter()
            .rev()
            .find(|g| matches!(g, Got::Torque(_))),
        Some(&Got::Torque(150)),
        "the torque answers the device's newest sample"
    );
}

/// Silence is judged by the device's sample numbers: a device that keeps sending its last
/// sample again has said nothing new, and the link's timeout (here 100 ms, `timeout_ms=`)
/// trips, counted; a new number is read again.
#[test]
fn a_device_repeating_its_sample_number_is_silent_and_the_timeout_trips() {
    let fake = Fake::start(false, 1000, DeviceState::Idle);
    let mut rig = rig_for(&fake, 100);
    fake.meas(7);
    fake.delivered(&rig);
    rig.read_counts(0).unwrap();
    fake.meas(7);
    fake.meas(6);
    fake.delivered(&rig);
    let e = rig.read_counts(1).expect_err("no new sample");
    assert!(format!("{e:#}").contains("100 ms"), "{e:#}");
    assert_eq!(rig.health().meas_timeouts.load(Relaxed), 1);
    // The same silence fails every tick but is one trip.
    assert!(rig.read_counts(2).is_err());
    assert_eq!(rig.health().meas_timeouts.load(Relaxed), 1);
    assert_eq!(rig.counters().meas_timeouts, 1);
    fake.meas(8);
    fake.delivered(&rig);
    assert_eq!(rig.read_counts(3).unwrap().q1, 8);
}

/// The timeout is the link's: a property of the spec, with a default per link kind.
#[test]
fn the_measurement_timeout_is_a_property_of_the_link() {
    let fake = Fake::start(false, 1000, DeviceState::Idle);
    let spec = SerialSpec::parse(&format!("serial:{}", fake.path)).unwrap();
    assert_eq!(spec.kind, sea_gateway::serial::LinkKind::Pty);
    let c = SerialRigConfig::new(spec);
    assert_eq!(
        c.meas_timeout,
        Duration::from_millis(250),
        "a pty's default"
    );
    let rig = rig_for(&fake, 33);
    assert_eq!(rig.counters().timeout_ms, 33);
}

fn device_run(samples: u64) -> RunInfo {
    RunInfo {
        run_id: Some("r".into()),
        seq0: 0,
        disturbances: vec![],
        device: Some(DeviceRun {
            settings: serde_json::json!({}),
            samples,
        }),
    }
}

fn telemetry(k: std::ops::Range<u64>) -> DeviceToHost<'static> {
    let mut b = Batch::new();
    for k in k {
        b.push(TelemetrySample {
            k,
            ..TelemetrySample::default()
        })
        .unwrap();
    }
    DeviceToHost::Telemetry(b)
}

/// During a controller-on-device run the host sends no `Torque`, whatever the pacing loop
/// writes: only commands and heartbeats (one when nothing went for a quarter of the device's
/// 8 ms watchdog; the test waits longer than that between reads). Samples read ahead are the
/// rig's backlog, forwarded without waiting.
#[test]
fn controller_on_device_runs_send_no_torque_only_heartbeats() {
    let fake = Fake::start(false, 8, DeviceState::Idle);
    let mut rig = rig_for(&fake, 10_000);
    assert_eq!(rig.heartbeat_every(), Duration::from_millis(2));
    rig.enable().unwrap();
    rig.run(&device_run(10));
    fake.caught_up(&rig);
    let started = fake.got().len();
    for k in 0..5 {
        fake.send(&telemetry(2 * k..2 * k + 2));
    }
    fake.delivered(&rig);
    for k in 0..10 {
        rig.read_counts(k).unwrap();
        assert_eq!(rig.device_out().map(|d| d.k), Some(k));
        assert_eq!(rig.backlog(), 9 - k as usize, "read ahead");
        rig.write_torque(0.05).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    fake.caught_up(&rig);
    let during = &fake.got()[started..];
    assert!(
        !during.iter().any(|g| matches!(g, Got::Torque(_))),
        "{during:?}"
    );
    assert!(during.contains(&Got::Heartbeat), "{during:?}");
}

/// While the device is faulted the rig does not repeat `Disable` (the fault switched the power
/// off); a device that never confirms one gets it again at most every 200 ms
/// (`DISABLE_RESEND`), bounded by the test's own clock however long the loop took.
#[test]
fn disable_is_sent_once_not_every_sample() {
    let fake = Fake::start(false, 1000, DeviceState::Idle);
    let mut rig = rig_for(&fake, 10_000);
    rig.enable().unwrap();
    fake.caught_up(&rig);
    fake.fault();
    fake.delivered(&rig);
    assert!(rig.read_counts(0).is_err(), "the device faulted");
    let n0 = commands(&fake.got(), Command::Disable).len();
    for _ in 0..1000 {
        // What the pacing loop does each sample while faulted.
        let _ = rig.write_torque(0.0);
        let _ = rig.disable();
    }
    fake.caught_up(&rig);
    assert_eq!(commands(&fake.got(), Command::Disable).len(), n0);

    // A mute device: the power-off is not confirmed, so it is repeated, slowly.
    let fake = Fake::start(false, 1000, DeviceState::Idle);
    let mut rig = rig_for(&fake, 10_000);
    rig.enable().unwrap();
    fake.caught_up(&rig);
    fake.mute.store(true, Relaxed);
    let n0 = commands(&fake.got(), Command::Disable).len();
    let t0 = Instant::now();
    for _ in 0..2000 {
        let _ = rig.disable();
        std::thread::sleep(Duration::from_micros(200));
    }
    let elapsed = t0.elapsed();
    fake.caught_up(&rig);
    let sent = commands(&fake.got(), Command::Disable).len() - n0;
    let bound = 1 + (elapsed.as_millis() / 200) as usize;
    assert!(
        (1..=bound).contains(&sent),
        "{sent} disables in {elapsed:?}"
    );
}

/// `Reset` only leaves `fault`: at connection a device is probed with `Disable` (idle, armed and
/// running take it) and reset only if it refuses because it is faulted; no reset after a
/// controller-on-device run ends or around enable/disable.
#[test]
fn reset_is_sent_only_to_a_faulted_device() {
    let fake = Fake::start(false, 1000, DeviceState::Fault);
    let mut rig = rig_for(&fake, 10_000);
    fake.caught_up(&rig);
    assert_eq!(
        commands(&fake.got(), Command::Reset),
        vec![DeviceState::Fault],
        "found faulted: reset once"
    );
    assert_eq!(*fake.state.lock().unwrap(), DeviceState::Idle);
    rig.enable().unwrap();
    rig.disable().unwrap();
    rig.enable().unwrap();
    rig.run(&device_run(1));
    fake.caught_up(&rig);
    fake.send(&telemetry(0..1));
    fake.send(&DeviceToHost::RunEnd {
        samples: 1,
        dropped: 0,
        fault: None,
    });
    *fake.state.lock().unwrap() = DeviceState::Armed;
    fake.send(&DeviceToHost::State {
        state: DeviceState::Armed,
        tick: 0,
    });
    fake.meas(3);
    fake.delivered(&rig);
    rig.read_counts(0).unwrap();
    rig.read_counts(1).unwrap();
    fake.caught_up(&rig);
    assert_eq!(
        commands(&fake.got(), Command::Reset),
        vec![DeviceState::Fault]
    );
    // A fault: leaving it (the operator's enable) takes the one reset the diagram shows.
    fake.fault();
    fake.delivered(&rig);
    assert!(rig.read_counts(2).is_err());
    rig.enable().unwrap();
    fake.caught_up(&rig);
    assert_eq!(
        commands(&fake.got(), Command::Reset),
        vec![DeviceState::Fault, DeviceState::Fault]
    );
    // The connection's probe found the fault (the one refused `Disable`); none after it.
    let refused = commands(&fake.got(), Command::Disable)
        .into_iter()
        .filter(|s| *s == DeviceState::Fault)
        .count();
    assert_eq!(refused, 1, "no disable to a known-faulted device");
}

/// A host-clocked rig whose read fails after a long wait (a stalled device: here 1.2 s, more
/// than the 2000-sample catch-up window) goes on with the next tick: no jump in `Tick`.
#[test]
fn no_jump_in_the_tick_sequence_after_a_rig_fault() {
    struct Stalls(Arc<Mutex<Vec<u64>>>);
    impl Rig for Stalls {
        fn info(&self) -> RigInfo {
            sea_test_support::rig_info("stalls")
        }
        fn read_counts(&mut self, seq: u64) -> Result<Counts, RigError> {
            self.0.lock().unwrap().push(seq);
            if seq == 10 {
                std::thread::sleep(Duration::from_millis(1200));
                return Err(RigError::Timeout("no measurement from the device".into()));
            }
            Ok(Counts::default())
        }
        fn write_torque(&mut self, _: f64) -> Result<(), RigError> {
            Ok(())
        }
        fn enable(&mut self) -> Result<(), RigError> {
            Ok(())
        }
        fn disable(&mut self) -> Result<(), RigError> {
            Ok(())
        }
        fn overrun(&self) -> Overrun {
            Overrun::CatchUp
        }
    }
    let seqs = Arc::new(Mutex::new(Vec::new()));
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut cfg = sea_gateway::GatewayConfig::new(&format!("ws://127.0.0.1:{port}/ws/gateway"));
    cfg.reconnect = false;
    let g = sea_gateway::spawn(cfg, Box::new(Stalls(seqs.clone()))).unwrap();
    wait_for("ticks after the fault", 30, || {
        seqs.lock().unwrap().len() > 20
    });
    g.kill();
    let s = seqs.lock().unwrap().clone();
    let at = s.iter().position(|&q| q == 10).unwrap();
    assert_eq!(s[at + 1], 11, "{:?}", &s[..at + 2]);
}

/// The binary's counters at exit (Ctrl-C) include the link's: frames dropped by reason,
/// timeouts with the link's timeout, skipped samples.
#[test]
fn the_binary_prints_the_link_counters_at_exit() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let tty = std::env::temp_dir().join(format!("sea-link-bin-{}", std::process::id()));
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_sea-gateway"))
        .args([
            "--rig",
            &format!("emulated:{},timeout_ms=1500", tty.display()),
            "--server",
            &format!("ws://127.0.0.1:{port}/ws/gateway"),
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = child.stderr.take().unwrap();
    let mut text = String::new();
    let mut buf = [0u8; 4096];
    let t0 = Instant::now();
    // The line before the loop starts (the Ctrl-C handler is in place by then).
    let started = format!("-> ws://127.0.0.1:{port}/ws/gateway");
    while !text.contains(&started) && t0.elapsed() < Duration::from_secs(60) {
        let n = err.read(&mut buf).unwrap();
        if n == 0 {
            break;
        }
        text.push_str(&String::from_utf8_lossy(&buf[..n]));
    }
    assert!(text.contains("measurement timeout 1500 ms"), "{text}");
    let ok = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
    err.read_to_string(&mut text).unwrap();
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?} {text}");
    let exit = text
        .lines()
        .find(|l| l.contains("at exit"))
        .unwrap_or_else(|| panic!("{text}"));
    for want in [
        "link: dropped 0 (",
        "crc 0",
        "meas timeouts",
        "timeout 1500 ms",
        "skipped",
    ] {
        assert!(exit.contains(want), "{want:?} in {exit}");
    }
}

/// A v1 device (version byte 1 on its frames) is told this gateway's version, the constant's
/// (2), and docs/device-protocol.md quotes the same message.
#[test]
fn the_version_refusal_names_this_gateways_version() {
    use sea_gateway::emulated::{EmuConfig, EmulatedDevice};
    let tty = std::env::temp_dir().join(format!("sea-link-v1-{}", std::process::id()));
    let cfg = EmuConfig {
        protocol: 1,
        ..EmuConfig::default()
    };
    let dev = EmulatedDevice::spawn(&sea_experiment::builtin("fig4").unwrap(), cfg, &tty).unwrap();
    let mut c =
        SerialRigConfig::new(SerialSpec::parse(&format!("serial:{}", tty.display())).unwrap());
    c.reconnect = false;
    let msg = format!("{:#}", SerialRig::open(c).err().expect("refused"));
    let want = format!("the device speaks device protocol v1, this gateway v{VERSION}");
    assert_eq!(VERSION, 2);
    assert!(msg.contains(&want), "{msg}");
    drop(dev);
    let docs = include_str!("../../../docs/device-protocol.md").replace('\n', " ");
    let docs = docs.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(
        docs.contains(&format!("protocol vN, this gateway v{VERSION}")),
        "docs/device-protocol.md quotes the refusal with this gateway's version"
    );
}

/// The emulated device on its own clock, 300 ppm fast and 300 ppm slow, runs fig4's controller
/// itself; the rig, read as the pacing loop reads it, hands on every sample in order and equal
/// to the offline simulation bit for bit, skipping none (a controller-on-device run's
/// telemetry is the record). If this machine kept the rig's reader off the pty for longer than
/// the device's output queue holds (~250 ms), the device dropped output (`tx_dropped`) and the
/// test holds the rig to what it can: the samples it did hand on are in order and exact.
#[test]
fn a_free_running_device_clock_is_followed_both_ways_in_a_device_run() {
    use sea_gateway::emulated::{EmuConfig, EmulatedDevice};
    let mut e = sea_experiment::builtin("fig4").unwrap();
    e.duration_s = 1.5;
    if let sea_core::reference::Reference::Step { t0_s, .. } = &mut e.reference {
        *t0_s = 0.2;
    }
    let n = e.samples();
    for ppm in [300.0, -300.0] {
        let tty = std::env::temp_dir().join(format!("sea-link-free-{}-{ppm}", std::process::id()));
        let cfg = EmuConfig {
            watchdog: Duration::from_secs(1),
            free_clock_ppm: Some(ppm),
            ..EmuConfig::default()
        };
        let dev = EmulatedDevice::spawn(&e, cfg, &tty).unwrap();
        let spec = SerialSpec::parse(&format!("serial:{},timeout_ms=2000", tty.display())).unwrap();
        let mut rig = SerialRig::open(SerialRigConfig::new(spec)).unwrap();
        assert_eq!(rig.overrun(), Overrun::RigClock);
        let json = sea_device_protocol::settings::RunSettings::of(&e)
            .to_json()
            .unwrap();
        rig.run(&RunInfo {
            run_id: Some("free".into()),
            seq0: 0,
            disturbances: vec![],
            device: Some(DeviceRun {
                settings: serde_json::from_slice(&json).unwrap(),
                samples: n,
            }),
        });
        let mut sim = sea_core::Simulation::new(&e).unwrap();
        let mut want_k = 0;
        let mut seq = 0;
        let t0 = Instant::now();
        while want_k < n {
            assert!(
                t0.elapsed() < Duration::from_secs(120),
                "the run did not end"
            );
            let c = rig.read_counts(seq).unwrap();
            seq += 1 + rig.take_skipped();
            let Some(d) = rig.device_out() else {
                // Back to host-in-the-loop: the device's run is over.
                if dev.stats().runs.load(Relaxed) > 0 {
                    break;
                }
                continue;
            };
            if dev.stats().tx_dropped.load(Relaxed) == 0 {
                assert_eq!(d.k, want_k, "{ppm} ppm: in order, none skipped");
            }
            while want_k < d.k {
                sim.step();
                want_k += 1;
            }
            let o = sim.step();
            want_k += 1;
            assert_eq!(
                (c.q2 as f64 * sea_device::rad_per_count(4096)).to_bits(),
                o.q2_meas.to_bits(),
                "q2 at {}",
                d.k
            );
            assert_eq!(d.u.to_bits(), o.u.to_bits(), "u at {}", d.k);
            assert_eq!(d.flat.to_bits(), o.y.to_bits(), "y at {}", d.k);
        }
        if dev.stats().tx_dropped.load(Relaxed) == 0 {
            assert_eq!(want_k, n, "{ppm} ppm: every sample");
        }
    }
}

/// A device run's sample the rig gets to later than the link's timeout after it arrived (here
/// the test holds the read back 300 ms after the arrival, against a 100 ms timeout) faults the
/// run: the gateway fell behind the device.
#[test]
fn a_device_run_the_rig_fell_behind_faults() {
    let fake = Fake::start(false, 1000, DeviceState::Idle);
    let mut rig = rig_for(&fake, 100);
    rig.enable().unwrap();
    rig.run(&device_run(4));
    fake.caught_up(&rig);
    fake.send(&telemetry(0..4));
    fake.delivered(&rig);
    std::thread::sleep(Duration::from_millis(300));
    let e = rig.read_counts(0).expect_err("behind");
    assert!(format!("{e:#}").contains("fell behind the device"), "{e:#}");
}
