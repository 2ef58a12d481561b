//! px4_msgs channels (PX4's uORB topics bridged to ROS 2), decoded by the schema text the MCAP
//! carries: PX4 changes its field layouts between versions, so fields are found by name in
//! that text ([`crate::decode::ros2msg`]) and read by [`crate::decode::dyncdr`] — no layout is built in.
//!
//! - `px4_msgs/msg/SensorCombined` → an IMU sample: `gyro_rad` and `accelerometer_m_s2` in
//!   PX4's FRD body axes, turned into FLU (x, −y, −z) as the rest of dgkf expects.
//! - `px4_msgs/msg/SensorGps` and the older `VehicleGpsPosition` → a GNSS sample with position
//!   and NED velocity from one message: `latitude_deg`/`longitude_deg`/`altitude_msl_m` (f64,
//!   newer) or `lat`/`lon` (1e-7 deg) and `alt` (mm), `vel_n_m_s`/`vel_e_m_s`/`vel_d_m_s`,
//!   `s_variance_m_s` (a speed sigma despite its name) as the velocity sigma, `eph` as the
//!   position sigma; `fix_type` below 3 (no fix or 2D) and `vel_ned_valid` false are skipped.
//!
//! - `px4_msgs/msg/VehicleAttitude` → an [`AttitudeSample`] (`q`, FRD body → NED), at
//!   `timestamp_sample` when the layout has it (the IMU sample the estimate is for), else
//!   `timestamp`.
//!
//! Time: the payload's `timestamp` (µs) is the sample time, as for every channel
//! (INTERFACES.md); the accelerometer's `accelerometer_timestamp_relative` offset from it (PX4:
//! within one sampling period) is not applied: both vectors are taken at the gyro's time.
//! PX4 stamps in its own clock (µs since boot unless the bridge synchronises it with the
//! agent's), so a log whose px4 channels and other channels (a ROS NavSatFix, say) are in
//! different clocks does not line up; px4 channels alone always do.

use crate::decode::dyncdr::{self, Value};
use crate::decode::ros2msg::{Arity, Base, FieldPath, Schema, SchemaError};
use crate::samples::{schema, AttitudeFrame, AttitudeSample, Bad, GnssSample, ImuSample};

/// The px4 IMU schema.
pub const SENSOR_COMBINED: &str = schema::PX4_IMU;
/// The px4 GNSS schema (PX4 v1.14 on).
pub const SENSOR_GPS: &str = schema::PX4_GPS;
/// The px4 GNSS schema of older versions.
pub const VEHICLE_GPS_POSITION: &str = schema::PX4_GPS_OLD;
/// The px4 attitude estimate schema.
pub const VEHICLE_ATTITUDE: &str = schema::PX4_ATTITUDE;
/// `SensorCombined.RELATIVE_TIMESTAMP_INVALID`: the accelerometer values are invalid.
pub const RELATIVE_TIMESTAMP_INVALID: i64 = 2_147_483_647;

/// Is this a px4 schema dgkf decodes?
pub fn is_px4(schema_name: &str) -> bool {
    [
        SENSOR_COMBINED,
        SENSOR_GPS,
        VEHICLE_GPS_POSITION,
        VEHICLE_ATTITUDE,
    ]
    .contains(&schema_name)
}

/// One SensorCombined message as PX4 wrote it (FRD axes, PX4 units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Px4Imu {
    /// `timestamp`: µs (the gyro's time).
    pub timestamp_us: u64,
    /// `gyro_rad`: rad/s, FRD.
    pub gyro_rad: [f64; 3],
    /// `gyro_integral_dt`: µs.
    pub gyro_integral_dt_us: Option<u64>,
    /// `accelerometer_timestamp_relative`: µs after `timestamp`.
    pub accelerometer_timestamp_relative_us: Option<i64>,
    /// `accelerometer_m_s2`: m/s², FRD.
    pub accelerometer_m_s2: [f64; 3],
    /// `accelerometer_integral_dt`: µs.
    pub accelerometer_integral_dt_us: Option<u64>,
}

impl Px4Imu {
    /// The IMU sample at `time_ns`: both vectors FRD → FLU (x, −y, −z).
    pub fn sample(&self, time_ns: i64) -> ImuSample {
        let flu = |[x, y, z]: [f64; 3]| [x, -y, -z];
        ImuSample {
            time_ns,
            angular_velocity_radps: flu(self.gyro_rad),
            linear_acceleration_mps2: flu(self.accelerometer_m_s2),
        }
    }
}

