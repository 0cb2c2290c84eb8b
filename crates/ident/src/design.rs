//! The identification experiment: a periodic multisine link-position reference tracked by a
//! gentle DFC loop (poles at a few tens of rad/s, so the loop only keeps the link near its range
//! and the excitation comes from the flatness feed-forward of the prior model).
//!
//! Amplitudes: the link reference has a flat velocity spectrum above a knee frequency (amplitude
//! falling as `1 / f` up to `f_max`, about twice the prior's resonance, so the fit sees the
//! rigid-body motion, the resonance and the anti-resonance) and a flat position spectrum below
//! it. On this actuator the link range binds long before the torque limit for slow components
//! (0.01 N m moves the 6e-6 kg m^2 rotor-plus-link 2.5 rad at 4 Hz), while a flat torque
//! spectrum would leave the top of the band below one encoder count; `1 / f` puts the torque
//! where the resonance is and uses both bounds. Phases are
//! Schroeder's (low crest factor) or, with a seed, random (an ensemble of independent runs). The
//! whole signal is then scaled so that over one period the prior's feed-forward torque peaks at
//! `torque_fraction x torque_limit` and the link reference at `link_range_rad`, whichever binds.

use crate::IdentError;
use sea_core::controller::{ControllerConfig, GainDesign, Law, Mode};
use sea_core::gains::Pole;
use sea_core::model::Params;
use sea_core::observer::ObserverKind;
use sea_core::plant::{Friction, PlantConfig};
use sea_core::reference::Reference;
use sea_core::velocity::VelocitySource;
use sea_core::Experiment;

/// What to design.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignSpec {
    /// The prior model (what the controller's feed-forward uses; the fit does not need it).
    pub nominal: Params,
    /// The truth plant written into the file (for simulation; a rig ignores it).
    pub plant: PlantConfig,
    /// The controller's torque limit, N m.
    pub torque_limit_nm: f64,
    /// Peak feed-forward torque as a fraction of the limit (the rest is margin for feedback and
    /// for the prior being wrong).
    pub torque_fraction: f64,
    /// Peak link reference |q2_des|, rad.
    pub link_range_rad: f64,
    /// Highest excited frequency, Hz (`None`: twice the prior's resonance).
    pub f_max_hz: Option<f64>,
    /// Below this frequency the link amplitude is held constant, Hz.
    pub knee_hz: f64,
    /// Period, s (frequency resolution 1 / period).
    pub period_s: f64,
    /// Periods recorded after the settling period.
    pub periods: u32,
    /// Number of components (log-spaced harmonics; duplicates merged).
    pub components: usize,
    /// The gentle loop's four poles, rad/s (negative).
    pub loop_pole_rad_s: f64,
    /// 0: Schroeder phases; otherwise the seed of random phases.
    pub phase_seed: u64,
    /// The controller's sample time, s (the rig's; the period must be a whole number of
    /// samples).
    pub ts_s: f64,
}

impl Default for DesignSpec {
    fn default() -> Self {
        Self {
            nominal: Params::paper(),
            plant: default_truth(),
            torque_limit_nm: 0.2,
            torque_fraction: 0.4,
            link_range_rad: 0.5,
            f_max_hz: None,
            knee_hz: 4.0,
            period_s: 1.0,
            periods: 8,
            components: 40,
            loop_pole_rad_s: -100.0,
            phase_seed: 0,
            ts_s: 5e-4,
        }
    }
}

/// The truth plant of the designed file: not the prior (so the fit has something to find), with
/// Coulomb friction on both sides and the paper's encoders (2048/1024 counts per revolution).
/// Integrated by ROS3P with its substeps: the default plant's one step per sample damps the
/// spring mode numerically (~0.4 % of b1 / m1), more than a fit of the damping should be
/// judged against.
pub fn default_truth() -> PlantConfig {
    let fr = |c: f64| Friction {
        coulomb_nm: c,
        stiction_nm: c,
        stribeck_rad_s: 0.0,
        smoothing_rad_s: 0.05,
        viscous_nms: 0.0,
    };
    PlantConfig {
        params: Params {
            m1: 2.4e-6,
            m2: 4.4e-6,
            k: 0.133,
            b1: 1.2e-4,
            b2: 0.9e-4,
        },
        motor_friction: fr(1.0e-3),
        link_friction: fr(1.5e-3),
        motor_counts_per_rev: 2048,
        link_counts_per_rev: 1024,
        noise_rad: 2e-4,
        noise_seed: 1,
        integrator: sea_core::plant::Integrator::Ros3p,
        ..PlantConfig::default()
    }
}

