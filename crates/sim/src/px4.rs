//! px4_msgs logs for tests: PX4's message definitions (the schema text an MCAP recorded by
//! rosbag2 carries), their CDR encoding, and [`transcode_to_px4`], which turns a ROS 2
//! strapdown log (`dgkf simulate --scenario imu-drive-ros`: `sensor_msgs/msg/Imu`, `NavSatFix`,
//! `TwistWithCovarianceStamped`) into the same readings as `px4_msgs/msg/SensorCombined` and
//! a GNSS layout of choice ([`GpsLayout`]), log times kept and every other channel copied.
//!
//! The IMU's axes go FLU → FRD (x, −y, −z) and the GNSS velocity ENU → NED, so a reader that
//! undoes both sees the same numbers up to PX4's `float32` (and the older layouts' 1e-7°
//! latitude/longitude and mm altitude).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use dgkf_nav::Mounting;
use dgkf_reader::cdr::{self, RosFix};
use dgkf_reader::px4::{SENSOR_COMBINED, VEHICLE_ATTITUDE};
use dgkf_reader::{McapSource, ReadError};

use dgkf_writer::{AtomicFile, ChunkedWriter, WriteError};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// PX4 v1.14 `msg/SensorCombined.msg`.
pub const SENSOR_COMBINED_MSG: &str = "\
# Sensor readings in SI-unit form.
# These fields are scaled and offset-compensated where possible and do not
# change with board revisions and sensor updates.

uint64 timestamp                                # time since system start (microseconds)

int32 RELATIVE_TIMESTAMP_INVALID = 2147483647   # (0x7fffffff) If one of the relative timestamps is set to this value, it means the associated sensor values are invalid

# gyro timstamp is equal to the timestamp of the message
float32[3] gyro_rad                     # average angular rate measured in the FRD body frame XYZ-axis in rad/s over the last gyro sampling period
uint32 gyro_integral_dt                 # gyro measurement sampling period in microseconds

int32 accelerometer_timestamp_relative  # timestamp + accelerometer_timestamp_relative = Accelerometer timestamp
float32[3] accelerometer_m_s2           # average value acceleration measured in the FRD body frame XYZ-axis in m/s^2 over the last accelerometer sampling period
uint32 accelerometer_integral_dt        # accelerometer measurement sampling period in microseconds

uint8 CLIPPING_X = 1
uint8 CLIPPING_Y = 2
uint8 CLIPPING_Z = 4

uint8 accelerometer_clipping    # bitfield indicating if there was any accelerometer clipping (per axis) during the integration time frame
uint8 gyro_clipping             # bitfield indicating if there was any gyro clipping (per axis) during the integration time frame

uint8 accel_calibration_count   # Calibration changed counter. Monotonically increases whenever accelerometer calibration changes.
uint8 gyro_calibration_count    # Calibration changed counter. Monotonically increases whenever rate gyro calibration changes.
";

/// px4_msgs `msg/SensorGps.msg` of PX4 v1.14 (latitude and longitude in 1e-7°, altitude in mm).
pub const SENSOR_GPS_V114_MSG: &str = "\
# GPS position in WGS84 coordinates.
# the field 'timestamp' is for the position & velocity (microseconds)
uint64 timestamp\t\t# time since system start (microseconds)
uint64 timestamp_sample

uint32 device_id                # unique device ID for the sensor that does not change between power cycles

int32 lat\t\t\t# Latitude in 1E-7 degrees
int32 lon\t\t\t# Longitude in 1E-7 degrees
int32 alt\t\t\t# Altitude in 1E-3 meters above MSL, (millimetres)
int32 alt_ellipsoid \t\t# Altitude in 1E-3 meters bove Ellipsoid, (millimetres)

float32 s_variance_m_s\t\t# GPS speed accuracy estimate, (metres/sec)
float32 c_variance_rad\t\t# GPS course accuracy estimate, (radians)
uint8 fix_type # 0-1: no fix, 2: 2D fix, 3: 3D fix, 4: RTCM code differential, 5: Real-Time Kinematic, float, 6: Real-Time Kinematic, fixed, 8: Extrapolated. Some applications will not use the value of this field unless it is at least two, so always correctly fill in the fix.

float32 eph\t\t\t# GPS horizontal position accuracy (metres)
float32 epv\t\t\t# GPS vertical position accuracy (metres)

float32 hdop\t\t\t# Horizontal dilution of precision
float32 vdop\t\t\t# Vertical dilution of precision

int32 noise_per_ms\t\t# GPS noise per millisecond
uint16 automatic_gain_control   # Automatic gain control monitor

uint8 JAMMING_STATE_UNKNOWN  = 0
uint8 JAMMING_STATE_OK       = 1
uint8 JAMMING_STATE_WARNING  = 2
uint8 JAMMING_STATE_CRITICAL = 3
uint8 jamming_state\t\t# indicates whether jamming has been detected or suspected by the receivers. O: Unknown, 1: OK, 2: Warning, 3: Critical
int32 jamming_indicator\t\t# indicates jamming is occurring

float32 vel_m_s\t\t\t# GPS ground speed, (metres/sec)
float32 vel_n_m_s\t\t# GPS North velocity, (metres/sec)
float32 vel_e_m_s\t\t# GPS East velocity, (metres/sec)
float32 vel_d_m_s\t\t# GPS Down velocity, (metres/sec)
float32 cog_rad\t\t\t# Course over ground (NOT heading, but direction of movement), -PI..PI, (radians)
bool vel_ned_valid\t\t# True if NED velocity is valid

