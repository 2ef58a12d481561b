//! Typed samples in sensor-time order.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};
use std::path::PathBuf;

use dgkf_core::units::NS_PER_S;
use dgkf_core::{DgReading, EastChannel, GnssMeasurement, NavState};
use serde::Deserialize;

use crate::source::{InputChunk, McapSource, RawMessage, SourceItem};
use crate::{ReadError, Result};

/// Schema names of the native channels.
pub mod schema {
    /// Hardware directional gyro.
    pub const DG: &str = "dgkf.DirectionalGyro";
    /// GNSS velocity.
    pub const GNSS: &str = "dgkf.GnssVelocity";
    /// Strapdown IMU.
    pub const IMU: &str = "dgkf.Imu";
    /// Simulator truth.
    pub const TRUTH: &str = "dgkf.Truth";
    /// ROS 2 GNSS velocity (ENU).
    pub const ROS_TWIST: &str = "geometry_msgs/msg/TwistWithCovarianceStamped";
    /// ROS 2 GNSS fix.
    pub const ROS_FIX: &str = "sensor_msgs/msg/NavSatFix";
    /// ROS 2 IMU.
    pub const ROS_IMU: &str = "sensor_msgs/msg/Imu";
    /// ROS 2 transforms (`/tf_static`).
    pub const ROS_TF: &str = "tf2_msgs/msg/TFMessage";
}

/// What a channel is used for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Role {
    /// Directional-gyro records.
    Dg,
    /// GNSS velocity.
    Gnss,
    /// Strapdown IMU samples (recognised, not yet processed).
    Imu,
    /// Simulator truth.
    Truth,
    /// GNSS position (ROS NavSatFix): gives GNSS velocity records their position.
    GnssFix,
    /// Static transforms (ROS `/tf_static`).
    Tf,
}

/// Every role, in the order channels are matched against them.
pub const ROLES: [Role; 6] = [
    Role::Dg,
    Role::Gnss,
    Role::Imu,
    Role::Truth,
    Role::GnssFix,
    Role::Tf,
];

impl Role {
    /// Lower-case name used in messages and reports.
    pub fn name(self) -> &'static str {
        match self {
            Role::Dg => "dg",
            Role::Gnss => "gnss",
            Role::Imu => "imu",
            Role::Truth => "truth",
            Role::GnssFix => "gnss_fix",
            Role::Tf => "tf",
        }
    }
    /// The schema name that identifies the role (the native one where there are two).
    pub fn schema(self) -> &'static str {
        self.schemas()[0]
    }
    /// Every schema name that identifies the role.
    pub fn schemas(self) -> &'static [&'static str] {
        match self {
            Role::Dg => &[schema::DG],
            Role::Gnss => &[schema::GNSS, schema::ROS_TWIST],
            Role::Imu => &[schema::IMU, schema::ROS_IMU],
            Role::Truth => &[schema::TRUTH],
            Role::GnssFix => &[schema::ROS_FIX],
            Role::Tf => &[schema::ROS_TF],
        }
    }
}

/// Topic overrides: `None` finds the role by schema name (the first channel with it wins).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Topics {
    /// Topic of the directional gyro.
    pub dg: Option<String>,
    /// Topic of the GNSS velocity.
    pub gnss: Option<String>,
    /// Topic of the IMU.
    pub imu: Option<String>,
    /// Topic of the truth channel.
    pub truth: Option<String>,
}

/// Gives channels their roles: by configured topic, else by schema name (first channel wins).
#[derive(Clone, Debug, Default)]
pub struct RoleFinder {
    topics: Topics,
    claimed: BTreeMap<Role, String>,
}

impl RoleFinder {
    /// A finder with these overrides.
    pub fn new(topics: Topics) -> Self {
        RoleFinder {
            topics,
            claimed: BTreeMap::new(),
        }
    }

