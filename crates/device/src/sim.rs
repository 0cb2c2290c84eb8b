//! A board backed by the core's truth plant: the same device runs against it in tests, in the
//! serial gateway's emulated device and in the QEMU firmware.
//!
//! Time is a sample count: the world stands still between two calls of [`SimBoard::advance`],
//! which integrates the plant over one sample with the torque on the board (zero while the power
//! stage is off) and the experiment's disturbances. A driver loop is
//! `loop { device.tick(); device.board_mut().advance(); }`.

use crate::board::{Board, Counts};
use crate::device::rad_per_count;
use crate::error::BoardError;
use alloc::vec::Vec;
use sea_core::experiment::{external_torque, Disturbance};
use sea_core::plant::{ExternalTorque, PlantConfig, TruthPlant};
use sea_core::{CoreError, Experiment};

/// Board failures a test can inject ([`SimBoard::inject`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimFailure {
    /// `read_encoders` fails.
    Read,
    /// `write_torque` fails.
    Write,
}

/// The error code a [`SimBoard`] returns for an injected failure.
pub const SIM_FAILURE: BoardError = BoardError(0xee);

/// The truth plant as a [`Board`].
#[derive(Debug, Clone)]
pub struct SimBoard {
    plant: TruthPlant,
    disturbances: Vec<Disturbance>,
    ts_s: f64,
    ts_us: u64,
    rad_per_count: [f64; 2],
    k: u64,
    torque_nm: f64,
    power: bool,
    /// The counters of this sample (sensed once: the noise generator draws once per sample).
    latched: Option<Counts>,
    link_push: (f64, u64),
    failure: Option<SimFailure>,
}

impl SimBoard {
    /// A board with the truth plant `plant` and `disturbances`, sampled every `ts_s` (a whole
    /// number of µs). The plant's encoders need counts per revolution (not 0 = exact).
    pub fn new(
        plant: &PlantConfig,
        disturbances: &[Disturbance],
        ts_s: f64,
    ) -> Result<Self, CoreError> {
        sea_core::error::positive("ts_s", ts_s)?;
        for (what, c) in [
            ("plant.motor_counts_per_rev", plant.motor_counts_per_rev),
            ("plant.link_counts_per_rev", plant.link_counts_per_rev),
        ] {
            if c == 0 {
                return Err(CoreError::OutOfRange {
                    what,
                    rule: "a board has encoders: must be positive",
                    value: 0.0,
                });
            }
        }
        for d in disturbances {
            d.profile.validate()?;
        }
        Ok(Self {
            plant: TruthPlant::new(plant)?,
            disturbances: disturbances.to_vec(),
            ts_s,
            ts_us: sea_core::math::round(ts_s * 1e6) as u64,
            rad_per_count: [
                rad_per_count(plant.motor_counts_per_rev),
                rad_per_count(plant.link_counts_per_rev),
            ],
            k: 0,
            torque_nm: 0.0,
            power: false,
            latched: None,
            link_push: (0.0, 0),
            failure: None,
        })
    }

    /// The board of experiment `e`: its truth plant, disturbances and sample time.
    pub fn from_experiment(e: &Experiment) -> Result<Self, CoreError> {
        Self::new(&e.plant, &e.disturbances, e.controller.ts_s)
    }

    /// One sample passes: the plant integrates over `ts_s` with the torque on the board (zero if
    /// the power stage is off) and the disturbances at the sample's start.
    pub fn advance(&mut self) {
        let t = self.k as f64 * self.ts_s;
        let mut ext: ExternalTorque = external_torque(&self.disturbances, t);
        if self.k < self.link_push.1 {
            ext.link_nm += self.link_push.0;
        }
        let u = if self.power { self.torque_nm } else { 0.0 };
        self.plant.advance(u, &ext, self.ts_s);
        self.k += 1;
        self.latched = None;
    }

    /// A hand on the link: `torque_nm` for the next `samples` samples (replaces a running push).
    pub fn push_link(&mut self, torque_nm: f64, samples: u64) -> Result<(), CoreError> {
        sea_core::error::finite("push torque_nm", torque_nm)?;
        self.link_push = (torque_nm, self.k + samples);
        Ok(())
    }

    /// Makes every following call of that kind fail with [`SIM_FAILURE`] (`None`: heal).
    pub fn inject(&mut self, failure: Option<SimFailure>) {
        self.failure = failure;
    }

