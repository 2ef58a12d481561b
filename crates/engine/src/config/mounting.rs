//! `[mounting]`: the IMU's mounting as roll, pitch and yaw, its range check and its rotation.

use serde::{Deserialize, Serialize};

use super::numbers::as_written;

/// `[mounting]`: the rotation from the IMU's frame to base_link (FLU) as roll, pitch, yaw in
/// degrees, z-y-x: `R_base_from_imu = Rz(yaw) · Ry(pitch) · Rx(roll)` (the ROS RPY
/// convention of `tf2::Quaternion::setRPY`). When present it overrides `/tf_static`.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct MountingSection {
    /// Roll about x, deg.
    pub roll_deg: f64,
    /// Pitch about y, deg.
    pub pitch_deg: f64,
    /// Yaw about z, deg.
    pub yaw_deg: f64,
}

impl MountingSection {
    /// The rotation, each angle within ±360°.
    pub(super) fn mounting(&self) -> Result<dgkf_nav::Mounting, String> {
        let m = self;
        for (key, v) in [
            ("roll_deg", m.roll_deg),
            ("pitch_deg", m.pitch_deg),
            ("yaw_deg", m.yaw_deg),
        ] {
            // An angle beyond a turn is a unit slip (radians ×, arcmin?), not a mounting.
            if !v.is_finite() || v.abs() > 360.0 {
                return Err(format!(
                    "[mounting] {key} must be an angle within ±360 degrees, got {}",
                    as_written(v)
                ));
            }
        }
        Ok(dgkf_nav::Mounting::from_roll_pitch_yaw_deg(
            m.roll_deg,
            m.pitch_deg,
            m.yaw_deg,
        ))
    }
}