    /// The role of a newly seen channel (call once per channel).
    pub fn assign(&mut self, topic: &str, schema_name: &str) -> Option<Role> {
        let role = ROLES.into_iter().find(|&r| match self.topics.get(r) {
            Some(t) => t == topic,
            None => r.schemas().contains(&schema_name) && !self.claimed.contains_key(&r),
        })?;
        self.claimed.insert(role, topic.to_string());
        Some(role)
    }

    /// The topic that has each role.
    pub fn claimed(&self) -> &BTreeMap<Role, String> {
        &self.claimed
    }
}

impl Topics {
    fn get(&self, role: Role) -> Option<&str> {
        match role {
            Role::Dg => self.dg.as_deref(),
            Role::Gnss => self.gnss.as_deref(),
            Role::Imu => self.imu.as_deref(),
            Role::Truth => self.truth.as_deref(),
            Role::GnssFix | Role::Tf => None,
        }
    }
}

/// A directional-gyro record (SI units except heading).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DgSample {
    /// Sensor time, ns.
    pub time_ns: i64,
    /// The reading (heading in [0, 360), zero control when absent, the east channel when the
    /// record has both `accel_east_mps2` and `velocity_east_mps`).
    pub dg: DgReading,
}

/// A GNSS velocity record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GnssSample {
    /// Sensor time, ns.
    pub time_ns: i64,
    /// Latitude, deg.
    pub latitude_deg: f64,
    /// Longitude, deg.
    pub longitude_deg: f64,
    /// Altitude, m.
    pub altitude_m: f64,
    /// North velocity, m/s.
    pub velocity_north_mps: f64,
    /// East velocity, m/s.
    pub velocity_east_mps: f64,
    /// Up velocity, m/s.
    pub velocity_up_mps: f64,
    /// The record's own velocity sigma, m/s, if it has one.
    pub velocity_sigma_mps: Option<f64>,
    /// Horizontal sigma of the position, m, when the record's position is a measurement
    /// (a NavSatFix at the same time with a known covariance, or the native
    /// `position_sigma_m`); None: the position only gives the latitude.
    pub position_sigma_m: Option<f64>,
}

impl GnssSample {
    /// The record as a velocity measurement (`default_sigma_mps` when it has no sigma of its
    /// own; no position measurement).
    pub fn measurement(&self, default_sigma_mps: f64) -> GnssMeasurement {
        GnssMeasurement {
            velocity_north_mps: self.velocity_north_mps,
            velocity_east_mps: self.velocity_east_mps,
            velocity_sigma_mps: self.velocity_sigma_mps.unwrap_or(default_sigma_mps),
            position_residual: None,
        }
    }

    /// Where the record says the vehicle is.
    pub fn nav(&self) -> NavState {
        NavState {
            latitude_deg: self.latitude_deg,
            longitude_deg: self.longitude_deg,
            altitude_m: self.altitude_m,
            velocity_enu_mps: [
                self.velocity_east_mps,
                self.velocity_north_mps,
                self.velocity_up_mps,
            ],
        }
    }
}

/// A simulator truth record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthSample {
    /// Sensor time, ns.
    pub time_ns: i64,
    /// True heading, deg.
    pub heading_deg: f64,
    /// True error state (MODEL.md order, SI): dg9's nine states, then — for a DG with the
    /// east channel — its six (zero when the record has only nine).
    pub x: [f64; 15],
    /// How many states the record carried (9 or 15; 0 for an IMU log's truth, heading only).
    pub states: usize,
}

/// A strapdown IMU sample (sensor frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSample {
    /// Sensor time, ns.
    pub time_ns: i64,
    /// Angular velocity, rad/s.
    pub angular_velocity_radps: [f64; 3],
    /// Specific force including gravity, m/s².
    pub linear_acceleration_mps2: [f64; 3],
}

/// A decoded sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Sample {
    /// Strapdown IMU.
    Imu(ImuSample),
    /// Directional gyro.
    Dg(DgSample),
    /// GNSS velocity.
    Gnss(GnssSample),
    /// Truth.
    Truth(TruthSample),
}

