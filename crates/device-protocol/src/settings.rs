//! The run settings in [`crate::Settings::json`]: JSON of the core's own config types, so a
//! controller has exactly one definition (the core's) and the device validates it with the
//! core's validation. Sent once per run, so the size of JSON (~0.6 KiB for fig4) does not
//! matter; postcard cannot carry the core's internally tagged enums.

extern crate alloc;

use alloc::vec::Vec;
use sea_core::model::Params;
use sea_core::reference::Reference;
use sea_core::{ControllerConfig, CoreError, Experiment};
use serde::{Deserialize, Serialize};

/// What the device needs to step the controller of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSettings {
    /// The controller's nominal model.
    pub nominal: Params,
    /// The controller.
    pub controller: ControllerConfig,
    /// The reference.
    pub reference: Reference,
}

/// Why settings were refused.
#[derive(Debug, Clone, PartialEq)]
pub enum SettingsError {
    /// Longer than [`crate::MAX_SETTINGS_JSON`].
    TooLong,
    /// Not JSON of [`RunSettings`].
    Parse,
    /// The core's validation refused it.
    Invalid(CoreError),
}

impl RunSettings {
    /// The settings of experiment `e`.
    pub fn of(e: &Experiment) -> Self {
        Self {
            nominal: e.nominal,
            controller: e.controller.clone(),
            reference: e.reference.clone(),
        }
    }

    /// Validates with the core's rules (what the device does before accepting them).
    pub fn validate(&self) -> Result<(), SettingsError> {
        self.nominal.validate().map_err(SettingsError::Invalid)?;
        self.controller.validate().map_err(SettingsError::Invalid)?;
        self.reference.validate().map_err(SettingsError::Invalid)?;
        Ok(())
    }

    /// Compact JSON for [`crate::Settings::json`].
    pub fn to_json(&self) -> Result<Vec<u8>, SettingsError> {
        let v = serde_json::to_vec(self).map_err(|_| SettingsError::Parse)?;
        if v.len() > crate::MAX_SETTINGS_JSON {
            return Err(SettingsError::TooLong);
        }
        Ok(v)
    }

    /// Parses and validates settings JSON.
    pub fn from_json(json: &[u8]) -> Result<Self, SettingsError> {
        if json.len() > crate::MAX_SETTINGS_JSON {
            return Err(SettingsError::TooLong);
        }
        let s: Self = serde_json::from_slice(json).map_err(|_| SettingsError::Parse)?;
        s.validate()?;
        Ok(s)
    }
}
