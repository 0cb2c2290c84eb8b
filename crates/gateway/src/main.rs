//! `sea-gateway`: runs a rig against a sea-lab server.
//!
//! ```text
//! sea-gateway --sim [--experiment fig4] [--server ws://127.0.0.1:8080/ws/gateway]
//!             [--watchdog-ms 10] [--torque-limit NM] [--name NAME] [--token T] [--no-reconnect]
//!             [--lockstep] [--transport direct|threaded] [--truth k=0.8,m2=1.1]
//! sea-gateway --rig serial:/dev/ttyACM0[,baud=N][,timeout_ms=N] ...   # docs/device-protocol.md
//! sea-gateway --rig emulated[:PATH] [--experiment fig4] # the emulated device behind a pty
//! sea-gateway --rig serial:PATH --check [--check-torque NM] [--check-ms MS] [--state-dir DIR]
//!                                 # the wiring check (docs/device.md, "Checking the wiring")
//! sea-gateway --rig serial:PATH --require-check ...  # refuses a device without a passed check
//! sea-gateway --rig NAME ...      # hardware: see crates/gateway/src/rig.rs ("Adding hardware")
//! ```
//! The token may also come from `SEA_GATEWAY_TOKEN` (the server prints it at start).
//! Every 10 s, and at exit (Ctrl-C, or a vanished device with `--no-reconnect`), it prints its
//! counters, a serial rig's link counters among them.

use anyhow::{bail, Context};
use clap::Parser;
use sea_gateway::{spawn, GatewayConfig, Rig, SimRig, Stats};
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::Arc;
use std::time::Duration;

/// Hardware rigs compiled into this binary. Add yours here (and implement `Rig` for it).
fn hardware_rig(name: &str) -> anyhow::Result<Box<dyn Rig>> {
    bail!("no hardware rig named {name:?} is compiled in; implement sea_gateway::Rig for your board and add it in crates/gateway/src/main.rs (hardware_rig)")
}

/// Who owns the WebSocket (see `sea_gateway::Transport`).
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum TransportArg {
    /// The pacing thread itself (blocking tungstenite).
    Direct,
    /// A tokio IO thread behind channels.
    Threaded,
}