int32 timestamp_time_relative\t# timestamp + timestamp_time_relative = Time of the UTC timestamp since system start, (microseconds)
uint64 time_utc_usec\t\t# Timestamp (microseconds, UTC), this is the timestamp which comes from the gps module. It might be unavailable right after cold start, indicated by a value of 0

uint8 satellites_used\t\t# Number of satellites used

float32 heading\t\t\t# heading angle of XYZ body frame rel to NED. Set to NaN if not available and updated (used for dual antenna GPS), (rad, [-PI, PI])
float32 heading_offset\t\t# heading offset of dual antenna array in body frame. Set to NaN if not applicable. (rad, [-PI, PI])
float32 heading_accuracy\t# heading accuracy (rad, [0, 2PI])

float32 rtcm_injection_rate\t# RTCM message injection rate Hz
uint8 selected_rtcm_instance\t# uorb instance that is being used for RTCM corrections
";

/// `msg/SensorGps.msg` of newer PX4 (v1.15 on: latitude and longitude as float64 degrees).
pub const SENSOR_GPS_F64_MSG: &str = "\
# GPS position in WGS84 coordinates.
# the field 'timestamp' is for the position & velocity (microseconds)
uint64 timestamp\t\t# time since system start (microseconds)
uint64 timestamp_sample

uint32 device_id                # unique device ID for the sensor that does not change between power cycles

float64 latitude_deg\t\t# Latitude in degrees, allows centimeter level RTK precision
float64 longitude_deg\t\t# Longitude in degrees, allows centimeter level RTK precision
float64 altitude_msl_m\t\t# Altitude above MSL, meters
float64 altitude_ellipsoid_m\t# Altitude above Ellipsoid, meters

float32 s_variance_m_s\t\t# GPS speed accuracy estimate, (metres/sec)
float32 c_variance_rad\t\t# GPS course accuracy estimate, (radians)
uint8 FIX_TYPE_NONE                   = 1       # Value 0 is also valid to represent no fix.
uint8 FIX_TYPE_2D                     = 2
uint8 FIX_TYPE_3D                     = 3
uint8 FIX_TYPE_RTCM_CODE_DIFFERENTIAL = 4
uint8 FIX_TYPE_RTK_FLOAT              = 5
uint8 FIX_TYPE_RTK_FIXED              = 6
uint8 FIX_TYPE_EXTRAPOLATED           = 8
uint8 fix_type                  # Some applications will not use the value of this field unless it is at least two, so always correctly fill in the fix.

float32 eph\t\t\t# GPS horizontal position accuracy (metres)
float32 epv\t\t\t# GPS vertical position accuracy (metres)

float32 hdop\t\t\t# Horizontal dilution of precision
float32 vdop\t\t\t# Vertical dilution of precision

int32 noise_per_ms\t\t# GPS noise per millisecond
uint16 automatic_gain_control   # Automatic gain control monitor

uint8 JAMMING_STATE_UNKNOWN   = 0 #default
uint8 JAMMING_STATE_OK        = 1
uint8 JAMMING_STATE_MITIGATED = 2
uint8 JAMMING_STATE_DETECTED  = 3
uint8 jamming_state\t      # indicates whether jamming has been detected or suspected by the receivers. O: Unknown, 1: OK, 2: Mitigated, 3: Detected
int32 jamming_indicator\t      # indicates jamming is occurring

uint8 SPOOFING_STATE_UNKNOWN   = 0 #default
uint8 SPOOFING_STATE_OK        = 1
uint8 SPOOFING_STATE_MITIGATED = 2
uint8 SPOOFING_STATE_DETECTED  = 3
uint8 spoofing_state\t       # indicates whether spoofing has been detected or suspected by the receivers. O: Unknown, 1: OK, 2: Mitigated, 3: Detected

# Combined authentication state (e.g. Galileo OSNMA)
uint8 AUTHENTICATION_STATE_UNKNOWN      = 0 #default
uint8 AUTHENTICATION_STATE_INITIALIZING = 1
uint8 AUTHENTICATION_STATE_ERROR        = 2
uint8 AUTHENTICATION_STATE_OK           = 3
uint8 AUTHENTICATION_STATE_DISABLED     = 4
uint8 authentication_state              # GPS signal authentication state

float32 vel_m_s\t\t\t# GPS ground speed, (metres/sec)
float32 vel_n_m_s\t\t# GPS North velocity, (metres/sec)
float32 vel_e_m_s\t\t# GPS East velocity, (metres/sec)
float32 vel_d_m_s\t\t# GPS Down velocity, (metres/sec)
float32 cog_rad\t\t\t# Course over ground (NOT heading, but direction of movement), -PI..PI, (radians)
bool vel_ned_valid\t\t# True if NED velocity is valid

int32 timestamp_time_relative\t# timestamp + timestamp_time_relative = Time of the UTC timestamp since system start, (microseconds)
uint64 time_utc_usec\t\t# Timestamp (microseconds, UTC), this is the timestamp which comes from the gps module. It might be unavailable right after cold start, indicated by a value of 0

uint8 satellites_used\t\t# Number of satellites used

uint32 SYSTEM_ERROR_OK                   = 0 #default
uint32 SYSTEM_ERROR_INCOMING_CORRECTIONS = 1
uint32 system_error                      # General errors with the connected GPS receiver

float32 heading\t\t\t# heading angle of XYZ body frame rel to NED. Set to NaN if not available and updated (used for dual antenna GPS), (rad, [-PI, PI])
float32 heading_offset\t\t# heading offset of dual antenna array in body frame. Set to NaN if not applicable. (rad, [-PI, PI])
float32 heading_accuracy\t# heading accuracy (rad, [0, 2PI])

