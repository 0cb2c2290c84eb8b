//! The bench's child processes: a real `nats-server` and `sea-server --edge` servers, each on a
//! free loopback port, and `loop-bench viewers` clients, all killed when dropped; each optionally
//! pinned to one CPU (`taskset -c CPU`).

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// `program` to be run on CPU `pin` (`taskset -c CPU program ...`: taskset execs it, so the
/// child's pid is the program's), or as is without `pin`. Its arguments follow.
pub fn command(program: impl AsRef<std::ffi::OsStr>, pin: Option<usize>) -> Command {
    match pin {
        Some(cpu) => {
            let mut c = Command::new("taskset");
            c.arg("-c").arg(cpu.to_string()).arg(program);
            c
        }
        None => Command::new(program),
    }
}

/// A child process killed (and reaped) when dropped.
pub struct Proc {
    child: Child,
    /// Its temporary directory, removed when dropped.
    dir: Option<PathBuf>,
}

impl Proc {
    /// This process's CPU time so far (user + system), us; `None` once it is gone.
    pub fn cpu_us(&self) -> Option<f64> {
        let stat = std::fs::read_to_string(format!("/proc/{}/stat", self.child.id())).ok()?;
        let f: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
        let (u, s): (f64, f64) = (f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?);
        Some((u + s) / 100.0 * 1e6)
    }

    /// Whether it still runs.
    pub fn running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        if let Some(d) = &self.dir {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

fn free_port() -> anyhow::Result<u16> {
    Ok(TcpListener::bind((Ipv4Addr::LOCALHOST, 0))?
        .local_addr()?
        .port())
}

/// Polls `f` every 20 ms for at most `secs`.
fn wait(what: &str, secs: u64, mut f: impl FnMut() -> anyhow::Result<bool>) -> anyhow::Result<()> {
    let t0 = Instant::now();
    while !f()? {
        anyhow::ensure!(
            t0.elapsed() < Duration::from_secs(secs),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}

/// A `nats-server` (Debian's package) on a free port: `nats-server -a 127.0.0.1 -p PORT -n NAME`;
/// returns once the server that greets on the port is this one (by its name). Its URL is the
/// second value.
/// With `pin`, on that CPU.
pub fn nats_server(pin: Option<usize>) -> anyhow::Result<(Proc, String)> {
    for attempt in 0..5 {
        let port = free_port()?;
        let name = format!("sea-loop-bench-{}-{attempt}", std::process::id());
        let child = command("nats-server", pin)
            .args(["-a", "127.0.0.1", "-p", &port.to_string(), "-n", &name])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| {
                anyhow::anyhow!("cannot start nats-server ({e}): apt-get install nats-server")
            })?;
        let mut p = Proc { child, dir: None };
        let mut ours = false;
        wait("nats-server to accept connections", 20, || {
            if !p.running() {
                return Ok(true);
            }
            ours = TcpStream::connect((Ipv4Addr::LOCALHOST, port)).is_ok_and(|c| greets(c, &name));
            Ok(ours)
        })?;
        if ours {
            return Ok((p, format!("nats://127.0.0.1:{port}")));
        }
    }
    anyhow::bail!("nats-server did not start on any of five free ports")
}

/// NATS greets with an `INFO {...}` line holding its `server_name`.
fn greets(c: TcpStream, name: &str) -> bool {
    let _ = c.set_read_timeout(Some(Duration::from_secs(5)));
    let mut line = String::new();
    BufReader::new(c).read_line(&mut line).is_ok()
        && line.contains(&format!("\"server_name\":\"{name}\""))
}

/// An edge server: `SERVER --edge --edge-name NAME --nats URL --nats-lab LAB --addr
/// 127.0.0.1:PORT --runs-dir TMP --web-dir TMP --quiet` with the rig server's operator token in
/// its environment; returns it and its address once `GET /api/health` answers 200 (at most 30 s).
/// With `pin`, on that CPU.
pub fn edge_server(
    pin: Option<usize>,
    server_bin: &Path,
    name: &str,
    nats: &str,
    lab: &str,
    operator_token: &str,
) -> anyhow::Result<(Proc, SocketAddr)> {
    let port = free_port()?;
    let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, port));
    let dir = std::env::temp_dir().join(format!("sea-loop-bench-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let child = command(server_bin, pin)
        .args([
            "--edge",
            "--edge-name",
            name,
            "--nats",
            nats,
            "--nats-lab",
            lab,
        ])
        .args(["--addr", &addr.to_string()])
        .arg("--runs-dir")
        .arg(&dir)
        .arg("--web-dir")
        .arg(dir.join("no-web"))
        .arg("--quiet")
        .env("SEA_OPERATOR_TOKEN", operator_token)
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| anyhow::anyhow!("cannot start {}: {e}", server_bin.display()))?;
    let mut p = Proc {
        child,
        dir: Some(dir),
    };
    wait(&format!("edge {name} to answer /api/health"), 30, || {
        anyhow::ensure!(p.running(), "edge {name} exited");
        Ok(http_get(addr, "/api/health").is_ok_and(|r| r.starts_with("HTTP/1.1 200")))
    })?;
    Ok((p, addr))
}

/// A plain HTTP/1.1 GET; the whole response.
pub fn http_get(addr: SocketAddr, path: &str) -> std::io::Result<String> {
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(5))?;
    s.set_read_timeout(Some(Duration::from_secs(10)))?;
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )?;
    let mut out = String::new();
    s.read_to_string(&mut out)?;
    Ok(out)
}

