//! Record bytes → samples: the native `dgkf.*` JSON channels and the ROS 2 CDR ones, each
//! checked (finite, in range) before it is used.

use dgkf_core::units::{wrap_heading_deg, NS_PER_S};
use dgkf_core::{DgReading, EastChannel};
use serde::Deserialize;

use crate::attitude::{AttitudeFrame, AttitudeSample};
use crate::cdr;
use crate::cdr::Wire;
use crate::samples::{Bad, DgSample, GnssSample, ImuSample, Role, Sample, TruthSample};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Time {
    sec: i64,
    nsec: i64,
}

impl Time {
    fn ns(&self) -> std::result::Result<i64, Bad> {
        if !(0..NS_PER_S).contains(&self.nsec) {
            return Err(Bad::new(
                "out of range",
                format!("timestamp nsec {} outside 0..1e9", self.nsec),
            ));
        }
        self.sec
            .checked_mul(NS_PER_S)
            .and_then(|s| s.checked_add(self.nsec))
            .ok_or_else(|| Bad::new("out of range", format!("timestamp sec {}", self.sec)))
    }
}

#[derive(Deserialize)]
struct DgJson {
    timestamp: Time,
    heading_deg: f64,
    accel_mps2: f64,
    velocity_mps: f64,
    #[serde(default)]
    control: Option<ControlJson>,
    #[serde(default)]
    accel_east_mps2: Option<f64>,
    #[serde(default)]
    velocity_east_mps: Option<f64>,
}

#[derive(Deserialize, Default)]
struct ControlJson {
    #[serde(default)]
    beta_radps: f64,
    #[serde(default)]
    gamma_radps: f64,
    #[serde(default)]
    velocity_mps2: f64,
}

#[derive(Deserialize)]
struct GnssJson {
    timestamp: Time,
    latitude_deg: f64,
    #[serde(default)]
    longitude_deg: f64,
    #[serde(default)]
    altitude_m: f64,
    velocity_north_mps: f64,
    velocity_east_mps: f64,
    #[serde(default)]
    velocity_up_mps: f64,
    #[serde(default)]
    velocity_sigma_mps: Option<f64>,
    #[serde(default)]
    position_sigma_m: Option<f64>,
}

#[derive(Deserialize)]
struct TruthJson {
    timestamp: Time,
    heading_deg: f64,
    #[serde(default)]
    x: Vec<f64>,
}

/// Largest plausible vehicle speed, m/s: faster GNSS records are rejected.
pub const MAX_SPEED_MPS: f64 = 300.0;

pub(crate) fn finite(values: &[f64]) -> std::result::Result<(), Bad> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Bad::new("not finite", "a value is NaN or infinite"))
    }
}

#[derive(Deserialize)]
struct Xyz {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Deserialize)]
struct ImuJson {
    timestamp: Time,
    angular_velocity: Xyz,
    linear_acceleration: Xyz,
}

/// What a ROS 2 CDR message decodes to.
#[derive(Clone, Debug, PartialEq)]
pub enum Ros {
    /// A sample of its own.
    Sample(Sample),
    /// GNSS velocity that still needs a position from the latest fix.
    Velocity(RosVelocity),
    /// A GNSS fix.
    Fix(crate::cdr::RosFix),
    /// Static transforms.
    Tf(Vec<crate::cdr::RosTransform>),
    /// An IMU sample, the orientation its message carries (if any) and its `header.frame_id`.
    Imu(ImuSample, Option<AttitudeSample>, String),
}