float32 rtcm_injection_rate\t# RTCM message injection rate Hz
uint8 selected_rtcm_instance\t# uorb instance that is being used for RTCM corrections

bool rtcm_crc_failed\t\t# RTCM message CRC failure detected

uint8 RTCM_MSG_USED_UNKNOWN = 0
uint8 RTCM_MSG_USED_NOT_USED = 1
uint8 RTCM_MSG_USED_USED = 2
uint8 rtcm_msg_used\t\t# Indicates if the RTCM message was used successfully by the receiver

float32 antenna_offset_x\t# [m] [@frame body frame FRD] [@invalid 0 If invalid/unknown] X Position of GNSS antenna
float32 antenna_offset_y\t# [m] [@frame body frame FRD] [@invalid 0 If invalid/unknown] Y Position of GNSS antenna
float32 antenna_offset_z\t# [m] [@frame body frame FRD] [@invalid 0 If invalid/unknown] Z Position of GNSS antenna

# TOPICS sensor_gps vehicle_gps_position
";

/// An older `VehicleGpsPosition` (the uORB `vehicle_gps_position.msg` of PX4 before the
/// SensorGps split, with the `timestamp` px4_msgs adds and the dual-antenna heading): no
/// `timestamp_sample`, `device_id` or jamming state, so every field after `lat` moves.
pub const VEHICLE_GPS_POSITION_OLD_MSG: &str = "\
# GPS position in WGS84 coordinates.
# the field 'timestamp' is for the position & velocity (microseconds)
uint64 timestamp\t\t# time since system start (microseconds)
int32 lat\t\t\t# Latitude in 1E-7 degrees
int32 lon\t\t\t# Longitude in 1E-7 degrees
int32 alt\t\t\t# Altitude in 1E-3 meters above MSL, (millimetres)
int32 alt_ellipsoid \t\t# Altitude in 1E-3 meters bove Ellipsoid, (millimetres)

float32 s_variance_m_s\t\t# GPS speed accuracy estimate, (metres/sec)
float32 c_variance_rad\t\t# GPS course accuracy estimate, (radians)
uint8 fix_type # 0-1: no fix, 2: 2D fix, 3: 3D fix, 4: RTCM code differential, 5: Real-Time Kinematic, float, 6: Real-Time Kinematic, fixed, 8: Extrapolated. Some applications will not use the value of this field unless it is at least two, so always correctly fill in the fix.

float32 eph\t\t\t# GPS horizontal position accuracy (metres)
float32 epv\t\t\t# GPS vertical position accuracy (metres)

float32 hdop\t\t\t# Horizontal dilution of precision
float32 vdop\t\t\t# Vertical dilution of precision

int32 noise_per_ms\t\t# GPS noise per millisecond
int32 jamming_indicator\t\t# indicates jamming is occurring

float32 vel_m_s\t\t\t# GPS ground speed, (metres/sec)
float32 vel_n_m_s\t\t# GPS North velocity, (metres/sec)
float32 vel_e_m_s\t\t# GPS East velocity, (metres/sec)
float32 vel_d_m_s\t\t# GPS Down velocity, (metres/sec)
float32 cog_rad\t\t\t# Course over ground (NOT heading, but direction of movement), -PI..PI, (radians)
bool vel_ned_valid\t\t# True if NED velocity is valid

int32 timestamp_time_relative\t# timestamp + timestamp_time_relative = Time of the UTC timestamp since system start, (microseconds)
uint64 time_utc_usec\t\t# Timestamp (microseconds, UTC), this is the timestamp which comes from the gps module. It might be unavailable right after cold start, indicated by a value of 0

uint8 satellites_used\t\t# Number of satellites used

float32 heading\t\t\t# heading angle of XYZ body frame rel to NED. Set to NaN if not available and updated (used for dual antenna GPS), (rad, [-PI, PI])
float32 heading_offset\t\t# heading offset of dual antenna array in body frame. Set to NaN if not applicable. (rad, [-PI, PI])
";

/// A wire type of the layouts above.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wire {
    /// `bool`.
    Bool,
    /// `uint8`.
    U8,
    /// `uint16`.
    U16,
    /// `int32`.
    I32,
    /// `uint32`.
    U32,
    /// `uint64`.
    U64,
    /// `float32`.
    F32,
    /// `float64`.
    F64,
    /// `float32[3]`.
    F32x3,
    /// `float32[4]`.
    F32x4,
}

use Wire::*;

/// [`SENSOR_COMBINED_MSG`]'s fields in wire order.
pub const SENSOR_COMBINED_FIELDS: &[(Wire, &str)] = &[
    (U64, "timestamp"),
    (F32x3, "gyro_rad"),
    (U32, "gyro_integral_dt"),
    (I32, "accelerometer_timestamp_relative"),
    (F32x3, "accelerometer_m_s2"),
    (U32, "accelerometer_integral_dt"),
    (U8, "accelerometer_clipping"),
    (U8, "gyro_clipping"),
    (U8, "accel_calibration_count"),
    (U8, "gyro_calibration_count"),
];

/// The fields every GNSS layout has from `s_variance_m_s` to `vdop`.
const GPS_ACCURACY: [(Wire, &str); 7] = [
    (F32, "s_variance_m_s"),
    (F32, "c_variance_rad"),
    (U8, "fix_type"),
    (F32, "eph"),
    (F32, "epv"),
    (F32, "hdop"),
    (F32, "vdop"),
];

/// The fields every GNSS layout has from `vel_m_s` to `satellites_used`.
const GPS_VELOCITY: [(Wire, &str); 9] = [
    (F32, "vel_m_s"),
    (F32, "vel_n_m_s"),
    (F32, "vel_e_m_s"),
    (F32, "vel_d_m_s"),
    (F32, "cog_rad"),
    (Bool, "vel_ned_valid"),
    (I32, "timestamp_time_relative"),
    (U64, "time_utc_usec"),
    (U8, "satellites_used"),
];

