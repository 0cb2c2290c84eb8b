//! The unified robust motion controller: velocity estimate, disturbance observer, flatness
//! references (PRC with estimates, DFC without), and state feedback `u = u_ref + K (x_ref - x)`.

use crate::error::{finite, positive, CoreError, Field};
use crate::flatness::Coefficients;
use crate::gains::{acker_continuous, acker_discrete, Pole};
use crate::linalg::zoh;
use crate::model::Params;
use crate::observer::{AnyObserver, DisturbanceObserver, Estimate, ObserverKind};
use crate::reference::Derivatives;
use crate::velocity::{FilteredDifference, VelocitySource};
use alloc::{vec, vec::Vec};
use nalgebra::{Matrix2, Vector2, Vector4};

/// What is controlled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Mode {
    /// Link position q2 tracks the reference (rad), eq. 35-36.
    #[default]
    Position,
    /// Spring force `k (q1 - q2)` tracks the reference (N m), eq. 37-38.
    Force,
}

/// Which control law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Law {
    /// The paper's proposed robust controller: flatness references with disturbance estimates.
    #[default]
    Prc,
    /// The conventional differential-flatness controller: the same with all estimates zero.
    Dfc,
}

/// How the state-feedback gain is designed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum GainDesign {
    /// The paper's continuous Ackermann design (reproduces the printed K); the sampled loop's
    /// poles then differ from the design poles.
    #[default]
    Continuous,
    /// Places `exp(p Ts)` on the ZOH model: the sampled loop has the requested poles.
    Discrete,
}

/// Everything that defines a controller.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct ControllerConfig {
    /// Position or force control.
    #[cfg_attr(feature = "serde", serde(default))]
    pub mode: Mode,
    /// PRC or DFC.
    #[cfg_attr(feature = "serde", serde(default))]
    pub law: Law,
    /// Which disturbance observer.
    #[cfg_attr(feature = "serde", serde(default))]
    pub observer: ObserverKind,
    /// Four closed-loop poles, rad/s, negative real parts.
    pub poles: Vec<Pole>,
    /// Gain design method.
    #[cfg_attr(feature = "serde", serde(default))]
    pub gain_design: GainDesign,
    /// Observer bandwidth g (triple pole at -g), rad/s.
    pub dob_bandwidth_rad_s: f64,
    /// Motor torque limit, N m (symmetric).
    pub torque_limit_nm: f64,
    /// Sample time, s.
    #[cfg_attr(feature = "serde", serde(default = "default_ts"))]
    pub ts_s: f64,
    /// Where velocities come from. The `encoder` observer estimates its own velocities and uses
    /// the filter bandwidth for its two kinematic poles (2000 rad/s with `measured`).
    #[cfg_attr(feature = "serde", serde(default))]
    pub velocity: VelocitySource,
}

#[cfg(feature = "serde")]
fn default_ts() -> f64 {
    5e-4
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            mode: Mode::Position,
            law: Law::Prc,
            observer: ObserverKind::Digital,
            poles: vec![Pole::real(-100.0); 4],
            gain_design: GainDesign::Continuous,
            dob_bandwidth_rad_s: 700.0,
            torque_limit_nm: 0.2,
            ts_s: 5e-4,
            velocity: VelocitySource::default(),
        }
    }
}

/// One sample of measurements: positions (rad), and velocities (rad/s) which are used only when
/// the velocity source is [`VelocitySource::Measured`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Motor angle q1, rad.
    pub q1: f64,
    /// Link angle q2, rad.
    pub q2: f64,
    /// Motor velocity, rad/s (ignored unless measured).
    pub dq1: f64,
    /// Link velocity, rad/s (ignored unless measured).
    pub dq2: f64,
}

/// What one control step produces.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Output {
    /// Torque command after saturation, N m (zero if anything was not finite).
    pub u: f64,
    /// Torque before saturation, `u_ref + K (x_ref - x)`, N m (summed in its own order, see
    /// [`Controller::step`], so equal to that expression up to rounding).
    pub u_unsat: f64,
    /// True if the command was clipped or zeroed.
    pub saturated: bool,
    /// True if a non-finite value appeared (the command is then zero).
    pub fault: bool,
    /// State the feedback used `[q1, q1', q2, q2']`.
    pub x: Vector4<f64>,
    /// State reference (eq. 33).
    pub x_ref: Vector4<f64>,
    /// Feed-forward torque (eq. 34), N m.
    pub u_ref: f64,
    /// Flat output and its four derivatives.
    pub flat: [f64; 5],
    /// Disturbance estimates (zero-valued for the law only in DFC; the observer still runs).
    pub estimate: Estimate,
    /// Spring force from the measurement `k (q1 - q2)`, N m.
    pub spring_force: f64,
}

