//! Run metrics, accumulated sample by sample (no buffers, constant memory).

use crate::experiment::Window;
use crate::telemetry::Row;
use alloc::{string::String, vec::Vec};

/// Error statistics over one window.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct WindowMetrics {
    /// Window name.
    pub name: String,
    /// Window start, s.
    pub t0_s: f64,
    /// Window end, s.
    pub t1_s: f64,
    /// RMS tracking error.
    pub rms_error: f64,
    /// Max absolute tracking error.
    pub max_abs_error: f64,
    /// Mean tracking error.
    pub mean_error: f64,
    /// Peak-to-peak tracking error.
    pub p2p_error: f64,
    /// Samples in the window.
    pub samples: u64,
}

/// Metrics of one run. Error units: rad in position mode, N m in force mode.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Metrics {
    /// RMS tracking error over the whole run.
    pub rms_error: f64,
    /// Max absolute tracking error over the whole run.
    pub max_abs_error: f64,
    /// Mean error over the last second of the run.
    pub steady_state_error: f64,
    /// Peak-to-peak error over the last second of the run (a limit cycle shows here).
    pub steady_state_p2p: f64,
    /// RMS torque command, N m.
    pub control_effort: f64,
    /// Standard deviation of the first difference of u, N m.
    pub u_noise: f64,
    /// RMS of estimated minus true matched disturbance, N m.
    pub estimate_error_matched: f64,
    /// RMS of estimated minus true mismatched disturbance, N m.
    pub estimate_error_mismatched: f64,
    /// False if the state left the divergence bound.
    pub stable: bool,
    /// Samples in the run.
    pub samples: u64,
    /// Per-window statistics.
    pub windows: Vec<WindowMetrics>,
}

/// Count, sum and sum of squares: what an RMS or a standard deviation needs (the channels
/// whose extremes are not reported skip [`Acc`]'s min/max bookkeeping).
#[derive(Debug, Clone, Default)]
struct Moments {
    n: u64,
    sum: f64,
    sum2: f64,
}

impl Moments {
    #[inline]
    fn push(&mut self, v: f64) {
        self.n += 1;
        self.sum += v;
        self.sum2 += v * v;
    }
    fn rms(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            crate::math::sqrt(self.sum2 / self.n as f64)
        }
    }
    fn std(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            let m = self.sum / self.n as f64;
            crate::math::sqrt((self.sum2 / self.n as f64 - m * m).max(0.0))
        }
    }
}

/// [`Moments`] plus the extremes, for the tracking error (inputs are finite: checked by
/// [`MetricsAccumulator::push`]).
#[derive(Debug, Clone)]
struct Acc {
    m: Moments,
    max_abs: f64,
    min: f64,
    max: f64,
}

impl Default for Acc {
    fn default() -> Self {
        // min/max start at the infinities so the first finite sample sets both, with no
        // first-sample branch; an empty Acc reports 0 p2p through `p2p`.
        Self {
            m: Moments::default(),
            max_abs: 0.0,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        }
    }
}

impl Acc {
    #[inline]
    fn push(&mut self, v: f64) {
        self.m.push(v);
        self.max_abs = self.max_abs.max(crate::math::abs(v));
        self.min = self.min.min(v);
        self.max = self.max.max(v);
    }
    fn rms(&self) -> f64 {
        self.m.rms()
    }
    fn mean(&self) -> f64 {
        if self.m.n == 0 {
            0.0
        } else {
            self.m.sum / self.m.n as f64
        }
    }
    fn p2p(&self) -> f64 {
        if self.m.n == 0 {
            0.0
        } else {
            self.max - self.min
        }
    }
}

/// Accumulates [`Metrics`] from samples.
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    err: Acc,
    tail: Acc,
    tail_from: f64,
    u: Moments,
    du: Moments,
    u_prev: Option<f64>,
    em: Moments,
    emis: Moments,
    windows: Vec<(Window, Acc)>,
    stable: bool,
}

impl MetricsAccumulator {
    /// For a run of `duration_s` with the given windows.
    pub fn new(duration_s: f64, windows: &[Window]) -> Self {
        Self {
            err: Acc::default(),
            tail: Acc::default(),
            tail_from: (duration_s - 1.0).max(0.0),
            u: Moments::default(),
            du: Moments::default(),
            u_prev: None,
            em: Moments::default(),
            emis: Moments::default(),
            windows: windows
                .iter()
                .map(|w| (w.clone(), Acc::default()))
                .collect(),
            stable: true,
        }
    }

    /// Adds one sample.
    #[inline]
    pub fn push(&mut self, s: &Row) {
        // The true error in simulation, the measured one where there is no truth.
        let error = s.best_error();
        if !error.is_finite() {
            self.stable = false;
            return;
        }
        self.err.push(error);
        if s.t >= self.tail_from {
            self.tail.push(error);
        }
        self.u.push(s.u);
        if let Some(p) = self.u_prev {
            self.du.push(s.u - p);
        }
        self.u_prev = Some(s.u);
        self.em.push(s.tau_m_hat - s.tau_m_true);
        self.emis.push(s.tau_mis_hat - s.tau_mis_true);
        for (w, a) in &mut self.windows {
            if s.t >= w.t0_s && s.t < w.t1_s {
                a.push(error);
            }
        }
    }

    /// Marks the run unstable.
    pub fn mark_unstable(&mut self) {
        self.stable = false;
    }

    /// The metrics so far.
    pub fn finish(&self) -> Metrics {
        Metrics {
            rms_error: self.err.rms(),
            max_abs_error: self.err.max_abs,
            steady_state_error: self.tail.mean(),
            steady_state_p2p: self.tail.p2p(),
            control_effort: self.u.rms(),
            u_noise: self.du.std(),
            estimate_error_matched: self.em.rms(),
            estimate_error_mismatched: self.emis.rms(),
            stable: self.stable,
            samples: self.err.m.n,
            windows: self
                .windows
                .iter()
                .map(|(w, a)| WindowMetrics {
                    name: w.name.clone(),
                    t0_s: w.t0_s,
                    t1_s: w.t1_s,
                    rms_error: a.rms(),
                    max_abs_error: a.max_abs,
                    mean_error: a.mean(),
                    p2p_error: a.p2p(),
                    samples: a.m.n,
                })
                .collect(),
        }
    }
}

impl Metrics {
    /// The window named `name`, if any.
    pub fn window(&self, name: &str) -> Option<&WindowMetrics> {
        self.windows.iter().find(|w| w.name == name)
    }
}
