//! px4_msgs channels (PX4's uORB topics bridged to ROS 2), decoded by the schema text the MCAP
//! carries: PX4 changes its field layouts between versions, so fields are found by name in
//! that text ([`crate::ros2msg`]) and read by [`crate::dyncdr`] — no layout is built in.
//!
//! - `px4_msgs/msg/SensorCombined` → an IMU sample: `gyro_rad` and `accelerometer_m_s2` in
//!   PX4's FRD body axes, turned into FLU (x, −y, −z) as the rest of dgkf expects.
//! - `px4_msgs/msg/SensorGps` and the older `VehicleGpsPosition` → a GNSS sample with position
//!   and NED velocity from one message: `latitude_deg`/`longitude_deg`/`altitude_msl_m` (f64,
//!   newer) or `lat`/`lon` (1e-7 deg) and `alt` (mm), `vel_n_m_s`/`vel_e_m_s`/`vel_d_m_s`,
//!   `s_variance_m_s` (a speed sigma despite its name) as the velocity sigma, `eph` as the
//!   position sigma; `fix_type` below 3 (no fix or 2D) and `vel_ned_valid` false are skipped.
//!
//! Time: PX4's `timestamp` is µs since the autopilot booted, not Unix time, so the sample
//! time is the MCAP log time (the recorder's clock, like the header stamps of the ROS
//! channels); `timestamp` is kept in [`Px4Imu`] / [`Px4Gps`].

use crate::dyncdr::{self, Value};
use crate::ros2msg::{Arity, Base, FieldPath, Schema, SchemaError};
use crate::samples::{Bad, GnssSample, ImuSample};

/// The px4 IMU schema.
pub const SENSOR_COMBINED: &str = "px4_msgs/msg/SensorCombined";
/// The px4 GNSS schema (PX4 v1.14 on).
pub const SENSOR_GPS: &str = "px4_msgs/msg/SensorGps";
/// The px4 GNSS schema of older versions.
pub const VEHICLE_GPS_POSITION: &str = "px4_msgs/msg/VehicleGpsPosition";
/// `SensorCombined.RELATIVE_TIMESTAMP_INVALID`: the accelerometer values are invalid.
pub const RELATIVE_TIMESTAMP_INVALID: i64 = 2_147_483_647;

/// Is this a px4 schema dgkf decodes?
pub fn is_px4(schema_name: &str) -> bool {
    [SENSOR_COMBINED, SENSOR_GPS, VEHICLE_GPS_POSITION].contains(&schema_name)
}

/// One SensorCombined message as PX4 wrote it (FRD axes, PX4 units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Px4Imu {
    /// `timestamp`: µs since boot (the gyro's time).
    pub timestamp_us: Option<u64>,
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
    /// `timestamp`: µs since boot.
    pub timestamp_us: Option<u64>,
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
        crate::decode::finite(&[
            self.latitude_deg,
            self.longitude_deg,
            self.altitude_m,
            vn,
            ve,
            vd,
        ])?;
        crate::decode::plausible(self.latitude_deg, self.longitude_deg, vn, ve)?;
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

    fn vector3(&self, v: &Value) -> Result<[f64; 3], Bad> {
        match self.value(v)?.as_array() {
            Some([x, y, z]) => match (x.as_f64(), y.as_f64(), z.as_f64()) {
                (Some(x), Some(y), Some(z)) => Ok([x, y, z]),
                _ => Err(Bad::new("invalid cdr", format!("field `{}`", self.name))),
            },
            _ => Err(Bad::new(
                "invalid cdr",
                format!("field `{}` is not 3 numbers", self.name),
            )),
        }
    }
}

/// An optional field's number.
fn optional(f: &Option<Named>, v: &Value) -> Result<Option<f64>, Bad> {
    f.as_ref().map(|f| f.number(v)).transpose()
}

/// An optional field's non-negative integer.
fn optional_u64(f: &Option<Named>, v: &Value) -> Result<Option<u64>, Bad> {
    f.as_ref()
        .map(|f| {
            f.integer(v).and_then(|i| {
                u64::try_from(i)
                    .map_err(|_| Bad::new("out of range", format!("field `{}` is {i}", f.name)))
            })
        })
        .transpose()
}

/// Where one layout keeps the fields of a SensorCombined.
#[derive(Clone, Debug)]
struct ImuFields {
    timestamp: Option<Named>,
    gyro: Named,
    gyro_dt: Option<Named>,
    accel_relative: Option<Named>,
    accel: Named,
    accel_dt: Option<Named>,
}

/// Where one layout keeps the fields of a GNSS message.
#[derive(Clone, Debug)]
struct GpsFields {
    timestamp: Option<Named>,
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

#[derive(Clone, Debug)]
enum Fields {
    Imu(Box<ImuFields>),
    Gps(Box<GpsFields>),
}

/// What a px4 message decodes to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Px4Message {
    /// A SensorCombined.
    Imu(Px4Imu),
    /// A SensorGps / VehicleGpsPosition.
    Gps(Px4Gps),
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
    /// A fixed array of three numbers.
    Vector3,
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
        Shape::Vector3 => path.ty.arity == Arity::Fixed(3),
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
                Shape::Scalar => "one number",
                Shape::Vector3 => "an array of 3 numbers",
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
        timestamp: scalar(s, "timestamp")?,
        gyro: required(s, &[("gyro_rad", 1.0)], Shape::Vector3)?,
        gyro_dt: scalar(s, "gyro_integral_dt")?,
        accel_relative: scalar(s, "accelerometer_timestamp_relative")?,
        accel: required(s, &[("accelerometer_m_s2", 1.0)], Shape::Vector3)?,
        accel_dt: scalar(s, "accelerometer_integral_dt")?,
    })
}