/// A `loop-bench viewers` child (this binary's hidden subcommand): `count` viewers of `url`
/// in their own process. It prints a `{"ready":..}` line once they are connected, waits for a
/// line on its stdin ([`Viewers::go`]), counts for `secs` and prints its counts as one JSON
/// line (crate::scale::viewers_child). Killed when dropped.
pub struct Viewers {
    proc: Proc,
    stdin: Option<ChildStdin>,
    lines: mpsc::Receiver<String>,
}

impl Viewers {
    /// Starts `loop-bench viewers --url URL --count N --seconds S`, on CPU `pin` if given.
    pub fn spawn(url: &str, count: usize, secs: f64, pin: Option<usize>) -> anyhow::Result<Self> {
        let exe = std::env::current_exe()?;
        let mut child = command(&exe, pin)
            .args(["viewers", "--url", url])
            .args([
                "--count",
                &count.to_string(),
                "--seconds",
                &secs.to_string(),
            ])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| anyhow::anyhow!("cannot start {} viewers: {e}", exe.display()))?;
        let stdin = child.stdin.take();
        let stdout = child.stdout.take();
        let (tx, lines) = mpsc::channel();
        if let Some(out) = stdout {
            std::thread::spawn(move || {
                for l in BufReader::new(out).lines() {
                    let Ok(l) = l else { break };
                    if tx.send(l).is_err() {
                        break;
                    }
                }
            });
        }
        Ok(Self {
            proc: Proc { child, dir: None },
            stdin,
            lines,
        })
    }

    /// Its next stdout line parsed as JSON, waiting at most `within`.
    pub fn line(&mut self, within: Duration) -> anyhow::Result<serde_json::Value> {
        let l = self.lines.recv_timeout(within).map_err(|e| {
            let gone = if self.proc.running() {
                ""
            } else {
                " (it exited)"
            };
            anyhow::anyhow!("no line from a viewers process within {within:?}{gone}: {e}")
        })?;
        serde_json::from_str(&l).map_err(|e| anyhow::anyhow!("viewers process said {l:.200}: {e}"))
    }

    /// Tells it to start counting.
    pub fn go(&mut self) -> anyhow::Result<()> {
        let s = self
            .stdin
            .as_mut()
            .ok_or_else(|| anyhow::anyhow!("viewers process without stdin"))?;
        s.write_all(b"go\n")?;
        s.flush()?;
        Ok(())
    }
}