/// A GNSS message layout: PX4's schema name, its text and its fields in wire order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GpsLayout {
    /// `SensorGps` of PX4 v1.14 ([`SENSOR_GPS_V114_MSG`]).
    SensorGpsV114,
    /// `SensorGps` of PX4 v1.15 on ([`SENSOR_GPS_F64_MSG`]).
    SensorGpsF64,
    /// An older `VehicleGpsPosition` ([`VEHICLE_GPS_POSITION_OLD_MSG`]).
    VehicleGpsPositionOld,
}

impl GpsLayout {
    /// The schema name.
    pub fn schema_name(self) -> &'static str {
        match self {
            GpsLayout::VehicleGpsPositionOld => "px4_msgs/msg/VehicleGpsPosition",
            _ => "px4_msgs/msg/SensorGps",
        }
    }

    /// The schema text.
    pub fn text(self) -> &'static str {
        match self {
            GpsLayout::SensorGpsV114 => SENSOR_GPS_V114_MSG,
            GpsLayout::SensorGpsF64 => SENSOR_GPS_F64_MSG,
            GpsLayout::VehicleGpsPositionOld => VEHICLE_GPS_POSITION_OLD_MSG,
        }
    }

    /// The fields in wire order (as the text has them).
    pub fn fields(self) -> Vec<(Wire, &'static str)> {
        let head: &[(Wire, &str)] = match self {
            GpsLayout::SensorGpsV114 => &[
                (U64, "timestamp"),
                (U64, "timestamp_sample"),
                (U32, "device_id"),
                (I32, "lat"),
                (I32, "lon"),
                (I32, "alt"),
                (I32, "alt_ellipsoid"),
            ],
            GpsLayout::SensorGpsF64 => &[
                (U64, "timestamp"),
                (U64, "timestamp_sample"),
                (U32, "device_id"),
                (F64, "latitude_deg"),
                (F64, "longitude_deg"),
                (F64, "altitude_msl_m"),
                (F64, "altitude_ellipsoid_m"),
            ],
            GpsLayout::VehicleGpsPositionOld => &[
                (U64, "timestamp"),
                (I32, "lat"),
                (I32, "lon"),
                (I32, "alt"),
                (I32, "alt_ellipsoid"),
            ],
        };
        let jamming: &[(Wire, &str)] = match self {
            GpsLayout::SensorGpsV114 => &[
                (I32, "noise_per_ms"),
                (U16, "automatic_gain_control"),
                (U8, "jamming_state"),
                (I32, "jamming_indicator"),
            ],
            GpsLayout::SensorGpsF64 => &[
                (I32, "noise_per_ms"),
                (U16, "automatic_gain_control"),
                (U8, "jamming_state"),
                (I32, "jamming_indicator"),
                (U8, "spoofing_state"),
                (U8, "authentication_state"),
            ],
            GpsLayout::VehicleGpsPositionOld => {
                &[(I32, "noise_per_ms"), (I32, "jamming_indicator")]
            }
        };
        let tail: &[(Wire, &str)] = match self {
            GpsLayout::SensorGpsV114 => &[
                (F32, "heading"),
                (F32, "heading_offset"),
                (F32, "heading_accuracy"),
                (F32, "rtcm_injection_rate"),
                (U8, "selected_rtcm_instance"),
            ],
            GpsLayout::SensorGpsF64 => &[
                (U32, "system_error"),
                (F32, "heading"),
                (F32, "heading_offset"),
                (F32, "heading_accuracy"),
                (F32, "rtcm_injection_rate"),
                (U8, "selected_rtcm_instance"),
                (Bool, "rtcm_crc_failed"),
                (U8, "rtcm_msg_used"),
                (F32, "antenna_offset_x"),
                (F32, "antenna_offset_y"),
                (F32, "antenna_offset_z"),
            ],
            GpsLayout::VehicleGpsPositionOld => &[(F32, "heading"), (F32, "heading_offset")],
        };
        [head, &GPS_ACCURACY, jamming, &GPS_VELOCITY, tail].concat()
    }
}

/// Little-endian CDR: each value aligned to its size after the 4-byte header.
#[derive(Debug)]
struct Enc(Vec<u8>);

impl Enc {
    fn new() -> Enc {
        Enc(vec![0x00, 0x01, 0x00, 0x00])
    }

    fn put(&mut self, bytes: &[u8]) {
        while !(self.0.len() - 4).is_multiple_of(bytes.len()) {
            self.0.push(0);
        }
        self.0.extend_from_slice(bytes);
    }

    /// Writes `value(name)` (the first one, three for a `float32[3]`, four for a `float32[4]`)
    /// for each field.
    fn fields(mut self, fields: &[(Wire, &str)], value: impl Fn(&str) -> [f64; 4]) -> Vec<u8> {
        for &(wire, name) in fields {
            let v = value(name);
            match wire {
                Bool | U8 => self.put(&[v[0] as u8]),
                U16 => self.put(&(v[0] as u16).to_le_bytes()),
                I32 => self.put(&(v[0].round() as i32).to_le_bytes()),
                U32 => self.put(&(v[0] as u32).to_le_bytes()),
                U64 => self.put(&(v[0] as u64).to_le_bytes()),
                F32 => self.put(&(v[0] as f32).to_le_bytes()),
                F64 => self.put(&v[0].to_le_bytes()),
                F32x3 => v[..3]
                    .iter()
                    .for_each(|x| self.put(&(*x as f32).to_le_bytes())),
                F32x4 => v.iter().for_each(|x| self.put(&(*x as f32).to_le_bytes())),
            }
        }
        self.0
    }
}

