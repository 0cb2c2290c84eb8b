//! The truth plant's integration: RK4, ROS3P and the adaptive single step, sensing.

use super::encoder::{quantise_to, resolution};
use super::ros3p::{Eval, Factored, StepSize};
use super::*;

impl TruthPlant {
    /// A plant at its initial state.
    pub fn new(cfg: &PlantConfig) -> Result<Self, CoreError> {
        cfg.validate()?;
        let p = &cfg.params;
        let spring = p.k * (1.0 / p.m1 + 1.0 / p.m2);
        let (soft, wall) = cfg.contact.map_or((0.0, 0.0), |c| {
            (
                c.soft_stiffness_nm_rad / p.m2,
                (c.soft_stiffness_nm_rad + c.wall_stiffness_nm_rad) / p.m2,
            )
        });
        Ok(Self {
            cfg: cfg.clone(),
            x: Vector4::from(cfg.initial_state),
            rng: Rng::new(cfg.noise_seed),
            w: [spring, spring + soft, spring + wall].map(crate::math::sqrt),
            // Tables only where they are used (RK4 evaluates the law directly).
            friction: if cfg.integrator != Integrator::Rk4 {
                [
                    FrictionTable::new(&cfg.motor_friction),
                    FrictionTable::new(&cfg.link_friction),
                ]
            } else {
                [
                    FrictionTable::direct(&cfg.motor_friction),
                    FrictionTable::direct(&cfg.link_friction),
                ]
            },
            inv_m: [1.0 / p.m1, 1.0 / p.m2],
            damping: [
                p.b1 + cfg.motor_friction.viscous_nms,
                p.b2 + cfg.link_friction.viscous_nms,
            ],
            last_accel: [0.0; 2],
            resolution: [cfg.motor_counts_per_rev, cfg.link_counts_per_rev].map(resolution),
            fallbacks: 0,
            single_ok: cfg.contact.is_none() && cfg.substeps == 1,
        })
    }