impl Sample {
    /// Sensor time, ns.
    pub fn time_ns(&self) -> i64 {
        match self {
            Sample::Dg(s) => s.time_ns,
            Sample::Gnss(s) => s.time_ns,
            Sample::Truth(s) => s.time_ns,
            Sample::Imu(s) => s.time_ns,
        }
    }
}

/// Why a record is unusable: a kind (counted in reports) and the detail (logged).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Bad {
    /// Short kind: `invalid json`, `not finite`, `out of range`, `unsupported encoding`,
    /// `not processed`, `duplicate timestamp`, `timestamp backwards`, `out of order`.
    pub kind: &'static str,
    /// What exactly was wrong.
    pub detail: String,
}

impl Bad {
    fn new(kind: &'static str, detail: impl Into<String>) -> Bad {
        Bad {
            kind,
            detail: detail.into(),
        }
    }
}

impl std::fmt::Display for Bad {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.kind, self.detail)
    }
}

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

fn finite(values: &[f64]) -> std::result::Result<(), Bad> {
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
    Velocity(GnssSample),
    /// A GNSS fix.
    Fix(crate::cdr::RosFix),
    /// Static transforms.
    Tf(Vec<crate::cdr::RosTransform>),
}

fn cdr_bad(e: crate::cdr::CdrError) -> Bad {
    match e {
        crate::cdr::CdrError::Truncated { .. } => Bad::new("truncated cdr", e.to_string()),
        _ => Bad::new("invalid cdr", e.to_string()),
    }
}