    /// The truth plant (exact state, for tests).
    pub fn plant(&self) -> &TruthPlant {
        &self.plant
    }
    /// Samples advanced so far.
    pub fn samples(&self) -> u64 {
        self.k
    }
    /// The torque the board holds, N m, and whether the power stage is on.
    pub fn output(&self) -> (f64, bool) {
        (self.torque_nm, self.power)
    }
}

impl Board for SimBoard {
    fn read_encoders(&mut self) -> Result<Counts, BoardError> {
        if self.failure == Some(SimFailure::Read) {
            return Err(SIM_FAILURE);
        }
        if let Some(c) = self.latched {
            return Ok(c);
        }
        let s = self.plant.sense();
        // `sense` returns whole counts times the resolution; dividing back is exact to far below
        // half a count, and the counters wrap at 32 bits like hardware.
        let c = Counts {
            motor: sea_core::math::round(s.q1 / self.rad_per_count[0]) as i64 as i32,
            link: sea_core::math::round(s.q2 / self.rad_per_count[1]) as i64 as i32,
        };
        self.latched = Some(c);
        Ok(c)
    }

    fn write_torque(&mut self, torque_nm: f64) -> Result<(), BoardError> {
        if self.failure == Some(SimFailure::Write) {
            return Err(SIM_FAILURE);
        }
        self.torque_nm = torque_nm;
        Ok(())
    }

    fn set_power(&mut self, on: bool) -> Result<(), BoardError> {
        self.power = on;
        if !on {
            self.torque_nm = 0.0;
        }
        Ok(())
    }

    fn now_us(&mut self) -> u64 {
        self.k * self.ts_us
    }
}

/// The truth plant as the world of a protocol firmware ([`crate::firmware::Firmware`]): a
/// [`SimBoard`] without disturbances of its own, whose world plays the experiment's link-side
/// disturbances from the run's first sample (as the offline simulation and the gateway's
/// simulated rig do), and can be put back at rest ([`Board::home`]). Its clock is the sample
/// count; a board with a clock of its own (a wall clock, a hardware timer) wraps it.
#[derive(Debug, Clone)]
pub struct SimWorld {
    board: SimBoard,
    plant: PlantConfig,
    disturbances: Vec<Disturbance>,
    ts_s: f64,
}

impl SimWorld {
    /// The world of experiment-like parts: `plant` (with encoders), link-side `disturbances`
    /// (motor-side ones are refused: a rig's hand is on the link), sample time `ts_s`.
    pub fn new(
        plant: &PlantConfig,
        disturbances: &[Disturbance],
        ts_s: f64,
    ) -> Result<Self, CoreError> {
        if disturbances
            .iter()
            .any(|d| d.side == sea_core::experiment::Side::Motor)
        {
            return Err(CoreError::OutOfRange {
                what: "disturbances",
                rule: "a simulated world plays link-side disturbances only",
                value: 0.0,
            });
        }
        Ok(Self {
            board: SimBoard::new(plant, &[], ts_s)?,
            plant: plant.clone(),
            disturbances: disturbances.to_vec(),
            ts_s,
        })
    }

    /// The board inside (exact state, torque and power for tests and shells).
    pub fn sim(&self) -> &SimBoard {
        &self.board
    }
}

impl Board for SimWorld {
    fn read_encoders(&mut self) -> Result<Counts, BoardError> {
        self.board.read_encoders()
    }
    fn write_torque(&mut self, torque_nm: f64) -> Result<(), BoardError> {
        self.board.write_torque(torque_nm)
    }
    fn set_power(&mut self, on: bool) -> Result<(), BoardError> {
        self.board.set_power(on)
    }
    fn now_us(&mut self) -> u64 {
        self.board.now_us()
    }
    fn advance_world(&mut self, run_sample: Option<u64>) {
        let link = match run_sample {
            Some(k) => external_torque(&self.disturbances, k as f64 * self.ts_s).link_nm,
            None => 0.0,
        };
        if link != 0.0 {
            let _ = self.board.push_link(link, 1);
        }
        self.board.advance();
    }
    fn home(&mut self) {
        if let Ok(b) = SimBoard::new(&self.plant, &[], self.ts_s) {
            self.board = b;
        }
    }
}
