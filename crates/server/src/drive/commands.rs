//! UI side of the rig: its members (names, limits, signed-token expiry), the control lock and
//! the operator commands, each a call into [`super::machine`] plus the data checks it needs.

use super::*;

impl Rig {
    /// Registers a UI client under a name no other connected client has (`alice`, then
    /// `alice (2)`, ...), which it returns; `Err(busy)` when `max_clients` are connected, or for a
    /// viewer when only the `operator_reserve` places are left (viewers cannot lock operators
    /// out).
    pub fn add_client(&mut self, mut c: Member) -> Result<String, ProtoError> {
        let limit = match c.role {
            Role::Operator => self.cfg.max_clients,
            Role::Viewer => self
                .cfg
                .max_clients
                .saturating_sub(self.cfg.operator_reserve),
        };
        if self.clients.len() >= limit {
            return Err(err(
                ErrorCode::Busy,
                format!(
                    "{} clients connected, the limit for a {:?}",
                    self.clients.len(),
                    c.role
                ),
            ));
        }
        let taken = |n: &str| {
            self.clients
                .values()
                .any(|o| o.who.name.to_lowercase() == n.to_lowercase())
        };
        let base = c.who.name.clone();
        let mut k = 1;
        while taken(&c.who.name) {
            k += 1;
            c.who.name = format!("{base} ({k})");
        }
        let name = c.who.name.clone();
        self.clients.insert(c.who.id, c);
        self.changed = true;
        Ok(name)
    }