/// One SensorGps / VehicleGpsPosition message in SI units (degrees for angles).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Px4Gps {
    /// `timestamp`: µs.
    pub timestamp_us: u64,
    /// Latitude, deg.
    pub latitude_deg: f64,
    /// Longitude, deg.
    pub longitude_deg: f64,
    /// Altitude above MSL, m.
    pub altitude_m: f64,
    /// `vel_n_m_s`, `vel_e_m_s`, `vel_d_m_s`: NED velocity, m/s.
    pub velocity_ned_mps: [f64; 3],
    /// `s_variance_m_s`: speed accuracy (a sigma), m/s.
    pub speed_sigma_mps: Option<f64>,
    /// `eph`: horizontal position accuracy, m.
    pub eph_m: Option<f64>,
    /// `epv`: vertical position accuracy, m.
    pub epv_m: Option<f64>,
    /// `fix_type`: 0–1 none, 2 2D, 3 3D, 4+ differential / RTK.
    pub fix_type: i64,
    /// `vel_ned_valid`, when the layout has it.
    pub vel_ned_valid: Option<bool>,
}

/// Fix types below this are not used (no fix, 2D).
pub const MIN_FIX_TYPE: i64 = 3;

impl Px4Gps {
    /// The GNSS sample at `time_ns`: a 3D fix with a valid, plausible velocity.
    pub fn sample(&self, time_ns: i64) -> Result<GnssSample, Bad> {
        if self.fix_type < MIN_FIX_TYPE {
            return Err(Bad::new("no fix", format!("fix_type {}", self.fix_type)));
        }
        if self.vel_ned_valid == Some(false) {
            return Err(Bad::new("no velocity", "vel_ned_valid is false"));
        }
        let [vn, ve, vd] = self.velocity_ned_mps;
        crate::decode::check::finite(&[
            self.latitude_deg,
            self.longitude_deg,
            self.altitude_m,
            vn,
            ve,
            vd,
        ])?;
        crate::decode::check::plausible(self.latitude_deg, self.longitude_deg, vn, ve)?;
        let positive = |v: Option<f64>| v.filter(|s| s.is_finite() && *s > 0.0);
        Ok(GnssSample {
            time_ns,
            latitude_deg: self.latitude_deg,
            longitude_deg: self.longitude_deg,
            altitude_m: self.altitude_m,
            velocity_north_mps: vn,
            velocity_east_mps: ve,
            velocity_up_mps: -vd,
            velocity_sigma_mps: positive(self.speed_sigma_mps),
            position_sigma_m: positive(self.eph_m),
        })
    }
}

/// A field the layout has: its name (for errors), where it is, and the scale to SI / deg.
#[derive(Clone, Debug)]
struct Named {
    name: &'static str,
    path: FieldPath,
    scale: f64,
}

impl Named {
    fn value<'v>(&self, v: &'v Value) -> Result<&'v Value, Bad> {
        v.get(&self.path)
            .ok_or_else(|| Bad::new("invalid cdr", format!("field `{}` not decoded", self.name)))
    }

    fn number(&self, v: &Value) -> Result<f64, Bad> {
        let x = self.value(v)?;
        x.as_f64().map(|x| x * self.scale).ok_or_else(|| {
            Bad::new(
                "invalid cdr",
                format!("field `{}` is not a number", self.name),
            )
        })
    }

    fn integer(&self, v: &Value) -> Result<i64, Bad> {
        self.value(v)?.as_i64().ok_or_else(|| {
            Bad::new(
                "out of range",
                format!("field `{}` is not an integer", self.name),
            )
        })
    }

    /// A fixed array of `N` numbers.
    fn array<const N: usize>(&self, v: &Value) -> Result<[f64; N], Bad> {
        let bad = || {
            Bad::new(
                "invalid cdr",
                format!("field `{}` is not {N} numbers", self.name),
            )
        };
        let items = self
            .value(v)?
            .as_array()
            .filter(|a| a.len() == N)
            .ok_or_else(bad)?;
        let mut out = [0.0; N];
        for (o, x) in out.iter_mut().zip(items) {
            *o = x.as_f64().ok_or_else(bad)?;
        }
        Ok(out)
    }

    /// A non-negative integer.
    fn unsigned(&self, v: &Value) -> Result<u64, Bad> {
        let i = self.integer(v)?;
        u64::try_from(i)
            .map_err(|_| Bad::new("out of range", format!("field `{}` is {i}", self.name)))
    }
}

