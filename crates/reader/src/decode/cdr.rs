//! ROS 2 CDR (XCDR1) decoding of the message types dgkf reads, with every read bounds-checked:
//! a message shorter than its type is an error, never a panic.
//!
//! Layout: a 4-byte encapsulation header (`00 01` little-endian, `00 00` big-endian, then two
//! option bytes), then the fields, each aligned to its own size relative to the end of the
//! header. Strings are a u32 length (including the terminating NUL) and the bytes.
//!
//! The same types in ROS 1's serialisation ([`Wire::Ros1`], message encoding `ros1`) have the
//! same fields in the same order, little-endian and packed: no encapsulation header, no
//! alignment, strings without the NUL, and a header that starts with a `uint32 seq` and has
//! an unsigned `time` (u32 seconds, u32 nanoseconds).

use dgkf_core::units::NS_PER_S;

/// Why a CDR message could not be decoded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CdrError {
    /// The message ended before its type did.
    Truncated {
        /// Bytes needed at least.
        needed: usize,
        /// Bytes there are.
        len: usize,
    },
    /// An encapsulation other than plain CDR.
    Encapsulation(u8, u8),
    /// A length or count that cannot be right.
    BadLength(u32),
    /// A header stamp whose nanoseconds are not below one second.
    BadNanosec(u32),
    /// A bounded sequence (`T[<=N]`) longer than its bound.
    OverBound {
        /// The count on the wire.
        len: u32,
        /// The bound.
        bound: usize,
    },
    /// A type the decoder cannot read (`wstring`).
    Unsupported(&'static str),
}

impl std::error::Error for CdrError {}

impl std::fmt::Display for CdrError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CdrError::Truncated { needed, len } => {
                write!(
                    f,
                    "message of {len} bytes is shorter than its type ({needed}+ bytes)"
                )
            }
            CdrError::Encapsulation(a, b) => {
                write!(f, "unsupported CDR encapsulation {a:#04x} {b:#04x}")
            }
            CdrError::BadLength(n) => write!(f, "implausible length {n}"),
            CdrError::BadNanosec(n) => {
                write!(f, "header stamp nanosec {n} outside 0..1e9")
            }
            CdrError::OverBound { len, bound } => {
                write!(f, "sequence of {len} elements over its bound {bound}")
            }
            CdrError::Unsupported(what) => write!(f, "{what} is not supported"),
        }
    }
}

/// How a message's bytes are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wire {
    /// ROS 2 CDR (message encoding `cdr`).
    Cdr,
    /// ROS 1 serialisation (message encoding `ros1`).
    Ros1,
}

impl Wire {
    /// The wire of a message encoding dgkf reads ROS messages in (`cdr` or `ros1`).
    pub fn of_encoding(encoding: &str) -> Option<Wire> {
        match encoding {
            "cdr" => Some(Wire::Cdr),
            "ros1" => Some(Wire::Ros1),
            _ => None,
        }
    }

    /// A reader of `data`.
    pub fn reader(self, data: &[u8]) -> Result<Cdr<'_>, CdrError> {
        match self {
            Wire::Cdr => Cdr::new(data),
            Wire::Ros1 => Ok(Cdr {
                data,
                pos: 0,
                little: true,
                ros1: true,
            }),
        }
    }
}

/// A bounds-checked CDR (or ROS 1) reader.
pub struct Cdr<'a> {
    data: &'a [u8],
    pos: usize,
    little: bool,
    /// ROS 1: packed, and its header.
    ros1: bool,
}

impl<'a> Cdr<'a> {
    /// Reads the encapsulation header.
    pub fn new(data: &'a [u8]) -> Result<Self, CdrError> {
        if data.len() < 4 {
            return Err(CdrError::Truncated {
                needed: 4,
                len: data.len(),
            });
        }
        let little = match (data[0], data[1]) {
            (0x00, 0x01) => true,
            (0x00, 0x00) => false,
            (a, b) => return Err(CdrError::Encapsulation(a, b)),
        };
        Ok(Cdr {
            data: &data[4..],
            pos: 0,
            little,
            ros1: false,
        })
    }

    fn take<const K: usize>(&mut self) -> Result<[u8; K], CdrError> {
        let start = if self.ros1 {
            self.pos
        } else {
            self.pos.next_multiple_of(K.max(1))
        };
        let end = start + K;
        let bytes = self.data.get(start..end).ok_or(CdrError::Truncated {
            needed: end + 4,
            len: self.data.len() + 4,
        })?;
        self.pos = end;
        let mut out = [0u8; K];
        out.copy_from_slice(bytes);
        if !self.little {
            out.reverse();
        }
        Ok(out)
    }

