//! On-board attitude estimates carried by a log (the flight stack's own estimator), for the
//! report's comparison with dgkf's heading. The filter does not use them.
//!
//! - `px4_msgs/msg/VehicleAttitude`: `q` (w, x, y, z), the rotation from the FRD body frame
//!   to NED ([`AttitudeFrame::BodyFrdToNed`]), from its own channel (role `attitude`).
//! - `sensor_msgs/msg/Imu` `orientation` (x, y, z, w), the rotation of the IMU's frame
//!   relative to ENU (REP 145, [`AttitudeFrame::ImuToEnu`]), when the driver fills it in:
//!   `orientation_covariance[0] >= 0` (−1 marks "no orientation", REP 145) and a finite
//!   quaternion of non-zero norm. It comes from the IMU channel beside the IMU sample, as long
//!   as no channel has the attitude role.
//!
//! The heading is that of the vehicle's forward axis (base_link / FRD x), clockwise from
//! north; for an Imu orientation the IMU's mounting (the same `base_link → imu` rotation
//! `dgkf_nav::Mounting` applies to the IMU's rates) turns the IMU frame into base_link first
//! ([`AttitudeSample::heading_deg`]).

use dgkf_core::units::wrap_heading_deg;

/// The frames an attitude quaternion rotates between.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AttitudeFrame {
    /// PX4: the FRD body frame → NED.
    BodyFrdToNed,
    /// ROS `sensor_msgs/msg/Imu`: the IMU's frame → ENU.
    ImuToEnu,
}

/// An on-board attitude estimate ([module docs](self)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeSample {
    /// Sensor time, ns.
    pub time_ns: i64,
    /// Unit quaternion `(w, x, y, z)` rotating `frame`'s first frame into its second
    /// (normalised by the reader).
    pub q_wxyz: [f64; 4],
    /// What the quaternion rotates.
    pub frame: AttitudeFrame,
}

/// Hamilton product `a ⊗ b` of `(w, x, y, z)` quaternions.
fn multiply(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [aw, ax, ay, az] = a;
    let [bw, bx, by, bz] = b;
    [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]
}

/// The unit quaternion of `q`, or None when it is not finite or (near) zero.
fn normalised(q: [f64; 4]) -> Option<[f64; 4]> {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    (n.is_finite() && n > 1e-9).then(|| q.map(|v| v / n))
}

impl AttitudeSample {
    /// The sample of a quaternion `(w, x, y, z)` in `frame`, or None when the quaternion is not
    /// finite or has (near) zero norm.
    pub fn new(time_ns: i64, q_wxyz: [f64; 4], frame: AttitudeFrame) -> Option<AttitudeSample> {
        Some(AttitudeSample {
            time_ns,
            q_wxyz: normalised(q_wxyz)?,
            frame,
        })
    }

