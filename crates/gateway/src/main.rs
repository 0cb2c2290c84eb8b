//! `sea-gateway`: runs a rig against a sea-lab server.
//!
//! ```text
//! sea-gateway --sim [--experiment fig4] [--server ws://127.0.0.1:8080/ws/gateway]
//!             [--watchdog-ms 10] [--torque-limit NM] [--name NAME] [--token T] [--no-reconnect]
//!             [--lockstep] [--transport direct|threaded]
//! sea-gateway --rig serial:/dev/ttyACM0[,baud=N] ...   # a device speaking docs/device-protocol.md
//! sea-gateway --rig emulated[:PATH] [--experiment fig4] # the emulated device behind a pty
//! sea-gateway --rig NAME ...      # hardware: see crates/gateway/src/rig.rs ("Adding hardware")
//! ```
//! The token may also come from `SEA_GATEWAY_TOKEN`.

use anyhow::{bail, Context};
use sea_gateway::{spawn, GatewayConfig, Rig, SimRig};
use std::time::Duration;

const USAGE: &str = "usage: sea-gateway (--sim [--experiment NAME] | --rig serial:PATH[,baud=N] | --rig emulated[:PATH] | --rig NAME) [--server URL] [--watchdog-ms MS] \
[--torque-limit NM] [--name NAME] [--token TOKEN] [--no-reconnect] [--lockstep] [--transport direct|threaded]";

/// Hardware rigs compiled into this binary. Add yours here (and implement `Rig` for it).
fn hardware_rig(name: &str) -> anyhow::Result<Box<dyn Rig>> {
    bail!("no hardware rig named {name:?} is compiled in; implement sea_gateway::Rig for your board and add it in crates/gateway/src/main.rs (hardware_rig)")
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let (mut sim, mut rig_name, mut experiment) = (false, None::<String>, "fig4".to_string());
    let mut server = "ws://127.0.0.1:8080/ws/gateway".to_string();
    let (mut watchdog_ms, mut torque_limit, mut name) = (10.0f64, None::<f64>, None::<String>);
    let mut token = std::env::var("SEA_GATEWAY_TOKEN").ok();
    let (mut reconnect, mut lockstep) = (true, false);
    let mut transport = sea_gateway::Transport::Direct;
    while let Some(a) = args.next() {
        let mut val = |what: &str| {
            args.next()
                .with_context(|| format!("{what} needs a value\n{USAGE}"))
        };
        match a.as_str() {
            "--sim" => sim = true,
            "--rig" => rig_name = Some(val("--rig")?),
            "--experiment" => experiment = val("--experiment")?,
            "--server" => server = val("--server")?,
            "--watchdog-ms" => {
                watchdog_ms = val("--watchdog-ms")?.parse().context("--watchdog-ms")?
            }
            "--torque-limit" => {
                torque_limit = Some(val("--torque-limit")?.parse().context("--torque-limit")?)
            }
            "--name" => name = Some(val("--name")?),
            "--token" => token = Some(val("--token")?),
            "--no-reconnect" => reconnect = false,
            "--lockstep" => lockstep = true,
            "--transport" => {
                transport = match val("--transport")?.as_str() {
                    "direct" => sea_gateway::Transport::Direct,
                    "threaded" => sea_gateway::Transport::Threaded,
                    other => bail!("--transport direct|threaded, got {other:?}"),
                }
            }
            "-h" | "--help" => {
                println!("{USAGE}");
                return Ok(());
            }
            other => bail!("unknown argument {other:?}\n{USAGE}"),
        }
    }
    let (mut serial_health, mut _emulated) = (None, None);
    let rig: Box<dyn Rig> = match (sim, rig_name) {
        (true, None) => {
            let e = sea_experiment::builtin(&experiment).with_context(|| {
                format!(
                    "no built-in experiment {experiment:?}; known: {:?}",
                    sea_experiment::builtin_names()
                )
            })?;
            let limit = torque_limit.unwrap_or(e.controller.torque_limit_nm);
            let n = name.unwrap_or_else(|| format!("sim-{}", e.name));
            Box::new(SimRig::new(
                &e.plant,
                &n,
                e.controller.ts_s,
                limit,
                watchdog_ms / 1000.0,
            )?)
        }
        (false, Some(r)) => {
            match sea_gateway::serial_cli::rig_for(&r, &experiment, reconnect, name.clone())? {
                Some(s) => {
                    serial_health = Some(s.health);
                    _emulated = s.emulated;
                    s.rig
                }
                None => hardware_rig(&r)?,
            }
        }
        _ => bail!("give exactly one of --sim or --rig NAME\n{USAGE}"),
    };
    let info = rig.info();
    let mut cfg = GatewayConfig::new(&server);
    cfg.token = token;
    cfg.reconnect = reconnect;
    cfg.max_backoff = Duration::from_secs(2);
    cfg.transport = transport;
    if lockstep {
        cfg.command_wait = sea_gateway::client::CommandWait::Lockstep;
    }
    eprintln!(
        "sea-gateway: rig {} ({:?}), Ts {} s, torque limit {} N m, watchdog {} ms -> {server}",
        info.name, info.kind, info.ts_s, info.torque_limit_nm, watchdog_ms
    );
    let g = spawn(cfg, rig)?;
    let stats = g.stats().clone();
    use std::sync::atomic::Ordering::Relaxed;
    let mut ticks = 0u64;
    loop {
        std::thread::sleep(Duration::from_millis(100));
        if let Some(h) = &serial_health {
            if h.gone.load(Relaxed) {
                let why = h.last_error.lock().map(|s| s.clone()).unwrap_or_default();
                g.kill();
                bail!("the device vanished ({why}) and --no-reconnect is set");
            }
        }
        ticks += 1;
        if !ticks.is_multiple_of(100) {
            continue;
        }
        eprintln!(
            "sea-gateway: connected {} samples {} cmds {} missed {} late {} watchdog trips {} \
             round trip p50 {} us p99 {} us max {} us",
            stats.connected.load(Relaxed),
            stats.samples.load(Relaxed),
            stats.cmds.load(Relaxed),
            stats.missed.load(Relaxed),
            stats.late.load(Relaxed),
            stats.watchdog_trips.load(Relaxed),
            stats.rtt.quantile(0.5).as_micros(),
            stats.rtt.quantile(0.99).as_micros(),
            stats.rtt.max().as_micros(),
        );
    }
}