    /// Samples so far in which [`Integrator::Ros3pAdaptive`]'s error estimate rejected the
    /// single step and the sample was redone with ROS3P's substeps (0 for the other
    /// integrators).
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }

    /// The configuration.
    pub fn config(&self) -> &PlantConfig {
        &self.cfg
    }

    /// Exact state `[q1, q1', q2, q2']`.
    pub fn state(&self) -> Vector4<f64> {
        self.x
    }

    /// Spring torque `k * deadzone(q1 - q2)`, N m.
    pub fn spring_torque(&self, x: &Vector4<f64>) -> f64 {
        let d = x[0] - x[2];
        let b = self.cfg.backlash_rad;
        let e = if d > b {
            d - b
        } else if d < -b {
            d + b
        } else {
            0.0
        };
        self.cfg.params.k * e
    }

    /// Environment torque on the link at state `x`, N m.
    pub fn contact_torque(&self, x: &Vector4<f64>) -> f64 {
        self.cfg.contact.map_or(0.0, |c| c.torque(x[2], x[3]))
    }

    fn deriv(&self, x: &Vector4<f64>, u: f64, ext: &ExternalTorque) -> Vector4<f64> {
        let p = &self.cfg.params;
        let fs = self.spring_torque(x);
        let f1 = self.cfg.motor_friction.torque(x[1]);
        let f2 = self.cfg.link_friction.torque(x[3]);
        let env = self.contact_torque(x);
        Vector4::new(
            x[1],
            (u - fs - p.b1 * x[1] - f1 + ext.motor_nm) / p.m1,
            x[3],
            (fs - p.b2 * x[3] - f2 + env + ext.link_nm) / p.m2,
        )
    }

    /// The true lumped disturbances `[tau_m, tau_mis]` (N m) relative to the nominal model at the
    /// current state: what the observers should estimate (eq. 2-3).
    pub fn true_disturbance(&self, nominal: &Params, u: f64, ext: &ExternalTorque) -> [f64; 2] {
        let x = self.x;
        let xd = self.deriv(&x, u, ext);
        let n = nominal;
        [
            u - n.k * (x[0] - x[2]) - n.b1 * x[1] - n.m1 * xd[1],
            n.k * (x[0] - x[2]) - n.b2 * x[3] - n.m2 * xd[3],
        ]
    }

    /// Advances by `ts_s` with torque `u` and external torques held.
    pub fn advance(&mut self, u: f64, ext: &ExternalTorque, ts_s: f64) {
        match self.cfg.integrator {
            Integrator::Rk4 => self.advance_rk4(u, ext, ts_s),
            Integrator::Ros3p => self.advance_ros3p(u, ext, ts_s),
            Integrator::Ros3pAdaptive => self.advance_adaptive(u, ext, ts_s),
        }
    }

    /// [`TruthPlant::advance`] that also returns the true lumped disturbances at the start of
    /// the sample (what [`TruthPlant::true_disturbance`] gives before advancing), computed from
    /// the integrator's first evaluation instead of a second one.
    #[inline]
    pub fn advance_reporting(
        &mut self,
        nominal: &Params,
        u: f64,
        ext: &ExternalTorque,
        ts_s: f64,
    ) -> [f64; 2] {
        match self.cfg.integrator {
            Integrator::Rk4 => {
                let d = self.true_disturbance(nominal, u, ext);
                self.advance_rk4(u, ext, ts_s);
                d
            }
            Integrator::Ros3p | Integrator::Ros3pAdaptive => {
                let x = self.x;
                if self.cfg.integrator == Integrator::Ros3pAdaptive {
                    self.advance_adaptive(u, ext, ts_s);
                } else {
                    self.advance_ros3p(u, ext, ts_s);
                }
                let [a1, a2] = self.last_accel;
                let n = nominal;
                [
                    u - n.k * (x[0] - x[2]) - n.b1 * x[1] - n.m1 * a1,
                    n.k * (x[0] - x[2]) - n.b2 * x[3] - n.m2 * a2,
                ]
            }
        }
    }

    /// Right-hand side and Jacobian entries for ROS3P (the law of `deriv`, friction from its
    /// table).
    #[inline(always)]
    fn eval(&self, x: &[f64; 4], u: f64, ext: &ExternalTorque) -> Eval {
        let p = &self.cfg.params;
        let d = x[0] - x[2];
        let b = self.cfg.backlash_rad;
        let (e, kd) = if d > b {
            (d - b, p.k)
        } else if d < -b {
            (d + b, p.k)
        } else {
            (0.0, 0.0)
        };
        let fs = p.k * e;
        let (g1, dg1) = self.friction[0].smooth(x[1]);
        let (g2, dg2) = self.friction[1].smooth(x[3]);
        let (mut env, mut kc, mut dc) = (0.0, 0.0, 0.0);
        if let Some(c) = &self.cfg.contact {
            let mut layer = |from: f64, k: f64, dmp: f64| {
                let pen = x[2] - from;
                if pen > 0.0 {
                    let push = k * pen + dmp * x[3];
                    if push > 0.0 {
                        env -= push;
                        kc += k;
                        dc += dmp;
                    }
                }
            };
            layer(c.position_rad, c.soft_stiffness_nm_rad, c.soft_damping_nms);
            layer(c.wall_rad, c.wall_stiffness_nm_rad, c.wall_damping_nms);
        }
        let [im1, im2] = self.inv_m;
        let [b1, b2] = self.damping;
        // The friction's smooth part, the last to be ready, enters last.
        Eval {
            dx: [
                x[1],
                (((u + ext.motor_nm) - fs) - b1 * x[1] - g1) * im1,
                x[3],
                (((fs + ext.link_nm) + env) - b2 * x[3] - g2) * im2,
            ],
            j10: -kd * im1,
            j30: kd * im2,
            j32: -(kd + kc) * im2,
            damp: [b1 + dg1, (b2 + dc) + dg2],
        }
    }

    /// Substeps ROS3P takes for the coming sample of length `ts_s` (see [`Integrator::Ros3p`]).
    pub fn substeps_for(&self, ts_s: f64) -> u32 {
        self.substeps_with(ts_s, MAX_PHASE_PER_SUBSTEP_RAD)
    }

    fn substeps_with(&self, ts_s: f64, phase: f64) -> u32 {
        self.substeps_in(self.region(ts_s), ts_s, phase)
    }

    /// Which linear mode bounds the substep this sample: 0 free, 1 the soft layer within
    /// reach, 2 the wall within reach.
    fn region(&self, ts_s: f64) -> usize {
        let x = &self.x;
        match &self.cfg.contact {
            None => 0,
            Some(c) => {
                // Farthest the link can get this sample at its current speed (with margin).
                let reach = x[2] + 2.0 * crate::math::abs(x[3]) * ts_s;
                if reach > c.wall_rad && c.wall_stiffness_nm_rad > 0.0 {
                    2
                } else if reach > c.position_rad {
                    1
                } else {
                    0
                }
            }
        }
    }

    fn substeps_in(&self, region: usize, ts_s: f64, phase: f64) -> u32 {
        let n = crate::math::ceil(ts_s * self.w[region] / phase);
        // Bounded: the validated parameters keep this finite; never more than 1000.
        let n = if n.is_finite() {
            n.clamp(1.0, 1000.0) as u32
        } else {
            1000
        };
        n.max(self.cfg.substeps)
    }

    /// ROS3P over one sample with its own substeps (see [`Integrator::Ros3p`]).
    fn advance_ros3p(&mut self, u: f64, ext: &ExternalTorque, ts_s: f64) {
        let n = self.substeps_for(ts_s);
        let x0 = [self.x[0], self.x[1], self.x[2], self.x[3]];
        let e = self.eval(&x0, u, ext);
        if let Some(x) = self.ros3p::<false>(&x0, e, u, ext, ts_s, n) {
            self.x = Vector4::new(x[0], x[1], x[2], x[3]);
        }
    }

    /// One sample of [`Integrator::Ros3pAdaptive`].
    #[inline(always)]
    fn advance_adaptive(&mut self, u: f64, ext: &ExternalTorque, ts_s: f64) {
        let x0 = [self.x[0], self.x[1], self.x[2], self.x[3]];
        // The first evaluation is the same for the single step and the substeps.
        let e = self.eval(&x0, u, ext);
        let single = self.single_ok && ts_s * self.w[0] <= ADAPTIVE_MAX_PHASE_RAD;
        let x = if single {
            match self.ros3p::<true>(&x0, e, u, ext, ts_s, 1) {
                Some(x) => Some(x),
                None => {
                    // The substep count only where it is used (the state is still `x0`).
                    self.fallbacks += 1;
                    let n = self.substeps_for(ts_s);
                    self.ros3p::<false>(&x0, e, u, ext, ts_s, n)
                }
            }
        } else {
            let n = self.substeps_for(ts_s);
            self.ros3p::<false>(&x0, e, u, ext, ts_s, n)
        };
        if let Some(x) = x {
            self.x = Vector4::new(x[0], x[1], x[2], x[3]);
        }
    }

    /// `n` ROS3P substeps over a sample from `x0`, whose evaluation is `e0` (Hairer-Wanner
    /// form): `G K_i = f(Y_i) + sum_j c_ij / h K_j`, `Y_2 = Y_3 = x + a21 K_1`,
    /// `x+ = x + sum m_i K_i`, `G = I / (gamma h) - J(x)`. With `CHECK`, `None` as soon as a
    /// substep's error estimate `sum (m_i - m^_i) K_i` (Lang & Verwer's embedded order-2
    /// weights `m^`, so the third stage does not enter) exceeds [`ADAPTIVE_ATOL`] +
    /// [`ADAPTIVE_RTOL`] |x| in a component, `x` the substep's start; without it, always `Some`.
    #[inline(always)]
    fn ros3p<const CHECK: bool>(
        &mut self,
        x0: &[f64; 4],
        e0: Eval,
        u: f64,
        ext: &ExternalTorque,
        ts_s: f64,
        n: u32,
    ) -> Option<[f64; 4]> {
        const A21: f64 = 1.267949192431123;
        const M: [f64; 3] = [2.0, 5.773502691896258e-1, 4.226497308103742e-1];
        // m - m^ with m^ = [2.113248654051871, 1, 0.4226497308103742] (the third weights
        // agree).
        const E: [f64; 2] = [2.0 - 2.113248654051871, 5.773502691896258e-1 - 1.0];
        let size = StepSize::of(ts_s, n, self.inv_m);
        let [c21, c31, c32] = size.c;
        let mut x = *x0;
        self.last_accel = [e0.dx[1], e0.dx[3]];
        for i in 0..n {
            let e = if i == 0 { e0 } else { self.eval(&x, u, ext) };
            let w = Factored::new(&e, &size);
            let k1 = w.solve(e.dx);
            let y2 = [
                x[0] + A21 * k1[0],
                x[1] + A21 * k1[1],
                x[2] + A21 * k1[2],
                x[3] + A21 * k1[3],
            ];
            let f2 = self.eval(&y2, u, ext).dx;
            let k2 = w.solve(core::array::from_fn(|j| f2[j] + c21 * k1[j]));
            if CHECK {
                // The estimate needs only the first two stages: checked before the third, so a
                // rejected step ends (and the substeps start) as early as possible.
                for j in 0..4 {
                    let est = E[0] * k1[j] + E[1] * k2[j];
                    let tol = ADAPTIVE_ATOL[j] + ADAPTIVE_RTOL * crate::math::abs(x[j]);
                    // A NaN is never within.
                    let within = crate::math::abs(est) <= tol;
                    if !within {
                        return None;
                    }
                }
            }
            let k3 = w.solve(core::array::from_fn(|j| {
                (f2[j] + c31 * k1[j]) + c32 * k2[j]
            }));
            // The last stage enters last.
            for j in 0..4 {
                x[j] = (x[j] + (M[0] * k1[j] + M[1] * k2[j])) + M[2] * k3[j];
            }
        }
        Some(x)
    }

    /// RK4 with `substeps` fixed substeps (the former integrator, unchanged bit for bit).
    fn advance_rk4(&mut self, u: f64, ext: &ExternalTorque, ts_s: f64) {
        let n = self.cfg.substeps;
        let h = ts_s / n as f64;
        for _ in 0..n {
            let x = self.x;
            let k1 = self.deriv(&x, u, ext);
            let k2 = self.deriv(&(x + k1 * (h / 2.0)), u, ext);
            let k3 = self.deriv(&(x + k2 * (h / 2.0)), u, ext);
            let k4 = self.deriv(&(x + k3 * h), u, ext);
            self.x = x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
    }

    /// What the encoders report now: position plus noise, rounded to whole counts.
    #[inline]
    pub fn sense(&mut self) -> Sensed {
        let mut q1 = self.x[0];
        let mut q2 = self.x[2];
        if self.cfg.noise_rad > 0.0 {
            q1 += self.cfg.noise_rad * self.rng.normal();
            q2 += self.cfg.noise_rad * self.rng.normal();
        }
        Sensed {
            q1: quantise_to(q1, self.resolution[0]),
            q2: quantise_to(q2, self.resolution[1]),
        }
    }

    /// Slowest-to-resolve time constant of the friction smoothing, s (m / (fs / v_eps)).
    pub fn stiffest_time_constant_s(&self) -> f64 {
        let tc = |f: &Friction, m: f64| {
            let slope = f.coulomb_nm.max(f.stiction_nm) / f.smoothing_rad_s.max(1e-300);
            if slope > 0.0 {
                m / slope
            } else {
                f64::INFINITY
            }
        };
        tc(&self.cfg.motor_friction, self.cfg.params.m1)
            .min(tc(&self.cfg.link_friction, self.cfg.params.m2))
    }
}
