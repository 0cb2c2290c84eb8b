//! Who may take the rig's operator lock: the class service's sessions ([`Gate`]). Without the
//! class service the gate stays [`Gate::Open`] (anyone with an operator token, as a one-bench lab
//! has it); with it a rig starts [`Gate::Closed`], is [`Rig::bind_session`]ed to one user for a
//! session (the lock, hand-over and deadman keep working inside it, among that user's clients)
//! and [`Rig::end_session`]ed after. The server's own runs (the health check) go through
//! [`Rig::start_server_run`] on an unbound rig.

use super::*;

/// Who may hold the rig's operator lock.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Gate {
    /// Anyone with an operator token (a lab without the class service).
    #[default]
    Open,
    /// Only the clients of `user`, until the class service ends the session (`until_ms`, ms
    /// since the Unix epoch, is shown; the service ends it).
    Bound {
        /// The user (a signed token's name, `operator` or `admin` for the static tokens).
        user: String,
        /// The session's planned end.
        until_ms: u64,
    },
    /// Between sessions: nobody.
    Closed,
}

impl Rig {
    /// The gate now.
    pub fn gate(&self) -> &Gate {
        &self.gate
    }

    /// Closes the gate (the class service schedules this rig from now on): nobody may acquire
    /// until [`Rig::bind_session`].
    pub fn close_gate(&mut self) {
        self.gate = Gate::Closed;
        self.changed = true;
    }

    /// From now only `user`'s clients may acquire the lock, until [`Rig::end_session`]; a
    /// holder that is not `user`'s loses it. Logged.
    pub fn bind_session(&mut self, user: &str, until_ms: u64) {
        if let Some(h) = self.lock.holder().cloned() {
            if self.user_of(h.id) != Some(user) {
                self.lock.release(h.id);
                self.log(&format!("{}#{}", h.name, h.id), "release", "session bound");
            }
        }
        self.gate = Gate::Bound {
            user: user.to_string(),
            until_ms,
        };
        self.changed = true;
        self.log(
            "server",
            "session",
            &format!("bound to {user} until {until_ms} ms"),
        );
    }

    /// Ends the session: any run stopped, the drive disabled (a fault stays a fault, at zero
    /// torque), the lock released, and nobody may acquire until the next bind. `reason` is
    /// logged.
    pub fn end_session(&mut self, reason: &str) {
        let _ = self.fire(Event::Stop);
        self.pending = None;
        if let Some(h) = self.lock.holder().cloned() {
            self.lock.release(h.id);
        }
        self.gate = Gate::Closed;
        self.changed = true;
        self.log("server", "session_end", reason);
    }

    /// A notice to `user`'s clients only (a `log` entry; not broadcast, not in the audit log).
    pub fn notify_user(&mut self, user: &str, text: &str) {
        let entry = LogEntry {
            t_unix_ms: crate::clock::unix_ms(),
            who: "server".into(),
            cmd: "notice".into(),
            detail: text.into(),
        };
        let ids: Vec<u64> = self
            .clients
            .values()
            .filter(|m| m.user.as_deref() == Some(user))
            .map(|m| m.who.id)
            .collect();
        for id in ids {
            self.to_clients
                .push(ToClient::Send(id, ServerToUi::Log(entry.clone())));
        }
    }

    /// The user of client `id`, if it has one.
    fn user_of(&self, id: u64) -> Option<&str> {
        self.clients.get(&id).and_then(|m| m.user.as_deref())
    }

    /// `Ok` if client `id` may hold the lock under the gate, else why not (`forbidden`).
    pub(super) fn may_hold(&self, id: u64) -> Result<(), ProtoError> {
        match &self.gate {
            Gate::Open => Ok(()),
            Gate::Bound { user, .. } if self.user_of(id) == Some(user.as_str()) => Ok(()),
            Gate::Bound { .. } => Err(err(
                ErrorCode::Forbidden,
                "this rig is in another user's session: join the queue (POST /api/queue)",
            )),
            Gate::Closed => Err(err(
                ErrorCode::Forbidden,
                "this rig is between sessions: join the queue (POST /api/queue)",
            )),
        }
    }

    /// Starts `p` as the server itself on an unbound rig nobody holds: arm, enable (holding the
    /// link where it is), then the run, unattended. The id of the run, or why not.
    pub fn start_server_run(&mut self, mut p: PendingRun) -> Result<String, ProtoError> {
        if matches!(self.gate, Gate::Bound { .. }) || self.lock.holder().is_some() {
            return Err(err(
                ErrorCode::Busy,
                "the rig is in a session or held by an operator",
            ));
        }
        if self.drive == DriveState::Disabled {
            self.arm(None)?;
        }
        if self.drive == DriveState::Ready {
            self.enable()?;
        }
        if let Step::Refuse(e) = machine::transition(self.phase(), Event::StartRun) {
            return Err(e);
        }
        p.unattended = true;
        p.meta.run_mode = Some(self.device.resolve(p.requested_mode)?);
        let id = p.meta.id.clone();
        self.pending = Some(Box::new(p));
        self.changed = true;
        self.log(
            "server",
            "start_run",
            &format!("accepted: {id} (the server's own)"),
        );
        Ok(id)
    }
}
