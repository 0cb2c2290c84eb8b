//! The link's contact environment: a soft layer backed by a wall.

use crate::error::{CoreError, Field, Rule};

/// A contact environment on the link side: a soft layer (sponge) from `position_rad`, backed by a
/// stiff wall (metal) from `wall_rad`. Each acts only while penetrated and only pushes.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Contact {
    /// Link angle where the soft layer starts, rad.
    pub position_rad: f64,
    /// Soft layer stiffness, N m/rad.
    pub soft_stiffness_nm_rad: f64,
    /// Soft layer damping, N m s/rad.
    pub soft_damping_nms: f64,
    /// Link angle where the stiff wall starts (>= position_rad), rad.
    pub wall_rad: f64,
    /// Wall stiffness, N m/rad.
    pub wall_stiffness_nm_rad: f64,
    /// Wall damping, N m s/rad.
    pub wall_damping_nms: f64,
}

impl Contact {
    /// Torque the environment exerts on the link (negative = pushes back), N m.
    pub fn torque(&self, q2: f64, dq2: f64) -> f64 {
        let layer = |from: f64, k: f64, d: f64| {
            let pen = q2 - from;
            if pen > 0.0 {
                (k * pen + d * dq2).max(0.0)
            } else {
                0.0
            }
        };
        -(layer(
            self.position_rad,
            self.soft_stiffness_nm_rad,
            self.soft_damping_nms,
        ) + layer(
            self.wall_rad,
            self.wall_stiffness_nm_rad,
            self.wall_damping_nms,
        ))
    }
    /// Checks every field; errors name the field.
    pub fn validate(&self) -> Result<(), CoreError> {
        Field::new("contact", "position_rad").finite(self.position_rad)?;
        Field::new("contact", "soft_stiffness_nm_rad").non_negative(self.soft_stiffness_nm_rad)?;
        Field::new("contact", "soft_damping_nms").non_negative(self.soft_damping_nms)?;
        Field::new("contact", "wall_rad").finite(self.wall_rad)?;
        Field::new("contact", "wall_stiffness_nm_rad").non_negative(self.wall_stiffness_nm_rad)?;
        Field::new("contact", "wall_damping_nms").non_negative(self.wall_damping_nms)?;
        if self.wall_rad < self.position_rad {
            return Err(Field::new("contact", "wall_rad").refuse(
                Rule::Is("must be at or beyond contact.position_rad"),
                self.wall_rad,
            ));
        }
        Ok(())
    }
}
