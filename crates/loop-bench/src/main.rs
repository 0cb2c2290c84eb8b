//! `loop-bench`: loopback latency of the remote loop at 2 kHz, next to a pacing-only baseline
//! measured in the same run (this VM stalls, so the baseline is what the loop is judged against).
//!
//! ```text
//! cargo run --release -p sea-loop-bench -- [single] [--seconds 20] [--viewers 50] [--foxglove 10] [--transport direct|threaded]
//! cargo run --release -p sea-loop-bench -- pool [--seconds 20] [--viewers 50]
//! cargo run --release -p sea-loop-bench -- queue [--seconds 20] [--users 500]
//! cargo run --release -p sea-loop-bench -- scale [--seconds 20] [--viewers 50] [--edge-viewers 500,2000] [--server-bin target/release/sea-server] [--pin]
//! ```
//! - `single` (the default): phases, each `--seconds` long: (1) a thread that only paces 2 kHz
//!   ticks; (2) a raw synchronous gateway client (the transport's floor); (3) server + sim
//!   gateway (hardware-like: ticks lost in a stall are skipped) running fig4's plant and
//!   controller on a 0.05 rad 1 Hz sine (recorded) with no viewer; (4) the same with
//!   `--foxglove` Foxglove WebSocket clients subscribed to every channel (skipped with 0);
//!   (5) those still connected plus `--viewers` telemetry viewers connected and reading, plus
//!   one that never reads.
//! - `pool`: one server, one rig with `--viewers` viewers, then [`pool::RIGS`] rigs with as many
//!   viewers each, every rig running the bench's controller; per rig against the one-rig phase.
//! - `queue`: a class server (SQLite in a temporary directory) with the pool's sim rigs;
//!   `--users` users with signed tokens join `POST /api/queue` at once and poll it.
//! - `scale`: a real `nats-server`, the rig's server in process publishing on it, edge servers
//!   (`sea-server --edge` child processes) with the viewers. `--pin` (at least 2 CPUs and
//!   `taskset`): CPU 0 holds this process (the rig's server, its gateway, the viewers on the
//!   rig's server), CPU 1 what a deployment puts on other machines: nats-server, the edges and
//!   their viewers (`loop-bench viewers` child processes, a hidden subcommand, one per edge).
//!
//! A deadline is missed when the command of a sample is not back on the gateway's pacing thread
//! before the next tick, or the tick was skipped. Round trip: measurement handed to the IO
//! thread -> its command back on the pacing thread. Everything listens on 127.0.0.1 only.

mod clients;
mod phase;
mod pool;
mod procs;
mod queue;
mod raw;
mod rig;
mod scale;
mod single;

use std::path::PathBuf;

/// Which run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    Single,
    Pool,
    Queue,
    Scale,
    /// Hidden: scale's edge viewers in their own process.
    Viewers,
}

/// The command line.
#[derive(Clone, Debug)]
pub struct Args {
    mode: Mode,
    /// Seconds per phase.
    pub secs: f64,
    /// Viewers (single: in the last phase; pool: per rig; scale: on the rig's server).
    pub viewers: usize,
    /// Foxglove subscribers (single).
    pub foxglove: usize,
    /// The sim gateways' transport.
    pub transport: sea_gateway::Transport,
    /// Users joining the queue (queue).
    pub users: usize,
    /// Viewers over the edges in scale's first edge phase.
    pub edge_viewers_first: usize,
    /// Viewers over the edges in scale's second edge phase.
    pub edge_viewers: usize,
    /// The `sea-server` binary scale starts with `--edge`.
    pub server_bin: PathBuf,
    /// Scale: this process on CPU 0, NATS, the edges and their viewers on CPU 1.
    pub pin: bool,
    /// Viewers: the URL they watch.
    pub url: String,
    /// Viewers: how many.
    pub count: usize,
}

const USAGE: &str =
    "usage: loop-bench [single|pool|queue|scale] [--seconds S] [--viewers N] [--foxglove N] \
[--transport direct|threaded] [--users N] [--edge-viewers FIRST,SECOND] [--server-bin PATH] [--pin]";

fn value<T: std::str::FromStr>(flag: &str, v: Option<String>) -> anyhow::Result<T>
where
    T::Err: std::fmt::Display,
{
    let v = v.ok_or_else(|| anyhow::anyhow!("{flag} needs a value; {USAGE}"))?;
    v.parse()
        .map_err(|e| anyhow::anyhow!("{flag} {v}: {e}; {USAGE}"))
}

/// `target/release/sea-server` next to this binary (which is target/release/loop-bench), else
/// relative to the working directory.
fn default_server_bin() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(|d| d.join("sea-server")))
        .filter(|p| p.exists())
        .unwrap_or_else(|| PathBuf::from("target/release/sea-server"))
}