fn cdr_bad(wire: Wire, e: crate::cdr::CdrError) -> Bad {
    let (truncated, invalid) = match wire {
        Wire::Cdr => ("truncated cdr", "invalid cdr"),
        Wire::Ros1 => ("truncated ros1", "invalid ros1"),
    };
    match e {
        crate::cdr::CdrError::Truncated { .. } => Bad::new(truncated, e.to_string()),
        crate::cdr::CdrError::BadNanosec(_) => Bad::new("out of range", e.to_string()),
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
    pub fn at_fix(&self, fix: &crate::cdr::RosFix) -> GnssSample {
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
/// (`orientation_covariance[0] >= 0`, a finite quaternion of non-zero norm; [`crate::attitude`]).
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

/// How a channel's messages are decoded, chosen once from its schema.
#[derive(Clone, Debug)]
pub enum ChannelDecoder {
    /// By the channel's role: native JSON, or the fixed ROS 2 layouts ([`decode_ros`]).
    ByRole,
    /// `geometry_msgs/msg/TwistStamped` ([`decode_twist_stamped`]).
    TwistStamped,
    /// A px4_msgs type, by the layout in the channel's schema text.
    Px4(Box<crate::px4::Px4Decoder>),
}

impl ChannelDecoder {
    /// The decoder for a channel with `schema` (an error when a px4 schema cannot be used).
    pub fn for_schema(
        schema: Option<&mcap::Schema<'_>>,
    ) -> std::result::Result<ChannelDecoder, crate::ros2msg::SchemaError> {
        Ok(match schema {
            Some(s) if crate::px4::is_px4(&s.name) => ChannelDecoder::Px4(Box::new(
                crate::px4::Px4Decoder::new(&s.name, &s.encoding, &s.data)?,
            )),
            Some(s)
                if crate::samples::ros2_schema_name(&s.name)
                    == crate::samples::schema::ROS_TWIST_STAMPED =>
            {
                ChannelDecoder::TwistStamped
            }
            _ => ChannelDecoder::ByRole,
        })
    }

    /// Decodes one message of `role` in `encoding` (`cdr` is ROS 2, `ros1` ROS 1, anything
    /// else native JSON, which rejects encodings other than `json`).
    pub fn decode(&self, role: Role, encoding: &str, data: &[u8]) -> std::result::Result<Ros, Bad> {
        match (self, Wire::of_encoding(encoding)) {
            (ChannelDecoder::ByRole, Some(wire)) => decode_ros_in(role, wire, data),
            (ChannelDecoder::ByRole, None) => decode(role, encoding, data).map(Ros::Sample),
            (ChannelDecoder::TwistStamped, Some(wire)) => decode_twist_stamped(wire, data),
            (ChannelDecoder::Px4(d), Some(Wire::Cdr)) => d.sample(data).map(Ros::Sample),
            (ChannelDecoder::Px4(_), Some(Wire::Ros1)) | (_, None) => Err(Bad::new(
                "unsupported encoding",
                format!("message encoding `{encoding}` (expected cdr)"),
            )),
        }
    }
}

/// Decodes one native JSON message of a known role.
pub fn decode(role: Role, encoding: &str, data: &[u8]) -> std::result::Result<Sample, Bad> {
    if encoding != "json" {
        return Err(Bad::new(
            "unsupported encoding",
            format!(
                "message encoding `{encoding}` is not supported for {} (expected json)",
                role.schema()
            ),
        ));
    }
    match role {
        Role::Dg => dg(data).map(Sample::Dg),
        Role::Gnss => gnss(data).map(Sample::Gnss),
        Role::Truth => truth(data).map(Sample::Truth),
        Role::Imu => imu(data).map(Sample::Imu),
        Role::GnssFix | Role::Tf | Role::Attitude => Err(Bad::new(
            "unsupported encoding",
            format!("{} is read from ROS 2 CDR only", role.schema()),
        )),
    }
}

/// The JSON message of `role` (`invalid json` when it does not parse as one).
fn json<'a, T: Deserialize<'a>>(role: Role, data: &'a [u8]) -> std::result::Result<T, Bad> {
    serde_json::from_slice(data).map_err(|e| {
        // ROS 2 CDR starts with its encapsulation header: say so, not where the JSON broke.
        if data.starts_with(&[0x00, 0x01, 0x00, 0x00]) {
            Bad::new(
                "ROS 2 CDR bytes, not json",
                format!(
                    "{}: the bytes start with CDR's encapsulation header 00 01 00 00, but the channel's message encoding says json",
                    role.schema()
                ),
            )
        } else {
            Bad::new("invalid json", format!("{}: {e}", role.schema()))
        }
    })
}

/// A native directional-gyro record: finite, the east channel whole or absent.
fn dg(data: &[u8]) -> std::result::Result<DgSample, Bad> {
    let m: DgJson = json(Role::Dg, data)?;
    let c = m.control.unwrap_or_default();
    finite(&[
        m.heading_deg,
        m.accel_mps2,
        m.velocity_mps,
        c.beta_radps,
        c.gamma_radps,
        c.velocity_mps2,
        m.accel_east_mps2.unwrap_or(0.0),
        m.velocity_east_mps.unwrap_or(0.0),
    ])?;
    let east = match (m.accel_east_mps2, m.velocity_east_mps) {
        (Some(accel_mps2), Some(velocity_mps)) => Some(EastChannel {
            accel_mps2,
            velocity_mps,
        }),
        (None, None) => None,
        _ => {
            return Err(Bad::new(
                "incomplete east channel",
                "accel_east_mps2 and velocity_east_mps must come together".to_string(),
            ))
        }
    };
    Ok(DgSample {
        time_ns: m.timestamp.ns()?,
        dg: DgReading {
            heading_deg: wrap_heading_deg(m.heading_deg),
            accel_mps2: m.accel_mps2,
            velocity_mps: m.velocity_mps,
            control: [c.beta_radps, c.gamma_radps, c.velocity_mps2],
            east,
        },
    })
}

/// A GNSS position in range (latitude within ±90°, longitude within ±360°) and a horizontal
/// speed up to [`MAX_SPEED_MPS`].
pub(crate) fn plausible(
    latitude_deg: f64,
    longitude_deg: f64,
    north_mps: f64,
    east_mps: f64,
) -> std::result::Result<(), Bad> {
    if latitude_deg.abs() > 90.0 || longitude_deg.abs() > 360.0 {
        return Err(Bad::new(
            "out of range",
            format!("latitude {latitude_deg} deg, longitude {longitude_deg} deg"),
        ));
    }
    let speed = north_mps.hypot(east_mps);
    if speed > MAX_SPEED_MPS {
        return Err(Bad::new(
            "out of range",
            format!("speed {speed:.1} m/s above {MAX_SPEED_MPS} m/s"),
        ));
    }
    Ok(())
}

/// A native GNSS velocity record: finite, in range, with positive sigmas when it has them.
fn gnss(data: &[u8]) -> std::result::Result<GnssSample, Bad> {
    let m: GnssJson = json(Role::Gnss, data)?;
    finite(&[
        m.latitude_deg,
        m.longitude_deg,
        m.altitude_m,
        m.velocity_north_mps,
        m.velocity_east_mps,
        m.velocity_up_mps,
        m.velocity_sigma_mps.unwrap_or(1.0),
    ])?;
    plausible(
        m.latitude_deg,
        m.longitude_deg,
        m.velocity_north_mps,
        m.velocity_east_mps,
    )?;
    for (key, v) in [
        ("velocity_sigma_mps", m.velocity_sigma_mps),
        ("position_sigma_m", m.position_sigma_m),
    ] {
        if let Some(s) = v {
            if !(s.is_finite() && s > 0.0) {
                return Err(Bad::new(
                    "out of range",
                    format!("{key} {s} is not positive"),
                ));
            }
        }
    }
    Ok(GnssSample {
        time_ns: m.timestamp.ns()?,
        latitude_deg: m.latitude_deg,
        longitude_deg: m.longitude_deg,
        altitude_m: m.altitude_m,
        velocity_north_mps: m.velocity_north_mps,
        velocity_east_mps: m.velocity_east_mps,
        velocity_up_mps: m.velocity_up_mps,
        velocity_sigma_mps: m.velocity_sigma_mps,
        position_sigma_m: m.position_sigma_m,
    })
}

/// A native truth record: finite, with 0, 9 or 15 states.
fn truth(data: &[u8]) -> std::result::Result<TruthSample, Bad> {
    let m: TruthJson = json(Role::Truth, data)?;
    if !matches!(m.x.len(), 0 | 9 | 15) {
        return Err(Bad::new(
            "invalid json",
            format!("dgkf.Truth: x has {} numbers, expected 9 or 15", m.x.len()),
        ));
    }
    finite(&m.x)?;
    finite(&[m.heading_deg])?;
    let mut x = [0.0; 15];
    x[..m.x.len()].copy_from_slice(&m.x);
    Ok(TruthSample {
        time_ns: m.timestamp.ns()?,
        heading_deg: m.heading_deg,
        x,
        states: m.x.len(),
    })
}

/// A native IMU sample: finite.
fn imu(data: &[u8]) -> std::result::Result<ImuSample, Bad> {
    let m: ImuJson = json(Role::Imu, data)?;
    let w = [
        m.angular_velocity.x,
        m.angular_velocity.y,
        m.angular_velocity.z,
    ];
    let f = [
        m.linear_acceleration.x,
        m.linear_acceleration.y,
        m.linear_acceleration.z,
    ];
    finite(&w)?;
    finite(&f)?;
    Ok(ImuSample {
        time_ns: m.timestamp.ns()?,
        angular_velocity_radps: w,
        linear_acceleration_mps2: f,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_dg_with_and_without_control() {
        let d = br#"{"timestamp":{"sec":1,"nsec":500},"heading_deg":-10.0,"accel_mps2":0.1,"velocity_mps":3.0}"#;
        let Sample::Dg(s) = decode(Role::Dg, "json", d).unwrap() else {
            panic!()
        };
        assert_eq!(s.time_ns, 1_000_000_500);
        assert_eq!(s.dg.heading_deg, 350.0);
        assert_eq!(s.dg.control, [0.0; 3]);
        let d = br#"{"timestamp":{"sec":1,"nsec":0},"heading_deg":10,"accel_mps2":0,"velocity_mps":3,"control":{"beta_radps":1e-5,"gamma_radps":2e-5,"velocity_mps2":3e-3}}"#;
        let Sample::Dg(s) = decode(Role::Dg, "json", d).unwrap() else {
            panic!()
        };
        assert_eq!(s.dg.control, [1e-5, 2e-5, 3e-3]);
    }

    #[test]
    fn rejects_bad_gnss() {
        let ok = br#"{"timestamp":{"sec":1,"nsec":0},"latitude_deg":50,"longitude_deg":30,"altitude_m":0,"velocity_north_mps":1,"velocity_east_mps":2,"velocity_up_mps":0}"#;
        assert!(decode(Role::Gnss, "json", ok).is_ok());
        let fast = br#"{"timestamp":{"sec":1,"nsec":0},"latitude_deg":50,"velocity_north_mps":400,"velocity_east_mps":2}"#;
        assert!(decode(Role::Gnss, "json", fast)
            .unwrap_err()
            .detail
            .contains("speed"));
        let lat = br#"{"timestamp":{"sec":1,"nsec":0},"latitude_deg":91,"velocity_north_mps":4,"velocity_east_mps":2}"#;
        assert_eq!(
            decode(Role::Gnss, "json", lat).unwrap_err().kind,
            "out of range"
        );
        let wrong = br#"{"timestamp":{"sec":1,"nsec":0},"latitude_deg":"x","velocity_north_mps":4,"velocity_east_mps":2}"#;
        assert_eq!(
            decode(Role::Gnss, "json", wrong).unwrap_err().kind,
            "invalid json"
        );
        let huge = br#"{"timestamp":{"sec":1,"nsec":0},"latitude_deg":1e999,"velocity_north_mps":4,"velocity_east_mps":2}"#;
        assert!(decode(Role::Gnss, "json", huge).is_err());
        assert_eq!(
            decode(Role::Gnss, "cdr", ok).unwrap_err().kind,
            "unsupported encoding"
        );
    }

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
