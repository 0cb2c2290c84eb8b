//! Controller-on-device runs (`docs/device-protocol.md`): the rig's device steps the controller
//! itself, the server sends the run's settings, starts the run at the device's first sample and
//! records what the device computed instead of stepping its own controller. Recording, fan-out
//! and supervision (limits, stale measurements, stop from any operator) are unchanged.

use super::PendingRun;
use sea_core::nalgebra::Vector4;
use sea_core::observer::Estimate;
use sea_core::reference::Derivatives;
use sea_core::{Controller, Measurement, Output};
use sea_protocol::gateway::{DeviceRun, Meas, RunInfo, RunMode};
use sea_protocol::{ErrorCode, ProtoError};

/// Samples a controller-on-device rig has to start the run after the settings were sent.
pub const DEVICE_START_SAMPLES: u64 = 2000;

/// What the rig knows about controller-on-device runs.
#[derive(Debug, Clone)]
pub struct DeviceMode {
    /// The connected gateway's rig can run controllers itself.
    pub gateway: bool,
    /// The mode of a run that names none (the gateway's hello).
    pub default: RunMode,
    /// The settings of the pending run were sent at this sample.
    pub asked_at: Option<u64>,
    /// The current run is on the device.
    pub running: bool,
}

/// The run message that hands `p` to the device.
fn request(p: &PendingRun, seq: u64) -> RunInfo {
    let c = &p.controller;
    let settings = serde_json::json!({
        "nominal": c.nominal(),
        "controller": c.config(),
        "reference": p.reference,
    });
    RunInfo {
        run_id: Some(p.meta.id.clone()),
        seq0: seq,
        disturbances: p.disturbances.clone(),
        device: Some(DeviceRun {
            settings,
            samples: p.duration_samples,
        }),
    }
}

impl Default for DeviceMode {
    fn default() -> Self {
        Self {
            gateway: false,
            default: RunMode::HostInTheLoop,
            asked_at: None,
            running: false,
        }
    }
}

impl DeviceMode {
    /// The run modes the connected rig offers.
    pub fn modes(&self) -> Vec<RunMode> {
        let mut m = vec![RunMode::HostInTheLoop];
        if self.gateway {
            m.push(RunMode::OnDevice);
        }
        m
    }

    /// The mode a run will use: the operator's choice, else the gateway's default; refused if
    /// the rig cannot run it.
    pub fn resolve(&self, requested: Option<RunMode>) -> Result<RunMode, ProtoError> {
        let mode = requested.unwrap_or(self.default);
        if mode == RunMode::OnDevice && !self.gateway {
            return Err(ProtoError::new(
                ErrorCode::InvalidSettings,
                "run_mode: this rig cannot run the controller on its device (it offers host_in_the_loop only)",
            ));
        }
        Ok(mode)
    }

    /// With a pending run and the drive enabled: may the run start at measurement `m`? A
    /// host-in-the-loop rig starts at once; a controller-on-device rig is first sent the
    /// settings (`run_msg`), and the run starts at its first sample (`device.k == 0`).
    pub fn may_start(
        &mut self,
        p: &PendingRun,
        m: &Meas,
        run_msg: &mut Option<RunInfo>,
    ) -> Result<bool, String> {
        if p.meta.run_mode != Some(RunMode::OnDevice) {
            return Ok(true);
        }
        if !self.gateway {
            return Err("the rig no longer offers on-device runs".to_string());
        }
        match (m.device, self.asked_at) {
            (Some(d), Some(_)) if d.k == 0 => {
                self.asked_at = None;
                self.running = true;
                Ok(true)
            }
            (_, None) => {
                self.asked_at = Some(m.seq);
                *run_msg = Some(request(p, m.seq));
                Ok(false)
            }
            (_, Some(s)) if m.seq.saturating_sub(s) > DEVICE_START_SAMPLES => {
                self.asked_at = None;
                Err(format!(
                    "the device did not start the run within {DEVICE_START_SAMPLES} samples"
                ))
            }
            _ => Ok(false),
        }
    }

    /// A device run whose sample came without the device's values: the device stopped it
    /// (its own fault, e.g. its watchdog, or a reset).
    pub fn stopped(&self, m: &Meas) -> Option<(&'static str, String)> {
        (self.running && m.device.is_none()).then(|| {
            (
                "device_stopped",
                "the device stopped the run (its own fault or a reset)".to_string(),
            )
        })
    }

    /// The controller's output for this sample: the device's values in a device run (a sample
    /// without them means the device stopped: `fault`), else the server's own step.
    pub fn step(
        &self,
        m: &Meas,
        ctl: &mut Controller,
        meas: &Measurement,
        r: &Derivatives,
    ) -> Output {
        if !self.running {
            return ctl.step(meas, r);
        }
        let spring_force = ctl.nominal().k * (meas.q1 - meas.q2);
        let Some(d) = m.device else {
            return Output {
                fault: true,
                spring_force,
                ..Output::default()
            };
        };
        Output {
            u: d.u,
            u_unsat: d.u,
            saturated: false,
            fault: false,
            x: Vector4::new(meas.q1, d.dq1_est, meas.q2, d.dq2_est),
            // The device sends the references the columns show (q1_ref, q2_ref, y), not the
            // state reference's velocities or the flat output's derivatives.
            x_ref: Vector4::new(d.q1_ref, 0.0, d.q2_ref, 0.0),
            u_ref: d.u_ref,
            flat: [d.flat, 0.0, 0.0, 0.0, 0.0],
            estimate: Estimate {
                matched: [d.tau_m_hat, 0.0, 0.0],
                mismatched: [d.tau_mis_hat, 0.0, 0.0],
                velocity: None,
            },
            spring_force,
        }
    }
}