/// Decodes one ROS 2 CDR message of a known role.
pub fn decode_ros(role: Role, data: &[u8]) -> std::result::Result<Ros, Bad> {
    use crate::cdr;
    match role {
        Role::Gnss => {
            let t = cdr::twist_with_covariance_stamped(data).map_err(cdr_bad)?;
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
            Ok(Ros::Velocity(GnssSample {
                time_ns: t.stamp_ns,
                latitude_deg: f64::NAN,
                longitude_deg: f64::NAN,
                altitude_m: f64::NAN,
                velocity_north_mps: vn,
                velocity_east_mps: ve,
                velocity_up_mps: t.linear[2],
                velocity_sigma_mps: (var_n.is_finite() && var_n > 0.0).then(|| var_n.sqrt()),
                position_sigma_m: None,
            }))
        }
        Role::GnssFix => {
            let f = cdr::nav_sat_fix(data).map_err(cdr_bad)?;
            finite(&[f.latitude_deg, f.longitude_deg, f.altitude_m])?;
            if f.status < 0 {
                return Err(Bad::new("no fix", format!("NavSatFix status {}", f.status)));
            }
            if f.latitude_deg.abs() > 90.0 {
                return Err(Bad::new(
                    "out of range",
                    format!("latitude {} deg", f.latitude_deg),
                ));
            }
            Ok(Ros::Fix(f))
        }
        Role::Imu => {
            let m = cdr::imu(data).map_err(cdr_bad)?;
            finite(&m.angular_velocity)?;
            finite(&m.linear_acceleration)?;
            Ok(Ros::Sample(Sample::Imu(ImuSample {
                time_ns: m.stamp_ns,
                angular_velocity_radps: m.angular_velocity,
                linear_acceleration_mps2: m.linear_acceleration,
            })))
        }
        Role::Tf => Ok(Ros::Tf(cdr::tf_message(data).map_err(cdr_bad)?)),
        Role::Dg | Role::Truth => Err(Bad::new(
            "unsupported encoding",
            format!("{} has no ROS 2 form", role.schema()),
        )),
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
    let bad = |e: serde_json::Error| Bad::new("invalid json", format!("{}: {e}", role.schema()));
    match role {
        Role::Dg => {
            let m: DgJson = serde_json::from_slice(data).map_err(bad)?;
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
            Ok(Sample::Dg(DgSample {
                time_ns: m.timestamp.ns()?,
                dg: DgReading {
                    heading_deg: m.heading_deg.rem_euclid(360.0),
                    accel_mps2: m.accel_mps2,
                    velocity_mps: m.velocity_mps,
                    control: [c.beta_radps, c.gamma_radps, c.velocity_mps2],
                    east,
                },
            }))
        }
        Role::Gnss => {
            let m: GnssJson = serde_json::from_slice(data).map_err(bad)?;
            finite(&[
                m.latitude_deg,
                m.longitude_deg,
                m.altitude_m,
                m.velocity_north_mps,
                m.velocity_east_mps,
                m.velocity_up_mps,
                m.velocity_sigma_mps.unwrap_or(1.0),
            ])?;
            if m.latitude_deg.abs() > 90.0 || m.longitude_deg.abs() > 360.0 {
                return Err(Bad::new(
                    "out of range",
                    format!(
                        "latitude {} deg, longitude {} deg",
                        m.latitude_deg, m.longitude_deg
                    ),
                ));
            }
            let speed = m.velocity_north_mps.hypot(m.velocity_east_mps);
            if speed > MAX_SPEED_MPS {
                return Err(Bad::new(
                    "out of range",
                    format!("speed {speed:.1} m/s above {MAX_SPEED_MPS} m/s"),
                ));
            }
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
            Ok(Sample::Gnss(GnssSample {
                time_ns: m.timestamp.ns()?,
                latitude_deg: m.latitude_deg,
                longitude_deg: m.longitude_deg,
                altitude_m: m.altitude_m,
                velocity_north_mps: m.velocity_north_mps,
                velocity_east_mps: m.velocity_east_mps,
                velocity_up_mps: m.velocity_up_mps,
                velocity_sigma_mps: m.velocity_sigma_mps,
                position_sigma_m: m.position_sigma_m,
            }))
        }
        Role::Truth => {
            let m: TruthJson = serde_json::from_slice(data).map_err(bad)?;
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
            Ok(Sample::Truth(TruthSample {
                time_ns: m.timestamp.ns()?,
                heading_deg: m.heading_deg,
                x,
                states: m.x.len(),
            }))
        }
        Role::Imu => {
            let m: ImuJson = serde_json::from_slice(data).map_err(bad)?;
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
            Ok(Sample::Imu(ImuSample {
                time_ns: m.timestamp.ns()?,
                angular_velocity_radps: w,
                linear_acceleration_mps2: f,
            }))
        }
        Role::GnssFix | Role::Tf => Err(Bad::new(
            "unsupported encoding",
            format!("{} is read from ROS 2 CDR only", role.schema()),
        )),
    }
}

/// Per-channel counts kept while streaming.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ChannelStats {
    /// Schema name ("" when none).
    pub schema: String,
    /// Role of the channel, if it has one.
    pub role: Option<Role>,
    /// Messages seen.
    pub messages: u64,
    /// Messages decoded and used.
    pub used: u64,
    /// Skipped messages by reason.
    pub skipped: BTreeMap<String, u64>,
}

/// A skipped record, for logs.
#[derive(Clone, Debug, PartialEq)]
pub struct Skipped {
    /// Topic.
    pub topic: String,
    /// MCAP log time, ns.
    pub log_time_ns: u64,
    /// Why.
    pub reason: String,
}

/// Options of [`SampleStream`].
#[derive(Clone, Debug)]
pub struct StreamOptions {
    /// Topic overrides.
    pub topics: Topics,
    /// Reordering window, ns: samples may arrive this much out of sensor-time order.
    pub reorder_window_ns: i64,
    /// Turn the first bad record into an error.
    pub strict: bool,
    /// Added to every IMU sample's time, ns.
    pub imu_time_offset_ns: i64,
    /// Added to every GNSS record's time, ns.
    pub gnss_time_offset_ns: i64,
}

impl Default for StreamOptions {
    fn default() -> Self {
        StreamOptions {
            topics: Topics::default(),
            reorder_window_ns: 2_000_000_000,
            strict: false,
            imu_time_offset_ns: 0,
            gnss_time_offset_ns: 0,
        }
    }
}