/// The process next to the actuator: paces the rig at its sample time and exchanges one
/// measurement and one command per sample with a sea-lab server.
#[derive(Debug, Parser)]
#[command(name = "sea-gateway", version)]
#[command(group(clap::ArgGroup::new("which").required(true).args(["sim", "rig"])))]
struct Args {
    /// A simulated rig (the core's truth plant of the experiment).
    #[arg(long)]
    sim: bool,
    /// A device on a serial port (`serial:/dev/ttyACM0[,baud=N]`, docs/device-protocol.md), the
    /// emulated device behind a pseudo-terminal (`emulated[:PATH]`), or a hardware rig compiled
    /// into this binary.
    #[arg(long, value_name = "NAME")]
    rig: Option<String>,
    /// Built-in experiment whose plant and limits the simulated rig uses.
    #[arg(long, default_value = "fig4", value_name = "NAME")]
    experiment: String,
    /// Simulation only: factors on the experiment's truth plant, a rig that drifted (names
    /// m1, m2, k, b1, b2, motor_friction, link_friction); the rig's firmware says so.
    #[arg(long, conflicts_with = "rig", value_name = "NAME=FACTOR,...")]
    truth: Option<sea_gateway::rig::TruthScale>,
    /// Server endpoint.
    #[arg(
        long,
        default_value = "ws://127.0.0.1:8080/ws/gateway",
        value_name = "URL"
    )]
    server: String,
    /// Zero torque and switch the rig off after this long without a valid command.
    #[arg(long, default_value_t = 10.0, value_name = "MS")]
    watchdog_ms: f64,
    /// Torque limit the gateway clamps every command to (default: the experiment's).
    #[arg(long, value_name = "NM")]
    torque_limit: Option<f64>,
    /// Rig name shown to operators (default sim-EXPERIMENT).
    #[arg(long)]
    name: Option<String>,
    /// Gateway token (the server prints it at start).
    #[arg(long, env = "SEA_GATEWAY_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// Serial and emulated rigs: runs that name no mode are host-in-the-loop (the server's loop
    /// steps the controller each sample) instead of controller-on-device (the default). A run
    /// may still choose either mode (`start_run`'s `run_mode`).
    #[arg(long)]
    host_in_the_loop: bool,
    /// Exit the connection for good when it is lost.
    #[arg(long)]
    no_reconnect: bool,
    /// Simulation only: wait for each command (the simulated world waits for the controller).
    #[arg(long)]
    lockstep: bool,
    /// Who owns the socket.
    #[arg(long, value_enum, default_value = "direct")]
    transport: TransportArg,
    /// Serial rigs: run the encoder and torque-sign check (small torque pulses with the power
    /// on), store its result in the state dir and exit: 0 pass, 1 fail, 2 a usage or link error.
    #[arg(long, requires = "rig")]
    check: bool,
    /// The check's pulse torque (default: 10 % of the device's limit, at most 0.5 N m).
    #[arg(long, value_name = "NM", requires = "check")]
    check_torque: Option<f64>,
    /// The check's pulse length.
    #[arg(long, value_name = "MS", default_value_t = sea_gateway::check::DEFAULT_PULSE_MS)]
    check_ms: f64,
    /// Where wiring checks are kept.
    #[arg(long, value_name = "DIR", default_value = ".sea-gateway")]
    state_dir: std::path::PathBuf,
    /// Serial rigs: refuse to connect to the server unless the state dir holds a passed check
    /// of this device's id and firmware version.
    #[arg(long, requires = "rig", conflicts_with = "check")]
    require_check: bool,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let (mut serial_health, mut _emulated) = (None, None);
    let rig: Box<dyn Rig> = match (a.sim, a.rig.as_deref()) {
        (true, None) => {
            let e = sea_experiment::builtin(&a.experiment).with_context(|| {
                format!(
                    "no built-in experiment {:?}; known: {:?}",
                    a.experiment,
                    sea_experiment::builtin_names()
                )
            })?;
            let limit = a.torque_limit.unwrap_or(e.controller.torque_limit_nm);
            let n = a.name.clone().unwrap_or_else(|| format!("sim-{}", e.name));
            Box::new(SimRig::with_truth(
                &e.plant,
                &a.truth.clone().unwrap_or_default(),
                &n,
                e.controller.ts_s,
                limit,
                a.watchdog_ms / 1000.0,
            )?)
        }
        (false, Some(r)) => {
            let setup = sea_gateway::serial_cli::rig_for(
                r,
                &a.experiment,
                !a.no_reconnect && !a.check,
                a.name.clone(),
                !a.host_in_the_loop,
            );
            if a.check {
                std::process::exit(check(setup, &a));
            }
            match setup? {
                Some(s) => {
                    let (id, fw) = (&s.device.device_id, s.device.firmware_version());
                    if a.require_check && !sea_gateway::check::has_passed(&a.state_dir, id, &fw) {
                        bail!(
                            "no passed wiring check for device {id}: run sea-gateway --rig serial:PATH --check first (looked in {} for firmware {fw})",
                            a.state_dir.display()
                        );
                    }
                    serial_health = Some(s.health);
                    _emulated = s.emulated;
                    s.rig
                }
                None => hardware_rig(r)?,
            }
        }
        _ => bail!("give exactly one of --sim or --rig NAME"),
    };
    let info = rig.info();
    let mut cfg = GatewayConfig::new(&a.server);
    cfg.token = a.token.clone();
    cfg.reconnect = !a.no_reconnect;
    cfg.max_backoff = Duration::from_secs(2);
    cfg.transport = match a.transport {
        TransportArg::Direct => sea_gateway::Transport::Direct,
        TransportArg::Threaded => sea_gateway::Transport::Threaded,
    };
    if a.lockstep {
        cfg.command_wait = sea_gateway::CommandWait::Lockstep;
    }
    let interrupted = Arc::new(AtomicBool::new(false));
    {
        let i = interrupted.clone();
        if let Err(e) = ctrlc::set_handler(move || i.store(true, Relaxed)) {
            eprintln!("sea-gateway: no Ctrl-C handler ({e}): counters are not printed at exit");
        }
    }
    eprintln!(
        "sea-gateway: rig {} ({:?}), Ts {} s, torque limit {} N m, watchdog {} ms -> {}",
        info.name, info.kind, info.ts_s, info.torque_limit_nm, a.watchdog_ms, a.server
    );
    let g = spawn(cfg, rig)?;
    let stats = g.stats().clone();
    let mut ticks = 0u64;
    loop {
        std::thread::sleep(Duration::from_millis(100));
        if let Some(h) = &serial_health {
            if h.gone.load(Relaxed) {
                let why = h.last_error.lock().map(|s| s.clone()).unwrap_or_default();
                g.kill();
                eprintln!("{}", status_line("at exit", &stats));
                bail!("the device vanished ({why}) and --no-reconnect is set");
            }
        }
        if interrupted.load(Relaxed) {
            g.shutdown();
            eprintln!("{}", status_line("at exit", &stats));
            return Ok(());
        }
        ticks += 1;
        if ticks.is_multiple_of(100) {
            eprintln!("{}", status_line("", &stats));
        }
    }
}

