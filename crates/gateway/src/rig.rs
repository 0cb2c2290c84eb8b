//! The actuator behind the gateway.
//!
//! # Adding hardware
//!
//! Implement [`Rig`] for your DAQ board (read the two encoder counters, write the motor torque
//! through the amplifier's analogue input, switch the power stage), return [`Overrun::Skip`], and
//! add a `--rig NAME` arm in `src/main.rs` (`hardware_rig`). Everything else (pacing, protocol,
//! watchdog, torque limit) is shared.
//!
//! Every call that touches hardware returns a `Result`: a failed read, write or switch (a serial
//! timeout, a DAQ error) makes the pacing thread fault: it writes zero torque, switches the power
//! stage off, reports `fault` to the server (which faults the drive) and keeps the rig disabled
//! until the server has answered with `enable: false`. A rig never has to retry by itself.

pub use crate::error::RigError;
use sea_core::experiment::{external_torque, Disturbance};
use sea_core::plant::{rad_to_counts, ExternalTorque, PlantConfig, TruthPlant};
use sea_core::Experiment;
use sea_protocol::gateway::{DeviceOut, LinkCounters, RigInfo, RigKind, RunInfo, RunMode};

/// Encoder positions of one read, in counts: 64-bit and unwrapped, as the protocols carry them
/// (`q1`/`q2` of the measurement messages). Not the device's `sea_device::Counts`, the raw 32-bit
/// hardware counters that wrap, which the device extends to these positions. Radians:
/// `sea_core::plant::counts_to_rad`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counts {
    /// Motor encoder, counts.
    pub q1: i64,
    /// Link encoder, counts.
    pub q2: i64,
}

/// What the pacing thread does after it woke up more than one sample late.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Overrun {
    /// Physical time passed: skip the lost ticks (sequence numbers jump). Hardware.
    Skip,
    /// Simulated time is a sample count: run the lost ticks back to back, so a stall of the
    /// machine is a stall of the simulated world and no sample is lost. Simulation.
    CatchUp,
    /// The rig has its own sample clock (a device ticking on its own timer): the gateway keeps
    /// no schedule; each [`Rig::read_counts`] waits for the rig's next sample (bounded: a stalled
    /// stream is an error) and the loop forwards samples as they come, so a device clock that
    /// runs faster or slower than the gateway's neither grows a queue nor starves it.
    RigClock,
}

/// An actuator with two encoders and a torque input.
pub trait Rig: Send {
    /// Identity and parameters, sent in the hello.
    fn info(&self) -> RigInfo;
    /// Reads both encoders at tick `seq`. A simulated rig first advances its plant over the
    /// previous sample with the torque written during it. An error faults the gateway.
    fn read_counts(&mut self, seq: u64) -> Result<Counts, RigError>;
    /// Applies `torque_nm` from now on (already clamped and finite; zero while disabled). An
    /// error faults the gateway.
    fn write_torque(&mut self, torque_nm: f64) -> Result<(), RigError>;
    /// Switches the power stage on. An error faults the gateway.
    fn enable(&mut self) -> Result<(), RigError>;
    /// Switches the power stage off (torque zero). Called on every fault path too; an error is
    /// reported, and the gateway keeps writing zero torque.
    fn disable(&mut self) -> Result<(), RigError>;
    /// A run started or ended; a simulated rig plays its disturbances, hardware ignores it.
    fn run(&mut self, _info: &RunInfo) {}
    /// The rig can run a run's controller itself (a device offering controller-on-device
    /// runs); the server then sends the settings of each such run in the run message.
    /// Default: no.
    fn controller_on_device(&self) -> bool {
        false
    }
    /// The mode of a run that names none (told to the server in the hello). Default: on the
    /// device if the rig offers it.
    fn default_mode(&self) -> RunMode {
        if self.controller_on_device() {
            RunMode::OnDevice
        } else {
            RunMode::HostInTheLoop
        }
    }
    /// Controller-on-device: what the device computed for the sample just read.
    fn device_out(&mut self) -> Option<DeviceOut> {
        None
    }
    /// The next part of a device's fault black box for the server, if one came (a serial rig's).
    fn take_blackbox(&mut self) -> Option<sea_protocol::gateway::BlackBox> {
        None
    }
    /// See [`Overrun`].
    fn overrun(&self) -> Overrun {
        Overrun::Skip
    }
    /// [`Overrun::RigClock`]: the rig's own samples the last [`Rig::read_counts`] passed over
    /// (it was behind and took the newest); the pacing loop's sequence jumps by as many, so the
    /// server sees the gap. Default: none.
    fn take_skipped(&mut self) -> u64 {
        0
    }
    /// [`Overrun::RigClock`]: samples already read from the rig and not yet forwarded (a
    /// controller-on-device run's telemetry); while there are any, the pacing loop does not wait
    /// for each one's command. Default: none.
    fn backlog(&self) -> usize {
        0
    }
    /// The counters of the rig's link to its hardware (a serial device's), shown in the
    /// gateway's log line and sent to the server. Default: none.
    fn link_counters(&self) -> Option<LinkCounters> {
        None
    }
}