/// Decoded samples in sensor-time order, with the raw messages handed to an observer
/// (for pass-through) as they are read.
pub struct SampleStream {
    source: McapSource,
    options: StreamOptions,
    /// Role per channel id (None = no role).
    roles: BTreeMap<u16, Option<Role>>,
    finder: RoleFinder,
    stats: BTreeMap<String, ChannelStats>,
    heap: BinaryHeap<Reverse<Queued>>,
    arrival: u64,
    newest_ns: i64,
    emitted_ns: Option<i64>,
    last_per_role: BTreeMap<Role, i64>,
    skipped_log: Vec<Skipped>,
    last_fix: Option<crate::cdr::RosFix>,
    /// A queued GNSS velocity has no fix at its stamp yet.
    awaiting_fix: bool,
    transforms: Vec<crate::cdr::RosTransform>,
    done: bool,
}

/// A sample in the reorder heap, ordered by (sensor time, arrival).
#[derive(Clone, Copy, Debug)]
struct Queued {
    time_ns: i64,
    arrival: u64,
    sample: Sample,
}

impl PartialEq for Queued {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == std::cmp::Ordering::Equal
    }
}
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Queued {
    /// At equal times truth comes first, so it is known when the epoch at that time is formed.
    fn rank(&self) -> u8 {
        match self.sample {
            Sample::Truth(_) => 0,
            _ => 1,
        }
    }
}

impl Ord for Queued {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.time_ns, self.rank(), self.arrival).cmp(&(other.time_ns, other.rank(), other.arrival))
    }
}

impl SampleStream {
    /// Bytes of the file read so far and its length (for progress).
    pub fn progress_bytes(&self) -> (u64, u64) {
        self.source.progress_bytes()
    }

    /// Streams `source` with `options`.
    pub fn new(source: McapSource, options: StreamOptions) -> Self {
        SampleStream {
            source,
            roles: BTreeMap::new(),
            finder: RoleFinder::new(options.topics.clone()),
            stats: BTreeMap::new(),
            heap: BinaryHeap::new(),
            arrival: 0,
            newest_ns: i64::MIN,
            emitted_ns: None,
            last_per_role: BTreeMap::new(),
            skipped_log: Vec::new(),
            last_fix: None,
            awaiting_fix: false,
            transforms: Vec::new(),
            done: false,
            options,
        }
    }

    /// Per-topic statistics so far.
    pub fn stats(&self) -> &BTreeMap<String, ChannelStats> {
        &self.stats
    }

    /// The topic that has each role.
    pub fn claimed(&self) -> &BTreeMap<Role, String> {
        self.finder.claimed()
    }

    /// Static transforms read so far (`/tf_static`).
    pub fn transforms(&self) -> &[crate::cdr::RosTransform] {
        &self.transforms
    }

    /// Takes the records skipped since the last call.
    pub fn take_skipped(&mut self) -> Vec<Skipped> {
        std::mem::take(&mut self.skipped_log)
    }

    /// The file being read.
    pub fn path(&self) -> PathBuf {
        self.source.path().to_path_buf()
    }

    fn role_of(&mut self, ch: &mcap::Channel<'static>) -> Option<Role> {
        if let Some(r) = self.roles.get(&ch.id) {
            return *r;
        }
        let schema_name = ch.schema.as_ref().map(|s| s.name.as_str()).unwrap_or("");
        let role = self.finder.assign(&ch.topic, schema_name);
        self.roles.insert(ch.id, role);
        let st = self.stats.entry(ch.topic.clone()).or_default();
        st.role = role;
        st.schema = schema_name.to_string();
        role
    }

    fn skip(&mut self, m: &RawMessage, bad: Bad) -> Result<()> {
        let reason = bad.to_string();
        if self.options.strict {
            return Err(ReadError::BadRecord {
                path: self.path(),
                topic: m.channel.topic.clone(),
                log_time_ns: m.log_time_ns,
                reason,
            });
        }
        let st = self.stats.entry(m.channel.topic.clone()).or_default();
        // Count by kind, keep the detail in the log.
        *st.skipped.entry(bad.kind.to_string()).or_default() += 1;
        self.skipped_log.push(Skipped {
            topic: m.channel.topic.clone(),
            log_time_ns: m.log_time_ns,
            reason,
        });
        Ok(())
    }