    /// The heading of the vehicle's forward axis, deg clockwise from north in [0, 360).
    ///
    /// `imu_mounting_xyzw` is the rotation `base_link → imu` in ROS order `(x, y, z, w)` (the
    /// `/tf_static` rotation, or the configured `[mounting]` as a quaternion; it maps IMU-frame
    /// vectors to base_link, like `dgkf_nav::Mounting::base_from_imu`); None = the IMU is
    /// mounted along base_link. It applies to [`AttitudeFrame::ImuToEnu`] only (PX4's body
    /// frame is the vehicle's). None when the forward axis is (near) vertical or the mounting
    /// is not a rotation.
    pub fn heading_deg(&self, imu_mounting_xyzw: Option<[f64; 4]>) -> Option<f64> {
        let q = match (self.frame, imu_mounting_xyzw) {
            (AttitudeFrame::ImuToEnu, Some([x, y, z, w])) => {
                // q_enu←base = q_enu←imu ⊗ q_imu←base = q_enu←imu ⊗ conj(q_base←imu).
                let [mw, mx, my, mz] = normalised([w, x, y, z])?;
                multiply(self.q_wxyz, [mw, -mx, -my, -mz])
            }
            _ => self.q_wxyz,
        };
        let [w, x, y, z] = q;
        // The forward axis in the level frame: the first column of R(q).
        let c0 = 1.0 - 2.0 * (y * y + z * z);
        let c1 = 2.0 * (x * y + w * z);
        let (north, east) = match self.frame {
            AttitudeFrame::BodyFrdToNed => (c0, c1),
            AttitudeFrame::ImuToEnu => (c1, c0),
        };
        (north.hypot(east) > 1e-6).then(|| wrap_heading_deg(east.atan2(north).to_degrees()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `(w, x, y, z)` of a rotation by `deg` about the unit `axis`.
    fn about(axis: [f64; 3], deg: f64) -> [f64; 4] {
        let (s, c) = (deg.to_radians() / 2.0).sin_cos();
        [c, axis[0] * s, axis[1] * s, axis[2] * s]
    }

    fn close(a: Option<f64>, b: f64) {
        let a = a.unwrap();
        let d = dgkf_core::units::heading_difference_deg(a, b).abs();
        assert!(d < 1e-9, "{a} vs {b}");
    }

    #[test]
    fn px4_yaw_is_the_heading_clockwise_from_north() {
        for yaw in [0.0, 30.0, 135.0, 250.0, 359.0] {
            // NED: a positive rotation about down turns north towards east.
            let s =
                AttitudeSample::new(0, about([0.0, 0.0, 1.0], yaw), AttitudeFrame::BodyFrdToNed)
                    .unwrap();
            close(s.heading_deg(None), yaw);
            // Pitch and roll after the yaw do not move the forward axis' azimuth.
            let tilted = multiply(
                about([0.0, 0.0, 1.0], yaw),
                multiply(about([0.0, 1.0, 0.0], 20.0), about([1.0, 0.0, 0.0], -35.0)),
            );
            let s = AttitudeSample::new(0, tilted, AttitudeFrame::BodyFrdToNed).unwrap();
            close(s.heading_deg(None), yaw);
            // The mounting is not PX4's business.
            close(s.heading_deg(Some([0.0, 0.0, 1.0, 0.0])), yaw);
        }
    }

    #[test]
    fn ros_enu_yaw_is_ninety_minus_the_heading() {
        for heading in [0.0, 45.0, 90.0, 200.0] {
            let q = about([0.0, 0.0, 1.0], 90.0 - heading);
            let s = AttitudeSample::new(0, q, AttitudeFrame::ImuToEnu).unwrap();
            close(s.heading_deg(None), heading);
            // An IMU yawed 90° left on base_link (its x along base y): the IMU's x points
            // 90° counter-clockwise of the vehicle's nose, so the nose is 90° clockwise of it.
            let h = std::f64::consts::FRAC_1_SQRT_2;
            close(s.heading_deg(Some([0.0, 0.0, h, h])), heading + 90.0);
        }
    }

    #[test]
    fn unusable_quaternions_and_a_vertical_nose_have_no_heading() {
        let f = AttitudeFrame::ImuToEnu;
        assert_eq!(AttitudeSample::new(0, [0.0; 4], f), None);
        assert_eq!(AttitudeSample::new(0, [f64::NAN, 0.0, 0.0, 1.0], f), None);
        assert_eq!(
            AttitudeSample::new(0, [f64::INFINITY, 0.0, 0.0, 0.0], f),
            None
        );
        // Not normalised: normalised.
        let s = AttitudeSample::new(0, [2.0, 0.0, 0.0, 0.0], f).unwrap();
        assert_eq!(s.q_wxyz, [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(s.heading_deg(Some([0.0; 4])), None);
        // Nose straight up (pitch 90° about ENU's y... about −y so x goes to up).
        let up = AttitudeSample::new(0, about([0.0, -1.0, 0.0], 90.0), f).unwrap();
        assert_eq!(up.heading_deg(None), None);
    }
}