/// `--check`: the exit code (0 pass, 1 fail, 2 a usage or link error).
fn check(setup: anyhow::Result<Option<sea_gateway::serial_cli::SerialSetup>>, a: &Args) -> i32 {
    let s = match setup {
        Ok(Some(s)) => s,
        Ok(None) => {
            eprintln!("sea-gateway: --check needs --rig serial:PATH (or emulated)");
            return 2;
        }
        Err(e) => {
            eprintln!("sea-gateway: {e:#}");
            return 2;
        }
    };
    let mut rig = s.rig;
    let info = rig.info();
    let plan = match sea_gateway::check::Plan::new(
        a.check_torque,
        a.check_ms,
        info.torque_limit_nm,
        info.ts_s,
    ) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("sea-gateway: {e}");
            return 2;
        }
    };
    let fw = s.device.firmware_version();
    let code = match sea_gateway::check::run(
        rig.as_mut(),
        &s.device.device_id,
        &fw,
        &plan,
        &a.state_dir,
    ) {
        Ok(v) if v.pass() => 0,
        Ok(_) => 1,
        Err(e) => {
            eprintln!("sea-gateway: {e:#}");
            2
        }
    };
    // The rig (its port) before the emulated device it talks to.
    drop(rig);
    drop(s.emulated);
    code
}

/// The periodic (and final) log line: the loop's counters, then the rig's link counters.
fn status_line(when: &str, stats: &Stats) -> String {
    let mut s = format!(
        "sea-gateway{}{when}: connected {} samples {} cmds {} missed {} late {} skipped {} \
         watchdog trips {} rig faults {} (latched {}) round trip p50 {} us p99 {} us max {} us",
        if when.is_empty() { "" } else { " " },
        stats.connected.load(Relaxed),
        stats.samples.load(Relaxed),
        stats.cmds.load(Relaxed),
        stats.missed.load(Relaxed),
        stats.late.load(Relaxed),
        stats.skipped.load(Relaxed),
        stats.watchdog_trips.load(Relaxed),
        stats.rig_faults.load(Relaxed),
        stats.faulted.load(Relaxed),
        stats.rtt.quantile(0.5).as_micros(),
        stats.rtt.quantile(0.99).as_micros(),
        stats.rtt.max().as_micros(),
    );
    if let Some(l) = stats.link() {
        s.push_str(&format!("; link: {l}"));
    }
    s
}