/// One SensorCombined's readings (FRD axes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuValues {
    /// µs since boot.
    pub timestamp_us: u64,
    /// rad/s, FRD.
    pub gyro_rad: [f64; 3],
    /// m/s², FRD.
    pub accelerometer_m_s2: [f64; 3],
    /// The sampling period, µs.
    pub integral_dt_us: u32,
}

/// Encodes a SensorCombined ([`SENSOR_COMBINED_MSG`]) as CDR.
pub fn sensor_combined(m: &ImuValues) -> Vec<u8> {
    Enc::new().fields(SENSOR_COMBINED_FIELDS, |name| match name {
        "timestamp" => [m.timestamp_us as f64; 4],
        "gyro_rad" => four(m.gyro_rad),
        "accelerometer_m_s2" => four(m.accelerometer_m_s2),
        "gyro_integral_dt" | "accelerometer_integral_dt" => [f64::from(m.integral_dt_us); 4],
        _ => [0.0; 4],
    })
}

/// One GNSS message's readings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GpsValues {
    /// µs since boot.
    pub timestamp_us: u64,
    /// deg.
    pub latitude_deg: f64,
    /// deg.
    pub longitude_deg: f64,
    /// m above MSL.
    pub altitude_m: f64,
    /// NED velocity, m/s.
    pub velocity_ned_mps: [f64; 3],
    /// Speed sigma, m/s.
    pub speed_sigma_mps: f64,
    /// Horizontal and vertical position sigmas, m.
    pub eph_m: f64,
    /// m.
    pub epv_m: f64,
    /// 0–1 none, 2 2D, 3 3D, …
    pub fix_type: u8,
    /// The velocity is valid.
    pub vel_ned_valid: bool,
}

/// Encodes a GNSS message in `layout` as CDR.
pub fn gps(layout: GpsLayout, m: &GpsValues) -> Vec<u8> {
    let [vn, ve, vd] = m.velocity_ned_mps;
    Enc::new().fields(&layout.fields(), |name| {
        [match name {
            "timestamp" | "timestamp_sample" => m.timestamp_us as f64,
            "latitude_deg" => m.latitude_deg,
            "longitude_deg" => m.longitude_deg,
            "altitude_msl_m" | "altitude_ellipsoid_m" => m.altitude_m,
            "lat" => m.latitude_deg * 1e7,
            "lon" => m.longitude_deg * 1e7,
            "alt" | "alt_ellipsoid" => m.altitude_m * 1e3,
            "s_variance_m_s" => m.speed_sigma_mps,
            "fix_type" => f64::from(m.fix_type),
            "eph" => m.eph_m,
            "epv" => m.epv_m,
            "vel_m_s" => vn.hypot(ve),
            "vel_n_m_s" => vn,
            "vel_e_m_s" => ve,
            "vel_d_m_s" => vd,
            "cog_rad" => ve.atan2(vn),
            "vel_ned_valid" => f64::from(u8::from(m.vel_ned_valid)),
            "satellites_used" => 12.0,
            _ => 0.0,
        }; 4]
    })
}

/// A vector as the encoder's four values (the fourth unused).
fn four([x, y, z]: [f64; 3]) -> [f64; 4] {
    [x, y, z, 0.0]
}

/// PX4 v1.14 `msg/VehicleAttitude.msg`.
pub const VEHICLE_ATTITUDE_MSG: &str = "\
# This is similar to the mavlink message ATTITUDE_QUATERNION, but for onboard use

uint64 timestamp\t\t# time since system start (microseconds)

uint64 timestamp_sample # the timestamp of the raw data (microseconds)

float32[4] q\t\t\t# Quaternion rotation from the FRD body frame to the NED earth frame
float32[4] delta_q_reset # Amount by which quaternion has changed during last reset
uint8 quat_reset_counter # Quaternion reset counter

# TOPICS vehicle_attitude vehicle_attitude_groundtruth vehicle_vision_attitude
";

/// [`VEHICLE_ATTITUDE_MSG`]'s fields in wire order.
pub const VEHICLE_ATTITUDE_FIELDS: &[(Wire, &str)] = &[
    (U64, "timestamp"),
    (U64, "timestamp_sample"),
    (F32x4, "q"),
    (F32x4, "delta_q_reset"),
    (U8, "quat_reset_counter"),
];

/// Encodes a VehicleAttitude ([`VEHICLE_ATTITUDE_MSG`]) at `timestamp_us` (also its
/// `timestamp_sample`) with `q` (w, x, y, z), FRD body → NED.
pub fn vehicle_attitude(timestamp_us: u64, q: [f64; 4]) -> Vec<u8> {
    Enc::new().fields(VEHICLE_ATTITUDE_FIELDS, |name| match name {
        "timestamp" | "timestamp_sample" => [timestamp_us as f64; 4],
        "q" => q,
        _ => [0.0; 4],
    })
}

/// `q_ned←frd` (w, x, y, z) of a `base_link` (FLU) → ENU rotation:
/// `q_ned←enu ⊗ q_enu←flu ⊗ q_flu←frd`, the outer two 180° turns about (1, 1, 0)/√2 and x.
pub fn frd_to_ned(enu_from_flu: &UnitQuaternion<f64>) -> [f64; 4] {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let ned_from_enu = UnitQuaternion::new_unchecked(Quaternion::new(0.0, h, h, 0.0));
    let flu_from_frd = UnitQuaternion::new_unchecked(Quaternion::new(0.0, 1.0, 0.0, 0.0));
    let q = ned_from_enu * enu_from_flu * flu_from_frd;
    [q.w, q.i, q.j, q.k]
}

