//! JSON schemas of every channel dgkf writes. The `foxglove.*` ones are Foxglove's published
//! schemas copied verbatim (see `schemas/foxglove/README.md`).

/// `dgkf.Heading`.
pub const HEADING: &str = include_str!("../schemas/dgkf/Heading.json");
/// `dgkf.ErrorState`.
pub const ERROR_STATE: &str = include_str!("../schemas/dgkf/ErrorState.json");
/// `dgkf.Innovation`.
pub const INNOVATION: &str = include_str!("../schemas/dgkf/Innovation.json");
/// `dgkf.DirectionalGyro` (input; written by the simulator).
pub const DIRECTIONAL_GYRO: &str = include_str!("../schemas/dgkf/DirectionalGyro.json");
/// `dgkf.GnssVelocity` (input; written by the simulator).
pub const GNSS_VELOCITY: &str = include_str!("../schemas/dgkf/GnssVelocity.json");
/// `dgkf.Imu` (input; written by the simulator).
pub const IMU: &str = include_str!("../schemas/dgkf/Imu.json");
/// `dgkf.Truth` (simulator).
pub const TRUTH: &str = include_str!("../schemas/dgkf/Truth.json");
/// `foxglove.LocationFix`.
pub const LOCATION_FIX: &str = include_str!("../schemas/foxglove/LocationFix.json");
/// `foxglove.PoseInFrame`.
pub const POSE_IN_FRAME: &str = include_str!("../schemas/foxglove/PoseInFrame.json");
/// `foxglove.Log`.
pub const LOG: &str = include_str!("../schemas/foxglove/Log.json");
/// `foxglove.FrameTransform`.
pub const FRAME_TRANSFORM: &str = include_str!("../schemas/foxglove/FrameTransform.json");

/// All schemas by name.
pub const ALL: [(&str, &str); 11] = [
    ("dgkf.Heading", HEADING),
    ("dgkf.ErrorState", ERROR_STATE),
    ("dgkf.Innovation", INNOVATION),
    ("dgkf.DirectionalGyro", DIRECTIONAL_GYRO),
    ("dgkf.GnssVelocity", GNSS_VELOCITY),
    ("dgkf.Imu", IMU),
    ("dgkf.Truth", TRUTH),
    ("foxglove.LocationFix", LOCATION_FIX),
    ("foxglove.PoseInFrame", POSE_IN_FRAME),
    ("foxglove.Log", LOG),
    ("foxglove.FrameTransform", FRAME_TRANSFORM),
];

/// The schema text for `name`.
pub fn by_name(name: &str) -> Option<&'static str> {
    ALL.iter().find(|(n, _)| *n == name).map(|(_, s)| *s)
}

/// ROS 2 message definitions (`ros2msg`) of the ROS channels the simulator writes.
pub const ROS2: [(&str, &str); 4] = [
    (
        "sensor_msgs/msg/Imu",
        include_str!("../schemas/ros2/sensor_msgs_msg_Imu.msg"),
    ),
    (
        "sensor_msgs/msg/NavSatFix",
        include_str!("../schemas/ros2/sensor_msgs_msg_NavSatFix.msg"),
    ),
    (
        "geometry_msgs/msg/TwistWithCovarianceStamped",
        include_str!("../schemas/ros2/geometry_msgs_msg_TwistWithCovarianceStamped.msg"),
    ),
    (
        "tf2_msgs/msg/TFMessage",
        include_str!("../schemas/ros2/tf2_msgs_msg_TFMessage.msg"),
    ),
];

#[cfg(test)]
mod tests {
    #[test]
    fn every_schema_parses_and_is_titled_by_its_name() {
        for (name, text) in super::ALL {
            let v: serde_json::Value = serde_json::from_str(text).unwrap();
            assert_eq!(v["title"], name);
        }
    }
}
