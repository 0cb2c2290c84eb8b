//! A real `nats-server` (Debian's package, `scripts/setup.sh` installs it) on a free loopback
//! port, for the tests of the bus: started, killed and restarted on the same port.

use crate::{wait_for, KillOnDrop};
use std::io::{BufRead, BufReader};
use std::net::{Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

/// A running `nats-server`, killed when dropped.
#[derive(Debug)]
pub struct NatsServer {
    /// Its client port on 127.0.0.1.
    pub port: u16,
    /// Its `server_name`, unique to this test process: the proof that the server on the port is
    /// this one (two tests may draw the same free port, and the second server then fails to bind).
    name: String,
    args: Vec<String>,
    child: Option<KillOnDrop>,
}

impl NatsServer {
    /// Starts `nats-server -a 127.0.0.1 -p PORT ARGS...` on a free port and waits (at most 20 s)
    /// until it accepts connections. Panics, saying what to install, if there is no
    /// `nats-server`.
    pub fn start(args: &[&str]) -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        for _ in 0..5 {
            let port = TcpListener::bind((Ipv4Addr::LOCALHOST, 0))
                .and_then(|l| l.local_addr())
                .expect("a free port")
                .port();
            let mut s = Self {
                port,
                name: format!(
                    "sea-test-{}-{}",
                    std::process::id(),
                    N.fetch_add(1, Ordering::Relaxed)
                ),
                args: args.iter().map(|a| a.to_string()).collect(),
                child: None,
            };
            if s.spawn() {
                return s;
            }
        }
        panic!("nats-server did not start on any of five free ports");
    }

    /// `nats://127.0.0.1:PORT`.
    pub fn url(&self) -> String {
        format!("nats://127.0.0.1:{}", self.port)
    }

    /// Kills the server (SIGKILL: no goodbye to its clients) and waits until it is gone.
    pub fn kill(&mut self) {
        self.child = None;
        let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, self.port));
        wait_for("nats-server to stop listening", 20, || {
            TcpStream::connect(addr).is_err()
        });
    }

    /// Starts it again on the same port (after [`NatsServer::kill`]).
    pub fn restart(&mut self) {
        assert!(
            self.spawn(),
            "nats-server did not start again on port {}",
            self.port
        );
    }

    /// Starts the process; `true` once this server (by its name) answers on the port, `false`
    /// if it exited (the port was taken).
    fn spawn(&mut self) -> bool {
        let child = Command::new("nats-server")
            .args(["-a", "127.0.0.1", "-p", &self.port.to_string()])
            .args(["-n", &self.name])
            .args(&self.args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| {
                panic!("cannot start nats-server ({e}): install it with `apt-get install nats-server` (scripts/setup.sh --test does)")
            });
        let mut child = KillOnDrop(child);
        let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, self.port));
        let mut ours = false;
        wait_for("nats-server to accept connections", 20, || {
            if matches!(child.0.try_wait(), Ok(Some(_))) {
                return true; // exited: not ours
            }
            ours = TcpStream::connect(addr).is_ok_and(|c| self.greets(c));
            ours
        });
        if ours {
            self.child = Some(child);
        }
        ours
    }

    /// Whether the server behind `c` is this one: NATS greets with an `INFO {...}` line that
    /// holds its `server_name`.
    fn greets(&self, c: TcpStream) -> bool {
        let _ = c.set_read_timeout(Some(Duration::from_secs(5)));
        let mut line = String::new();
        BufReader::new(c).read_line(&mut line).is_ok()
            && line.contains(&format!("\"server_name\":\"{}\"", self.name))
    }
}
