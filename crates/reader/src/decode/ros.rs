//! ROS messages (ROS 2 CDR, or ROS 1) of the fixed layouts in [`crate::decode::cdr`] → samples,
//! velocities still to be positioned, fixes and transforms, each checked (finite, in range,
//! stamped) before it is used.

use crate::decode::cdr;
use crate::decode::cdr::Wire;
use crate::decode::check::{finite, MAX_SPEED_MPS};
use crate::samples::{AttitudeFrame, AttitudeSample, Bad, GnssSample, ImuSample, Role, Sample};

/// What a ROS 2 CDR message decodes to.
#[derive(Clone, Debug, PartialEq)]
pub enum Ros {
    /// A sample of its own.
    Sample(Sample),
    /// GNSS velocity that still needs a position from the latest fix.
    Velocity(RosVelocity),
    /// A GNSS fix.
    Fix(crate::decode::cdr::RosFix),
    /// Static transforms.
    Tf(Vec<crate::decode::cdr::RosTransform>),
    /// An IMU sample, the orientation its message carries (if any) and its `header.frame_id`.
    Imu(ImuSample, Option<AttitudeSample>, String),
}

fn cdr_bad(wire: Wire, e: crate::decode::cdr::CdrError) -> Bad {
    let (truncated, invalid) = match wire {
        Wire::Cdr => ("truncated cdr", "invalid cdr"),
        Wire::Ros1 => ("truncated ros1", "invalid ros1"),
    };
    match e {
        crate::decode::cdr::CdrError::Truncated { .. } => Bad::new(truncated, e.to_string()),
        crate::decode::cdr::CdrError::BadNanosec(_) => Bad::new("out of range", e.to_string()),
        _ => Bad::new(invalid, e.to_string()),
    }
}

/// Decodes one ROS 2 CDR message of a known role.
pub fn decode_ros(role: Role, data: &[u8]) -> std::result::Result<Ros, Bad> {
    decode_ros_in(role, Wire::Cdr, data)
}

/// Decodes one ROS message of a known role in `wire` (ROS 2 CDR or ROS 1).
pub fn decode_ros_in(role: Role, wire: Wire, data: &[u8]) -> std::result::Result<Ros, Bad> {
    match role {
        Role::Gnss => ros_velocity(
            cdr::twist_with_covariance_stamped_in(wire, data).map_err(|e| cdr_bad(wire, e))?,
        ),
        Role::GnssFix => ros_fix(wire, data),
        Role::Imu => ros_imu(wire, data),
        Role::Tf => Ok(Ros::Tf(
            cdr::tf_message_in(wire, data).map_err(|e| cdr_bad(wire, e))?,
        )),
        Role::Dg | Role::Truth | Role::Attitude => Err(Bad::new(
            "unsupported encoding",
            format!("{} has no ROS 2 form dgkf reads by role", role.schema()),
        )),
    }
}

/// Decodes one `geometry_msgs/msg/TwistStamped` (a GNSS velocity in ENU without a
/// covariance: its sigma is the configured default).
pub fn decode_twist_stamped(wire: Wire, data: &[u8]) -> std::result::Result<Ros, Bad> {
    ros_velocity(cdr::twist_stamped_in(wire, data).map_err(|e| cdr_bad(wire, e))?)
}

/// A ROS header stamp that is a time: exactly 0 is a message its driver never stamped.
fn stamped(stamp_ns: i64) -> std::result::Result<(), Bad> {
    if stamp_ns == 0 {
        return Err(Bad::new(
            "zero stamp",
            "header stamp 0 (the driver did not stamp the message)",
        ));
    }
    Ok(())
}

/// A ROS GNSS velocity (ENU), still without a position (that comes from the fixes).
fn ros_velocity(t: cdr::RosTwist) -> std::result::Result<Ros, Bad> {
    stamped(t.stamp_ns)?;
    finite(&t.linear)?;
    let (ve, vn) = (t.linear[0], t.linear[1]);
    let speed = ve.hypot(vn);
    if speed > MAX_SPEED_MPS {
        return Err(Bad::new(
            "out of range",
            format!("speed {speed:.1} m/s above {MAX_SPEED_MPS} m/s"),
        ));
    }
    // The north variance sets the y2 noise; non-positive means "unknown".
    let var_n = t.covariance[7];
    Ok(Ros::Velocity(RosVelocity {
        time_ns: t.stamp_ns,
        velocity_north_mps: vn,
        velocity_east_mps: ve,
        velocity_up_mps: t.linear[2],
        velocity_sigma_mps: (var_n.is_finite() && var_n > 0.0).then(|| var_n.sqrt()),
    }))
}

/// A ROS GNSS velocity (ENU twist), which has no position of its own: the latest NavSatFix
/// gives it one ([`RosVelocity::at_fix`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RosVelocity {
    /// Sensor time, ns.
    pub time_ns: i64,
    /// North velocity, m/s.
    pub velocity_north_mps: f64,
    /// East velocity, m/s.
    pub velocity_east_mps: f64,
    /// Up velocity, m/s.
    pub velocity_up_mps: f64,
    /// The record's own velocity sigma, m/s, if its covariance gives one.
    pub velocity_sigma_mps: Option<f64>,
}

