//! The roles channels have, the schema names that give them (the native ones, ROS's and
//! px4's) and the `[topics]` overrides that assign them.

use std::collections::BTreeMap;

/// Schema names of the native channels.
pub mod schema {
    /// Hardware directional gyro.
    pub const DG: &str = "dgkf.DirectionalGyro";
    /// GNSS velocity.
    pub const GNSS: &str = "dgkf.GnssVelocity";
    /// Strapdown IMU.
    pub const IMU: &str = "dgkf.Imu";
    /// Simulator truth.
    pub const TRUTH: &str = "dgkf.Truth";
    /// ROS 2 GNSS velocity (ENU).
    pub const ROS_TWIST: &str = "geometry_msgs/msg/TwistWithCovarianceStamped";
    /// ROS 2 GNSS fix.
    pub const ROS_FIX: &str = "sensor_msgs/msg/NavSatFix";
    /// ROS 2 IMU.
    pub const ROS_IMU: &str = "sensor_msgs/msg/Imu";
    /// ROS 2 transforms (`/tf_static`).
    pub const ROS_TF: &str = "tf2_msgs/msg/TFMessage";
    /// ROS 2 twist without covariance: a GNSS velocity (ENU) only on a GNSS topic
    /// ([`super::is_gnss_topic`]), as mavros publishes `/mavros/global_position/raw/gps_vel`.
    pub const ROS_TWIST_STAMPED: &str = "geometry_msgs/msg/TwistStamped";
    /// px4 IMU.
    pub const PX4_IMU: &str = "px4_msgs/msg/SensorCombined";
    /// px4 GNSS (v1.14 on).
    pub const PX4_GPS: &str = "px4_msgs/msg/SensorGps";
    /// px4 GNSS (older versions).
    pub const PX4_GPS_OLD: &str = "px4_msgs/msg/VehicleGpsPosition";
    /// px4 on-board attitude estimate.
    pub const PX4_ATTITUDE: &str = "px4_msgs/msg/VehicleAttitude";
}

/// A schema name as ROS 2 spells it: ROS 1's `pkg/Type` (a bag converted to MCAP keeps them,
/// with `ros1msg` schemas) is `pkg/msg/Type`, and ROS 1's `tf/tfMessage` (the same layout) is
/// `tf2_msgs/msg/TFMessage`; other names are as they are.
pub fn ros2_schema_name(name: &str) -> std::borrow::Cow<'_, str> {
    match name.split('/').collect::<Vec<_>>()[..] {
        ["tf", "tfMessage"] => schema::ROS_TF.into(),
        [package, ty] if !package.is_empty() && !ty.is_empty() => {
            format!("{package}/msg/{ty}").into()
        }
        _ => name.into(),
    }
}

/// Is `topic` a GNSS one by its name (it contains `gps`, `gnss` or `fix`, in any case)? A
/// `geometry_msgs/msg/TwistStamped` is the GNSS velocity only on such a topic (or on the
/// configured `[topics] gnss`): other twists (commands, the autopilot's own velocity) are not.
pub fn is_gnss_topic(topic: &str) -> bool {
    let t = topic.to_ascii_lowercase();
    ["gps", "gnss", "fix"].iter().any(|w| t.contains(w))
}

/// What a channel is used for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Role {
    /// Directional-gyro records.
    Dg,
    /// GNSS velocity.
    Gnss,
    /// Strapdown IMU samples (recognised, not yet processed).
    Imu,
    /// Simulator truth.
    Truth,
    /// GNSS position (ROS NavSatFix): gives GNSS velocity records their position.
    GnssFix,
    /// Static transforms (ROS `/tf_static`).
    Tf,
    /// The flight stack's own attitude estimate (px4 VehicleAttitude), a reference only.
    Attitude,
}

/// Every role, in the order channels are matched against them.
pub const ROLES: [Role; 7] = [
    Role::Dg,
    Role::Gnss,
    Role::Imu,
    Role::Truth,
    Role::GnssFix,
    Role::Tf,
    Role::Attitude,
];

impl Role {
    /// Lower-case name used in messages and reports.
    pub fn name(self) -> &'static str {
        match self {
            Role::Dg => "dg",
            Role::Gnss => "gnss",
            Role::Imu => "imu",
            Role::Truth => "truth",
            Role::GnssFix => "gnss_fix",
            Role::Tf => "tf",
            Role::Attitude => "attitude",
        }
    }
    /// The `[topics]` key that names the role's topic (None: the first channel has it).
    pub fn topics_key(self) -> Option<&'static str> {
        match self {
            Role::Dg => Some("dg"),
            Role::Gnss => Some("gnss"),
            Role::Imu => Some("imu"),
            Role::Truth => Some("truth"),
            Role::GnssFix => Some("gnss_fix"),
            Role::Tf => Some("tf_static"),
            Role::Attitude => None,
        }
    }
    /// The role in words.
    pub fn what(self) -> &'static str {
        match self {
            Role::Dg => "directional gyro",
            Role::Gnss => "GNSS velocity",
            Role::Imu => "IMU",
            Role::Truth => "truth",
            Role::GnssFix => "GNSS fix",
            Role::Tf => "static transforms",
            Role::Attitude => "on-board attitude",
        }
    }
    /// The schema name that identifies the role (the native one where there are two).
    pub fn schema(self) -> &'static str {
        self.schemas()[0]
    }
    /// Every schema name that identifies the role.
    pub fn schemas(self) -> &'static [&'static str] {
        match self {
            Role::Dg => &[schema::DG],
            Role::Gnss => &[
                schema::GNSS,
                schema::ROS_TWIST,
                schema::ROS_TWIST_STAMPED,
                schema::PX4_GPS,
                schema::PX4_GPS_OLD,
            ],
            Role::Imu => &[schema::IMU, schema::ROS_IMU, schema::PX4_IMU],
            Role::Truth => &[schema::TRUTH],
            Role::GnssFix => &[schema::ROS_FIX],
            Role::Tf => &[schema::ROS_TF],
            Role::Attitude => &[schema::PX4_ATTITUDE],
        }
    }
}