    /// Drops every client whose signed token is `revoked` or expired at `now_s` (s since the Unix
    /// epoch): it is told why, its connection is closed ([`ToClient::Kick`]), and the audit log
    /// says so.
    pub fn drop_tokens(&mut self, now_s: u64, revoked: impl Fn(&str) -> bool) {
        let gone: Vec<(ClientRef, &'static str)> = self
            .clients
            .values()
            .filter_map(|c| {
                let (jti, exp) = c.token.as_ref()?;
                let why = if revoked(jti) {
                    "revoked"
                } else if now_s >= *exp {
                    "expired"
                } else {
                    return None;
                };
                Some((c.who.clone(), why))
            })
            .collect();
        for (who, why) in gone {
            let e = err(ErrorCode::Unauthorized, format!("signed token {why}"));
            let msg = ServerToUi::Error(sea_protocol::ErrorMsg::from_error(&e, None, None));
            let reason = format!("signed token {why}");
            self.to_clients.push(ToClient::Kick(who.id, msg, reason));
            self.log(
                &format!("{}#{}", who.name, who.id),
                "dropped",
                &format!("signed token {why}"),
            );
        }
    }

    /// A viewer's command was refused (see [`Rig::command`]).
    pub fn viewer_refused(&mut self) {
        self.viewer_refusals += 1;
    }

    /// Removes a UI client (releases control if it held it).
    pub fn remove_client(&mut self, id: u64) {
        if let Some(c) = self.clients.remove(&id) {
            if self.lock.disconnected(id) {
                self.log(&format!("{}#{}", c.who.name, id), "release", "disconnected");
            }
        }
        self.changed = true;
    }

    /// Commits a prepared run (validated outside the lock).
    pub fn start_run(
        &mut self,
        who: &ClientRef,
        role: Role,
        p: PendingRun,
        now: Instant,
    ) -> Result<String, ProtoError> {
        let cmd = UiToServer::StartRun {
            id: None,
            experiment: serde_json::Value::Null,
            overrides: None,
            unattended: false,
            run_mode: None,
        };
        self.authorize(who, role, &cmd, now)?;
        if let Step::Refuse(e) = machine::transition(self.phase(), Event::StartRun) {
            return Err(e);
        }
        let mut p = p;
        p.meta.run_mode = Some(self.device.resolve(p.requested_mode)?);
        let id = p.meta.id.clone();
        self.pending = Some(Box::new(p));
        self.changed = true;
        Ok(id)
    }

    fn authorize(
        &mut self,
        who: &ClientRef,
        role: Role,
        cmd: &UiToServer,
        now: Instant,
    ) -> Result<(), ProtoError> {
        let open = matches!(cmd, UiToServer::Ping { .. });
        if open {
            self.lock.touch(who.id, now);
            return Ok(());
        }
        if role != Role::Operator {
            return Err(err(
                ErrorCode::Forbidden,
                "viewers cannot send control commands",
            ));
        }
        let needs_lock = !matches!(cmd, UiToServer::Acquire { .. } | UiToServer::Stop { .. });
        if needs_lock && !self.lock.is_holder(who.id) {
            let holder = self
                .lock
                .holder()
                .map_or("nobody".to_string(), |h| format!("{}#{}", h.name, h.id));
            return Err(err(
                ErrorCode::Forbidden,
                format!(
                    "{} needs control, held by {holder}; acquire first",
                    cmd.name()
                ),
            ));
        }
        self.lock.touch(who.id, now);
        Ok(())
    }

    /// A UI command (all but `hello` and `start_run`); every one is logged with who sent it.
    pub fn command(
        &mut self,
        who: &ClientRef,
        role: Role,
        cmd: &UiToServer,
        now: Instant,
    ) -> Result<String, ProtoError> {
        let r = self.command_inner(who, role, cmd, now);
        if role == Role::Viewer && r.is_err() {
            // Answered to that viewer only; counted, not logged or broadcast one by one, so a
            // flood of them cannot delay anyone else's events or fill the audit log.
            self.viewer_refused();
        } else if !matches!(cmd, UiToServer::Ping { .. }) {
            let detail = match &r {
                Ok(m) if m.is_empty() => "accepted".to_string(),
                Ok(m) => format!("accepted: {m}"),
                Err(e) => format!("refused: {:?}: {}", e.code, e.message),
            };
            self.log(&format!("{}#{}", who.name, who.id), cmd.name(), &detail);
        }
        r
    }

    fn command_inner(
        &mut self,
        who: &ClientRef,
        role: Role,
        cmd: &UiToServer,
        now: Instant,
    ) -> Result<String, ProtoError> {
        self.authorize(who, role, cmd, now)?;
        let msg = match cmd {
            UiToServer::Ping { .. } => String::new(),
            UiToServer::Acquire { .. } => match self
                .may_hold(who.id)
                .map(|()| self.lock.acquire(who.clone(), now))?
            {
                Acquire::Granted => {
                    self.changed = true;
                    "granted".into()
                }
                Acquire::Queued { holder } => {
                    let msg = ServerToUi::ControlRequest { from: who.clone() };
                    self.to_clients.push(ToClient::Send(holder.id, msg));
                    self.changed = true;
                    return Err(err(
                        ErrorCode::Forbidden,
                        format!(
                            "control is held by {}#{}; request passed on",
                            holder.name, holder.id
                        ),
                    ));
                }
            },
            UiToServer::Release { .. } => {
                self.lock.release(who.id);
                self.changed = true;
                String::new()
            }
            UiToServer::Handover { to, .. } => {
                let target = self
                    .clients
                    .get(to)
                    .filter(|c| c.role == Role::Operator)
                    .map(|c| c.who.clone());
                let Some(target) = target else {
                    return Err(err(
                        ErrorCode::OutOfRange,
                        format!("to: no connected operator with id {to}"),
                    ));
                };
                self.may_hold(target.id)?;
                self.lock.handover(who.id, target.clone(), now);
                self.changed = true;
                format!("to {}#{}", target.name, target.id)
            }
            UiToServer::Arm { session, .. } => self.arm(session.as_deref())?,
            UiToServer::Enable { .. } => self.enable()?,
            UiToServer::Disable { .. } => self.fired(Event::Disable)?,
            UiToServer::Stop { .. } => self.fired(Event::Stop)?,
            UiToServer::Reset { .. } => self.fired(Event::Reset)?,
            UiToServer::StopRun { .. } => self.fired(Event::StopRun)?,
            UiToServer::Hello(_) => {
                return Err(err(ErrorCode::HelloRequired, "hello only once, first"))
            }
            UiToServer::StartRun { .. } => {
                return Err(err(
                    ErrorCode::Internal,
                    "start_run goes through prepare_run",
                ))
            }
        };
        Ok(msg)
    }

    /// [`Rig::fire`] for a command whose reply says nothing.
    fn fired(&mut self, ev: Event) -> Result<String, ProtoError> {
        self.fire(ev).map(|_| String::new())
    }

    /// `arm`: with a connected gateway (the session the operator checked, if named), disabled
    /// -> ready; the reply says who is armed.
    pub(super) fn arm(&mut self, session: Option<&str>) -> Result<String, ProtoError> {
        let Step::Go(next, fx) = machine::transition(self.phase(), Event::Arm) else {
            return self.fired(Event::Arm);
        };
        let Some(g) = &self.gw else {
            return Err(err(ErrorCode::NoGateway, "arm needs a connected gateway"));
        };
        if let Some(want) = session.filter(|s| *s != g.session) {
            return Err(err(
                ErrorCode::InvalidState,
                format!(
                    "the connected gateway is session {}, not {want}: check it",
                    g.session
                ),
            ));
        }
        // Who is armed goes into the reply and the audit log.
        let msg = format!(
            "rig {} ({:?}), session {}, from {}, {}",
            g.rig.name,
            g.rig.kind,
            g.session,
            g.identity.peer.as_deref().unwrap_or("?"),
            if g.identity.authenticated {
                "gateway token"
            } else {
                "no gateway token"
            }
        );
        self.apply(Event::Arm, next, fx);
        Ok(msg)
    }

    /// `enable`: ready -> enabled, the hold controller (the hold settings under the rig's and the
    /// server's torque limits) holding the link where the last measurement has it.
    pub(super) fn enable(&mut self) -> Result<String, ProtoError> {
        let Step::Go(next, fx) = machine::transition(self.phase(), Event::Enable) else {
            return self.fired(Event::Enable);
        };
        let Some((rig, (q1, q2))) = self
            .gw
            .as_ref()
            .and_then(|g| g.q.map(|q| (g.rig.clone(), q)))
        else {
            return Err(err(
                ErrorCode::NoGateway,
                "enable needs a measurement from the gateway",
            ));
        };
        if (rig.ts_s - self.cfg.hold.ts_s).abs() > 1e-12 {
            return Err(err(
                ErrorCode::OutOfRange,
                format!(
                    "rig ts_s {} s differs from the hold controller's {} s",
                    rig.ts_s, self.cfg.hold.ts_s
                ),
            ));
        }
        let mut c = self.hold_proto.clone();
        let lim = self
            .cfg
            .hold
            .torque_limit_nm
            .min(rig.torque_limit_nm)
            .min(self.cfg.limits.torque_nm);
        c.set_torque_limit(lim)
            .map_err(|e| err(ErrorCode::OutOfRange, e.to_string()))?;
        c.reset(&Measurement {
            q1,
            q2,
            dq1: 0.0,
            dq2: 0.0,
        });
        debug_assert!(fx.start_hold);
        self.ctl = Some(c);
        self.reference = Reference::Constant { value: q2 };
        self.last_r = q2;
        self.over_torque = 0;
        self.apply(Event::Enable, next, fx);
        Ok(format!("holding q2 = {q2:.5} rad"))
    }
}