/// Why a log could not be transcoded.
#[derive(Debug, thiserror::Error)]
pub enum Px4Error {
    /// The input could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The output could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// An input message that does not decode as its type.
    #[error("{path}: topic {topic}, message at log time {log_time_ns} ns: {reason}")]
    BadMessage {
        /// The input.
        path: PathBuf,
        /// The message's topic.
        topic: String,
        /// Its log time, ns.
        log_time_ns: u64,
        /// What is wrong.
        reason: String,
    },
}

/// What [`transcode_to_px4`] wrote.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TranscodeStats {
    /// SensorCombined messages.
    pub imu: usize,
    /// GNSS messages (one per velocity record that had a fix before it).
    pub gnss: usize,
    /// VehicleAttitude messages (one per IMU message, when the truth attitude is given).
    pub attitude: usize,
    /// Messages of other channels copied as they were.
    pub copied: usize,
}

/// The px4 topics written.
pub const IMU_TOPIC: &str = "/fmu/out/sensor_combined";
/// The px4 GNSS topic written.
pub const GPS_TOPIC: &str = "/fmu/out/vehicle_gps_position";
/// The px4 attitude topic written.
pub const ATTITUDE_TOPIC: &str = "/fmu/out/vehicle_attitude";

/// The true attitude at a log time (ns) as `q_ned←frd` (w, x, y, z), for VehicleAttitude.
pub type TruthAttitude<'a> = &'a dyn Fn(i64) -> [f64; 4];

/// The output being written: its channels by input channel id or px4 topic.
struct Out {
    w: ChunkedWriter<AtomicFile>,
    path: PathBuf,
    ids: BTreeMap<String, u16>,
    next_id: u16,
    sequence: u32,
}

impl Out {
    fn io(&self, source: std::io::Error) -> WriteError {
        WriteError::Io {
            path: self.path.clone(),
            source,
        }
    }

    /// The channel for `topic` (declared with its own schema, name, encoding and text, on
    /// first use).
    fn channel(
        &mut self,
        topic: &str,
        schema: Option<(&str, &str, &[u8])>,
        enc: &str,
    ) -> Result<u16, WriteError> {
        if let Some(&id) = self.ids.get(topic) {
            return Ok(id);
        }
        let id = self.next_id;
        self.next_id += 1;
        let sid = match schema {
            Some((name, encoding, data)) => {
                self.w
                    .add_schema(id, name, encoding, data)
                    .map_err(|e| self.io(e))?;
                id
            }
            None => 0,
        };
        self.w
            .add_channel(id, sid, topic, enc, &BTreeMap::new())
            .map_err(|e| self.io(e))?;
        self.ids.insert(topic.to_string(), id);
        Ok(id)
    }

    fn message(&mut self, channel: u16, log_time_ns: u64, data: &[u8]) -> Result<(), WriteError> {
        self.sequence = self.sequence.wrapping_add(1);
        self.w
            .message(channel, self.sequence, log_time_ns, log_time_ns, data)
            .map_err(|e| self.io(e))
    }
}

/// The px4 `fix_type` of a NavSatFix status (−1 none, 0 fix, 1 SBAS, 2 GBAS).
fn fix_type(status: i8) -> u8 {
    match status {
        s if s < 0 => 0,
        1 => 4,
        2 => 6,
        _ => 3,
    }
}

/// The GNSS readings of a ROS velocity (ENU) with the latest fix.
fn gps_values(timestamp_us: u64, fix: &RosFix, twist: &cdr::RosTwist) -> GpsValues {
    let [ve, vn, vu] = twist.linear;
    let sigma = |var: f64| if var > 0.0 { var.sqrt() } else { 0.0 };
    GpsValues {
        timestamp_us,
        latitude_deg: fix.latitude_deg,
        longitude_deg: fix.longitude_deg,
        altitude_m: fix.altitude_m,
        velocity_ned_mps: [vn, ve, -vu],
        speed_sigma_mps: sigma(twist.covariance[7]),
        eph_m: fix.horizontal_sigma_m(fix.stamp_ns).unwrap_or(0.0),
        epv_m: sigma(fix.position_covariance[8]),
        fix_type: fix_type(fix.status),
        vel_ned_valid: true,
    }
}

/// The state of one transcoding: the output, the latest fix, the IMU's mounting and the
/// counts.
struct Transcoder<'a> {
    input: &'a Path,
    layout: GpsLayout,
    attitude: Option<TruthAttitude<'a>>,
    out: Out,
    last_fix: Option<RosFix>,
    mounting: Mounting,
    last_imu_ns: Option<u64>,
    stats: TranscodeStats,
}

