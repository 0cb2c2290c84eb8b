//! The `--rig serial:PATH[,baud=N]` and `--rig emulated[:PATH]` arms of `sea-gateway`.

use crate::emulated::{EmuConfig, EmulatedDevice};
use crate::serial::SerialSpec;
use crate::serial_rig::{SerialHealth, SerialRig, SerialRigConfig};
use crate::Rig;
use anyhow::Context;
use std::sync::Arc;
use std::time::Duration;

/// A serial rig and what keeps it alive.
pub struct SerialSetup {
    /// The rig.
    pub rig: Box<dyn Rig>,
    /// Its health (the gateway exits when the device is gone and reconnection is off).
    pub health: Arc<SerialHealth>,
    /// The emulated device, if one was started.
    pub emulated: Option<EmulatedDevice>,
}

/// `Ok(None)` if `spec` is not a serial or emulated rig.
pub fn rig_for(
    spec: &str,
    experiment: &str,
    reconnect: bool,
    name: Option<String>,
    controller_on_device: bool,
) -> anyhow::Result<Option<SerialSetup>> {
    let (path, emulated) = if let Some(rest) = spec.strip_prefix("emulated") {
        let path = match rest.strip_prefix(':') {
            Some(p) if !p.is_empty() => p.to_string(),
            _ if rest.is_empty() => std::env::temp_dir()
                .join(format!("sea-device-emu-{}", std::process::id()))
                .display()
                .to_string(),
            _ => anyhow::bail!("--rig emulated[:PATH], got {spec:?}"),
        };
        let e = sea_experiment::builtin(experiment).with_context(|| {
            format!(
                "no built-in experiment {experiment:?}; known: {:?}",
                sea_experiment::builtin_names()
            )
        })?;
        let dev = EmulatedDevice::spawn(&e, EmuConfig::default(), path.as_ref())?;
        eprintln!("sea-gateway: emulated device ({}) on {path}", e.name);
        (path, Some(dev))
    } else if spec.starts_with("serial:") {
        (spec.to_string(), None)
    } else {
        return Ok(None);
    };
    let mut cfg = SerialRigConfig::new(SerialSpec::parse(&path)?);
    cfg.reconnect = reconnect;
    cfg.name = name;
    cfg.controller_on_device = controller_on_device;
    if emulated.is_some() {
        cfg.meas_timeout = Duration::from_secs(1);
    }
    let rig = SerialRig::open(cfg).with_context(|| format!("no device on {path}"))?;
    if rig.device().has(sea_device_protocol::caps::HOST_CLOCKED) {
        eprintln!(
            "sea-gateway: the device is host-clocked (emulated): use --lockstep for runs identical to the offline simulation"
        );
    }
    let health = rig.health().clone();
    Ok(Some(SerialSetup {
        rig: Box::new(rig),
        health,
        emulated,
    }))
}