impl RosVelocity {
    /// The GNSS sample of this velocity at `fix`'s position (not yet a position measurement).
    pub fn at_fix(&self, fix: &crate::decode::cdr::RosFix) -> GnssSample {
        GnssSample {
            time_ns: self.time_ns,
            latitude_deg: fix.latitude_deg,
            longitude_deg: fix.longitude_deg,
            altitude_m: fix.altitude_m,
            velocity_north_mps: self.velocity_north_mps,
            velocity_east_mps: self.velocity_east_mps,
            velocity_up_mps: self.velocity_up_mps,
            velocity_sigma_mps: self.velocity_sigma_mps,
            position_sigma_m: None,
        }
    }
}

/// A ROS GNSS fix: one with a fix (status not negative) at a position in range (latitude
/// within ±90°, longitude within ±180°, as `sensor_msgs/NavSatFix` defines them) that is not
/// exactly (0, 0), the placeholder receivers and drivers publish before a fix.
fn ros_fix(wire: Wire, data: &[u8]) -> std::result::Result<Ros, Bad> {
    let f = cdr::nav_sat_fix_in(wire, data).map_err(|e| cdr_bad(wire, e))?;
    stamped(f.stamp_ns)?;
    finite(&[f.latitude_deg, f.longitude_deg, f.altitude_m])?;
    if f.status < 0 {
        return Err(Bad::new(NO_FIX, format!("NavSatFix status {}", f.status)));
    }
    if f.latitude_deg.abs() > 90.0 || f.longitude_deg.abs() > 180.0 {
        return Err(Bad::new(
            "out of range",
            format!(
                "latitude {} deg, longitude {} deg",
                f.latitude_deg, f.longitude_deg
            ),
        ));
    }
    if f.latitude_deg == 0.0 && f.longitude_deg == 0.0 {
        return Err(Bad::new(
            NO_FIX,
            "NavSatFix at latitude 0, longitude 0 (a placeholder, not a position)",
        ));
    }
    Ok(Ros::Fix(f))
}

/// The skip reason of a NavSatFix without a fix, and of the GNSS velocities recorded then.
pub const NO_FIX: &str = "no fix";

/// A ROS IMU sample.
fn ros_imu(wire: Wire, data: &[u8]) -> std::result::Result<Ros, Bad> {
    let m = cdr::imu_in(wire, data).map_err(|e| cdr_bad(wire, e))?;
    stamped(m.stamp_ns)?;
    finite(&m.angular_velocity)?;
    finite(&m.linear_acceleration)?;
    let imu = ImuSample {
        time_ns: m.stamp_ns,
        angular_velocity_radps: m.angular_velocity,
        linear_acceleration_mps2: m.linear_acceleration,
    };
    let orientation = imu_orientation(&m);
    Ok(Ros::Imu(imu, orientation, m.frame_id))
}

/// The orientation a `sensor_msgs/msg/Imu` carries, when its driver filled it in
/// (`orientation_covariance[0] >= 0`, a finite quaternion of non-zero norm; [`crate::samples::attitude`]).
/// The identity with an all-zero covariance is what a driver that fills neither leaves: not an
/// orientation.
fn imu_orientation(m: &cdr::RosImu) -> Option<AttitudeSample> {
    let c0 = m.orientation_covariance[0];
    if c0.is_nan() || c0 < 0.0 {
        return None;
    }
    let [x, y, z, w] = m.orientation_xyzw;
    if [x, y, z, w] == [0.0, 0.0, 0.0, 1.0] && m.orientation_covariance.iter().all(|&c| c == 0.0) {
        return None;
    }
    AttitudeSample::new(m.stamp_ns, [w, x, y, z], AttitudeFrame::ImuToEnu)
}
#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn an_imu_orientation_is_an_attitude_only_when_its_covariance_says_so() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let imu = |cov0: f64, q: [f64; 4]| cdr::RosImu {
            stamp_ns: 7,
            frame_id: "imu".into(),
            angular_velocity: [0.0; 3],
            linear_acceleration: [0.0, 0.0, 9.8],
            orientation_xyzw: q,
            orientation_covariance: [cov0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        // 90° about ENU's up: the x axis points north, heading 0.
        let a = imu_orientation(&imu(0.0, [0.0, 0.0, h, h])).unwrap();
        assert_eq!((a.time_ns, a.frame), (7, AttitudeFrame::ImuToEnu));
        let north = dgkf_core::units::heading_difference_deg(a.heading_deg(None).unwrap(), 0.0);
        assert!(north.abs() < 1e-9, "{a:?}");
        assert!(imu_orientation(&imu(0.01, [0.0, 0.0, h, h])).is_some());
        // REP 145's −1: no orientation; NaN, a zero or a non-finite quaternion neither.
        assert_eq!(imu_orientation(&imu(-1.0, [0.0, 0.0, h, h])), None);
        assert_eq!(imu_orientation(&imu(f64::NAN, [0.0, 0.0, h, h])), None);
        assert_eq!(imu_orientation(&imu(0.0, [0.0; 4])), None);
        assert_eq!(imu_orientation(&imu(0.0, [f64::NAN, 0.0, 0.0, 1.0])), None);
        // The identity with an all-zero covariance: a driver that filled neither.
        assert_eq!(imu_orientation(&imu(0.0, [0.0, 0.0, 0.0, 1.0])), None);
        assert!(imu_orientation(&imu(0.01, [0.0, 0.0, 0.0, 1.0])).is_some());
    }
}