/// Factors on a simulated rig's truth plant (`sea-gateway --sim --truth k=0.8,m2=1.1`): a rig
/// that drifted from its experiment (a softer spring, a heavier link), for the pool's health
/// check. Names are the plant's: `m1`, `m2`, `k`, `b1`, `b2` (its `params`) and
/// `motor_friction`, `link_friction` (every level of that side's friction).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TruthScale {
    factors: Vec<(&'static str, f64)>,
}

/// The names [`TruthScale`] knows, in the order its text lists them.
pub const TRUTH_NAMES: [&str; 7] = [
    "m1",
    "m2",
    "k",
    "b1",
    "b2",
    "motor_friction",
    "link_friction",
];

/// Largest factor [`TruthScale`] takes.
pub const MAX_TRUTH_FACTOR: f64 = 100.0;

impl std::str::FromStr for TruthScale {
    type Err = String;

    /// `NAME=FACTOR[,NAME=FACTOR...]`: each name once; inertias and stiffness positive, dampings
    /// and friction at least zero, none above [`MAX_TRUTH_FACTOR`].
    fn from_str(text: &str) -> Result<Self, String> {
        let mut factors: Vec<(&'static str, f64)> = vec![];
        for item in text.split(',') {
            let (name, value) = item
                .split_once('=')
                .ok_or_else(|| format!("{item:?}: expected NAME=FACTOR"))?;
            let name = TRUTH_NAMES
                .iter()
                .find(|n| **n == name.trim())
                .ok_or_else(|| {
                    format!(
                        "{:?}: not a truth plant parameter (known: {})",
                        name.trim(),
                        TRUTH_NAMES.join(", ")
                    )
                })?;
            let f: f64 = value
                .trim()
                .parse()
                .map_err(|_| format!("{name}: {value:?} is not a number"))?;
            let positive = matches!(*name, "m1" | "m2" | "k");
            if !f.is_finite() || f < 0.0 || (positive && f == 0.0) || f > MAX_TRUTH_FACTOR {
                return Err(format!(
                    "{name}={value}: the factor must be {} and at most {MAX_TRUTH_FACTOR}",
                    if positive { "above 0" } else { "at least 0" }
                ));
            }
            if factors.iter().any(|(n, _)| n == name) {
                return Err(format!("{name} is given twice"));
            }
            factors.push((name, f));
        }
        factors.sort_by_key(|(n, _)| TRUTH_NAMES.iter().position(|m| m == n));
        Ok(Self { factors })
    }
}

impl std::fmt::Display for TruthScale {
    /// The canonical text: names in [`TRUTH_NAMES`] order, shortest round-trip factors.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, (n, v)) in self.factors.iter().enumerate() {
            write!(f, "{}{n}={v}", if i == 0 { "" } else { "," })?;
        }
        Ok(())
    }
}

impl TruthScale {
    /// No factor: the experiment's plant as it is.
    pub fn is_empty(&self) -> bool {
        self.factors.is_empty()
    }

    /// `plant` with the factors applied.
    pub fn apply(&self, plant: &PlantConfig) -> PlantConfig {
        let mut p = plant.clone();
        for &(name, f) in &self.factors {
            let scale_friction = |fr: &mut sea_core::plant::Friction| {
                fr.coulomb_nm *= f;
                fr.stiction_nm *= f;
                fr.viscous_nms *= f;
            };
            match name {
                "m1" => p.params.m1 *= f,
                "m2" => p.params.m2 *= f,
                "k" => p.params.k *= f,
                "b1" => p.params.b1 *= f,
                "b2" => p.params.b2 *= f,
                "motor_friction" => scale_friction(&mut p.motor_friction),
                _ => scale_friction(&mut p.link_friction),
            }
        }
        p
    }
}

/// A simulated rig: the core's [`TruthPlant`], one sample per tick.
#[derive(Debug, Clone)]
pub struct SimRig {
    plant: TruthPlant,
    info: RigInfo,
    torque_nm: f64,
    enabled: bool,
    prev_seq: Option<u64>,
    run: Option<(u64, Vec<Disturbance>)>,
    overrun: Overrun,
}

