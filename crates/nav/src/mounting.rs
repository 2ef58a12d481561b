//! The IMU's mounting: the rotation from the IMU's sensor frame to the vehicle's `base_link`
//! (FLU), from a ROS `/tf_static` quaternion or from roll/pitch/yaw in degrees.

use dgkf_reader::cdr::RosTransform;
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

/// `R_base_from_imu`: a vector measured in the IMU frame, expressed in `base_link`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mounting {
    /// The rotation.
    pub base_from_imu: UnitQuaternion<f64>,
}

impl Mounting {
    /// No rotation: the IMU is mounted along `base_link`.
    pub fn identity() -> Self {
        Mounting {
            base_from_imu: UnitQuaternion::identity(),
        }
    }

    /// From a ROS transform `base_link → imu_link`: its rotation `(x, y, z, w)` is the
    /// orientation of the IMU frame in `base_link`, i.e. it maps IMU-frame vectors to
    /// `base_link`. Not normalised input is normalised; a zero quaternion is `None`.
    pub fn from_ros_quaternion(x: f64, y: f64, z: f64, w: f64) -> Option<Self> {
        let q = Quaternion::new(w, x, y, z);
        let n = q.norm();
        (n.is_finite() && n > 1e-9).then(|| Mounting {
            base_from_imu: UnitQuaternion::from_quaternion(q),
        })
    }

    /// The mounting the software DG uses: `configured` (`[mounting]`), else the first
    /// `/tf_static` transform's rotation when it is one (None: neither; the identity applies).
    pub fn configured_or_tf(configured: Option<Self>, transforms: &[RosTransform]) -> Option<Self> {
        configured.or_else(|| {
            let [x, y, z, w] = transforms.first()?.rotation;
            Self::from_ros_quaternion(x, y, z, w)
        })
    }

    /// The rotation as a ROS quaternion `(x, y, z, w)`.
    pub fn ros_quaternion(&self) -> [f64; 4] {
        let c = self.base_from_imu.coords;
        [c.x, c.y, c.z, c.w]
    }

    /// From roll, pitch, yaw in degrees: `R = Rz(yaw) · Ry(pitch) · Rx(roll)` (intrinsic
    /// z-y'-x'', the ROS/`tf2` RPY convention), rotating IMU-frame vectors into `base_link`.
    pub fn from_roll_pitch_yaw_deg(roll: f64, pitch: f64, yaw: f64) -> Self {
        Mounting {
            base_from_imu: UnitQuaternion::from_euler_angles(
                roll.to_radians(),
                pitch.to_radians(),
                yaw.to_radians(),
            ),
        }
    }

    /// The rotation matrix.
    pub fn matrix(&self) -> Matrix3<f64> {
        self.base_from_imu.to_rotation_matrix().into_inner()
    }

    /// An IMU-frame vector in `base_link`.
    pub fn to_base(&self, v_imu: &Vector3<f64>) -> Vector3<f64> {
        self.base_from_imu * v_imu
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_convention_is_z_then_y_then_x() {
        // Yaw 90°: the IMU's x axis points along base_link's y (left).
        let m = Mounting::from_roll_pitch_yaw_deg(0.0, 0.0, 90.0);
        let v = m.to_base(&Vector3::x());
        assert!((v - Vector3::y()).norm() < 1e-12, "{v}");
        // Roll 180°: upside down, z flips.
        let m = Mounting::from_roll_pitch_yaw_deg(180.0, 0.0, 0.0);
        assert!((m.to_base(&Vector3::z()) + Vector3::z()).norm() < 1e-12);
        // Composition order: R = Rz(yaw) Ry(pitch) Rx(roll).
        let (r, p, y) = (10f64.to_radians(), -20f64.to_radians(), 30f64.to_radians());
        let rz = Matrix3::new(y.cos(), -y.sin(), 0.0, y.sin(), y.cos(), 0.0, 0.0, 0.0, 1.0);
        let ry = Matrix3::new(p.cos(), 0.0, p.sin(), 0.0, 1.0, 0.0, -p.sin(), 0.0, p.cos());
        let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, r.cos(), -r.sin(), 0.0, r.sin(), r.cos());
        let m = Mounting::from_roll_pitch_yaw_deg(10.0, -20.0, 30.0);
        assert!((m.matrix() - rz * ry * rx).norm() < 1e-12);
    }

    #[test]
    fn ros_quaternion_maps_imu_vectors_to_base() {
        // 90° about z as a ROS (x, y, z, w) quaternion.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let m = Mounting::from_ros_quaternion(0.0, 0.0, h, h).unwrap();
        assert!((m.to_base(&Vector3::x()) - Vector3::y()).norm() < 1e-12);
        assert!(Mounting::from_ros_quaternion(0.0, 0.0, 0.0, 0.0).is_none());
        assert!(Mounting::from_ros_quaternion(f64::NAN, 0.0, 0.0, 1.0).is_none());
    }
}
