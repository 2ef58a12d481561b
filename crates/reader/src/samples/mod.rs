//! The reader's vocabulary, the bottom layer (it imports nothing else of the crate): the
//! typed samples every decoder gives, why a record is unusable ([`Bad`]) or was skipped
//! ([`Skipped`]), the on-board attitude estimates ([`attitude`]), and the roles channels have
//! with the schema names and topic overrides that assign them ([`roles`]). The decoders above
//! it turn record bytes into these samples; the stream puts them in sensor-time order.

pub mod attitude;
pub mod roles;

pub use attitude::{AttitudeFrame, AttitudeSample};
pub use roles::{is_gnss_topic, ros2_schema_name, schema, Rival, Role, RoleFinder, Topics, ROLES};

use dgkf_core::{DgReading, GnssMeasurement, NavState};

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
    /// An on-board attitude estimate (a reference for the report; [`crate::samples::attitude`]).
    Attitude(AttitudeSample),
}

impl Sample {
    /// Sensor time, ns.
    pub fn time_ns(&self) -> i64 {
        match self {
            Sample::Dg(s) => s.time_ns,
            Sample::Gnss(s) => s.time_ns,
            Sample::Truth(s) => s.time_ns,
            Sample::Imu(s) => s.time_ns,
            Sample::Attitude(s) => s.time_ns,
        }
    }

    /// The attitude estimate, when this is one.
    pub fn attitude(&self) -> Option<&AttitudeSample> {
        match self {
            Sample::Attitude(a) => Some(a),
            _ => None,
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
    pub(crate) fn new(kind: &'static str, detail: impl Into<String>) -> Bad {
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