impl Transcoder<'_> {
    /// Writes what one input message becomes.
    fn message(&mut self, m: &dgkf_reader::RawMessage) -> Result<(), Px4Error> {
        // px4 stamps in µs; here in the recorder's clock (the bridge's synchronised time).
        let timestamp_us = m.log_time_ns / 1000;
        let bad = |reason: cdr::CdrError| Px4Error::BadMessage {
            path: self.input.to_path_buf(),
            topic: m.channel.topic.clone(),
            log_time_ns: m.log_time_ns,
            reason: reason.to_string(),
        };
        let c = &m.channel;
        let schema = c
            .schema
            .as_deref()
            .map(|s| (s.name.as_str(), s.encoding.as_str(), &s.data[..]));
        match schema.map_or("", |s| s.0) {
            "sensor_msgs/msg/Imu" => {
                let r = cdr::imu(&m.data).map_err(bad)?;
                self.imu(m.log_time_ns, timestamp_us, &r)?;
            }
            "tf2_msgs/msg/TFMessage" => {
                // SensorCombined is in the body frame: the mounting is applied here, not
                // carried on.
                let tf = cdr::tf_message(&m.data).map_err(bad)?;
                if let Some([x, y, z, w]) = tf.first().map(|t| t.rotation) {
                    self.mounting = Mounting::from_ros_quaternion(x, y, z, w)
                        .unwrap_or_else(Mounting::identity);
                }
            }
            "sensor_msgs/msg/NavSatFix" => {
                self.last_fix = Some(cdr::nav_sat_fix(&m.data).map_err(bad)?);
            }
            "geometry_msgs/msg/TwistWithCovarianceStamped" => {
                let twist = cdr::twist_with_covariance_stamped(&m.data).map_err(bad)?;
                let Some(fix) = &self.last_fix else {
                    return Ok(());
                };
                let data = gps(self.layout, &gps_values(timestamp_us, fix, &twist));
                let l = self.layout;
                let schema = (l.schema_name(), "ros2msg", l.text().as_bytes());
                let ch = self.out.channel(GPS_TOPIC, Some(schema), "cdr")?;
                self.out.message(ch, m.log_time_ns, &data)?;
                self.stats.gnss += 1;
            }
            _ => {
                let ch = self.out.channel(&c.topic, schema, &c.message_encoding)?;
                self.out.message(ch, m.log_time_ns, &m.data)?;
                self.stats.copied += 1;
            }
        }
        Ok(())
    }

    /// A SensorCombined (sensor frame → base_link → FRD) and, with the truth attitude, a
    /// VehicleAttitude at the same time.
    fn imu(
        &mut self,
        log_time_ns: u64,
        timestamp_us: u64,
        r: &cdr::RosImu,
    ) -> Result<(), Px4Error> {
        let frd = |v: [f64; 3]| {
            let b = self.mounting.to_base(&Vector3::from(v));
            [b.x, -b.y, -b.z]
        };
        let dt_us = self
            .last_imu_ns
            .map_or(0, |t| log_time_ns.saturating_sub(t) / 1000);
        self.last_imu_ns = Some(log_time_ns);
        let data = sensor_combined(&ImuValues {
            timestamp_us,
            gyro_rad: frd(r.angular_velocity),
            accelerometer_m_s2: frd(r.linear_acceleration),
            integral_dt_us: u32::try_from(dt_us).unwrap_or(u32::MAX),
        });
        let schema = (SENSOR_COMBINED, "ros2msg", SENSOR_COMBINED_MSG.as_bytes());
        let ch = self.out.channel(IMU_TOPIC, Some(schema), "cdr")?;
        self.out.message(ch, log_time_ns, &data)?;
        self.stats.imu += 1;
        if let Some(truth) = self.attitude {
            let q = truth(log_time_ns as i64);
            let schema = (VEHICLE_ATTITUDE, "ros2msg", VEHICLE_ATTITUDE_MSG.as_bytes());
            let ch = self.out.channel(ATTITUDE_TOPIC, Some(schema), "cdr")?;
            self.out
                .message(ch, log_time_ns, &vehicle_attitude(timestamp_us, q))?;
            self.stats.attitude += 1;
        }
        Ok(())
    }
}