    /// f64.
    pub fn f64(&mut self) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.take::<8>()?))
    }
    /// u32.
    pub fn u32(&mut self) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.take::<4>()?))
    }
    /// i32.
    pub fn i32(&mut self) -> Result<i32, CdrError> {
        Ok(i32::from_le_bytes(self.take::<4>()?))
    }
    /// f32.
    pub fn f32(&mut self) -> Result<f32, CdrError> {
        Ok(f32::from_le_bytes(self.take::<4>()?))
    }
    /// u64.
    pub fn u64(&mut self) -> Result<u64, CdrError> {
        Ok(u64::from_le_bytes(self.take::<8>()?))
    }
    /// i64.
    pub fn i64(&mut self) -> Result<i64, CdrError> {
        Ok(i64::from_le_bytes(self.take::<8>()?))
    }
    /// i16.
    pub fn i16(&mut self) -> Result<i16, CdrError> {
        Ok(i16::from_le_bytes(self.take::<2>()?))
    }
    /// Bytes left after the current position (an upper bound on any count still to come).
    pub fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }
    /// u16.
    pub fn u16(&mut self) -> Result<u16, CdrError> {
        Ok(u16::from_le_bytes(self.take::<2>()?))
    }
    /// i8.
    pub fn i8(&mut self) -> Result<i8, CdrError> {
        Ok(self.take::<1>()?[0] as i8)
    }
    /// u8.
    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take::<1>()?[0])
    }
    /// A string (lossy UTF-8, without the NUL).
    pub fn string(&mut self) -> Result<String, CdrError> {
        let n = self.u32()?;
        if n as usize > self.data.len() {
            return Err(CdrError::BadLength(n));
        }
        let start = self.pos;
        let end = start + n as usize;
        let bytes = self.data.get(start..end).ok_or(CdrError::Truncated {
            needed: end + 4,
            len: self.data.len() + 4,
        })?;
        self.pos = end;
        let bytes = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        Ok(String::from_utf8_lossy(bytes).into_owned())
    }
    /// `K` consecutive f64.
    pub fn f64s<const K: usize>(&mut self) -> Result<[f64; K], CdrError> {
        let mut out = [0.0; K];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }
    /// `std_msgs/Header`: stamp (ns) and frame id.
    pub fn header(&mut self) -> Result<(i64, String), CdrError> {
        let sec = if self.ros1 {
            let _seq = self.u32()?;
            i64::from(self.u32()?)
        } else {
            i64::from(self.i32()?)
        };
        let nsec = self.u32()?;
        if i64::from(nsec) >= NS_PER_S {
            return Err(CdrError::BadNanosec(nsec));
        }
        let frame = self.string()?;
        Ok((sec * NS_PER_S + i64::from(nsec), frame))
    }
}

/// `sensor_msgs/msg/Imu` (the parts dgkf uses).
#[derive(Clone, Debug, PartialEq)]
pub struct RosImu {
    /// Header stamp, ns.
    pub stamp_ns: i64,
    /// Frame id.
    pub frame_id: String,
    /// Angular velocity, rad/s (sensor frame).
    pub angular_velocity: [f64; 3],
    /// Linear acceleration including gravity, m/s² (sensor frame).
    pub linear_acceleration: [f64; 3],
    /// Orientation `(x, y, z, w)`: the sensor frame relative to ENU (REP 145).
    pub orientation_xyzw: [f64; 4],
    /// Its covariance, row-major; `[0] = −1`: no orientation.
    pub orientation_covariance: [f64; 9],
}

/// Decodes `sensor_msgs/msg/Imu`.
pub fn imu(data: &[u8]) -> Result<RosImu, CdrError> {
    imu_in(Wire::Cdr, data)
}

/// As [`imu`], in `wire`.
pub fn imu_in(wire: Wire, data: &[u8]) -> Result<RosImu, CdrError> {
    let mut c = wire.reader(data)?;
    let (stamp_ns, frame_id) = c.header()?;
    let orientation_xyzw = c.f64s::<4>()?;
    let orientation_covariance = c.f64s::<9>()?;
    let angular_velocity = c.f64s::<3>()?;
    let _gyro_cov = c.f64s::<9>()?;
    let linear_acceleration = c.f64s::<3>()?;
    let _accel_cov = c.f64s::<9>()?;
    Ok(RosImu {
        stamp_ns,
        frame_id,
        angular_velocity,
        linear_acceleration,
        orientation_xyzw,
        orientation_covariance,
    })
}