/// An optional field's number.
fn optional(f: &Option<Named>, v: &Value) -> Result<Option<f64>, Bad> {
    f.as_ref().map(|f| f.number(v)).transpose()
}

/// An optional field's non-negative integer.
fn optional_u64(f: &Option<Named>, v: &Value) -> Result<Option<u64>, Bad> {
    f.as_ref().map(|f| f.unsigned(v)).transpose()
}

/// A `timestamp` in µs as ns.
fn us_to_ns(name: &str, us: u64) -> Result<i64, Bad> {
    us.checked_mul(1000)
        .and_then(|ns| i64::try_from(ns).ok())
        .ok_or_else(|| Bad::new("out of range", format!("`{name}` {us} µs")))
}

/// Where one layout keeps the fields of a SensorCombined.
#[derive(Clone, Debug)]
struct ImuFields {
    timestamp: Named,
    gyro: Named,
    gyro_dt: Option<Named>,
    accel_relative: Option<Named>,
    accel: Named,
    accel_dt: Option<Named>,
}

/// Where one layout keeps the fields of a GNSS message.
#[derive(Clone, Debug)]
struct GpsFields {
    timestamp: Named,
    latitude: Named,
    longitude: Named,
    altitude: Named,
    velocity_ned: [Named; 3],
    speed_sigma: Option<Named>,
    eph: Option<Named>,
    epv: Option<Named>,
    fix_type: Named,
    vel_ned_valid: Option<Named>,
}

/// Where one layout keeps the fields of a VehicleAttitude.
#[derive(Clone, Debug)]
struct AttitudeFields {
    timestamp: Named,
    timestamp_sample: Option<Named>,
    q: Named,
}

#[derive(Clone, Debug)]
enum Fields {
    Imu(Box<ImuFields>),
    Gps(Box<GpsFields>),
    Attitude(Box<AttitudeFields>),
}

/// One VehicleAttitude message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Px4Attitude {
    /// `timestamp`: µs.
    pub timestamp_us: u64,
    /// `timestamp_sample`: µs, the time of the IMU sample the estimate is for.
    pub timestamp_sample_us: Option<u64>,
    /// `q`: (w, x, y, z), FRD body → NED.
    pub q: [f64; 4],
}

/// What a px4 message decodes to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Px4Message {
    /// A SensorCombined.
    Imu(Px4Imu),
    /// A SensorGps / VehicleGpsPosition.
    Gps(Px4Gps),
    /// A VehicleAttitude.
    Attitude(Px4Attitude),
}

/// A px4 channel's decoder, made once from the channel's schema.
#[derive(Clone, Debug)]
pub struct Px4Decoder {
    schema: Schema,
    fields: Fields,
}

/// What a field must be.
#[derive(Clone, Copy, PartialEq)]
enum Shape {
    /// One number.
    Scalar,
    /// A fixed array of this many numbers.
    Fixed(usize),
}

/// The field `name` if the schema has it (None), with the `shape` it must have (an error).
fn find(
    schema: &Schema,
    name: &'static str,
    scale: f64,
    shape: Shape,
) -> Result<Option<Named>, SchemaError> {
    let Some(path) = schema.field(name) else {
        return Ok(None);
    };
    let numeric = matches!(path.ty.base, Base::Primitive(p) if p.is_numeric());
    let arity_ok = match shape {
        Shape::Scalar => path.ty.arity == Arity::Single,
        Shape::Fixed(n) => path.ty.arity == Arity::Fixed(n),
    };
    if numeric && arity_ok {
        return Ok(Some(Named { name, path, scale }));
    }
    Err(SchemaError::Field {
        message: schema.name().to_string(),
        field: name.to_string(),
        reason: format!(
            "is {}, expected {}",
            schema.type_name(&path.ty),
            match shape {
                Shape::Scalar => "one number".to_string(),
                Shape::Fixed(n) => format!("an array of {n} numbers"),
            }
        ),
    })
}

