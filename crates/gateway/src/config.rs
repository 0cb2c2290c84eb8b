//! How the gateway connects and how long it waits for each command.

use sea_protocol::gateway::RunMode;
use std::time::Duration;

/// In [`CommandWait::Lockstep`], how long a sample waits for its command.
pub const LOCKSTEP_WAIT: Duration = Duration::from_secs(1);

/// How long the pacing thread waits for the command of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CommandWait {
    /// Real time: until the next tick (the rule: hold the last torque for at most one
    /// sample, then zero).
    #[default]
    OneSample,
    /// Simulation only: wait up to [`LOCKSTEP_WAIT`] for each command, so that a stall of the
    /// machine (or a slow debug build) does not change the simulated run: the simulated world
    /// waits for the controller. The watchdog then counts samples only. Refused for rigs that
    /// skip ticks (hardware).
    Lockstep,
}

/// Where and how to connect.
#[derive(Debug, Clone)]
pub struct GatewayConfig {
    /// Server endpoint, `ws://host:port/ws/gateway`.
    pub url: String,
    /// Gateway token, if the server requires one.
    pub token: Option<String>,
    /// Reconnect after the connection is lost.
    pub reconnect: bool,
    /// Longest wait between reconnection attempts.
    pub max_backoff: Duration,
    /// How long to wait for each command.
    pub command_wait: CommandWait,
    /// Who owns the socket.
    pub transport: Transport,
    /// Told to the server in the hello; set by [`crate::spawn`] from
    /// [`crate::Rig::controller_on_device`].
    pub controller_on_device: bool,
    /// Told to the server in the hello; set by [`crate::spawn`] from [`crate::Rig::default_mode`].
    pub default_mode: Option<RunMode>,
}

/// Who owns the WebSocket.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Transport {
    /// The pacing thread itself, with blocking tungstenite (the protocol core of
    /// tokio-tungstenite) and a connector thread for (re)connecting: no thread handoff in the
    /// loop. `loop-bench` measured p50 ~40 us here against ~120 us for [`Transport::Threaded`].
    #[default]
    Direct,
    /// A tokio-tungstenite IO thread; the pacing thread talks to it through channels and never
    /// touches the network (two thread handoffs per sample).
    Threaded,
}

impl GatewayConfig {
    /// Defaults for `url`: reconnect with backoff up to 2 s, real-time command wait.
    pub fn new(url: &str) -> Self {
        Self {
            url: url.to_string(),
            token: None,
            reconnect: true,
            max_backoff: Duration::from_secs(2),
            command_wait: CommandWait::OneSample,
            transport: Transport::Direct,
            controller_on_device: false,
            default_mode: None,
        }
    }
}