/// The controller. Build once, then [`Controller::step`] every sample; the step never allocates.
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    cfg: ControllerConfig,
    nominal: Params,
    /// Eq. 33-34's parameter products for `nominal`.
    flatness: Coefficients,
    k: Vector4<f64>,
    /// The factors of the estimates `[tau_m, tau_mis, tau_mis', tau_mis'']` in
    /// `u_ref + K (x_ref - x)` ([`Coefficients::feedback_factors`]).
    est_gain: [f64; 4],
    observer: AnyObserver,
    vel: [FilteredDifference; 2],
    /// Force mode flat-output integrator `[y, y']` and its ZOH model.
    y: Vector2<f64>,
    y_phi: Matrix2<f64>,
    y_gam: Vector2<f64>,
    u_prev: f64,
}

impl ControllerConfig {
    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), CoreError> {
        crate::gains::validate_continuous_poles(&self.poles)?;
        if self.poles.len() != 4 {
            return Err(CoreError::PoleCount {
                expected: 4,
                got: self.poles.len(),
            });
        }
        Field::top("dob_bandwidth_rad_s").positive(self.dob_bandwidth_rad_s)?;
        Field::top("torque_limit_nm").positive(self.torque_limit_nm)?;
        Field::top("ts_s").positive(self.ts_s)?;
        self.velocity.validate()
    }
}

impl Controller {
    /// Builds the controller for the nominal model `nominal`.
    pub fn new(cfg: &ControllerConfig, nominal: &Params) -> Result<Self, CoreError> {
        cfg.validate()?;
        nominal.validate()?;
        let k = match cfg.gain_design {
            GainDesign::Continuous => acker_continuous(&nominal.a(), &nominal.b(), &cfg.poles)?,
            GainDesign::Discrete => {
                let d = nominal.discretize(cfg.ts_s)?;
                acker_discrete(&d.phi, &d.gamma, &cfg.poles, cfg.ts_s)?
            }
        };
        let bw = match cfg.velocity {
            VelocitySource::FilteredDifference { bandwidth_rad_s } => bandwidth_rad_s,
            VelocitySource::Measured => 2000.0, // unused; fast so it does not mask the loop's spectral radius
        };
        let observer =
            AnyObserver::new(cfg.observer, nominal, cfg.dob_bandwidth_rad_s, bw, cfg.ts_s)?;
        let fd = FilteredDifference::new(bw, cfg.ts_s)?;
        // y'' = -(b2/m2) y' + c, with c = (F - tau_mis)/(k m2) held over the sample.
        let (y_phi, y_gam) = zoh::<2, 1, 3>(
            &Matrix2::new(0.0, 1.0, 0.0, -nominal.b2 / nominal.m2),
            &Vector2::new(0.0, 1.0),
            cfg.ts_s,
        );
        let flatness = Coefficients::new(nominal);
        let mut c = Self {
            cfg: cfg.clone(),
            nominal: *nominal,
            flatness,
            k,
            est_gain: flatness.feedback_factors(&k),
            observer,
            vel: [fd, fd],
            y: Vector2::zeros(),
            y_phi,
            y_gam,
            u_prev: 0.0,
        };
        c.reset(&Measurement::default());
        Ok(c)
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }
    /// The nominal model.
    pub fn nominal(&self) -> &Params {
        &self.nominal
    }
    /// The state-feedback gain K.
    pub fn gain(&self) -> Vector4<f64> {
        self.k
    }

    /// Starts afresh at rest at the measured positions: zero estimates, zero torque history.
    pub fn reset(&mut self, m: &Measurement) {
        self.vel[0].reset(m.q1);
        self.vel[1].reset(m.q2);
        let x = Vector4::new(m.q1, 0.0, m.q2, 0.0);
        self.observer.reset(&x);
        self.u_prev = 0.0;
        self.y = Vector2::new(m.q2 / self.nominal.k, 0.0);
    }

    /// One control step at sample k: measurement at k, reference value and 4 derivatives at k.
    #[inline]
    pub fn step(&mut self, m: &Measurement, reference: &Derivatives) -> Output {
        let (v1, v2) = (self.vel[0].update(m.q1), self.vel[1].update(m.q2));
        let (dq1, dq2) = match self.cfg.velocity {
            VelocitySource::Measured => (m.dq1, m.dq2),
            VelocitySource::FilteredDifference { .. } => (v1, v2),
        };
        let mut x = Vector4::new(m.q1, dq1, m.q2, dq2);
        let estimate = self.observer.update(&x, self.u_prev);
        if let Some([v1, v2]) = estimate.velocity {
            x[1] = v1;
            x[3] = v2;
        }
        let used = match self.cfg.law {
            Law::Prc => estimate,
            Law::Dfc => Estimate {
                velocity: estimate.velocity,
                ..Estimate::default()
            },
        };
        let fl = &self.flatness;
        let flat = match self.cfg.mode {
            Mode::Position => {
                let f = fl.flat_output_position(reference);
                // Track the flat output so that a live switch to force mode starts where we are.
                self.y = Vector2::new(f[0], f[1]);
                f
            }
            Mode::Force => {
                let f = fl.flat_output_force(self.y[0], self.y[1], reference, &used);
                let c = f[2] + fl.b2_m2() * self.y[1];
                self.y = self.y_phi * self.y + self.y_gam * c;
                f
            }
        };
        // u_unsat = u_ref + K (x_ref - x), summed as the references without estimates plus the
        // estimates through their folded factors: the estimates, which depend on the last
        // torque, enter through one short sum (the loop's critical path), not through x_ref.
        let base = fl.without_estimates(&flat);
        let e = base.x - x;
        let k = &self.k;
        let feedback = (k[0] * e[0] + k[1] * e[1]) + (k[2] * e[2] + k[3] * e[3]);
        let [_, g1, g2, g3] = self.est_gain;
        let [tm, _, _] = used.matched;
        let [tmis, dtmis, ddtmis] = used.mismatched;
        let u_unsat = (base.u + feedback) + ((tm + g1 * tmis) + (g2 * dtmis + g3 * ddtmis));
        let (x_ref, u_ref) = fl.with_estimates(&base, &used);
        let lim = self.cfg.torque_limit_nm;
        let fault = !u_unsat.is_finite();
        let u = if fault { 0.0 } else { u_unsat.clamp(-lim, lim) };
        self.u_prev = u;
        let p = &self.nominal;
        Output {
            u,
            u_unsat,
            saturated: fault || u != u_unsat,
            fault,
            x,
            x_ref,
            u_ref,
            flat,
            estimate,
            spring_force: p.k * (m.q1 - m.q2),
        }
    }