fn parse(args: impl IntoIterator<Item = String>) -> anyhow::Result<Args> {
    let mut a = Args {
        mode: Mode::Single,
        secs: 20.0,
        viewers: 50,
        foxglove: 10,
        transport: sea_gateway::Transport::Direct,
        users: 500,
        edge_viewers_first: 500,
        edge_viewers: 2000,
        server_bin: default_server_bin(),
        pin: false,
        url: String::new(),
        count: 0,
    };
    let mut args = args.into_iter().peekable();
    if let Some(m) = args.peek() {
        let mode = match m.as_str() {
            "single" => Some(Mode::Single),
            "pool" => Some(Mode::Pool),
            "queue" => Some(Mode::Queue),
            "scale" => Some(Mode::Scale),
            "viewers" => Some(Mode::Viewers),
            _ => None,
        };
        if let Some(mode) = mode {
            a.mode = mode;
            args.next();
        }
    }
    while let Some(f) = args.next() {
        match f.as_str() {
            "--seconds" => a.secs = value(&f, args.next())?,
            "--viewers" => a.viewers = value(&f, args.next())?,
            "--foxglove" => a.foxglove = value(&f, args.next())?,
            "--users" => a.users = value(&f, args.next())?,
            "--pin" => a.pin = true,
            "--url" => a.url = value(&f, args.next())?,
            "--count" => a.count = value(&f, args.next())?,
            "--server-bin" => a.server_bin = PathBuf::from(value::<String>(&f, args.next())?),
            "--edge-viewers" => {
                let v: String = value(&f, args.next())?;
                let (first, second) = v.split_once(',').unwrap_or(("", v.as_str()));
                a.edge_viewers = value(&f, Some(second.to_string()))?;
                a.edge_viewers_first = if first.is_empty() {
                    a.edge_viewers / 4
                } else {
                    value(&f, Some(first.to_string()))?
                };
            }
            "--transport" => {
                a.transport = match args.next().as_deref() {
                    Some("direct") => sea_gateway::Transport::Direct,
                    Some("threaded") => sea_gateway::Transport::Threaded,
                    other => anyhow::bail!("--transport direct|threaded, got {other:?}"),
                }
            }
            // `cargo bench` passes it.
            "--bench" => {}
            "-h" | "--help" => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            other => anyhow::bail!("unknown argument {other}; {USAGE}"),
        }
    }
    anyhow::ensure!(
        a.secs.is_finite() && a.secs > 0.0 && a.secs <= 3600.0,
        "--seconds must be in (0, 3600]"
    );
    anyhow::ensure!(
        a.viewers <= 4000 && a.edge_viewers <= 10_000 && a.users <= 10_000,
        "at most 4000 viewers, 10000 edge viewers, 10000 users"
    );
    anyhow::ensure!(
        a.mode != Mode::Viewers || (a.url.starts_with("ws://") && a.count <= 10_000),
        "viewers needs --url ws://... and --count of at most 10000"
    );
    anyhow::ensure!(!a.pin || a.mode == Mode::Scale, "--pin is scale's");
    Ok(a)
}

/// The runtime the bench's clients run on (one worker: the clients must not take the server's
/// cores).
pub fn client_runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("bench-clients")
        .enable_all()
        .build()?)
}

/// The command line as the table's heading: what reproduces the run.
fn heading() -> String {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    format!(
        "`cargo run --release -p sea-loop-bench --{}{}`",
        if args.is_empty() { "" } else { " " },
        args.join(" ")
    )
}

fn main() -> anyhow::Result<()> {
    let a = parse(std::env::args().skip(1))?;
    if a.mode == Mode::Viewers {
        // Its stdout is the parent's protocol: no heading.
        return scale::viewers_child(&a);
    }
    println!("{}", heading());
    println!();
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    println!("({cores} cores; 127.0.0.1 only)");
    println!();
    match a.mode {
        Mode::Single => single::run(&a),
        Mode::Pool => pool::run(&a),
        Mode::Queue => queue::run(&a),
        Mode::Scale => scale::run(&a),
        Mode::Viewers => scale::viewers_child(&a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> anyhow::Result<Args> {
        parse(s.split_whitespace().map(String::from))
    }

    #[test]
    fn modes_and_flags() {
        assert_eq!(p("").unwrap().mode, Mode::Single);
        let a = p("pool --seconds 3 --viewers 5").unwrap();
        assert_eq!((a.mode, a.secs, a.viewers), (Mode::Pool, 3.0, 5));
        let a = p("scale --edge-viewers 10,40").unwrap();
        assert_eq!((a.edge_viewers_first, a.edge_viewers), (10, 40));
        let a = p("scale --edge-viewers 40").unwrap();
        assert_eq!((a.edge_viewers_first, a.edge_viewers), (10, 40));
        assert!(!a.pin);
        assert!(p("scale --pin").unwrap().pin);
        assert!(p("pool --pin").is_err());
        let a = p("viewers --url ws://127.0.0.1:1/ws/ui?rig=r --count 7 --seconds 2").unwrap();
        assert_eq!((a.mode, a.count, a.secs), (Mode::Viewers, 7, 2.0));
        assert!(p("viewers --count 7").is_err());
        assert!(p("--seconds").is_err());
        assert!(p("--seconds -1").is_err());
        assert!(p("bogus").is_err());
        assert!(p("--viewers x").is_err());
    }
}