impl SimRig {
    /// A simulated rig with `plant`. Encoder resolutions come from the plant config (8192/4096
    /// when it has exact positions).
    pub fn new(
        plant: &PlantConfig,
        name: &str,
        ts_s: f64,
        torque_limit_nm: f64,
        watchdog_s: f64,
    ) -> Result<Self, RigError> {
        let mut cfg = plant.clone();
        if cfg.motor_counts_per_rev == 0 {
            cfg.motor_counts_per_rev = 8192;
        }
        if cfg.link_counts_per_rev == 0 {
            cfg.link_counts_per_rev = 4096;
        }
        let info = RigInfo {
            name: name.to_string(),
            kind: RigKind::Sim,
            motor_counts_per_rev: cfg.motor_counts_per_rev,
            link_counts_per_rev: cfg.link_counts_per_rev,
            ts_s,
            torque_limit_nm,
            watchdog_s,
            // A simulated rig's firmware is this gateway.
            firmware: Some(concat!("sea-gateway ", env!("CARGO_PKG_VERSION")).to_string()),
        };
        use sea_protocol::Validate;
        info.validate().map_err(|e| RigError::Config(e.message))?;
        let plant =
            TruthPlant::new(&cfg).map_err(|e| RigError::Config(format!("plant config: {e}")))?;
        Ok(Self {
            plant,
            info,
            torque_nm: 0.0,
            enabled: false,
            prev_seq: None,
            run: None,
            overrun: Overrun::CatchUp,
        })
    }

    /// A simulated rig whose truth plant is `plant` scaled by `truth`; its identity says so:
    /// the firmware reads `sea-gateway VERSION, truth k=0.8` (the wire protocol is unchanged).
    pub fn with_truth(
        plant: &PlantConfig,
        truth: &TruthScale,
        name: &str,
        ts_s: f64,
        torque_limit_nm: f64,
        watchdog_s: f64,
    ) -> Result<Self, RigError> {
        let mut rig = Self::new(&truth.apply(plant), name, ts_s, torque_limit_nm, watchdog_s)?;
        if !truth.is_empty() {
            let fw = format!(
                "{}, truth {truth}",
                rig.info.firmware.take().unwrap_or_default()
            );
            rig.info.firmware = Some(fw);
            use sea_protocol::Validate;
            rig.info
                .validate()
                .map_err(|e| RigError::Config(format!("--truth {truth}: {}", e.message)))?;
        }
        Ok(rig)
    }

    /// A simulated rig with the truth plant, sample time and torque limit of experiment `e`.
    pub fn from_experiment(e: &Experiment, watchdog_s: f64) -> Result<Self, RigError> {
        Self::new(
            &e.plant,
            &format!("sim-{}", e.name),
            e.controller.ts_s,
            e.controller.torque_limit_nm,
            watchdog_s,
        )
    }

    /// Makes the simulated rig behave like hardware after a stall ([`Overrun::Skip`]: lost ticks
    /// are integrated with the held torque and the sequence jumps), e.g. for latency benchmarks.
    pub fn set_overrun(&mut self, overrun: Overrun) {
        self.overrun = overrun;
    }

    /// The truth plant (exact state, for tests).
    pub fn plant(&self) -> &TruthPlant {
        &self.plant
    }

    fn external(&self, seq: u64) -> ExternalTorque {
        match &self.run {
            Some((seq0, d)) if seq >= *seq0 => {
                external_torque(d, (seq - seq0) as f64 * self.info.ts_s)
            }
            _ => ExternalTorque::default(),
        }
    }
}

impl Rig for SimRig {
    fn info(&self) -> RigInfo {
        self.info.clone()
    }

    fn read_counts(&mut self, seq: u64) -> Result<Counts, RigError> {
        if let Some(prev) = self.prev_seq {
            let u = if self.enabled { self.torque_nm } else { 0.0 };
            let ext = self.external(prev);
            // After a resynchronisation (more than the catch-up window behind) the lost samples
            // are integrated with the held torque.
            for _ in prev..seq.max(prev + 1) {
                self.plant.advance(u, &ext, self.info.ts_s);
            }
        }
        self.prev_seq = Some(seq);
        let s = self.plant.sense();
        Ok(Counts {
            q1: rad_to_counts(s.q1, self.info.motor_counts_per_rev),
            q2: rad_to_counts(s.q2, self.info.link_counts_per_rev),
        })
    }

    fn write_torque(&mut self, torque_nm: f64) -> Result<(), RigError> {
        self.torque_nm = torque_nm;
        Ok(())
    }

    fn enable(&mut self) -> Result<(), RigError> {
        self.enabled = true;
        Ok(())
    }

    fn disable(&mut self) -> Result<(), RigError> {
        self.enabled = false;
        self.torque_nm = 0.0;
        Ok(())
    }

    fn run(&mut self, info: &RunInfo) {
        self.run = info
            .run_id
            .as_ref()
            .map(|_| (info.seq0, info.disturbances.clone()));
    }