/// `sensor_msgs/msg/NavSatFix`.
#[derive(Clone, Debug, PartialEq)]
pub struct RosFix {
    /// Header stamp, ns.
    pub stamp_ns: i64,
    /// Fix status (< 0: no fix).
    pub status: i8,
    /// Latitude, deg.
    pub latitude_deg: f64,
    /// Longitude, deg.
    pub longitude_deg: f64,
    /// Altitude, m.
    pub altitude_m: f64,
    /// Position covariance (ENU, m², row-major).
    pub position_covariance: [f64; 9],
    /// Covariance type (0 unknown … 3 known).
    pub position_covariance_type: u8,
}

/// A fix's position counts as a measurement at a velocity record within this of its stamp, ns.
pub const FIX_MATCH_NS: i64 = 5_000_000;

impl RosFix {
    /// Gives `g` this fix's position (latitude, longitude, altitude).
    pub fn position_into(&self, g: &mut crate::samples::GnssSample) {
        g.latitude_deg = self.latitude_deg;
        g.longitude_deg = self.longitude_deg;
        g.altitude_m = self.altitude_m;
    }

    /// The horizontal position sigma, m — the larger of the east and north sigmas — if the
    /// covariance is known (type > 0, positive finite diagonal) and the fix is stamped within
    /// [`FIX_MATCH_NS`] of `time_ns`; else None.
    pub fn horizontal_sigma_m(&self, time_ns: i64) -> Option<f64> {
        let (var_e, var_n) = (self.position_covariance[0], self.position_covariance[4]);
        let known = self.position_covariance_type > 0
            && [var_e, var_n].iter().all(|v| v.is_finite() && *v > 0.0);
        (known && (time_ns - self.stamp_ns).abs() <= FIX_MATCH_NS).then(|| var_e.max(var_n).sqrt())
    }
}

/// Decodes `sensor_msgs/msg/NavSatFix`.
pub fn nav_sat_fix(data: &[u8]) -> Result<RosFix, CdrError> {
    nav_sat_fix_in(Wire::Cdr, data)
}

/// As [`nav_sat_fix`], in `wire`.
pub fn nav_sat_fix_in(wire: Wire, data: &[u8]) -> Result<RosFix, CdrError> {
    let mut c = wire.reader(data)?;
    let (stamp_ns, _) = c.header()?;
    let status = c.i8()?;
    let _service = c.u16()?;
    let latitude_deg = c.f64()?;
    let longitude_deg = c.f64()?;
    let altitude_m = c.f64()?;
    let position_covariance = c.f64s::<9>()?;
    let position_covariance_type = c.u8()?;
    Ok(RosFix {
        stamp_ns,
        status,
        latitude_deg,
        longitude_deg,
        altitude_m,
        position_covariance,
        position_covariance_type,
    })
}

/// `geometry_msgs/msg/TwistWithCovarianceStamped` (GNSS velocity, ENU).
#[derive(Clone, Debug, PartialEq)]
pub struct RosTwist {
    /// Header stamp, ns.
    pub stamp_ns: i64,
    /// Linear velocity: x east, y north, z up, m/s.
    pub linear: [f64; 3],
    /// 6×6 covariance, row-major (linear x, y, z, angular x, y, z).
    pub covariance: [f64; 36],
}

/// Decodes `geometry_msgs/msg/TwistWithCovarianceStamped`.
pub fn twist_with_covariance_stamped(data: &[u8]) -> Result<RosTwist, CdrError> {
    twist_with_covariance_stamped_in(Wire::Cdr, data)
}

/// As [`twist_with_covariance_stamped`], in `wire`.
pub fn twist_with_covariance_stamped_in(wire: Wire, data: &[u8]) -> Result<RosTwist, CdrError> {
    let mut c = wire.reader(data)?;
    let (stamp_ns, _) = c.header()?;
    let linear = c.f64s::<3>()?;
    let _angular = c.f64s::<3>()?;
    let covariance = c.f64s::<36>()?;
    Ok(RosTwist {
        stamp_ns,
        linear,
        covariance,
    })
}