fn gps_fields(s: &Schema) -> Result<GpsFields, SchemaError> {
    let one = |name| required(s, &[(name, 1.0)], Shape::Scalar);
    Ok(GpsFields {
        timestamp: scalar(s, "timestamp")?,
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
        let fields = if schema_name == SENSOR_COMBINED {
            Fields::Imu(Box::new(imu_fields(&schema)?))
        } else {
            Fields::Gps(Box::new(gps_fields(&schema)?))
        };
        Ok(Px4Decoder { schema, fields })
    }

    /// Decodes one CDR message of the channel.
    pub fn decode(&self, data: &[u8]) -> Result<Px4Message, Bad> {
        let v = dyncdr::decode(&self.schema, data).map_err(|e| {
            let kind = match e.cause {
                crate::cdr::CdrError::Truncated { .. } => "truncated cdr",
                _ => "invalid cdr",
            };
            Bad::new(kind, format!("{}: {e}", self.schema.name()))
        })?;
        Ok(match &self.fields {
            Fields::Imu(f) => Px4Message::Imu(Px4Imu {
                timestamp_us: optional_u64(&f.timestamp, &v)?,
                gyro_rad: f.gyro.vector3(&v)?,
                gyro_integral_dt_us: optional_u64(&f.gyro_dt, &v)?,
                accelerometer_timestamp_relative_us: f
                    .accel_relative
                    .as_ref()
                    .map(|r| r.integer(&v))
                    .transpose()?,
                accelerometer_m_s2: f.accel.vector3(&v)?,
                accelerometer_integral_dt_us: optional_u64(&f.accel_dt, &v)?,
            }),
            Fields::Gps(f) => Px4Message::Gps(Px4Gps {
                timestamp_us: optional_u64(&f.timestamp, &v)?,
                latitude_deg: f.latitude.number(&v)?,
                longitude_deg: f.longitude.number(&v)?,
                altitude_m: f.altitude.number(&v)?,
                velocity_ned_mps: [
                    f.velocity_ned[0].number(&v)?,
                    f.velocity_ned[1].number(&v)?,
                    f.velocity_ned[2].number(&v)?,
                ],
                speed_sigma_mps: optional(&f.speed_sigma, &v)?,
                eph_m: optional(&f.eph, &v)?,
                epv_m: optional(&f.epv, &v)?,
                fix_type: f.fix_type.integer(&v)?,
                vel_ned_valid: optional(&f.vel_ned_valid, &v)?.map(|b| b != 0.0),
            }),
        })
    }

    /// Decodes one message into its sample at MCAP log time `log_time_ns` (module docs).
    pub fn sample(&self, data: &[u8], log_time_ns: u64) -> Result<crate::Sample, Bad> {
        let time_ns = i64::try_from(log_time_ns)
            .map_err(|_| Bad::new("out of range", format!("log time {log_time_ns} ns")))?;
        match self.decode(data)? {
            Px4Message::Imu(m) => {
                if m.accelerometer_timestamp_relative_us == Some(RELATIVE_TIMESTAMP_INVALID) {
                    return Err(Bad::new(
                        "invalid accelerometer",
                        "accelerometer_timestamp_relative is RELATIVE_TIMESTAMP_INVALID",
                    ));
                }
                let s = m.sample(time_ns);
                crate::decode::finite(&s.angular_velocity_radps)?;
                crate::decode::finite(&s.linear_acceleration_mps2)?;
                Ok(crate::Sample::Imu(s))
            }
            Px4Message::Gps(m) => m.sample(time_ns).map(crate::Sample::Gnss),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Sample;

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
        assert_eq!(m.timestamp_us, Some(123_456_789));
        assert_eq!(m.gyro_integral_dt_us, Some(4000));
        assert_eq!(m.accelerometer_timestamp_relative_us, Some(-200));
        let Sample::Imu(s) = d.sample(&sensor_combined(0), 5_000).unwrap() else {
            panic!()
        };
        assert_eq!(s.time_ns, 5_000);
        assert_eq!(s.angular_velocity_radps, [0.125, 0.25, -0.5]);
        assert_eq!(s.linear_acceleration_mps2, [1.0, -2.0, 9.75]);
        let e = d.sample(&sensor_combined(i32::MAX), 5_000).unwrap_err();
        assert_eq!(e.kind, "invalid accelerometer");
        let full = sensor_combined(0);
        let e = d.sample(&full[..26], 5_000).unwrap_err();
        assert_eq!(e.kind, "truncated cdr");
        assert!(e.detail.contains("`gyro_integral_dt`"), "{e}");
        assert!(d.sample(&full, u64::MAX).is_err());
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
        let Sample::Gnss(a) = new.sample(&gps_new(3, true), 9).unwrap() else {
            panic!()
        };
        let Sample::Gnss(b) = old.sample(&gps_old(), 9).unwrap() else {
            panic!()
        };
        for g in [a, b] {
            assert_eq!(g.time_ns, 9);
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
            let e = d.sample(&gps_new(fix, true), 1).unwrap_err();
            assert_eq!(e.kind, "no fix");
        }
        assert!(d.sample(&gps_new(6, true), 1).is_ok());
        assert_eq!(
            d.sample(&gps_new(3, false), 1).unwrap_err().kind,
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
}