    fn overrun(&self) -> Overrun {
        self.overrun
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truth_scale_parses_canonicalises_and_refuses() {
        let t: TruthScale = "m2=1.1, k=0.8".parse().unwrap();
        assert_eq!(t.to_string(), "m2=1.1,k=0.8");
        let p = t.apply(&PlantConfig::default());
        let q = PlantConfig::default().params;
        assert_eq!((p.params.k, p.params.m2), (q.k * 0.8, q.m2 * 1.1));
        assert_eq!(p.params.m1, q.m1);
        let f: TruthScale = "link_friction=2".parse().unwrap();
        let base = PlantConfig {
            link_friction: sea_core::plant::Friction {
                coulomb_nm: 1e-3,
                stiction_nm: 2e-3,
                ..Default::default()
            },
            ..PlantConfig::default()
        };
        let d = f.apply(&base);
        assert_eq!(
            (d.link_friction.coulomb_nm, d.link_friction.stiction_nm),
            (2e-3, 4e-3)
        );
        assert_eq!(d.motor_friction, base.motor_friction);
        for (bad, why) in [
            ("q=2", "not a truth plant parameter"),
            ("k", "expected NAME=FACTOR"),
            ("k=soft", "not a number"),
            ("k=0", "above 0"),
            ("m1=-1", "above 0"),
            ("b1=-0.5", "at least 0"),
            ("k=1e9", "at most"),
            ("k=NaN", "must be"),
            ("k=0.8,k=0.9", "twice"),
            ("", "expected NAME=FACTOR"),
        ] {
            let e = bad.parse::<TruthScale>().unwrap_err();
            assert!(e.contains(why), "{bad:?}: {e}");
        }
        assert!("b1=0".parse::<TruthScale>().is_ok());
    }

    /// The scaled plant is what the simulated rig steps: the same counts as a rig made from the
    /// scaled plant by hand, other counts than the nominal rig's; the identity says so.
    #[test]
    fn a_truth_scaled_sim_rig_steps_the_scaled_plant() {
        let plant = PlantConfig {
            initial_state: [0.0, 0.0, 0.0, 0.0],
            ..PlantConfig::default()
        };
        let truth: TruthScale = "k=0.8,m2=1.1".parse().unwrap();
        let mut by_hand_plant = plant.clone();
        by_hand_plant.params.k *= 0.8;
        by_hand_plant.params.m2 *= 1.1;
        let mut scaled = SimRig::with_truth(&plant, &truth, "t", 5e-4, 0.2, 0.01).unwrap();
        let mut by_hand = SimRig::new(&by_hand_plant, "t", 5e-4, 0.2, 0.01).unwrap();
        let mut nominal =
            SimRig::with_truth(&plant, &TruthScale::default(), "t", 5e-4, 0.2, 0.01).unwrap();
        assert_eq!(scaled.plant().config().params, by_hand_plant.params);
        let fw = scaled.info().firmware.unwrap();
        assert!(fw.ends_with(", truth m2=1.1,k=0.8"), "{fw}");
        assert_eq!(
            nominal.info(),
            SimRig::new(&plant, "t", 5e-4, 0.2, 0.01).unwrap().info()
        );
        let mut differs = false;
        for r in [&mut scaled, &mut by_hand, &mut nominal] {
            r.enable().unwrap();
        }
        for seq in 0..400 {
            // A torque square wave at 50 Hz, near the spring's resonance.
            let u = if (seq / 10) % 2 == 0 { 0.02 } else { -0.02 };
            let (a, b, c) = (
                scaled.read_counts(seq).unwrap(),
                by_hand.read_counts(seq).unwrap(),
                nominal.read_counts(seq).unwrap(),
            );
            assert_eq!(a, b, "sample {seq}");
            differs |= a != c;
            for r in [&mut scaled, &mut by_hand, &mut nominal] {
                r.write_torque(u).unwrap();
            }
        }
        assert!(differs, "the scaled rig moved like the nominal one");
    }

    #[test]
    fn sim_rig_counts_follow_the_plant() {
        let cfg = PlantConfig {
            initial_state: [0.1, 0.0, 0.05, 0.0],
            ..PlantConfig::default()
        };
        let mut r = SimRig::new(&cfg, "t", 5e-4, 0.2, 0.01).unwrap();
        let c = r.read_counts(0).unwrap();
        let pi = std::f64::consts::PI;
        assert_eq!(c.q1, (0.1 * 8192.0 / (2.0 * pi)).round() as i64);
        assert_eq!(c.q2, (0.05 * 4096.0 / (2.0 * pi)).round() as i64);
        r.enable().unwrap();
        r.write_torque(0.01).unwrap();
        let x0 = r.plant().state();
        r.read_counts(1).unwrap();
        assert!(r.plant().state()[1] > x0[1], "torque accelerated the motor");
    }
}