/// Transcodes a ROS 2 strapdown log into px4_msgs ([module docs](self)): `sensor_msgs/msg/Imu`
/// → [`IMU_TOPIC`] (SensorCombined: the `/tf_static` mounting applied, FLU → FRD, the
/// transforms themselves dropped), each `TwistWithCovarianceStamped` with the latest
/// `NavSatFix` → [`GPS_TOPIC`] in `layout` (ENU → NED), the fixes dropped, with `attitude` a
/// VehicleAttitude per IMU message → [`ATTITUDE_TOPIC`], every other channel copied; log
/// times kept, `timestamp` the log time in µs.
pub fn transcode_to_px4(
    input: &Path,
    output: &Path,
    layout: GpsLayout,
    attitude: Option<TruthAttitude<'_>>,
) -> Result<TranscodeStats, Px4Error> {
    let io = |source| WriteError::Io {
        path: output.to_path_buf(),
        source,
    };
    let w = ChunkedWriter::new(AtomicFile::create(output)?, "ros2", "dgkf-sim px4").map_err(io)?;
    let mut t = Transcoder {
        input,
        layout,
        attitude,
        out: Out {
            w,
            path: output.to_path_buf(),
            ids: BTreeMap::new(),
            next_id: 1,
            sequence: 0,
        },
        last_fix: None,
        mounting: Mounting::identity(),
        last_imu_ns: None,
        stats: TranscodeStats::default(),
    };
    for m in McapSource::open(input)? {
        t.message(&m?)?;
    }
    t.out.w.finish().map_err(io)?.commit()?;
    Ok(t.stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use dgkf_reader::px4::{Px4Decoder, Px4Message};
    use dgkf_reader::ros2msg::{Arity, Base, Primitive, Schema};

    const LAYOUTS: [GpsLayout; 3] = [
        GpsLayout::SensorGpsV114,
        GpsLayout::SensorGpsF64,
        GpsLayout::VehicleGpsPositionOld,
    ];

    /// The wire field lists are the texts' fields, name for name and type for type.
    #[test]
    fn the_field_lists_are_the_schema_texts() {
        let wire = |ty: &dgkf_reader::ros2msg::FieldType| match (&ty.base, ty.arity) {
            (Base::Primitive(Primitive::F32), Arity::Fixed(3)) => Some(F32x3),
            (Base::Primitive(Primitive::F32), Arity::Fixed(4)) => Some(F32x4),
            (Base::Primitive(p), Arity::Single) => Some(match p {
                Primitive::Bool => Bool,
                Primitive::U8 => U8,
                Primitive::U16 => U16,
                Primitive::I32 => I32,
                Primitive::U32 => U32,
                Primitive::U64 => U64,
                Primitive::F32 => F32,
                Primitive::F64 => F64,
                _ => return None,
            }),
            _ => None,
        };
        let mut cases = vec![(
            SENSOR_COMBINED,
            SENSOR_COMBINED_MSG,
            SENSOR_COMBINED_FIELDS.to_vec(),
        )];
        cases.extend(LAYOUTS.map(|l| (l.schema_name(), l.text(), l.fields())));
        cases.push((
            VEHICLE_ATTITUDE,
            VEHICLE_ATTITUDE_MSG,
            VEHICLE_ATTITUDE_FIELDS.to_vec(),
        ));
        for (name, text, fields) in cases {
            let s = Schema::parse(name, text.as_bytes()).unwrap();
            let parsed: Vec<_> = s.messages[0]
                .fields
                .iter()
                .map(|f| (wire(&f.ty).unwrap(), f.name.as_str()))
                .collect();
            assert_eq!(parsed, fields, "{name}");
        }
    }

    #[test]
    fn every_layout_decodes_to_the_values_it_was_given() {
        let v = GpsValues {
            timestamp_us: 42,
            latitude_deg: 40.097_123_4,
            longitude_deg: -105.147_654_3,
            altitude_m: 1600.125,
            velocity_ned_mps: [3.5, -4.25, 0.5],
            speed_sigma_mps: 0.05,
            eph_m: 0.02,
            epv_m: 0.04,
            fix_type: 6,
            vel_ned_valid: true,
        };
        let mut sizes = Vec::new();
        for l in LAYOUTS {
            let data = gps(l, &v);
            sizes.push(data.len());
            let d = Px4Decoder::new(l.schema_name(), "ros2msg", l.text().as_bytes()).unwrap();
            let Px4Message::Gps(g) = d.decode(&data).unwrap() else {
                panic!()
            };
            assert_eq!(g.timestamp_us, 42);
            assert!(
                (g.latitude_deg - v.latitude_deg).abs() < 1e-9,
                "{l:?} {g:?}"
            );
            assert!(
                (g.longitude_deg - v.longitude_deg).abs() < 1e-9,
                "{l:?} {g:?}"
            );
            assert!((g.altitude_m - v.altitude_m).abs() < 1e-9, "{l:?} {g:?}");
            assert_eq!(g.velocity_ned_mps, [3.5, -4.25, 0.5]);
            assert_eq!(g.speed_sigma_mps, Some(f64::from(0.05f32)));
            assert_eq!((g.fix_type, g.vel_ned_valid), (6, Some(true)));
        }
        // Three different layouts.
        sizes.dedup();
        assert_eq!(sizes.len(), 3, "{sizes:?}");
        let imu = ImuValues {
            timestamp_us: 7,
            gyro_rad: [0.5, -0.25, 0.125],
            accelerometer_m_s2: [0.0, 1.0, -9.75],
            integral_dt_us: 10_000,
        };
        let d =
            Px4Decoder::new(SENSOR_COMBINED, "ros2msg", SENSOR_COMBINED_MSG.as_bytes()).unwrap();
        let Px4Message::Imu(m) = d.decode(&sensor_combined(&imu)).unwrap() else {
            panic!()
        };
        assert_eq!(
            (m.gyro_rad, m.accelerometer_m_s2),
            (imu.gyro_rad, imu.accelerometer_m_s2)
        );
        assert_eq!(m.gyro_integral_dt_us, Some(10_000));
    }

    #[test]
    fn the_true_attitude_is_a_vehicle_attitude_with_the_trues_heading() {
        let d =
            Px4Decoder::new(VEHICLE_ATTITUDE, "ros2msg", VEHICLE_ATTITUDE_MSG.as_bytes()).unwrap();
        for (heading, pitch, roll) in [(0.0, 0.0, 0.0), (30.0, 10.0, -5.0), (250.0, -20.0, 15.0)] {
            // base_link → ENU: yaw (counter-clockwise from east) = 90° − heading, then pitch
            // (nose up is negative about y in FLU) and roll.
            let q: f64 = 90.0 - heading;
            let enu_from_flu = UnitQuaternion::from_euler_angles(
                f64::to_radians(roll),
                -f64::to_radians(pitch),
                q.to_radians(),
            );
            let data = vehicle_attitude(5, frd_to_ned(&enu_from_flu));
            let dgkf_reader::Sample::Attitude(a) = d.sample(&data).unwrap() else {
                panic!()
            };
            assert_eq!(a.time_ns, 5000);
            let h = a.heading_deg(None).unwrap();
            let e = dgkf_core::units::heading_difference_deg(h, heading);
            // float32 quaternion components: 1e-7 relative, ~1e-5°.
            assert!(e.abs() < 1e-4, "{heading} {h}");
            // The same rotation as ROS sees it (IMU along base_link, ENU): the same heading.
            let r = enu_from_flu;
            let ros = dgkf_reader::AttitudeSample::new(
                0,
                [r.w, r.i, r.j, r.k],
                dgkf_reader::AttitudeFrame::ImuToEnu,
            )
            .unwrap();
            let e =
                dgkf_core::units::heading_difference_deg(ros.heading_deg(None).unwrap(), heading);
            assert!(e.abs() < 1e-9, "{heading}");
        }
    }
}
