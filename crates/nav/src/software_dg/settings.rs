//! The software DG's settings: how the heading is first found, when the GNSS course aids it,
//! the yaw bank's decision, and the rule for a stopped GNSS record — the vocabulary the
//! software DG, its mechanisation and its yaw bank share (below all three).

use dgkf_reader::GnssSample;

use crate::rest::RestSettings;
use crate::Mounting;

/// How the heading is first found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AlignmentMethod {
    /// The yaw bank (any vehicle).
    YawBank,
    /// The GNSS course on a steady fast stretch (non-holonomic vehicles: heading ≈ course).
    Course,
}

/// When the GNSS course aids the heading (on fast straight epochs, after the alignment).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CourseAid {
    /// When the log shows that the vehicle points where it moves (heading − course RMS over
    /// the first fast straight epochs), or always with the course alignment.
    Auto,
    /// Always (a vehicle known to be non-holonomic).
    Always,
    /// Never.
    Never,
}

/// How the software DG turns an IMU log into epochs (`[imu]`, `[mounting]`, `[gnss]`), SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoftwareDgSettings {
    /// How the heading is first found.
    pub alignment: AlignmentMethod,
    /// When the GNSS course aids the heading.
    pub course_aid: CourseAid,
    /// The yaw bank's decision.
    pub bank: BankSettings,
    /// Rest from the IMU.
    pub rest: RestSettings,
    /// GNSS speed above which the course initialises the heading, m/s (course alignment).
    pub align_speed_mps: f64,
    /// Largest course rate at which the course is taken as the initial heading, deg/s.
    pub align_max_course_rate_degps: f64,
    /// GNSS speed below which the vehicle counts as stopped, m/s.
    pub stop_speed_mps: f64,
    /// The mounting from `[mounting]` (None: from `/tf_static`, else identity).
    pub mounting: Option<Mounting>,
    /// Use GNSS positions as measurements (`[gnss] use_positions`).
    pub use_positions: bool,
    /// Positions whose horizontal sigma exceeds this are not used, m.
    pub position_sigma_max_m: f64,
    /// A position's sigma is taken as at least this, m (0: as the receiver states it).
    pub position_sigma_floor_m: f64,
    /// GNSS velocity outlier threshold, m/s (None: no check).
    pub outlier_velocity_mps: Option<f64>,
    /// The GNSS antenna relative to the IMU in base_link (FLU), m.
    pub lever_arm_m: [f64; 3],
    /// The longest IMU gap the mechanisation may bridge, s (`[imu] max_gap_s`): a longer one
    /// before the heading is found restarts the levelling, one after it ends the run.
    pub max_imu_gap_s: f64,
    /// The GNSS velocity's lag behind its own record: it is the velocity this long before
    /// the record's (latency-corrected) stamp, where the position is, s (`[gnss]
    /// velocity_lag_s`, else estimated from the log).
    pub velocity_lag_s: f64,
    /// Every GNSS velocity sigma (the record's, else the default) is taken times this
    /// (`[gnss] velocity_sigma_scale`; a receiver's sigma is often cautious,
    /// [`crate::scatter::VelocityScatter`]).
    pub velocity_sigma_scale: f64,
    /// Every GNSS position sigma is taken times this, before `position_sigma_floor_m`
    /// (`[gnss] position_sigma_scale`).
    pub position_sigma_scale: f64,
    /// A GNSS velocity's sigma grows with the horizontal acceleration: `σ² = (scale σ_stated)²
    /// + (k |a|)²` with this `k`, s (`[gnss] velocity_sigma_per_accel_s`; a timing error of
    /// the records against the IMU shows as `a δt`).
    pub velocity_sigma_per_accel_s: f64,
}

impl Default for SoftwareDgSettings {
    fn default() -> Self {
        SoftwareDgSettings {
            alignment: AlignmentMethod::YawBank,
            course_aid: CourseAid::Auto,
            bank: BankSettings::default(),
            rest: RestSettings::default(),
            align_speed_mps: 5.0,
            align_max_course_rate_degps: 2.0,
            stop_speed_mps: 0.2,
            mounting: None,
            use_positions: true,
            position_sigma_max_m: 0.5,
            position_sigma_floor_m: 0.0,
            outlier_velocity_mps: Some(2.0),
            lever_arm_m: [0.0; 3],
            max_imu_gap_s: 1.0,
            velocity_lag_s: 0.0,
            velocity_sigma_scale: 1.0,
            position_sigma_scale: 1.0,
            velocity_sigma_per_accel_s: 0.0,
        }
    }
}

/// How the bank decides.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BankSettings {
    /// Number of yaw hypotheses on the circle.
    pub hypotheses: usize,
    /// The heading is acquired once the combined yaw sigma is below this, rad …
    pub acquire_sigma_rad: f64,
    /// … and at least this many GNSS updates have been weighed.
    pub min_updates: usize,
}

impl Default for BankSettings {
    fn default() -> Self {
        BankSettings {
            hypotheses: 12,
            acquire_sigma_rad: 3f64.to_radians(),
            min_updates: 10,
        }
    }
}

/// Has GNSS record `g` stopped? Its speed below `stop_speed_mps`, or below three times its
/// velocity sigma (else `default_sigma_mps`) when that is larger.
pub(super) fn gnss_stopped(
    g: &GnssSample,
    settings: &SoftwareDgSettings,
    default_sigma_mps: f64,
) -> bool {
    let sigma = g.velocity_sigma_mps.unwrap_or(default_sigma_mps);
    g.velocity_north_mps.hypot(g.velocity_east_mps) < settings.stop_speed_mps.max(3.0 * sigma)
}
