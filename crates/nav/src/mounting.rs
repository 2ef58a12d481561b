//! The IMU's mounting: the rotation from the IMU's sensor frame to the vehicle's `base_link`
//! (FLU), from a ROS `/tf_static` quaternion or from roll/pitch/yaw in degrees.

use std::collections::{BTreeMap, VecDeque};

use dgkf_reader::Frames;
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

/// The vehicle frame the IMU's mounting is relative to (REP 105).
pub const BASE_FRAME: &str = "base_link";

/// tf2's bound on a quaternion's squared norm: `|‖q‖² − 1| ≤ 0.01` (it refuses others).
const TF2_NORM2_TOLERANCE: f64 = 0.01;

/// Why `/tf_static` cannot give the IMU's mounting.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TfError {
    /// A transform between `base_link` and the IMU has no usable rotation.
    #[error("/tf_static transform {parent} → {child} has rotation (x, y, z, w) = ({x}, {y}, {z}, {w}), norm {norm}: not a unit quaternion (tf2 refuses it too); correct the transform, or set [mounting] roll_deg, pitch_deg, yaw_deg")]
    BadRotation {
        /// Parent frame.
        parent: String,
        /// Child frame.
        child: String,
        /// Quaternion x.
        x: f64,
        /// Quaternion y.
        y: f64,
        /// Quaternion z.
        z: f64,
        /// Quaternion w.
        w: f64,
        /// Its norm.
        norm: f64,
    },
    /// No transform names the IMU's frame (a recording's tf tree without its IMU).
    #[error("no /tf_static transform names the IMU's frame {imu_frame} (it has {list}): the IMU's mounting is unknown; set [mounting] roll_deg, pitch_deg, yaw_deg (all 0 for an IMU along base_link)")]
    Unnamed {
        /// The IMU's `header.frame_id`.
        imu_frame: String,
        /// `parent → child`, comma separated.
        list: String,
    },
    /// The IMU's transform came after the heading was found with the IMU along base_link.
    #[error("/tf_static's transform for the IMU ({chain}) came after the heading had been found with the IMU taken along base_link: the headings so far are the IMU's, not the vehicle's; record /tf_static at the start of the log, or set [mounting] roll_deg, pitch_deg, yaw_deg")]
    Late {
        /// The frames, vehicle frame first.
        chain: String,
    },
    /// A later transform gives the IMU another mounting after the heading was found.
    #[error("a later /tf_static gives the IMU's mounting ({chain}) a rotation {angle_deg:.3}° from the one in use since the heading was found: the mounting changed during the log; split the log there, or set [mounting] roll_deg, pitch_deg, yaw_deg")]
    Changed {
        /// The frames, vehicle frame first.
        chain: String,
        /// The rotation between the two mountings, degrees.
        angle_deg: f64,
    },
    /// The transforms above the IMU's frame go round in a loop.
    #[error("/tf_static's transforms above the IMU go round in a loop ({frames} → …): no vehicle frame is above it (tf2 refuses such a tree); correct the transforms, or set [mounting] roll_deg, pitch_deg, yaw_deg")]
    Loop {
        /// The frames passed, the IMU's first.
        frames: String,
    },
    /// The IMU's messages name no frame and several transforms could be its mounting.
    #[error("the IMU's messages have an empty header.frame_id and /tf_static has {count} transforms ({list}): which one is the IMU's cannot be told; set [mounting] roll_deg, pitch_deg, yaw_deg")]
    NoImuFrame {
        /// Transforms (distinct children).
        count: usize,
        /// `parent → child`, comma separated.
        list: String,
    },
}

/// What `/tf_static` says about the IMU's mounting ([`Mounting::from_frames`]).
#[derive(Clone, Debug, PartialEq)]
pub enum TfMounting {
    /// Nothing to go on yet (no IMU message, or no transform): the identity applies for now.
    Unknown,
    /// The mounting, composed along `chain` (frames from the vehicle frame to the IMU's).
    Found {
        /// The rotation.
        mounting: Mounting,
        /// The frames passed, vehicle frame first.
        chain: Vec<String>,
    },
    /// The IMU's frame is the root of the tree (no transform above it, none to a
    /// `base_link`): the identity applies, and `why` says so for the report.
    Identity {
        /// The reason, in words.
        why: String,
    },
    /// No transform names the IMU's frame: an error at the end of the log unless a later
    /// `/tf_static` names it (until then the identity applies).
    Unnamed(TfError),
}

