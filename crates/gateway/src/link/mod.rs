//! The pacing thread's link to the server: what it hears (`Ctl`), what it can do (`Link`),
//! and the one handshake (the hello, the server's welcome) both transports speak, all in
//! `session`. The socket belongs to a [`crate::Transport`]: the pacing thread itself (`direct`)
//! or a tokio-tungstenite IO thread (`threaded`).

mod direct;
mod session;
mod threaded;

use crate::config::{GatewayConfig, Transport};
use crate::error::GatewayError;
use crate::stats::Stats;
use sea_protocol::gateway::RigInfo;
pub(crate) use session::{authority, Ctl, Link, StopKind};
use std::sync::atomic::AtomicU8;
use std::sync::Arc;
use std::thread::JoinHandle;
use tokio::sync::watch;

/// Starts `cfg.transport`'s connection thread (the direct transport's connector, the threaded
/// one's IO thread) and returns the pacing thread's end. Stopping: `stop` (0 running, 1
/// graceful, 2 kill) for the direct transport, `stop_rx` for the threaded one.
pub(crate) fn start(
    cfg: GatewayConfig,
    info: RigInfo,
    stats: Arc<Stats>,
    stop: Arc<AtomicU8>,
    stop_rx: watch::Receiver<StopKind>,
) -> Result<(Box<dyn Link + Send>, JoinHandle<()>), GatewayError> {
    Ok(match cfg.transport {
        Transport::Threaded => {
            let (link, io) = threaded::start(cfg, info, stats, stop_rx)?;
            (Box::new(link), io)
        }
        Transport::Direct => {
            let (link, connector) = direct::start(cfg, info, stats, stop)?;
            (Box::new(link), connector)
        }
    })
}