/// Topic overrides: `None` finds the role by schema name (the first channel with it wins).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Topics {
    /// Topic of the directional gyro.
    pub dg: Option<String>,
    /// Topic of the GNSS velocity.
    pub gnss: Option<String>,
    /// Topic of the IMU.
    pub imu: Option<String>,
    /// Topic of the truth channel.
    pub truth: Option<String>,
    /// Topic of the GNSS fixes (ROS NavSatFix).
    pub gnss_fix: Option<String>,
    /// Topic of the static transforms (tf2_msgs TFMessage).
    pub tf_static: Option<String>,
}

/// Gives channels their roles: by configured topic, else by schema name. A second channel
/// with the schema of a role that has a `[topics]` key ([`Role::topics_key`]) is a rival
/// ([`RoleFinder::rival`]: which one is meant cannot be told); for the other roles the first
/// channel wins. `tf2_msgs/msg/TFMessage` is the static transforms only on a topic ending in
/// `tf_static` (`/tf` holds moving frames).
#[derive(Clone, Debug, Default)]
pub struct RoleFinder {
    topics: Topics,
    claimed: BTreeMap<Role, (String, String)>,
    topics_claimed: BTreeMap<Role, String>,
    rival: Option<Rival>,
}

/// Two channels for one role (see [`RoleFinder`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rival {
    /// The role.
    pub role: Role,
    /// The first channel's topic and schema.
    pub first: (String, String),
    /// The second's.
    pub second: (String, String),
}

impl RoleFinder {
    /// A finder with these overrides.
    pub fn new(topics: Topics) -> Self {
        RoleFinder {
            topics,
            ..RoleFinder::default()
        }
    }

    /// The role of a newly seen channel (call once per channel). A TwistStamped channel has
    /// the GNSS role by schema only on a GNSS topic ([`is_gnss_topic`]).
    pub fn assign(&mut self, topic: &str, schema_name: &str) -> Option<Role> {
        let by_schema = |r: Role| {
            r.schemas().contains(&schema_name)
                && (schema_name != schema::ROS_TWIST_STAMPED || is_gnss_topic(topic))
                && (schema_name != schema::ROS_TF || topic.ends_with("tf_static"))
        };
        // A `[topics]` key naming the topic wins over another role's schema.
        // Several channels on the static transforms' topic (several publishers, or
        // types) are one stream, as tf2 reads them.
        let same_topic =
            |r: Role| r == Role::Tf && self.claimed.get(&r).is_some_and(|(t, _)| t == topic);
        let role = ROLES
            .into_iter()
            .find(|&r| self.topics.get(r) == Some(topic))
            .or_else(|| {
                ROLES.into_iter().find(|&r| {
                    self.topics.get(r).is_none()
                        && by_schema(r)
                        && (!self.claimed.contains_key(&r) || same_topic(r))
                })
            });
        let Some(role) = role else {
            if let Some(r) = ROLES
                .into_iter()
                .find(|&r| r.topics_key().is_some() && self.topics.get(r).is_none() && by_schema(r))
            {
                if let (None, Some(first)) = (&self.rival, self.claimed.get(&r)) {
                    self.rival = Some(Rival {
                        role: r,
                        first: first.clone(),
                        second: (topic.to_string(), schema_name.to_string()),
                    });
                }
            }
            return None;
        };
        self.claimed
            .insert(role, (topic.to_string(), schema_name.to_string()));
        self.topics_claimed.insert(role, topic.to_string());
        Some(role)
    }

    /// The topic that has each role.
    pub fn claimed(&self) -> &BTreeMap<Role, String> {
        &self.topics_claimed
    }

    /// The first channel seen that could have a role another channel already has.
    pub fn rival(&self) -> Option<&Rival> {
        self.rival.as_ref()
    }
}

impl Topics {
    /// Could a channel of `topic` and `schema` (its name as written) take a role, whatever
    /// other channels have claimed?
    pub fn could_have_role(&self, topic: &str, schema: &str) -> bool {
        RoleFinder::new(self.clone())
            .assign(topic, &ros2_schema_name(schema))
            .is_some()
    }

    /// The topic configured for `role`, if any.
    pub fn get(&self, role: Role) -> Option<&str> {
        match role {
            Role::Dg => self.dg.as_deref(),
            Role::Gnss => self.gnss.as_deref(),
            Role::Imu => self.imu.as_deref(),
            Role::Truth => self.truth.as_deref(),
            Role::GnssFix => self.gnss_fix.as_deref(),
            Role::Tf => self.tf_static.as_deref(),
            Role::Attitude => None,
        }
    }
}