/// A frame's name as tf2 compares it: without ROS 1's leading `/` (`/imu_link` is
/// `imu_link`).
fn frame_name(name: &str) -> &str {
    name.strip_prefix('/').unwrap_or(name)
}

/// `parent → child, …`.
fn list<'a>(edges: impl Iterator<Item = &'a Edge<'a>>) -> String {
    edges
        .map(|e| format!("{} → {}", e.parent, e.child))
        .collect::<Vec<_>>()
        .join(", ")
}

/// One edge of the transform tree: `v_parent = q · v_child`.
struct Edge<'a> {
    parent: &'a str,
    child: &'a str,
    rotation: [f64; 4],
}

impl Edge<'_> {
    /// The rotation, normalised, or the error naming the transform.
    fn rotation(&self) -> Result<UnitQuaternion<f64>, TfError> {
        let [x, y, z, w] = self.rotation;
        let q = Quaternion::new(w, x, y, z);
        let norm = q.norm();
        if !norm.is_finite() || (norm * norm - 1.0).abs() > TF2_NORM2_TOLERANCE {
            return Err(TfError::BadRotation {
                parent: self.parent.into(),
                child: self.child.into(),
                x,
                y,
                z,
                w,
                norm,
            });
        }
        Ok(UnitQuaternion::from_quaternion(q))
    }
}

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

    /// The IMU's mounting from `/tf_static`, by its frame (tf2's rules: a later transform for
    /// the same child replaces the earlier one; a quaternion is refused unless
    /// `|‖q‖² − 1| ≤ 0.01`). The transforms form a tree, walked either way from the IMU's
    /// `frame_id` (an inverse transform `imu → base_link` is inverted) to the vehicle frame:
    /// [`BASE_FRAME`] when it is connected, else the root of the IMU frame's tree. Only the
    /// transforms on that path are used (and checked). An IMU frame that is the root itself is
    /// mounted along the vehicle (the identity, said in `why`); one in no transform is
    /// [`TfMounting::Unnamed`] (the mounting is unknown); an IMU
    /// whose messages name no frame takes the only transform there is, and is an error when
    /// there are several.
    pub fn from_frames(frames: &Frames) -> Result<TfMounting, TfError> {
        let Some(imu) = frames.imu_frame.as_deref().map(frame_name) else {
            return Ok(TfMounting::Unknown);
        };
        // The tree: each child's latest transform.
        let mut by_child: BTreeMap<&str, Edge> = BTreeMap::new();
        for t in frames
            .transforms
            .iter()
            .filter(|t| frame_name(&t.frame_id) != frame_name(&t.child_frame_id))
        {
            // A transform from a frame to itself says nothing (tf2 refuses it).
            by_child.insert(
                frame_name(&t.child_frame_id),
                Edge {
                    parent: frame_name(&t.frame_id),
                    child: frame_name(&t.child_frame_id),
                    rotation: t.rotation,
                },
            );
        }
        if by_child.is_empty() {
            return Ok(TfMounting::Unknown);
        }
        if imu.is_empty() {
            return match by_child.values().collect::<Vec<_>>()[..] {
                [only] => Ok(TfMounting::Found {
                    mounting: Mounting {
                        base_from_imu: only.rotation()?,
                    },
                    chain: vec![only.parent.into(), only.child.into()],
                }),
                ref edges => Err(TfError::NoImuFrame {
                    count: edges.len(),
                    list: list(edges.iter().copied()),
                }),
            };
        }
        if imu == BASE_FRAME {
            return Ok(TfMounting::Identity {
                why: format!("the IMU's frame is {BASE_FRAME} itself"),
            });
        }
        // Breadth first from the IMU: for each frame reached, the edges that led there.
        let mut came_by: BTreeMap<&str, (&str, &Edge)> = BTreeMap::new();
        let mut queue = VecDeque::from([imu]);
        let mut reached = vec![imu];
        while let Some(frame) = queue.pop_front() {
            let up = by_child.get(frame).map(|e| (e.parent, e));
            let down = by_child
                .values()
                .filter(|e| e.parent == frame)
                .map(|e| (e.child, e));
            for (next, edge) in up.into_iter().chain(down) {
                if !reached.contains(&next) {
                    reached.push(next);
                    came_by.insert(next, (frame, edge));
                    queue.push_back(next);
                }
            }
        }
        let target = if reached.contains(&BASE_FRAME) {
            BASE_FRAME
        } else {
            // The root above the IMU; a loop has none (tf2 refuses one).
            let mut root = imu;
            let mut passed = vec![imu];
            while let Some(e) = by_child.get(root) {
                if passed.contains(&e.parent) {
                    return Err(TfError::Loop {
                        frames: passed.join(" → "),
                    });
                }
                root = e.parent;
                passed.push(root);
            }
            root
        };
        if reached.len() == 1 {
            return Ok(TfMounting::Unnamed(TfError::Unnamed {
                imu_frame: imu.into(),
                list: list(by_child.values()),
            }));
        }
        if target == imu {
            return Ok(TfMounting::Identity {
                why: format!("the IMU's frame {imu} is the root of /tf_static's tree and no {BASE_FRAME} is in it"),
            });
        }
        // From the vehicle frame back to the IMU: R_target_from_imu, one edge at a time.
        let mut chain = vec![target];
        let mut base_from_imu: Option<UnitQuaternion<f64>> = None;
        let mut frame = target;
        while frame != imu {
            let (from, edge) = came_by[frame];
            // Going from `from` (nearer the IMU) to `frame`: R_frame_from_from.
            let q = edge.rotation()?;
            let step = if edge.parent == frame { q } else { q.inverse() };
            base_from_imu = Some(match base_from_imu {
                None => step,
                Some(r) => r * step,
            });
            frame = from;
            chain.push(frame);
        }
        Ok(TfMounting::Found {
            mounting: Mounting {
                base_from_imu: base_from_imu.unwrap_or_else(UnitQuaternion::identity),
            },
            chain: chain.into_iter().map(String::from).collect(),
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
    use dgkf_reader::cdr::RosTransform;

    fn tf(parent: &str, child: &str, rotation: [f64; 4]) -> RosTransform {
        RosTransform {
            frame_id: parent.into(),
            child_frame_id: child.into(),
            translation: [0.0; 3],
            rotation,
        }
    }

    fn frames(imu: &str, transforms: Vec<RosTransform>) -> Frames {
        Frames {
            transforms,
            imu_frame: Some(imu.into()),
            version: 1,
        }
    }

    /// A ROS quaternion of `angle_deg` about `axis`.
    fn q(axis: [f64; 3], angle_deg: f64) -> [f64; 4] {
        let u = UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::from(axis)),
            angle_deg.to_radians(),
        );
        [u.i, u.j, u.k, u.w]
    }

    fn found(f: &Frames) -> (Mounting, Vec<String>) {
        match Mounting::from_frames(f).unwrap() {
            TfMounting::Found { mounting, chain } => (mounting, chain),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn tf_static_is_matched_by_the_imus_frame_through_chains_either_way() {
        let yaw90 = q([0.0, 0.0, 1.0], 90.0);
        let roll180 = q([1.0, 0.0, 0.0], 180.0);
        let expected = Mounting::from_roll_pitch_yaw_deg(180.0, 0.0, 90.0);
        let close = |m: &Mounting, e: &Mounting| (m.matrix() - e.matrix()).norm() < 1e-12;
        // Another frame's transform first: the IMU's is found by name.
        let f = frames(
            "imu_link",
            vec![
                tf("base_link", "gps", yaw90),
                tf("base_link", "imu_link", roll180),
            ],
        );
        let (m, chain) = found(&f);
        assert!(close(
            &m,
            &Mounting::from_roll_pitch_yaw_deg(180.0, 0.0, 0.0)
        ));
        assert_eq!(chain, ["base_link", "imu_link"]);
        // A chain base_footprint → base_link → mount → imu_link: composed up to base_link.
        let f = frames(
            "imu_link",
            vec![
                tf("mount", "imu_link", roll180),
                tf("base_footprint", "base_link", q([0.0, 1.0, 0.0], 30.0)),
                tf("base_link", "mount", yaw90),
            ],
        );
        let (m, chain) = found(&f);
        assert!(close(&m, &expected), "{:?}", m.matrix());
        assert_eq!(chain, ["base_link", "mount", "imu_link"]);
        // The inverse direction imu_link → base_link: inverted.
        let inv = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0)
            * UnitQuaternion::identity();
        let r = (UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 90f64.to_radians()) * inv)
            .inverse();
        let f = frames(
            "imu_link",
            vec![tf("imu_link", "base_link", [r.i, r.j, r.k, r.w])],
        );
        let (m, chain) = found(&f);
        assert!(close(&m, &expected));
        assert_eq!(chain, ["base_link", "imu_link"]);
        // ROS 1's leading slash is not part of the name.
        let f = frames("/imu_link", vec![tf("/base_link", "imu_link", yaw90)]);
        assert_eq!(found(&f).1, ["base_link", "imu_link"]);
        // No base_link: the root of the IMU's tree.
        let f = frames("imu", vec![tf("chassis", "imu", yaw90)]);
        assert_eq!(found(&f).1, ["chassis", "imu"]);
        // A later transform for the same child replaces the earlier one (tf2).
        let f = frames(
            "imu_link",
            vec![
                tf("base_link", "imu_link", yaw90),
                tf("base_link", "imu_link", roll180),
            ],
        );
        assert!(close(
            &found(&f).0,
            &Mounting::from_roll_pitch_yaw_deg(180.0, 0.0, 0.0)
        ));
    }

    #[test]
    fn an_unmatched_or_ambiguous_or_bad_transform_is_said() {
        let yaw90 = q([0.0, 0.0, 1.0], 90.0);
        // The IMU's frame is in no transform, or is the root: the identity, with the reason.
        let f = frames("imu_link", vec![tf("base_link", "gps", yaw90)]);
        let Ok(TfMounting::Unnamed(e)) = Mounting::from_frames(&f) else {
            panic!()
        };
        let e = e.to_string();
        assert!(
            e.contains("imu_link") && e.contains("base_link → gps"),
            "{e}"
        );
        let f = frames("imu", vec![tf("imu", "gps", yaw90)]);
        assert!(matches!(
            Mounting::from_frames(&f),
            Ok(TfMounting::Identity { .. })
        ));
        // No IMU message yet, or no transforms: nothing known yet.
        let mut f = frames("imu_link", vec![]);
        assert_eq!(Mounting::from_frames(&f), Ok(TfMounting::Unknown));
        f.imu_frame = None;
        f.transforms.push(tf("base_link", "imu_link", yaw90));
        assert_eq!(Mounting::from_frames(&f), Ok(TfMounting::Unknown));
        // An IMU without a frame name takes the only transform, and cannot choose among two.
        f.imu_frame = Some(String::new());
        assert!(matches!(
            Mounting::from_frames(&f),
            Ok(TfMounting::Found { .. })
        ));
        f.transforms.push(tf("base_link", "gps", yaw90));
        let e = Mounting::from_frames(&f).unwrap_err().to_string();
        assert!(
            e.contains("empty header.frame_id")
                && e.contains("base_link → gps")
                && e.contains("[mounting]"),
            "{e}"
        );
        // A zero, NaN or far from unit quaternion on the path is an error naming the transform;
        // one elsewhere in the tree is not used.
        for bad in [[0.0; 4], [f64::NAN, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.1]] {
            let f = frames(
                "imu_link",
                vec![
                    tf("base_link", "mount", yaw90),
                    tf("mount", "imu_link", bad),
                ],
            );
            let e = Mounting::from_frames(&f).unwrap_err().to_string();
            assert!(
                e.contains("mount → imu_link") && e.contains("not a unit quaternion"),
                "{e}"
            );
            let f = frames(
                "imu_link",
                vec![
                    tf("base_link", "imu_link", yaw90),
                    tf("base_link", "gps", bad),
                ],
            );
            assert!(matches!(
                Mounting::from_frames(&f),
                Ok(TfMounting::Found { .. })
            ));
        }
        // A loop above the IMU is an error; a transform from a frame to itself is ignored.
        let f = frames(
            "imu_link",
            vec![
                tf("chassis", "imu_link", yaw90),
                tf("a", "chassis", yaw90),
                tf("chassis", "a", yaw90),
            ],
        );
        let e = Mounting::from_frames(&f).unwrap_err().to_string();
        assert!(
            e.contains("go round in a loop (imu_link → chassis → a → …)"),
            "{e}"
        );
        let f = frames(
            "imu_link",
            vec![
                tf("imu_link", "imu_link", yaw90),
                tf("base_link", "imu_link", yaw90),
            ],
        );
        assert_eq!(found(&f).1, ["base_link", "imu_link"]);
        // Within tf2's tolerance: normalised.
        let f = frames(
            "imu_link",
            vec![tf("base_link", "imu_link", [0.0, 0.0, 0.0, 1.004])],
        );
        assert!((found(&f).0.matrix() - Matrix3::identity()).norm() < 1e-12);
    }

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