/// Decodes `geometry_msgs/msg/TwistStamped` (mavros' GNSS velocity, ENU): a twist without a
/// covariance, so the covariance is all zero (unknown).
pub fn twist_stamped(data: &[u8]) -> Result<RosTwist, CdrError> {
    twist_stamped_in(Wire::Cdr, data)
}

/// As [`twist_stamped`], in `wire`.
pub fn twist_stamped_in(wire: Wire, data: &[u8]) -> Result<RosTwist, CdrError> {
    let mut c = wire.reader(data)?;
    let (stamp_ns, _) = c.header()?;
    let linear = c.f64s::<3>()?;
    let _angular = c.f64s::<3>()?;
    Ok(RosTwist {
        stamp_ns,
        linear,
        covariance: [0.0; 36],
    })
}

/// One `geometry_msgs/TransformStamped`.
#[derive(Clone, Debug, PartialEq)]
pub struct RosTransform {
    /// Parent frame.
    pub frame_id: String,
    /// Child frame.
    pub child_frame_id: String,
    /// Translation, m.
    pub translation: [f64; 3],
    /// Rotation quaternion `[x, y, z, w]`.
    pub rotation: [f64; 4],
}

/// Decodes `tf2_msgs/msg/TFMessage`.
pub fn tf_message(data: &[u8]) -> Result<Vec<RosTransform>, CdrError> {
    tf_message_in(Wire::Cdr, data)
}

/// As [`tf_message`], in `wire`.
pub fn tf_message_in(wire: Wire, data: &[u8]) -> Result<Vec<RosTransform>, CdrError> {
    let mut c = wire.reader(data)?;
    let n = c.u32()?;
    // Each transform takes at least 60 bytes: a count beyond that is corruption.
    if n as usize > data.len() / 60 + 1 {
        return Err(CdrError::BadLength(n));
    }
    let mut out = Vec::with_capacity(n as usize);
    for _ in 0..n {
        let (_, frame_id) = c.header()?;
        let child_frame_id = c.string()?;
        let translation = c.f64s::<3>()?;
        let rotation = c.f64s::<4>()?;
        out.push(RosTransform {
            frame_id,
            child_frame_id,
            translation,
            rotation,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fix_position_is_a_measurement_only_with_a_known_covariance_at_the_same_time() {
        let mut f = RosFix {
            stamp_ns: 1_000_000_000,
            status: 2,
            latitude_deg: 40.0,
            longitude_deg: -105.0,
            altitude_m: 1600.0,
            position_covariance: [1e-4, 0.0, 0.0, 0.0, 4e-4, 0.0, 0.0, 0.0, 9e-4],
            position_covariance_type: 2,
        };
        // The larger of east and north.
        assert_eq!(f.horizontal_sigma_m(1_000_000_000), Some(0.02));
        assert_eq!(
            f.horizontal_sigma_m(1_000_000_000 + FIX_MATCH_NS),
            Some(0.02)
        );
        assert_eq!(f.horizontal_sigma_m(1_000_000_000 + FIX_MATCH_NS + 1), None);
        f.position_covariance[0] = -1.0;
        assert_eq!(f.horizontal_sigma_m(1_000_000_000), None);
        f.position_covariance[0] = 1e-4;
        f.position_covariance_type = 0;
        assert_eq!(f.horizontal_sigma_m(1_000_000_000), None);
    }

    #[test]
    fn bad_lengths_and_encapsulations_are_errors() {
        // A NavSatFix whose header string claims 2^30 bytes: stamp 0 s, 0 ns, then the length.
        let mut b = vec![0x00, 0x01, 0x00, 0x00];
        for v in [0u32, 0, 1 << 30] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        assert!(matches!(nav_sat_fix(&b), Err(CdrError::BadLength(_))));
        // A stamp of 1 s + 1.5e9 ns is not a time.
        let mut b = vec![0x00, 0x01, 0x00, 0x00];
        for v in [1u32, 1_500_000_000, 1] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.push(0);
        assert!(matches!(
            nav_sat_fix(&b),
            Err(CdrError::BadNanosec(1_500_000_000))
        ));
        assert!(tf_message(&[0, 1, 0, 0, 255, 255, 255, 255]).is_err());
        assert!(matches!(
            imu(&[9, 9, 0, 0]),
            Err(CdrError::Encapsulation(9, 9))
        ));
    }
}