    /// Reads the next raw message, decoding it if it has a role. Returns the raw message so
    /// the caller can copy it through; decoded samples are queued for [`Self::pop_ready`].
    /// (Chunks, if the source captures them, are passed over.)
    pub fn next_raw(&mut self) -> Option<Result<RawMessage>> {
        loop {
            match self.next_source_item()? {
                Ok(SourceItem::Message(m)) => return Some(Ok(m)),
                Ok(SourceItem::Chunk(_)) => {}
                Err(e) => return Some(Err(e)),
            }
        }
    }

    /// The source's next item; a message is counted and decoded first if it has a role.
    fn next_source_item(&mut self) -> Option<Result<SourceItem>> {
        if self.done {
            return None;
        }
        let m = match self.source.next_item() {
            None => {
                self.done = true;
                return None;
            }
            Some(Err(e)) => {
                self.done = true;
                return Some(Err(e));
            }
            Some(Ok(SourceItem::Message(m))) => m,
            Some(Ok(chunk)) => return Some(Ok(chunk)),
        };
        match self.stats.get_mut(&m.channel.topic) {
            Some(st) => st.messages += 1,
            None => {
                self.stats
                    .entry(m.channel.topic.clone())
                    .or_default()
                    .messages += 1;
            }
        }
        if let Some(role) = self.role_of(&m.channel) {
            if let Err(e) = self.accept(role, &m) {
                self.done = true;
                return Some(Err(e));
            }
        }
        Some(Ok(SourceItem::Message(m)))
    }

    /// A fix recorded after the velocity records it belongs to: the queued GNSS samples
    /// (within the reorder window) that found no fix at their stamp take this one's position.
    fn attach_late_fix(&mut self, f: &crate::cdr::RosFix) {
        let offset = self.options.gnss_time_offset_ns;
        let mut queued = std::mem::take(&mut self.heap).into_vec();
        for Reverse(q) in queued.iter_mut() {
            if let Sample::Gnss(g) = &mut q.sample {
                let sigma = f.horizontal_sigma_m(g.time_ns.saturating_sub(offset));
                if let (None, Some(sigma)) = (g.position_sigma_m, sigma) {
                    f.position_into(g);
                    g.position_sigma_m = Some(sigma);
                }
            }
        }
        self.heap = BinaryHeap::from(queued);
        self.awaiting_fix = false;
    }