    /// The velocity filters' last estimates `[q1', q2']`, rad/s (positions 1 and 3 of
    /// [`Controller::state`]). The filters run whatever the velocity source, so these are the
    /// filtered differences of the positions fed so far.
    pub fn filtered_velocities(&self) -> [f64; 2] {
        [self.vel[0].state()[1], self.vel[1].state()[1]]
    }

    /// The torque the last step commanded (after saturation), N m: the last entry of
    /// [`Controller::state`], what the observer takes as applied over the next sample.
    pub fn last_torque(&self) -> f64 {
        self.u_prev
    }

    /// Number of internal states (velocity filters, observer, force integrator, last torque).
    pub fn state_len(&self) -> usize {
        4 + self.observer.state_len() + 2 + 1
    }

    /// Writes the internal state to `out[..state_len()]`.
    pub fn state(&self, out: &mut [f64]) {
        out[0..2].copy_from_slice(&self.vel[0].state());
        out[2..4].copy_from_slice(&self.vel[1].state());
        let n = self.observer.state_len();
        self.observer.state(&mut out[4..4 + n]);
        out[4 + n] = self.y[0];
        out[5 + n] = self.y[1];
        out[6 + n] = self.u_prev;
    }

    /// Reads the internal state from `s[..state_len()]`.
    pub fn set_state(&mut self, s: &[f64]) {
        self.vel[0].set_state([s[0], s[1]]);
        self.vel[1].set_state([s[2], s[3]]);
        let n = self.observer.state_len();
        self.observer.set_state(&s[4..4 + n]);
        self.y = Vector2::new(s[4 + n], s[5 + n]);
        self.u_prev = s[6 + n];
    }

    /// [`Controller::set_state`] for a state from outside (a server's message, a page): checks
    /// that `s` has exactly [`Controller::state_len`] values, all finite, before reading it; on
    /// error nothing changes. With [`Controller::state`] it moves a running controller's state
    /// (velocity filters, observer, force integrator, last torque) to another controller of the
    /// same settings bit for bit, e.g. so that a simulated twin starts from the state a rig's
    /// controller had. No allocation.
    pub fn import_state(&mut self, s: &[f64]) -> Result<(), CoreError> {
        if s.len() != self.state_len() {
            return Err(CoreError::OutOfRange {
                what: "controller state",
                rule: "must have state_len() values",
                value: s.len() as f64,
            });
        }
        for &v in s {
            crate::error::finite("controller state", v)?;
        }
        self.set_state(s);
        Ok(())
    }

    /// Takes over the running state of `old` so that settings can change mid-run without a jump:
    /// the velocity filters, the force-mode flat-output integrator and the last torque always; the
    /// observer's state when its design (kind, bandwidth, velocity bandwidth, sample time, nominal
    /// model) is unchanged, otherwise the observer restarts from zero estimates at the current
    /// state estimate.
    pub fn continue_from(&mut self, old: &Controller) {
        self.vel = old.vel;
        self.y = old.y;
        self.u_prev = old.u_prev;
        let same_observer = old.cfg.observer == self.cfg.observer
            && old.cfg.dob_bandwidth_rad_s == self.cfg.dob_bandwidth_rad_s
            && old.cfg.velocity == self.cfg.velocity
            && old.cfg.ts_s == self.cfg.ts_s
            && old.nominal == self.nominal;
        if same_observer {
            self.observer = old.observer;
        } else {
            let [q1, v1] = old.vel[0].state();
            let [q2, v2] = old.vel[1].state();
            self.observer.reset(&Vector4::new(q1, v1, q2, v2));
        }
    }

    /// Changes the torque limit live (N m, positive and finite).
    pub fn set_torque_limit(&mut self, limit_nm: f64) -> Result<(), CoreError> {
        self.cfg.torque_limit_nm =
            positive("torque_limit_nm", finite("torque_limit_nm", limit_nm)?)?;
        Ok(())
    }
}