/// A designed experiment and what it does to the prior model.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    /// The experiment file.
    pub experiment: Experiment,
    /// Peak feed-forward torque of the prior model over one period, N m.
    pub peak_torque_nm: f64,
    /// Peak link reference over one period, rad.
    pub peak_link_rad: f64,
    /// Crest factor (peak / rms) of the feed-forward torque.
    pub crest_factor: f64,
}

/// Resonance of the free two-mass model, Hz: `sqrt(k (m1 + m2) / (m1 m2)) / 2 pi`.
pub fn resonance_hz(p: &Params) -> f64 {
    libm::sqrt(p.k * (p.m1 + p.m2) / (p.m1 * p.m2)) / (2.0 * core::f64::consts::PI)
}

/// `u / q2` of the model at `w` rad/s: `D(jw) / k` (the flatness feed-forward, eq. 34), as
/// `(magnitude, phase)`.
fn feedforward(p: &Params, w: f64) -> (f64, f64) {
    let Params { m1, m2, k, b1, b2 } = *p;
    // D(s) = m1 m2 s^4 + (m1 b2 + m2 b1) s^3 + (b1 b2 + k (m1 + m2)) s^2 + k (b1 + b2) s
    let (w2, w3, w4) = (w * w, w * w * w, w * w * w * w);
    let re = m1 * m2 * w4 - (b1 * b2 + k * (m1 + m2)) * w2;
    let im = -(m1 * b2 + m2 * b1) * w3 + k * (b1 + b2) * w;
    (libm::hypot(re, im) / k, libm::atan2(im, re))
}

