//! `[topics]`: overrides of role detection by schema name, and their conversion to the
//! reader's [`dgkf_reader::Topics`].

use serde::{Deserialize, Serialize};

/// `[topics]`: a key that is set makes that topic the role's channel; unset keys find the
/// role by schema name (`dgkf.DirectionalGyro`, `dgkf.GnssVelocity`, `dgkf.Imu`, `dgkf.Truth`).
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct TopicsSection {
    /// DG topic.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dg: Option<String>,
    /// GNSS velocity topic.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gnss: Option<String>,
    /// IMU topic.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub imu: Option<String>,
    /// Truth topic.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<String>,
    /// GNSS fix topic (ROS `sensor_msgs/msg/NavSatFix`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gnss_fix: Option<String>,
    /// Static transforms topic (`tf2_msgs/msg/TFMessage`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tf_static: Option<String>,
}

impl TopicsSection {
    /// The reader's topic overrides.
    pub(super) fn topics(&self) -> dgkf_reader::Topics {
        dgkf_reader::Topics {
            dg: self.dg.clone(),
            gnss: self.gnss.clone(),
            imu: self.imu.clone(),
            truth: self.truth.clone(),
            gnss_fix: self.gnss_fix.clone(),
            tf_static: self.tf_static.clone(),
        }
    }
}
