//! The output message layouts (INTERFACES.md; Foxglove's for `foxglove.*`).

use dgkf_core::units::NS_PER_S;
use serde::Serialize;

/// Time as `{sec, nsec}` (Foxglove's convention).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Time {
    /// Seconds.
    pub sec: u32,
    /// Nanoseconds, 0..1e9.
    pub nsec: u32,
}

impl Time {
    /// From nanoseconds since the epoch (times before 1970 clamp to zero).
    pub fn from_ns(ns: i64) -> Time {
        let ns = ns.max(0);
        Time {
            sec: u32::try_from(ns / NS_PER_S).unwrap_or(u32::MAX),
            nsec: (ns % NS_PER_S) as u32,
        }
    }
}

/// `dgkf.Heading`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Heading {
    /// Epoch time.
    pub timestamp: Time,
    /// Corrected heading, deg clockwise from north in [0, 360).
    pub heading_deg: f64,
    /// One-sigma heading uncertainty, deg.
    pub heading_sigma_deg: f64,
    /// `heading_deg - heading_sigma_deg` (not wrapped), deg: the lower edge of a ±σ band.
    pub heading_minus_sigma_deg: f64,
    /// `heading_deg + heading_sigma_deg` (not wrapped), deg: the upper edge of a ±σ band.
    pub heading_plus_sigma_deg: f64,
    /// DG reading, deg.
    pub raw_heading_deg: f64,
    /// Estimated gamma, arcmin.
    pub gamma_arcmin: f64,
}

/// `dgkf.ErrorState`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ErrorState<'a> {
    /// Epoch time.
    pub timestamp: Time,
    /// State, SI.
    pub x: &'a [f64],
    /// Sigma, SI.
    pub sigma: &'a [f64],
}

/// `dgkf.Innovation`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Innovation<'a> {
    /// Epoch time.
    pub timestamp: Time,
    /// `y - H x⁻`.
    pub innovation: &'a [f64],
    /// Normalised innovation squared.
    pub nis: f64,
    /// Rejected by the gate.
    pub rejected: bool,
    /// The gate's NIS threshold (`null` when the gate is off).
    pub gate_nis: Option<f64>,
    /// Rejected at its epoch, then used late: the look-ahead gate found that the updates after
    /// it agreed with it (written only when true).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub reinstated: bool,
}

/// `foxglove.Vector3`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `foxglove.Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `foxglove.LocationFix`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LocationFix<'a> {
    /// Time.
    pub timestamp: Time,
    /// Frame.
    pub frame_id: &'a str,
    /// Latitude, deg.
    pub latitude: f64,
    /// Longitude, deg.
    pub longitude: f64,
    /// Altitude, m.
    pub altitude: f64,
    /// ENU position covariance, m², row-major.
    pub position_covariance: [f64; 9],
    /// `foxglove.PositionCovarianceType`: 0 unknown, 1 approximated, 2 diagonal known, 3 known.
    pub position_covariance_type: u8,
    /// Heading, rad clockwise from north.
    pub heading: f64,
    /// Velocity in ENU, m/s.
    pub velocity: Vector3,
}

/// `foxglove.Pose`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Pose {
    /// Position, m.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `foxglove.PoseInFrame`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PoseInFrame<'a> {
    /// Time.
    pub timestamp: Time,
    /// Frame.
    pub frame_id: &'a str,
    /// Pose.
    pub pose: Pose,
}

/// `foxglove.FrameTransform`: where the child frame is in the parent frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameTransform<'a> {
    /// Time.
    pub timestamp: Time,
    /// Parent frame (`enu`).
    pub parent_frame_id: &'a str,
    /// Child frame (`base_link`).
    pub child_frame_id: &'a str,
    /// The child's origin in the parent frame, m.
    pub translation: Vector3,
    /// The child's orientation in the parent frame.
    pub rotation: Quaternion,
}

/// `foxglove.Log`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Log<'a> {
    /// Time.
    pub timestamp: Time,
    /// `foxglove.LogLevel`: 1 debug, 2 info, 3 warning, 4 error, 5 fatal.
    pub level: u8,
    /// Text.
    pub message: &'a str,
    /// Process name.
    pub name: &'a str,
    /// File (the input log).
    pub file: &'a str,
    /// Line (0).
    pub line: u32,
}

/// Orientation in ENU of a vehicle whose heading is `heading_rad` clockwise from north:
/// a yaw of `π/2 - heading` counter-clockwise about up.
pub fn enu_orientation(heading_rad: f64) -> Quaternion {
    let yaw = std::f64::consts::FRAC_PI_2 - heading_rad;
    let (s, c) = (yaw / 2.0).sin_cos();
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_splits_ns() {
        assert_eq!(
            Time::from_ns(1_750_000_000_013_000_000),
            Time {
                sec: 1_750_000_000,
                nsec: 13_000_000
            }
        );
        assert_eq!(Time::from_ns(-5), Time { sec: 0, nsec: 0 });
    }

    #[test]
    fn heading_east_faces_enu_x() {
        let q = enu_orientation(std::f64::consts::FRAC_PI_2);
        assert!(q.z.abs() < 1e-15 && (q.w - 1.0).abs() < 1e-15);
        let q = enu_orientation(0.0); // north = +y: yaw 90°
        assert!((q.z - (0.5f64).sqrt()).abs() < 1e-15);
    }
}