    fn accept(&mut self, role: Role, m: &RawMessage) -> Result<()> {
        let decoded = if m.channel.message_encoding == "cdr" {
            decode_ros(role, &m.data)
        } else {
            decode(role, &m.channel.message_encoding, &m.data).map(Ros::Sample)
        };
        let sample = match decoded {
            Ok(Ros::Sample(s)) => s,
            Ok(Ros::Velocity(mut g)) => match &self.last_fix {
                Some(f) => {
                    f.position_into(&mut g);
                    g.position_sigma_m = f.horizontal_sigma_m(g.time_ns);
                    // Its own fix may still come (recorded after the velocity).
                    self.awaiting_fix |= g.position_sigma_m.is_none() && f.stamp_ns < g.time_ns;
                    Sample::Gnss(g)
                }
                None => {
                    return self.skip(
                        m,
                        Bad::new(
                            "no position yet",
                            "GNSS velocity before the first valid NavSatFix",
                        ),
                    )
                }
            },
            Ok(Ros::Fix(f)) => {
                self.stats.entry(m.channel.topic.clone()).or_default().used += 1;
                if self.awaiting_fix {
                    self.attach_late_fix(&f);
                }
                self.last_fix = Some(f);
                return Ok(());
            }
            Ok(Ros::Tf(t)) => {
                self.stats.entry(m.channel.topic.clone()).or_default().used += 1;
                self.transforms.extend(t);
                return Ok(());
            }
            Err(reason) => return self.skip(m, reason),
        };
        let sample = match sample {
            Sample::Imu(mut s) if self.options.imu_time_offset_ns != 0 => {
                s.time_ns = s.time_ns.saturating_add(self.options.imu_time_offset_ns);
                Sample::Imu(s)
            }
            Sample::Gnss(mut g) if self.options.gnss_time_offset_ns != 0 => {
                g.time_ns = g.time_ns.saturating_add(self.options.gnss_time_offset_ns);
                Sample::Gnss(g)
            }
            other => other,
        };
        let t = sample.time_ns();
        if let Some(&last) = self.last_per_role.get(&role) {
            if t == last {
                return self.skip(
                    m,
                    Bad::new(
                        "duplicate timestamp",
                        format!("{t} ns repeats the previous record"),
                    ),
                );
            }
            if t < last {
                return self.skip(
                    m,
                    Bad::new("timestamp backwards", format!("{t} ns after {last} ns")),
                );
            }
        }
        if self.emitted_ns.is_some_and(|e| t < e) {
            return self.skip(
                m,
                Bad::new(
                    "out of order",
                    format!("{t} ns arrived after later samples were processed (beyond the reorder window)"),
                ),
            );
        }
        self.last_per_role.insert(role, t);
        self.stats.entry(m.channel.topic.clone()).or_default().used += 1;
        self.newest_ns = self.newest_ns.max(t);
        self.heap.push(Reverse(Queued {
            time_ns: t,
            arrival: self.arrival,
            sample,
        }));
        self.arrival += 1;
        Ok(())
    }

    /// The next decoded sample in time order, reading as much of the file as that takes
    /// (raw messages are not returned; use the iterator for those).
    pub fn next_sample(&mut self) -> Option<Result<Sample>> {
        loop {
            match self.next()? {
                Ok(Item::Sample(s)) => return Some(Ok(s)),
                Ok(Item::Raw(_) | Item::Chunk(_)) => {}
                Err(e) => return Some(Err(e)),
            }
        }
    }

    /// The decoded samples waiting in the reorder queue (in no particular order).
    pub fn queued(&self) -> impl Iterator<Item = &Sample> {
        self.heap.iter().map(|Reverse(q)| &q.sample)
    }

    /// The next sample whose time is settled (older than the newest by the reorder window,
    /// or any sample once the file has been read to the end).
    pub fn pop_ready(&mut self) -> Option<Sample> {
        let t = self.heap.peek()?.0.time_ns;
        if !self.done
            && t > self
                .newest_ns
                .saturating_sub(self.options.reorder_window_ns)
        {
            return None;
        }
        let Reverse(q) = self.heap.pop()?;
        self.emitted_ns = Some(q.time_ns);
        Some(q.sample)
    }
}

/// What [`SampleStream`] yields: every raw message as it is read (for pass-through) and every
/// decoded sample once its time is settled, in sensor-time order.
#[derive(Clone, Debug)]
pub enum Item {
    /// A message as stored in the file.
    Raw(RawMessage),
    /// A chunk as stored in the file, before its messages (when the source captures chunks).
    Chunk(Box<InputChunk>),
    /// A decoded sample.
    Sample(Sample),
}

impl Iterator for SampleStream {
    type Item = Result<Item>;

    fn next(&mut self) -> Option<Result<Item>> {
        if let Some(s) = self.pop_ready() {
            return Some(Ok(Item::Sample(s)));
        }
        if self.done {
            return None;
        }
        match self.next_source_item() {
            Some(Ok(SourceItem::Message(m))) => Some(Ok(Item::Raw(m))),
            Some(Ok(SourceItem::Chunk(c))) => Some(Ok(Item::Chunk(c))),
            Some(Err(e)) => Some(Err(e)),
            // End of file: the rest of the queue is settled now.
            None => self.pop_ready().map(|s| Ok(Item::Sample(s))),
        }
    }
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
}
