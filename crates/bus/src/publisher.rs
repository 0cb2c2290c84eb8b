//! The rig server's side of the bus: [`Publisher::publish`] puts a message into a bounded queue
//! and returns at once; a background task takes them out in order and hands them to the NATS
//! client, which connects, reconnects and buffers on its own. A full queue (NATS slow or down
//! for longer than the queue lasts) drops the newest message and counts it: the loop that calls
//! `publish` never waits for NATS.

use crate::subjects::{Kind, Subjects};
use crate::{Auth, BusError, SEQ_HEADER};
use bytes::Bytes;
use serde::Serialize;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use tokio::sync::mpsc;

/// Where and how to publish.
#[derive(Debug, Clone)]
pub struct BusConfig {
    /// NATS server(s), e.g. `nats://127.0.0.1:4222` (comma-separated for a cluster).
    pub url: String,
    /// The lab's name (the subjects' second token, [`Subjects`]).
    pub lab: String,
    /// Credentials.
    pub auth: Auth,
    /// Messages the queue holds before it drops (a rig at 2 kHz sends 40 batches/s and a status
    /// every 0.5 s: 1024 is about 25 s of one rig, a NATS restart's worth).
    pub queue: usize,
    /// The connection's name as NATS monitoring shows it.
    pub name: String,
}

impl BusConfig {
    /// The defaults for `url` and `lab`: no credentials, a queue of 1024, named `sea-server`.
    pub fn new(url: &str, lab: &str) -> Self {
        Self {
            url: url.into(),
            lab: lab.into(),
            auth: Auth::None,
            queue: 1024,
            name: "sea-server".into(),
        }
    }
}

/// What the publisher did so far (for the server's status and log).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct BusStatus {
    /// The NATS URL.
    pub url: String,
    /// The lab's name.
    pub lab: String,
    /// Connected to a NATS server now.
    pub connected: bool,
    /// Messages handed to the NATS client.
    pub published: u64,
    /// Messages dropped because the queue was full.
    pub dropped: u64,
    /// Times the connection was lost.
    pub disconnects: u64,
    /// The last error NATS reported, if any.
    pub last_error: Option<String>,
}

#[derive(Default)]
struct Shared {
    connected: AtomicBool,
    published: AtomicU64,
    dropped: AtomicU64,
    disconnects: AtomicU64,
    last_error: Mutex<Option<String>>,
    client: OnceLock<async_nats::Client>,
}

impl Shared {
    fn error(&self, e: impl ToString) {
        *self.last_error.lock().unwrap_or_else(|p| p.into_inner()) = Some(e.to_string());
    }
}

struct Out {
    subject: String,
    seq: u64,
    payload: Bytes,
}

/// Publishes a lab's rig messages on NATS without ever blocking its caller.
pub struct Publisher {
    tx: mpsc::Sender<Out>,
    subjects: Subjects,
    url: String,
    /// The next sequence number per subject.
    seq: Mutex<HashMap<String, u64>>,
    shared: Arc<Shared>,
}

impl Publisher {
    /// Validates the configuration and starts the background task (inside a tokio runtime).
    /// Connecting happens in the background and is retried for ever: a NATS server that is not
    /// up yet is not an error, [`Publisher::status`] says so.
    pub fn spawn(cfg: BusConfig) -> Result<Self, BusError> {
        let subjects = Subjects::new(&cfg.lab)?;
        if cfg.queue == 0 {
            return Err(BusError::Name(
                "the bus queue must hold at least one message".into(),
            ));
        }
        let shared = Arc::new(Shared::default());
        let events = shared.clone();
        let opts = cfg
            .auth
            .options()?
            .name(&cfg.name)
            .retry_on_initial_connect()
            .max_reconnects(None)
            .event_callback(move |e| {
                let s = events.clone();
                async move {
                    match e {
                        async_nats::Event::Connected => s.connected.store(true, Ordering::Relaxed),
                        async_nats::Event::Disconnected => {
                            s.connected.store(false, Ordering::Relaxed);
                            s.disconnects.fetch_add(1, Ordering::Relaxed);
                        }
                        async_nats::Event::Closed => s.connected.store(false, Ordering::Relaxed),
                        other => s.error(other),
                    }
                }
            });
        let (tx, rx) = mpsc::channel(cfg.queue);
        tokio::spawn(run(cfg.url.clone(), opts, rx, shared.clone()));
        Ok(Self {
            tx,
            subjects,
            url: cfg.url,
            seq: Mutex::default(),
            shared,
        })
    }

    /// Queues `payload` for rig `rig`'s `kind` subject. Never waits: `false` if the message was
    /// dropped (the queue is full, or the rig id cannot be a subject).
    pub fn publish(&self, rig: &str, kind: Kind, payload: Bytes) -> bool {
        let Ok(subject) = self.subjects.rig(rig, kind) else {
            self.shared.dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        };
        let seq = {
            let mut m = self.seq.lock().unwrap_or_else(|p| p.into_inner());
            let n = m.entry(subject.clone()).or_insert(0);
            *n += 1;
            *n
        };
        // A dropped message keeps its number: a subscriber sees the gap.
        match self.tx.try_send(Out {
            subject,
            seq,
            payload,
        }) {
            Ok(()) => true,
            Err(_) => {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Counts `n` messages its caller lost before they reached [`Publisher::publish`] (a
    /// broadcast receiver that lagged): they are the bus's losses too.
    pub fn count_dropped(&self, n: u64) {
        self.shared.dropped.fetch_add(n, Ordering::Relaxed);
    }

    /// The subjects this publisher uses.
    pub fn subjects(&self) -> &Subjects {
        &self.subjects
    }

    /// What it did so far.
    pub fn status(&self) -> BusStatus {
        let s = &self.shared;
        let connected = s.connected.load(Ordering::Relaxed)
            || s.client
                .get()
                .is_some_and(|c| c.connection_state() == async_nats::connection::State::Connected);
        BusStatus {
            url: self.url.clone(),
            lab: self.subjects.lab().to_string(),
            connected,
            published: s.published.load(Ordering::Relaxed),
            dropped: s.dropped.load(Ordering::Relaxed),
            disconnects: s.disconnects.load(Ordering::Relaxed),
            last_error: s
                .last_error
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .clone(),
        }
    }
}

async fn run(
    url: String,
    opts: async_nats::ConnectOptions,
    mut rx: mpsc::Receiver<Out>,
    shared: Arc<Shared>,
) {
    let client = match opts.connect(url.as_str()).await {
        Ok(c) => c,
        Err(e) => {
            // Only a bad URL or credentials get here (connecting itself is retried).
            shared.error(e);
            while rx.recv().await.is_some() {
                shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
            return;
        }
    };
    let _ = shared.client.set(client.clone());
    while let Some(m) = rx.recv().await {
        let mut h = async_nats::HeaderMap::new();
        h.insert(SEQ_HEADER, m.seq.to_string().as_str());
        match client.publish_with_headers(m.subject, h, m.payload).await {
            Ok(()) => {
                shared.published.fetch_add(1, Ordering::Relaxed);
            }
            Err(e) => {
                shared.dropped.fetch_add(1, Ordering::Relaxed);
                shared.error(e);
            }
        }
    }
    // Every Publisher handle is gone: send what the client still buffers.
    let _ = client.flush().await;
}
