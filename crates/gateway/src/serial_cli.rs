//! The `--rig serial:PATH[,baud=N][,timeout_ms=N]` and
//! `--rig emulated[:PATH][,clock=free][,drift_ppm=N][,timeout_ms=N]` arms of `sea-gateway`.
//!
//! The measurement timeout is a property of the link: `timeout_ms=`, else the link kind's
//! default ([`crate::serial::LinkKind`]); the emulated device's is [`EMULATED_MEAS_TIMEOUT`].

use crate::emulated::{EmuConfig, EmulatedDevice};
use crate::serial::SerialSpec;
use crate::serial_rig::{SerialHealth, SerialRig, SerialRigConfig};
use crate::Rig;
use anyhow::Context;
use std::sync::Arc;
use std::time::Duration;

/// The emulated device's measurement timeout unless `timeout_ms=` is given: it runs on this
/// machine's scheduler, whose stalls under load reach hundreds of ms.
pub const EMULATED_MEAS_TIMEOUT: Duration = Duration::from_secs(1);

/// A serial rig and what keeps it alive.
pub struct SerialSetup {
    /// The rig.
    pub rig: Box<dyn Rig>,
    /// Its health (the gateway exits when the device is gone and reconnection is off).
    pub health: Arc<SerialHealth>,
    /// The emulated device, if one was started.
    pub emulated: Option<EmulatedDevice>,
    /// What the device said in its hello (`--check` and `--require-check` key on its id and
    /// firmware version).
    pub device: crate::serial::DeviceInfo,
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
        let (path, emu) = emulated_options(rest).with_context(|| {
            format!("--rig emulated[:PATH][,clock=free][,drift_ppm=N][,miswire=motor_encoder|torque][,timeout_ms=N], got {spec:?}")
        })?;
        let e = sea_experiment::builtin(experiment).with_context(|| {
            format!(
                "no built-in experiment {experiment:?}; known: {:?}",
                sea_experiment::builtin_names()
            )
        })?;
        let clock = match emu.free_clock_ppm {
            Some(ppm) => format!("its own clock, {ppm} ppm off"),
            None => "host-clocked".to_string(),
        };
        let at = path.split(',').next().unwrap_or_default();
        let dev = EmulatedDevice::spawn(&e, emu, at.as_ref())?;
        eprintln!("sea-gateway: emulated device ({}, {clock}) on {at}", e.name);
        (path, Some(dev))
    } else if spec.starts_with("serial:") {
        (spec.to_string(), None)
    } else {
        return Ok(None);
    };
    let serial = SerialSpec::parse(&path)?;
    let given = serial.meas_timeout.is_some();
    let mut cfg = SerialRigConfig::new(serial);
    cfg.reconnect = reconnect;
    cfg.name = name;
    cfg.controller_on_device = controller_on_device;
    if emulated.is_some() && !given {
        cfg.meas_timeout = EMULATED_MEAS_TIMEOUT;
    }
    eprintln!(
        "sea-gateway: measurement timeout {} ms ({})",
        cfg.meas_timeout.as_millis(),
        if given {
            "timeout_ms="
        } else if emulated.is_some() {
            "the emulated device's default"
        } else {
            "the link kind's default"
        }
    );
    let rig = SerialRig::open(cfg).with_context(|| format!("no device on {path}"))?;
    if rig.device().has(sea_device_protocol::caps::HOST_CLOCKED) {
        eprintln!(
            "sea-gateway: the device is host-clocked (emulated): use --lockstep for runs identical to the offline simulation"
        );
    }
    let health = rig.health().clone();
    let device = rig.device().clone();
    Ok(Some(SerialSetup {
        rig: Box::new(rig),
        health,
        emulated,
        device,
    }))
}

/// `[:ITEM[,ITEM]...]` after `emulated`: a PATH (default: a temporary path), `clock=host|free`,
/// `drift_ppm=N` (a free clock's offset, |N| <= 10000; implies `clock=free`),
/// `miswire=motor_encoder|torque` (a reversed motor encoder or torque, for `--check`), `timeout_ms=N`
/// (the link's measurement timeout, passed on to the serial spec: the returned path is then
/// `PATH,timeout_ms=N`).
pub fn emulated_options(rest: &str) -> anyhow::Result<(String, EmuConfig)> {
    let mut cfg = EmuConfig::default();
    let mut path = None;
    let mut timeout = None;
    let (mut free, mut ppm) = (false, 0.0);
    let items = match rest.strip_prefix(':') {
        Some(r) => r.split(',').collect(),
        None if rest.is_empty() => Vec::new(),
        None => anyhow::bail!("expected ':' after emulated"),
    };
    for item in items {
        match item.split_once('=') {
            Some(("clock", "free")) => free = true,
            Some(("clock", "host")) => free = false,
            Some(("drift_ppm", v)) => {
                ppm = v
                    .parse::<f64>()
                    .ok()
                    .filter(|p| p.is_finite() && p.abs() <= 10_000.0)
                    .with_context(|| format!("drift_ppm: a number within +-10000, got {v:?}"))?;
                free = true;
            }
            Some(("miswire", "motor_encoder")) => cfg.flip_motor_encoder = true,
            Some(("miswire", "torque")) => cfg.flip_torque = true,
            Some(("timeout_ms", v)) => {
                crate::serial::parse_timeout_ms(v)?;
                timeout = Some(v.to_string());
            }
            Some((k, _)) => anyhow::bail!("unknown option {k:?}"),
            None if item.is_empty() => anyhow::bail!("empty item"),
            None if path.is_none() => path = Some(item.to_string()),
            None => anyhow::bail!("two paths"),
        }
    }
    cfg.free_clock_ppm = free.then_some(ppm);
    let mut path = path.unwrap_or_else(|| {
        std::env::temp_dir()
            .join(format!("sea-device-emu-{}", std::process::id()))
            .display()
            .to_string()
    });
    if let Some(t) = timeout {
        path = format!("{path},timeout_ms={t}");
    }
    Ok((path, cfg))
}

#[cfg(test)]
mod tests {
    use super::emulated_options;

    #[test]
    fn emulated_options_parse() {
        let (p, c) = emulated_options("").unwrap();
        assert!(p.contains("sea-device-emu-") && c.free_clock_ppm.is_none());
        let (p, c) = emulated_options(":/tmp/x").unwrap();
        assert_eq!((p.as_str(), c.free_clock_ppm), ("/tmp/x", None));
        let (_, c) = emulated_options(":clock=free").unwrap();
        assert_eq!(c.free_clock_ppm, Some(0.0));
        let (p, c) = emulated_options(":/tmp/y,clock=free,drift_ppm=-300").unwrap();
        assert_eq!((p.as_str(), c.free_clock_ppm), ("/tmp/y", Some(-300.0)));
        let (_, c) = emulated_options(":miswire=motor_encoder,miswire=torque").unwrap();
        assert!(c.flip_motor_encoder && c.flip_torque);
        let (p, _) = emulated_options(":/tmp/z,timeout_ms=40").unwrap();
        assert_eq!(p, "/tmp/z,timeout_ms=40");
        for bad in [
            "x",
            ":",
            ":a,b",
            ":drift_ppm=nan",
            ":drift_ppm=1e9",
            ":speed=3",
            ":miswire=link",
            ":clock=free,",
            ":timeout_ms=0",
        ] {
            assert!(emulated_options(bad).is_err(), "{bad}");
        }
    }
}