/// An optional scalar field in SI units as written.
fn scalar(schema: &Schema, name: &'static str) -> Result<Option<Named>, SchemaError> {
    find(schema, name, 1.0, Shape::Scalar)
}

/// The first of `names` (with their scales) the schema has; an error naming them if none.
fn required(
    schema: &Schema,
    names: &[(&'static str, f64)],
    shape: Shape,
) -> Result<Named, SchemaError> {
    for &(name, scale) in names {
        if let Some(f) = find(schema, name, scale, shape)? {
            return Ok(f);
        }
    }
    let list: Vec<&str> = names.iter().map(|n| n.0).collect();
    Err(SchemaError::Field {
        message: schema.name().to_string(),
        field: list.join("` or `"),
        reason: "is missing".into(),
    })
}

fn imu_fields(s: &Schema) -> Result<ImuFields, SchemaError> {
    Ok(ImuFields {
        timestamp: required(s, &[("timestamp", 1.0)], Shape::Scalar)?,
        gyro: required(s, &[("gyro_rad", 1.0)], Shape::Fixed(3))?,
        gyro_dt: scalar(s, "gyro_integral_dt")?,
        accel_relative: scalar(s, "accelerometer_timestamp_relative")?,
        accel: required(s, &[("accelerometer_m_s2", 1.0)], Shape::Fixed(3))?,
        accel_dt: scalar(s, "accelerometer_integral_dt")?,
    })
}

fn gps_fields(s: &Schema) -> Result<GpsFields, SchemaError> {
    let one = |name| required(s, &[(name, 1.0)], Shape::Scalar);
    Ok(GpsFields {
        timestamp: one("timestamp")?,
        latitude: required(s, &[("latitude_deg", 1.0), ("lat", 1e-7)], Shape::Scalar)?,
        longitude: required(s, &[("longitude_deg", 1.0), ("lon", 1e-7)], Shape::Scalar)?,
        altitude: required(s, &[("altitude_msl_m", 1.0), ("alt", 1e-3)], Shape::Scalar)?,
        velocity_ned: [one("vel_n_m_s")?, one("vel_e_m_s")?, one("vel_d_m_s")?],
        speed_sigma: scalar(s, "s_variance_m_s")?,
        eph: scalar(s, "eph")?,
        epv: scalar(s, "epv")?,
        fix_type: one("fix_type")?,
        vel_ned_valid: scalar(s, "vel_ned_valid")?,
    })
}

fn attitude_fields(s: &Schema) -> Result<AttitudeFields, SchemaError> {
    Ok(AttitudeFields {
        timestamp: required(s, &[("timestamp", 1.0)], Shape::Scalar)?,
        timestamp_sample: scalar(s, "timestamp_sample")?,
        q: required(s, &[("q", 1.0)], Shape::Fixed(4))?,
    })
}

impl ImuFields {
    fn decode(&self, v: &Value) -> Result<Px4Imu, Bad> {
        Ok(Px4Imu {
            timestamp_us: self.timestamp.unsigned(v)?,
            gyro_rad: self.gyro.array(v)?,
            gyro_integral_dt_us: optional_u64(&self.gyro_dt, v)?,
            accelerometer_timestamp_relative_us: self
                .accel_relative
                .as_ref()
                .map(|r| r.integer(v))
                .transpose()?,
            accelerometer_m_s2: self.accel.array(v)?,
            accelerometer_integral_dt_us: optional_u64(&self.accel_dt, v)?,
        })
    }
}

impl GpsFields {
    fn decode(&self, v: &Value) -> Result<Px4Gps, Bad> {
        let [n, e, d] = &self.velocity_ned;
        Ok(Px4Gps {
            timestamp_us: self.timestamp.unsigned(v)?,
            latitude_deg: self.latitude.number(v)?,
            longitude_deg: self.longitude.number(v)?,
            altitude_m: self.altitude.number(v)?,
            velocity_ned_mps: [n.number(v)?, e.number(v)?, d.number(v)?],
            speed_sigma_mps: optional(&self.speed_sigma, v)?,
            eph_m: optional(&self.eph, v)?,
            epv_m: optional(&self.epv, v)?,
            fix_type: self.fix_type.integer(v)?,
            vel_ned_valid: optional(&self.vel_ned_valid, v)?.map(|b| b != 0.0),
        })
    }
}

impl AttitudeFields {
    fn decode(&self, v: &Value) -> Result<Px4Attitude, Bad> {
        Ok(Px4Attitude {
            timestamp_us: self.timestamp.unsigned(v)?,
            timestamp_sample_us: optional_u64(&self.timestamp_sample, v)?,
            q: self.q.array(v)?,
        })
    }
}

impl Px4Decoder {
    /// The decoder of a channel whose schema is `schema_name` (a px4 one, [`is_px4`]) in
    /// `encoding` (`ros2msg`) with definition `text`: an error names what is missing or wrong.
    pub fn new(schema_name: &str, encoding: &str, text: &[u8]) -> Result<Px4Decoder, SchemaError> {
        if encoding != "ros2msg" {
            return Err(SchemaError::Encoding {
                message: schema_name.to_string(),
                encoding: encoding.to_string(),
            });
        }
        if text.iter().all(u8::is_ascii_whitespace) {
            return Err(SchemaError::Empty {
                message: schema_name.to_string(),
            });
        }
        let schema = Schema::parse(schema_name, text)?;
        let fields = match schema_name {
            SENSOR_COMBINED => Fields::Imu(Box::new(imu_fields(&schema)?)),
            VEHICLE_ATTITUDE => Fields::Attitude(Box::new(attitude_fields(&schema)?)),
            _ => Fields::Gps(Box::new(gps_fields(&schema)?)),
        };
        Ok(Px4Decoder { schema, fields })
    }

    /// Decodes one CDR message of the channel.
    pub fn decode(&self, data: &[u8]) -> Result<Px4Message, Bad> {
        let v = dyncdr::decode(&self.schema, data).map_err(|e| {
            let kind = match e.cause {
                crate::decode::cdr::CdrError::Truncated { .. } => "truncated cdr",
                _ => "invalid cdr",
            };
            Bad::new(kind, format!("{}: {e}", self.schema.name()))
        })?;
        Ok(match &self.fields {
            Fields::Imu(f) => Px4Message::Imu(f.decode(&v)?),
            Fields::Gps(f) => Px4Message::Gps(f.decode(&v)?),
            Fields::Attitude(f) => Px4Message::Attitude(f.decode(&v)?),
        })
    }

    /// Decodes one message into its sample at its payload time (module docs).
    pub fn sample(&self, data: &[u8]) -> Result<crate::samples::Sample, Bad> {
        match self.decode(data)? {
            Px4Message::Imu(m) => {
                if m.accelerometer_timestamp_relative_us == Some(RELATIVE_TIMESTAMP_INVALID) {
                    return Err(Bad::new(
                        "invalid accelerometer",
                        "accelerometer_timestamp_relative is RELATIVE_TIMESTAMP_INVALID",
                    ));
                }
                let s = m.sample(us_to_ns("timestamp", m.timestamp_us)?);
                crate::decode::check::finite(&s.angular_velocity_radps)?;
                crate::decode::check::finite(&s.linear_acceleration_mps2)?;
                Ok(crate::samples::Sample::Imu(s))
            }
            Px4Message::Gps(m) => m
                .sample(us_to_ns("timestamp", m.timestamp_us)?)
                .map(crate::samples::Sample::Gnss),
            Px4Message::Attitude(m) => {
                let time_ns = match m.timestamp_sample_us {
                    Some(us) => us_to_ns("timestamp_sample", us)?,
                    None => us_to_ns("timestamp", m.timestamp_us)?,
                };
                AttitudeSample::new(time_ns, m.q, AttitudeFrame::BodyFrdToNed)
                    .map(crate::samples::Sample::Attitude)
                    .ok_or_else(|| {
                        Bad::new("invalid attitude", format!("q {:?} is not a rotation", m.q))
                    })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samples::Sample;

    /// A CDR encoder for the tests: each value aligned to its size after the header.
    #[derive(Default)]
    struct Enc(Vec<u8>);

    impl Enc {
        fn put(&mut self, bytes: &[u8]) -> &mut Self {
            while !self.0.len().is_multiple_of(bytes.len()) {
                self.0.push(0);
            }
            self.0.extend_from_slice(bytes);
            self
        }
        fn f32s(&mut self, v: [f32; 3]) -> &mut Self {
            v.iter().fold(self, |e, x| e.put(&x.to_le_bytes()))
        }
        fn done(&self) -> Vec<u8> {
            [&[0u8, 1, 0, 0][..], &self.0].concat()
        }
    }

    /// PX4 v1.14 `msg/SensorCombined.msg` (comments shortened).
    const SENSOR_COMBINED_V114: &str = "\
uint64 timestamp # time since system start (microseconds)
int32 RELATIVE_TIMESTAMP_INVALID = 2147483647 # (0x7fffffff)
float32[3] gyro_rad # FRD body frame XYZ-axis in rad/s
uint32 gyro_integral_dt # microseconds
int32 accelerometer_timestamp_relative # timestamp + this = Accelerometer timestamp
float32[3] accelerometer_m_s2 # FRD body frame XYZ-axis in m/s^2
uint32 accelerometer_integral_dt # microseconds
uint8 CLIPPING_X = 1
uint8 accelerometer_clipping
uint8 gyro_clipping
uint8 accel_calibration_count
uint8 gyro_calibration_count
";

    fn sensor_combined(relative: i32) -> Vec<u8> {
        let mut e = Enc::default();
        e.put(&123_456_789u64.to_le_bytes())
            .f32s([0.125, -0.25, 0.5])
            .put(&4000u32.to_le_bytes())
            .put(&relative.to_le_bytes())
            .f32s([1.0, 2.0, -9.75])
            .put(&4000u32.to_le_bytes())
            .put(&[0, 0, 1, 1]);
        e.done()
    }

    #[test]
    fn sensor_combined_is_an_imu_sample_in_flu_at_log_time() {
        let d =
            Px4Decoder::new(SENSOR_COMBINED, "ros2msg", SENSOR_COMBINED_V114.as_bytes()).unwrap();
        let Px4Message::Imu(m) = d.decode(&sensor_combined(-200)).unwrap() else {
            panic!()
        };
        assert_eq!(m.timestamp_us, 123_456_789);
        assert_eq!(m.gyro_integral_dt_us, Some(4000));
        assert_eq!(m.accelerometer_timestamp_relative_us, Some(-200));
        let Sample::Imu(s) = d.sample(&sensor_combined(0)).unwrap() else {
            panic!()
        };
        // The payload's µs, not the log time.
        assert_eq!(s.time_ns, 123_456_789_000);
        assert_eq!(s.angular_velocity_radps, [0.125, 0.25, -0.5]);
        assert_eq!(s.linear_acceleration_mps2, [1.0, -2.0, 9.75]);
        let e = d.sample(&sensor_combined(i32::MAX)).unwrap_err();
        assert_eq!(e.kind, "invalid accelerometer");
        let full = sensor_combined(0);
        let e = d.sample(&full[..26]).unwrap_err();
        assert_eq!(e.kind, "truncated cdr");
        assert!(e.detail.contains("`gyro_integral_dt`"), "{e}");
        // A timestamp beyond i64 nanoseconds.
        let mut late = full.clone();
        late[4..12].copy_from_slice(&u64::MAX.to_le_bytes());
        assert_eq!(d.sample(&late).unwrap_err().kind, "out of range");
    }

    /// A newer SensorGps (f64 degrees and metres), trimmed to the fields around the ones used.
    const SENSOR_GPS_NEW: &str = "\
uint64 timestamp
uint64 timestamp_sample
uint32 device_id
float64 latitude_deg
float64 longitude_deg
float64 altitude_msl_m
float64 altitude_ellipsoid_m
float32 s_variance_m_s
float32 c_variance_rad
uint8 FIX_TYPE_3D = 3
uint8 fix_type
float32 eph
float32 epv
string name   # not in PX4: a variable-length field before the velocity
float32 vel_m_s
float32 vel_n_m_s
float32 vel_e_m_s
float32 vel_d_m_s
float32 cog_rad
bool vel_ned_valid
int32 timestamp_time_relative
uint64 time_utc_usec
";

    /// An older VehicleGpsPosition (1e-7 deg, mm) with other fields between.
    const VEHICLE_GPS_OLD: &str = "\
uint64 timestamp
int32 lat # 1E-7 degrees
int32 lon
int32 alt # millimetres
int32 alt_ellipsoid
float32 s_variance_m_s
float32 c_variance_rad
uint8 fix_type
float32 eph
float32 epv
float32 hdop
float32 vdop
int32 noise_per_ms
int32 jamming_indicator
float32 vel_m_s
float32 vel_n_m_s
float32 vel_e_m_s
float32 vel_d_m_s
float32 cog_rad
bool vel_ned_valid
";

    fn gps_new(fix_type: u8, valid: bool) -> Vec<u8> {
        let mut e = Enc::default();
        e.put(&1u64.to_le_bytes())
            .put(&2u64.to_le_bytes())
            .put(&3u32.to_le_bytes());
        for v in [47.123_456_7f64, 8.765_432_1, 432.125, 480.0] {
            e.put(&v.to_le_bytes());
        }
        e.put(&0.25f32.to_le_bytes())
            .put(&0.1f32.to_le_bytes())
            .put(&[fix_type]);
        e.put(&1.5f32.to_le_bytes()).put(&2.5f32.to_le_bytes());
        e.put(&4u32.to_le_bytes()).put(b"gps\0");
        for v in [5.0f32, 3.0, 4.0, -0.5, 0.9] {
            e.put(&v.to_le_bytes());
        }
        e.put(&[u8::from(valid)])
            .put(&7i32.to_le_bytes())
            .put(&8u64.to_le_bytes());
        e.done()
    }

    fn gps_old() -> Vec<u8> {
        let mut e = Enc::default();
        e.put(&1u64.to_le_bytes());
        for v in [471_234_567i32, 87_654_321, 432_125, 480_000] {
            e.put(&v.to_le_bytes());
        }
        e.put(&0.25f32.to_le_bytes())
            .put(&0.1f32.to_le_bytes())
            .put(&[3]);
        for v in [1.5f32, 2.5, 0.8, 0.9] {
            e.put(&v.to_le_bytes());
        }
        e.put(&0i32.to_le_bytes()).put(&0i32.to_le_bytes());
        for v in [5.0f32, 3.0, 4.0, -0.5, 0.9] {
            e.put(&v.to_le_bytes());
        }
        e.put(&[1]);
        e.done()
    }

    #[test]
    fn the_same_gnss_sample_from_two_layouts() {
        let new = Px4Decoder::new(SENSOR_GPS, "ros2msg", SENSOR_GPS_NEW.as_bytes()).unwrap();
        let old =
            Px4Decoder::new(VEHICLE_GPS_POSITION, "ros2msg", VEHICLE_GPS_OLD.as_bytes()).unwrap();
        let Sample::Gnss(a) = new.sample(&gps_new(3, true)).unwrap() else {
            panic!()
        };
        let Sample::Gnss(b) = old.sample(&gps_old()).unwrap() else {
            panic!()
        };
        for g in [a, b] {
            assert_eq!(g.time_ns, 1000);
            assert!((g.latitude_deg - 47.123_456_7).abs() < 1e-12, "{g:?}");
            assert!((g.longitude_deg - 8.765_432_1).abs() < 1e-12, "{g:?}");
            assert!((g.altitude_m - 432.125).abs() < 1e-9, "{g:?}");
            // NED → north, east, up.
            assert_eq!(
                (g.velocity_north_mps, g.velocity_east_mps, g.velocity_up_mps),
                (3.0, 4.0, 0.5)
            );
            assert_eq!(g.velocity_sigma_mps, Some(0.25));
            assert_eq!(g.position_sigma_m, Some(1.5));
        }
    }

    #[test]
    fn no_3d_fix_or_no_valid_velocity_is_skipped() {
        let d = Px4Decoder::new(SENSOR_GPS, "ros2msg", SENSOR_GPS_NEW.as_bytes()).unwrap();
        for fix in [0, 1, 2] {
            let e = d.sample(&gps_new(fix, true)).unwrap_err();
            assert_eq!(e.kind, "no fix");
        }
        assert!(d.sample(&gps_new(6, true)).is_ok());
        assert_eq!(
            d.sample(&gps_new(3, false)).unwrap_err().kind,
            "no velocity"
        );
    }

    #[test]
    fn a_schema_without_what_dgkf_needs_is_an_error_naming_the_field() {
        let no_gyro = SENSOR_COMBINED_V114.replace("float32[3] gyro_rad", "float32[3] gyro");
        let e = Px4Decoder::new(SENSOR_COMBINED, "ros2msg", no_gyro.as_bytes()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "px4_msgs/SensorCombined: field `gyro_rad` is missing"
        );
        let scalar = SENSOR_COMBINED_V114.replace("float32[3] gyro_rad", "float32 gyro_rad");
        let e = Px4Decoder::new(SENSOR_COMBINED, "ros2msg", scalar.as_bytes()).unwrap_err();
        assert!(
            e.to_string().contains("is float32, expected an array of 3"),
            "{e}"
        );
        let e = Px4Decoder::new(SENSOR_GPS, "ros2msg", b"uint64 timestamp\n").unwrap_err();
        assert!(e.to_string().contains("`latitude_deg` or `lat`"), "{e}");
        let e = Px4Decoder::new(SENSOR_GPS, "ros2idl", b"module x {};").unwrap_err();
        assert!(matches!(e, SchemaError::Encoding { .. }), "{e}");
        let e = Px4Decoder::new(SENSOR_GPS, "ros2msg", b"").unwrap_err();
        assert!(matches!(e, SchemaError::Empty { .. }), "{e}");
    }

    /// PX4 v1.14 `msg/VehicleAttitude.msg` (comments shortened).
    const VEHICLE_ATTITUDE_V114: &str = "\
uint64 timestamp # time since system start (microseconds)
uint64 timestamp_sample # the timestamp of the raw data (microseconds)
float32[4] q # Quaternion rotation from the FRD body frame to the NED earth frame
float32[4] delta_q_reset # Amount by which quaternion has changed during last reset
uint8 quat_reset_counter # Quaternion reset counter
# TOPICS vehicle_attitude vehicle_attitude_groundtruth vehicle_vision_attitude
";

    fn vehicle_attitude(q: [f32; 4]) -> Vec<u8> {
        let mut e = Enc::default();
        e.put(&2_000_000u64.to_le_bytes())
            .put(&1_999_000u64.to_le_bytes());
        q.iter().fold(&mut e, |e, x| e.put(&x.to_le_bytes()));
        e.f32s([0.0; 3]).put(&0f32.to_le_bytes()).put(&[0]);
        e.done()
    }

    #[test]
    fn vehicle_attitude_is_a_heading_at_its_sample_time() {
        let d = Px4Decoder::new(
            VEHICLE_ATTITUDE,
            "ros2msg",
            VEHICLE_ATTITUDE_V114.as_bytes(),
        )
        .unwrap();
        // 30° about down (NED): heading 30° clockwise from north.
        let (s, c) = 15f32.to_radians().sin_cos();
        let Sample::Attitude(a) = d.sample(&vehicle_attitude([c, 0.0, 0.0, s])).unwrap() else {
            panic!()
        };
        assert_eq!(a.time_ns, 1_999_000_000);
        assert_eq!(a.frame, AttitudeFrame::BodyFrdToNed);
        assert!((a.heading_deg(None).unwrap() - 30.0).abs() < 1e-4, "{a:?}");
        // A zero or NaN quaternion is skipped, named.
        for q in [[0.0; 4], [f32::NAN, 0.0, 0.0, 1.0]] {
            let e = d.sample(&vehicle_attitude(q)).unwrap_err();
            assert_eq!(e.kind, "invalid attitude", "{e}");
        }
        // Truncated: the field named.
        let full = vehicle_attitude([1.0, 0.0, 0.0, 0.0]);
        let e = d.sample(&full[..30]).unwrap_err();
        assert!(
            e.kind == "truncated cdr" && e.detail.contains("`q[2]`"),
            "{e}"
        );
        // Without timestamp_sample (older layouts): at timestamp.
        let old = VEHICLE_ATTITUDE_V114.replace("uint64 timestamp_sample", "uint64 other");
        let d = Px4Decoder::new(VEHICLE_ATTITUDE, "ros2msg", old.as_bytes()).unwrap();
        assert_eq!(d.sample(&full).unwrap().time_ns(), 2_000_000_000);
        // Without q: the error names it.
        let no_q = VEHICLE_ATTITUDE_V114.replace("float32[4] q ", "float32[4] quat ");
        let e = Px4Decoder::new(VEHICLE_ATTITUDE, "ros2msg", no_q.as_bytes()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "px4_msgs/VehicleAttitude: field `q` is missing"
        );
    }
}
