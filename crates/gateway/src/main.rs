//! `sea-gateway`: runs a rig against a sea-lab server.
//!
//! ```text
//! sea-gateway --sim [--experiment fig4] [--server ws://127.0.0.1:8080/ws/gateway]
//!             [--watchdog-ms 10] [--torque-limit NM] [--name NAME] [--token T] [--no-reconnect]
//!             [--lockstep] [--transport direct|threaded]
//! sea-gateway --rig serial:/dev/ttyACM0[,baud=N][,timeout_ms=N] ...   # docs/device-protocol.md
//! sea-gateway --rig emulated[:PATH] [--experiment fig4] # the emulated device behind a pty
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
            Box::new(SimRig::new(
                &e.plant,
                &n,
                e.controller.ts_s,
                limit,
                a.watchdog_ms / 1000.0,
            )?)
        }
        (false, Some(r)) => {
            match sea_gateway::serial_cli::rig_for(
                r,
                &a.experiment,
                !a.no_reconnect,
                a.name.clone(),
                !a.host_in_the_loop,
            )? {
                Some(s) => {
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