/// Designs the identification experiment.
pub fn design(s: &DesignSpec) -> Result<Design, IdentError> {
    s.nominal.validate()?;
    s.plant.validate()?;
    let pos = |what: &'static str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(IdentError::OutOfRange {
                what,
                rule: "must be positive",
                value: v,
            })
        }
    };
    pos("torque_limit_nm", s.torque_limit_nm)?;
    pos("link_range_rad", s.link_range_rad)?;
    pos("period_s", s.period_s)?;
    pos("knee_hz", s.knee_hz)?;
    if !(s.torque_fraction > 0.0 && s.torque_fraction <= 1.0) {
        return Err(IdentError::OutOfRange {
            what: "torque_fraction",
            rule: "must be in (0, 1]",
            value: s.torque_fraction,
        });
    }
    if !(s.loop_pole_rad_s < 0.0 && s.loop_pole_rad_s.is_finite()) {
        return Err(IdentError::OutOfRange {
            what: "loop_pole_rad_s",
            rule: "must be negative",
            value: s.loop_pole_rad_s,
        });
    }
    if s.periods < 2 || s.periods > 1000 {
        return Err(IdentError::OutOfRange {
            what: "periods",
            rule: "must be 2..=1000",
            value: s.periods as f64,
        });
    }
    if s.components < 2 || s.components > sea_core::reference::MAX_MULTISINE_COMPONENTS {
        return Err(IdentError::OutOfRange {
            what: "components",
            rule: "must be 2..=1000",
            value: s.components as f64,
        });
    }
    let ts = pos("ts_s", s.ts_s)?;
    let np = s.period_s / ts;
    if (np - libm::round(np)).abs() > 1e-9 {
        return Err(IdentError::OutOfRange {
            what: "period_s",
            rule: "must be a whole number of samples",
            value: s.period_s,
        });
    }
    let f_max = s.f_max_hz.unwrap_or(2.0 * resonance_hz(&s.nominal));
    pos("f_max_hz", f_max)?;
    let h_max = libm::round(f_max * s.period_s).max(2.0);
    if h_max / s.period_s > 0.2 / ts {
        return Err(IdentError::OutOfRange {
            what: "f_max_hz",
            rule: "must be below a fifth of the sample rate",
            value: f_max,
        });
    }
    let nc = s.components;
    let mut hs: Vec<f64> = (0..nc)
        .map(|i| libm::round(libm::exp(libm::log(h_max) * i as f64 / (nc - 1) as f64)))
        .collect();
    hs.dedup();
    let two_pi = 2.0 * core::f64::consts::PI;
    let w_knee = two_pi * s.knee_hz;
    let mut rng = sea_core::rng::Rng::new(s.phase_seed);
    let n = hs.len();
    let mut comps: Vec<[f64; 3]> = Vec::with_capacity(n);
    let mut gains: Vec<(f64, f64)> = Vec::with_capacity(n);
    for (i, h) in hs.iter().enumerate() {
        let w = two_pi * h / s.period_s;
        let g = feedforward(&s.nominal, w);
        let a = (w_knee / w).min(1.0);
        let phase = if s.phase_seed == 0 {
            let k = (i + 1) as f64;
            -core::f64::consts::PI * k * (k - 1.0) / n as f64
        } else {
            two_pi * rng.uniform()
        };
        comps.push([*h, a, libm::remainder(phase, two_pi)]);
        gains.push(g);
    }
    // Peaks over one period (the prior's feed-forward torque and the link reference).
    let samples = libm::round(np) as usize;
    let (mut pq, mut pu, mut su) = (0.0f64, 0.0f64, 0.0f64);
    for j in 0..samples {
        let t = j as f64 * ts;
        let (mut q, mut u) = (0.0, 0.0);
        for (c, g) in comps.iter().zip(&gains) {
            let arg = two_pi * c[0] * t / s.period_s + c[2];
            q += c[1] * libm::sin(arg);
            u += c[1] * g.0 * libm::sin(arg + g.1);
        }
        pq = pq.max(q.abs());
        pu = pu.max(u.abs());
        su += u * u;
    }
    let rms_u = libm::sqrt(su / samples as f64);
    let scale = (s.link_range_rad / pq).min(s.torque_fraction * s.torque_limit_nm / pu);
    for c in &mut comps {
        c[1] *= scale;
    }
    let (t0, fade) = (0.5, 0.5);
    let duration = t0 + fade + s.period_s * (s.periods as f64 + 1.0);
    let controller = ControllerConfig {
        mode: Mode::Position,
        law: Law::Dfc,
        observer: ObserverKind::Digital,
        poles: vec![Pole::real(s.loop_pole_rad_s); 4],
        gain_design: GainDesign::Continuous,
        dob_bandwidth_rad_s: 300.0,
        torque_limit_nm: s.torque_limit_nm,
        ts_s: ts,
        velocity: VelocitySource::FilteredDifference {
            bandwidth_rad_s: 1000.0,
        },
    };
    let experiment = Experiment {
        schema: None,
        name: "ident".into(),
        description: format!(
            "Identification: multisine link reference, {n} components 1/{p} Hz .. {fm:.0} Hz, gentle DFC loop (poles {lp} x4); fit with `sea identify RUN.csv --experiment FILE`",
            p = s.period_s,
            fm = h_max / s.period_s,
            lp = s.loop_pole_rad_s
        ),
        notes: format!(
            "Designed by `sea identify design` for the prior model in `nominal`: over one period its feed-forward torque peaks at {:.4} N m ({:.0} % of the {} N m limit, crest factor {:.2}) and the link reference at {:.3} rad. Edit `plant` to try the fit on another truth; a rig ignores `plant`. The fit uses the samples after the fade-in and one settling period ({} periods of {} s).",
            pu * scale,
            100.0 * pu * scale / s.torque_limit_nm,
            s.torque_limit_nm,
            pu / rms_u,
            pq * scale,
            s.periods,
            s.period_s
        ),
        duration_s: duration,
        nominal: s.nominal,
        plant: s.plant.clone(),
        controller,
        reference: Reference::Multisine {
            t0_s: t0,
            period_s: s.period_s,
            components: comps,
            fade_in_s: fade,
        },
        disturbances: vec![],
        windows: vec![],
        sweep: None,
        divergence_bound_rad: (4.0 * s.link_range_rad).max(2.0),
    };
    experiment.validate()?;
    Ok(Design {
        experiment,
        peak_torque_nm: pu * scale,
        peak_link_rad: pq * scale,
        crest_factor: pu / rms_u,
    })
}
