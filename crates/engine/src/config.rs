//! The TOML configuration (INTERFACES.md): every key optional, unknown keys rejected by name.

use std::path::Path;

use dgkf_core::units::{s_to_ns, ARCMIN, DEG, DEG_PER_H as DEG_H, RT_H};
use dgkf_filter::dg15::EastParams;
use dgkf_filter::dg9::DgParams;
pub use dgkf_filter::kind::ModelKind;
use serde::{Deserialize, Serialize};

/// The whole configuration file.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// `[model]`.
    pub model: ModelSection,
    /// `[gyro]`, deg/h and s.
    pub gyro: GyroSection,
    /// `[accel]`, m/s² and s.
    pub accel: AccelSection,
    /// `[accel_east]`: the east channel's accelerometer (east-channel models), m/s² and s;
    /// unset keys take `[accel]`'s values.
    pub accel_east: AccelEastSection,
    /// `[gnss]`.
    pub gnss: GnssSection,
    /// `[initial]`.
    pub initial: InitialSection,
    /// `[topics]`: overrides of role detection by schema name.
    pub topics: TopicsSection,
    /// `[imu]`: the strapdown IMU's error model and the software DG's thresholds (IMU logs).
    pub imu: ImuSection,
    /// `[mounting]`: the IMU's mounting, overriding `/tf_static` (IMU logs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mounting: Option<MountingSection>,
}

/// `[imu]`: every key optional; unset keys take the defaults of a consumer MEMS IMU
/// (docs/strapdown.md). Noise per body axis (base_link FLU: x forward, y left, z up).
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuSection {
    /// Gyro white noise (angle random walk) per body axis, deg/√h.
    #[serde(
        skip_serializing_if = "Option::is_none",
        deserialize_with = "three_numbers_opt"
    )]
    pub gyro_noise_deg_rt_h: Option<[f64; 3]>,
    /// Accelerometer white noise (velocity random walk), m/s/√h.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub accel_noise_mps_rt_h: Option<f64>,
    /// Gyro bias random walk, deg/h per √h.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gyro_bias_walk_deg_h_rt_h: Option<f64>,
    /// Accelerometer bias random walk, m/s² per √h.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub accel_bias_walk_mps2_rt_h: Option<f64>,
    /// Prior sigma of the gyro bias errors after levelling, deg/h.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gyro_bias_sigma0_deg_h: Option<f64>,
    /// Prior sigma of the accelerometer bias errors, m/s².
    #[serde(skip_serializing_if = "Option::is_none")]
    pub accel_bias_sigma0_mps2: Option<f64>,
    /// Prior sigma of the tilts after levelling, deg.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tilt_sigma0_deg: Option<f64>,
    /// Prior sigma of the heading taken from the GNSS course, deg.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heading_sigma0_deg: Option<f64>,
    /// GNSS speed above which the course initialises the heading, m/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub align_speed_mps: Option<f64>,
    /// Largest GNSS course rate (over the last three records) at which the course is taken
    /// as the initial heading, deg/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub align_max_course_rate_deg_s: Option<f64>,
    /// GNSS speed below which the vehicle counts as stopped (zero-angular-rate update), m/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stop_speed_mps: Option<f64>,
    /// Added to every IMU timestamp, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_offset_s: Option<f64>,
    /// A GNSS velocity further than this from the mechanised one (within 2 s of the last
    /// measured epoch) is rejected as an outlier, m/s; 0 = no check.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outlier_velocity_mps: Option<f64>,
    /// How the heading is first found: `yaw-bank` (any vehicle; default) or `course` (the
    /// GNSS course, for a vehicle known to point where it moves).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alignment: Option<AlignmentKey>,
    /// When the GNSS course aids the heading on fast straight epochs: `auto` (default: when
    /// the first of them show that the vehicle points where it moves, or with `alignment =
    /// "course"`), `always` or `never`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub course_aid: Option<CourseAidKey>,
    /// Apply `[gnss] gate_sigma`'s chi-square gate to the software DG's updates too (default
    /// true; docs/strapdown.md, "The gate on IMU logs").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gate: Option<bool>,
    /// The gate's look-ahead: a rejected update is judged by this many updates the gate
    /// passes after it and used late when they agree better with it (default 2; 0 = a rejection is final;
    /// docs/strapdown.md, "The gate on IMU logs").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gate_look_ahead: Option<usize>,
    /// Number of yaw hypotheses in the bank.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub yaw_hypotheses: Option<usize>,
    /// The bank's heading is taken once its combined yaw sigma is below this, deg.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub acquire_heading_sigma_deg: Option<f64>,
    /// Rest: largest scatter of the body rates over the window (norm of the per-axis
    /// standard deviations), deg/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rest_gyro_std_max_deg_s: Option<f64>,
    /// Rest: largest scatter of the specific force over the window, m/s².
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rest_accel_std_max_mps2: Option<f64>,
    /// Rest: the window, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rest_window_s: Option<f64>,
    /// The longest IMU gap the mechanisation bridges, s: a longer one before the heading is
    /// found restarts the levelling, one after it ends the run with an error.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_gap_s: Option<f64>,
}

/// `[imu] alignment`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlignmentKey {
    /// The yaw bank.
    YawBank,
    /// The GNSS course.
    Course,
}

/// `[imu] course_aid`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum CourseAidKey {
    /// When the log shows the vehicle points where it moves.
    Auto,
    /// Always.
    Always,
    /// Never.
    Never,
}

/// `[mounting]`: the rotation from the IMU's frame to base_link (FLU) as roll, pitch, yaw in
/// degrees, z-y-x: `R_base_from_imu = Rz(yaw) · Ry(pitch) · Rx(roll)` (the ROS RPY
/// convention of `tf2::Quaternion::setRPY`). When present it overrides `/tf_static`.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct MountingSection {
    /// Roll about x, deg.
    pub roll_deg: f64,
    /// Pitch about y, deg.
    pub pitch_deg: f64,
    /// Yaw about z, deg.
    pub yaw_deg: f64,
}

/// `[model]`.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSection {
    /// The model: `dg9` (the seed paper's 9-state model), `dg9-consistent`, `dg15` and
    /// `dg15-consistent` (with the east channel), `ins` (strapdown IMU logs).
    pub kind: ModelKind,
    /// Gravity, m/s².
    pub gravity_mps2: f64,
    /// Earth radius, m.
    pub earth_radius_m: f64,
    /// Earth rotation rate, rad/s.
    pub earth_rate_radps: f64,
}

impl Default for ModelSection {
    fn default() -> Self {
        let p = DgParams::default();
        ModelSection {
            kind: ModelKind::default(),
            gravity_mps2: p.gravity_mps2,
            earth_radius_m: p.earth_radius_m,
            earth_rate_radps: p.earth_rate_radps,
        }
    }
}

/// `[gyro]`.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct GyroSection {
    /// Steady-state sigma of the random x drift, deg/h.
    pub x_random_sigma_deg_h: f64,
    /// Its correlation time, s.
    pub x_random_tau_s: f64,
    /// Steady-state sigma of the random z drift, deg/h.
    pub z_random_sigma_deg_h: f64,
    /// Its correlation time, s.
    pub z_random_tau_s: f64,
    /// Prior sigma of the systematic x drift, deg/h.
    pub x_systematic_sigma0_deg_h: f64,
    /// Prior sigma of the systematic z drift, deg/h.
    pub z_systematic_sigma0_deg_h: f64,
    /// East-channel models: steady-state sigma of the random drift about H, deg/h (unset:
    /// `x_random_sigma_deg_h`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub y_random_sigma_deg_h: Option<f64>,
    /// Its correlation time, s (unset: `x_random_tau_s`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub y_random_tau_s: Option<f64>,
    /// Prior sigma of the systematic drift about H, deg/h (unset: `x_systematic_sigma0_deg_h`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub y_systematic_sigma0_deg_h: Option<f64>,
}

impl Default for GyroSection {
    /// [`DgParams::default`] in the section's units (the conversions round-trip exactly:
    /// `defaults_come_from_the_models` checks it).
    fn default() -> Self {
        let p = DgParams::default();
        GyroSection {
            x_random_sigma_deg_h: p.gyro_x_random_sigma_radps / DEG_H,
            x_random_tau_s: p.gyro_x_random_tau_s,
            z_random_sigma_deg_h: p.gyro_z_random_sigma_radps / DEG_H,
            z_random_tau_s: p.gyro_z_random_tau_s,
            x_systematic_sigma0_deg_h: p.gyro_x_systematic_sigma0_radps / DEG_H,
            z_systematic_sigma0_deg_h: p.gyro_z_systematic_sigma0_radps / DEG_H,
            y_random_sigma_deg_h: None,
            y_random_tau_s: None,
            y_systematic_sigma0_deg_h: None,
        }
    }
}

/// `[accel]`.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct AccelSection {
    /// Steady-state sigma of the random accelerometer error, m/s².
    pub random_sigma_mps2: f64,
    /// Its correlation time, s.
    pub random_tau_s: f64,
    /// Prior sigma of the systematic accelerometer error, m/s².
    pub systematic_sigma0_mps2: f64,
    /// y1 measurement noise, m/s².
    pub noise_sigma_mps2: f64,
}

impl Default for AccelSection {
    /// [`DgParams::default`]'s accelerometer.
    fn default() -> Self {
        let p = DgParams::default();
        AccelSection {
            random_sigma_mps2: p.accel_random_sigma_mps2,
            random_tau_s: p.accel_random_tau_s,
            systematic_sigma0_mps2: p.accel_systematic_sigma0_mps2,
            noise_sigma_mps2: p.accel_noise_sigma_mps2,
        }
    }
}

/// `[accel_east]`: every key optional, falling back to `[accel]`.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct AccelEastSection {
    /// Steady-state sigma of the random east accelerometer error, m/s².
    #[serde(skip_serializing_if = "Option::is_none")]
    pub random_sigma_mps2: Option<f64>,
    /// Its correlation time, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub random_tau_s: Option<f64>,
    /// Prior sigma of the systematic east accelerometer error, m/s².
    #[serde(skip_serializing_if = "Option::is_none")]
    pub systematic_sigma0_mps2: Option<f64>,
    /// y3 measurement noise, m/s².
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise_sigma_mps2: Option<f64>,
}

/// `[gnss]`.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct GnssSection {
    /// Velocity sigma used when a record carries none, m/s.
    pub velocity_sigma_mps: f64,
    /// Innovation gate in sigma (chi-square equivalent for the update's dimension); 0 = off.
    pub gate_sigma: f64,
    /// Time constant of the low-pass on GNSS velocity differences that gives the vehicle
    /// acceleration to the consistent-form models, s.
    pub accel_filter_tau_s: f64,
    /// IMU logs: use GNSS positions (NavSatFix with a covariance) as measurements.
    pub use_positions: bool,
    /// IMU logs: positions whose horizontal sigma exceeds this are not used, m.
    pub position_sigma_max_m: f64,
    /// IMU logs: a position's sigma is taken as at least this, m (unset: as stated).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position_sigma_floor_m: Option<f64>,
    /// Added to every GNSS timestamp (velocity and position), s.
    pub time_offset_s: f64,
    /// IMU logs: the GNSS antenna's position relative to the IMU in base_link (FLU), m.
    #[serde(deserialize_with = "three_numbers")]
    pub antenna_lever_arm_m: [f64; 3],
    /// IMU logs: the GNSS velocity's latency (valid this long before its stamp), s; unset =
    /// estimated from the log (docs/vehicles.md).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency_s: Option<f64>,
    /// IMU logs: the GNSS velocity's lag behind its record's position (it is the velocity
    /// this long before the stamp, after `latency_s`), s; unset = estimated from the log.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity_lag_s: Option<f64>,
    /// IMU logs: every GNSS velocity sigma (the record's, else `velocity_sigma_mps`) is taken
    /// times this; unset = estimated from the innovations (report `gnss.velocity_noise`,
    /// which also has the log's own scatter).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity_sigma_scale: Option<f64>,
    /// IMU logs: every GNSS position sigma is taken times this (before
    /// `position_sigma_floor_m`); unset = estimated from the innovations (report
    /// `gnss.position_noise`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position_sigma_scale: Option<f64>,
    /// IMU logs: each GNSS velocity sigma grows with the horizontal acceleration, `σ² =
    /// (velocity_sigma_scale σ)² + (this |a|)²`, s; unset = estimated from the innovations.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity_sigma_per_accel_s: Option<f64>,
}

impl Default for GnssSection {
    /// The software DG's position use from [`dgkf_nav::SoftwareDgSettings::default`].
    fn default() -> Self {
        let d = dgkf_nav::SoftwareDgSettings::default();
        GnssSection {
            velocity_sigma_mps: 0.1,
            gate_sigma: 5.0,
            accel_filter_tau_s: 1.0,
            use_positions: d.use_positions,
            position_sigma_max_m: d.position_sigma_max_m,
            position_sigma_floor_m: None,
            time_offset_s: 0.0,
            antenna_lever_arm_m: [0.0; 3],
            latency_s: None,
            velocity_lag_s: None,
            velocity_sigma_scale: None,
            position_sigma_scale: None,
            velocity_sigma_per_accel_s: None,
        }
    }
}

/// `[initial]`.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitialSection {
    /// Prior sigma of beta, arcmin.
    pub beta_sigma_arcmin: f64,
    /// Prior sigma of gamma, arcmin.
    pub gamma_sigma_arcmin: f64,
    /// Prior sigma of dv_n, m/s.
    pub velocity_sigma_mps: f64,
    /// East-channel models: prior sigma of alpha, arcmin (unset: `beta_sigma_arcmin`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alpha_sigma_arcmin: Option<f64>,
    /// Prior sigma of dv_e, m/s (unset: `velocity_sigma_mps`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub east_velocity_sigma_mps: Option<f64>,
}

impl Default for InitialSection {
    /// [`DgParams::default`]'s priors in the section's units.
    fn default() -> Self {
        let p = DgParams::default();
        InitialSection {
            beta_sigma_arcmin: p.initial_beta_sigma_rad / ARCMIN,
            gamma_sigma_arcmin: p.initial_gamma_sigma_rad / ARCMIN,
            velocity_sigma_mps: p.initial_velocity_sigma_mps,
            alpha_sigma_arcmin: None,
            east_velocity_sigma_mps: None,
        }
    }
}

/// `[topics]`: a key that is set makes that topic the role's channel; unset keys find the
/// role by schema name (`dgkf.DirectionalGyro`, `dgkf.GnssVelocity`, `dgkf.Imu`, `dgkf.Truth`).
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct TopicsSection {
    /// DG topic.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dg: Option<String>,
    /// GNSS velocity topic.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gnss: Option<String>,
    /// IMU topic.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub imu: Option<String>,
    /// Truth topic.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<String>,
    /// GNSS fix topic (ROS `sensor_msgs/msg/NavSatFix`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gnss_fix: Option<String>,
    /// Static transforms topic (`tf2_msgs/msg/TFMessage`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tf_static: Option<String>,
}

/// A validated configuration, in SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// The model.
    pub kind: ModelKind,
    /// Its parameters.
    pub params: DgParams,
    /// The east channel's parameters (east-channel models).
    pub east: EastParams,
    /// The software DG's error model (`ins`; `[imu]`, defaults for a consumer MEMS IMU).
    pub ins: dgkf_filter::ins::InsParams,
    /// The software DG's thresholds, mounting and GNSS position use.
    pub software: dgkf_nav::SoftwareDgSettings,
    /// GNSS velocity sigma used when a record has none, m/s.
    pub default_velocity_sigma_mps: f64,
    /// Gate in sigma (0 = off).
    pub gate_sigma: f64,
    /// Low-pass time constant for GNSS-derived acceleration, s.
    pub accel_filter_tau_s: f64,
    /// Topic overrides.
    pub topics: dgkf_reader::Topics,
    /// Added to every IMU timestamp (`[imu] time_offset_s`), ns.
    pub imu_time_offset_ns: i64,
    /// Added to every GNSS timestamp (`[gnss] time_offset_s`), ns.
    pub gnss_time_offset_ns: i64,
    /// IMU logs: the GNSS latency, s (None: estimated from the log).
    pub gnss_latency_s: Option<f64>,
    /// IMU logs: the GNSS velocity's lag behind its record, s (None: estimated from the log).
    pub gnss_velocity_lag_s: Option<f64>,
    /// IMU logs: the GNSS velocity sigma's scale (None: estimated from the innovations).
    pub gnss_velocity_sigma_scale: Option<f64>,
    /// `[gnss] position_sigma_scale` (None: estimated from the innovations).
    pub gnss_position_sigma_scale: Option<f64>,
    /// `[gnss] velocity_sigma_per_accel_s`, s (None: estimated from the innovations).
    pub gnss_velocity_sigma_per_accel_s: Option<f64>,
    /// IMU logs: the chi-square gate applies to the software DG's updates (`[imu] gate`).
    pub imu_gate: bool,
    /// IMU logs: updates a rejection is judged by (`[imu] gate_look_ahead`; 0 = none).
    pub imu_gate_look_ahead: usize,
    /// The configuration these settings came from (written into the output's metadata).
    pub source: Config,
}

/// A configuration problem, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("{path}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// The TOML is invalid or has an unknown key.
    #[error("{path}: {message}")]
    Parse {
        /// File.
        path: String,
        /// What toml said (names the key and line).
        message: String,
    },
    /// A value is out of range.
    #[error("{path}: {message}")]
    Invalid {
        /// File.
        path: String,
        /// What is wrong.
        message: String,
    },
}

/// A vector of exactly three numbers (serde's arrays take the first three of a longer list).
fn three_numbers<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    <[f64; 3]>::try_from(v.as_slice()).map_err(|_| {
        let shown: Vec<f64> = v.iter().copied().take(6).collect();
        let more = if v.len() > 6 { ", …" } else { "" };
        serde::de::Error::custom(format!(
            "expected 3 numbers [x, y, z], got {} ({shown:?}{more})",
            v.len()
        ))
    })
}

/// As [`three_numbers`], for an optional key (a `default` field: absent is None).
fn three_numbers_opt<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<[f64; 3]>, D::Error> {
    three_numbers(d).map(Some)
}

/// A number as a person writes it: `2.5`, `0.001`, `1e308`, `-2e-9`.
fn as_written(v: f64) -> String {
    if v == 0.0 || (1e-4..1e6).contains(&v.abs()) || !v.is_finite() {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// `[imu] gate_look_ahead` by default: a rejection is judged by the next two updates the gate
/// passes (docs/strapdown.md, "The gate on IMU logs").
pub const DEFAULT_GATE_LOOK_AHEAD: usize = 2;
/// `[imu] gate_look_ahead` at most: the branch that used a rejection is linear in the
/// filter's own, so it should not be carried long.
const MAX_GATE_LOOK_AHEAD: usize = 10;

/// Numbers every key must stay within, by magnitude: beyond them the model's noise and
/// discretisation overflow or underflow (the run would fail with a numerical error naming no
/// key). Zero is allowed where the key's own check allows it.
const MAGNITUDE: std::ops::RangeInclusive<f64> = 1e-9..=1e9;

/// Every number in `config` (walked by key, as written in the file): finite, 0 or of a
/// magnitude within [`MAGNITUDE`]; keys of sigmas and correlation times not negative, and
/// prior sigmas (`*sigma0*`, `[initial]`) and correlation times (`*_tau_s`) positive. The
/// message names the key and its value as written.
fn check_numbers(config: &Config) -> Result<(), String> {
    let value = toml::Value::try_from(config).map_err(|e| e.to_string())?;
    let Some(sections) = value.as_table() else {
        return Ok(());
    };
    for (section, table) in sections {
        let Some(table) = table.as_table() else {
            continue;
        };
        for (key, v) in table {
            let numbers: Vec<f64> = match v {
                toml::Value::Float(f) => vec![*f],
                toml::Value::Integer(i) => vec![*i as f64],
                toml::Value::Array(a) => a.iter().filter_map(toml::Value::as_float).collect(),
                _ => continue,
            };
            let name = format!("[{section}] {key}");
            for x in numbers {
                let shown = as_written(x);
                if !x.is_finite() || (x != 0.0 && !MAGNITUDE.contains(&x.abs())) {
                    return Err(format!(
                        "{name} = {shown} is out of range: every number must be finite, and 0 or between 1e-9 and 1e9 in size"
                    ));
                }
                let sigma = key.contains("sigma") && key != "gate_sigma";
                let prior = key.contains("sigma0") || section == "initial";
                if (prior || key.ends_with("_tau_s")) && x <= 0.0 {
                    return Err(format!("{name} must be positive, got {shown}"));
                }
                if sigma && x < 0.0 {
                    return Err(format!("{name} must be 0 or positive, got {shown}"));
                }
            }
        }
    }
    Ok(())
}

/// An optional key checked by [`check`] (None stays None).
fn check_opt(key: &str, v: Option<f64>, positive: bool) -> Result<Option<f64>, String> {
    v.map(|v| check(key, v, positive)).transpose()
}

/// A time offset in ns: finite and within ±1e9 s (a boot clock may be decades off UTC).
fn offset_ns(key: &str, v: f64) -> Result<i64, String> {
    if v.is_finite() && v.abs() <= 1e9 {
        Ok(s_to_ns(v))
    } else {
        Err(format!("{key} must be within ±1e9 s, got {v}"))
    }
}

/// A finite value ≥ 0 (> 0 when `positive`), or a message naming `key`.
fn check(key: &str, v: f64, positive: bool) -> Result<f64, String> {
    if v.is_finite() && (v > 0.0 || (!positive && v == 0.0)) {
        Ok(v)
    } else {
        let what = if positive {
            "positive"
        } else {
            "0 or positive"
        };
        Err(format!("{key} must be {what}, got {v}"))
    }
}

impl Settings {
    /// The parameters of every model kind.
    pub fn model_params(&self) -> dgkf_filter::kind::ModelParams {
        dgkf_filter::kind::ModelParams {
            dg: self.params,
            east: self.east,
            ins: self.ins,
        }
    }

    /// How the input is read: the topic overrides and the clock offsets (the caller adds
    /// strictness, or moves the GNSS clock further).
    pub(crate) fn stream_options(&self) -> dgkf_reader::StreamOptions {
        dgkf_reader::StreamOptions {
            topics: self.topics.clone(),
            imu_time_offset_ns: self.imu_time_offset_ns,
            gnss_time_offset_ns: self.gnss_time_offset_ns,
            ..Default::default()
        }
    }
}

impl Config {
    /// Reads and parses a TOML file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: name.clone(),
            source,
        })?;
        Config::parse(&text, &name)
    }

    /// Parses TOML text; `name` is used in messages.
    pub fn parse(text: &str, name: &str) -> Result<Config, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: name.to_string(),
            message: e
                .to_string()
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" "),
        })
    }

    /// The software DG's error model in SI (`[imu]` over the defaults, `[model]` constants).
    fn ins_params(&self) -> Result<dgkf_filter::ins::InsParams, String> {
        let d = dgkf_filter::ins::InsParams::default();
        let i = &self.imu;
        let opt = |key: &str, v: Option<f64>, scale: f64, default: f64, positive: bool| {
            check_opt(&format!("[imu] {key}"), v, positive)
                .map(|v| v.map_or(default, |v| v * scale))
        };
        let gyro_noise = match i.gyro_noise_deg_rt_h {
            Some(g) => {
                let mut out = [0.0; 3];
                for (o, v) in out.iter_mut().zip(g) {
                    *o = check("[imu] gyro_noise_deg_rt_h", v, true)? * DEG / RT_H;
                }
                out
            }
            None => d.gyro_noise_rad_per_rt_s,
        };
        Ok(dgkf_filter::ins::InsParams {
            gravity_mps2: self.model.gravity_mps2,
            earth_radius_m: self.model.earth_radius_m,
            earth_rate_radps: self.model.earth_rate_radps,
            gyro_noise_rad_per_rt_s: gyro_noise,
            accel_noise_mps_per_rt_s: opt(
                "accel_noise_mps_rt_h",
                i.accel_noise_mps_rt_h,
                1.0 / RT_H,
                d.accel_noise_mps_per_rt_s,
                true,
            )?,
            gyro_bias_walk_radps_per_rt_s: opt(
                "gyro_bias_walk_deg_h_rt_h",
                i.gyro_bias_walk_deg_h_rt_h,
                DEG_H / RT_H,
                d.gyro_bias_walk_radps_per_rt_s,
                false,
            )?,
            accel_bias_walk_mps2_per_rt_s: opt(
                "accel_bias_walk_mps2_rt_h",
                i.accel_bias_walk_mps2_rt_h,
                1.0 / RT_H,
                d.accel_bias_walk_mps2_per_rt_s,
                false,
            )?,
            initial_tilt_sigma_rad: opt(
                "tilt_sigma0_deg",
                i.tilt_sigma0_deg,
                DEG,
                d.initial_tilt_sigma_rad,
                true,
            )?,
            initial_heading_sigma_rad: opt(
                "heading_sigma0_deg",
                i.heading_sigma0_deg,
                DEG,
                d.initial_heading_sigma_rad,
                true,
            )?,
            initial_velocity_sigma_mps: d.initial_velocity_sigma_mps,
            initial_gyro_bias_sigma_radps: opt(
                "gyro_bias_sigma0_deg_h",
                i.gyro_bias_sigma0_deg_h,
                DEG_H,
                d.initial_gyro_bias_sigma_radps,
                true,
            )?,
            initial_accel_bias_sigma_mps2: opt(
                "accel_bias_sigma0_mps2",
                i.accel_bias_sigma0_mps2,
                1.0,
                d.initial_accel_bias_sigma_mps2,
                true,
            )?,
            ..d
        })
    }

    /// The software DG's thresholds, mounting and position use.
    fn software_dg(&self) -> Result<dgkf_nav::SoftwareDgSettings, String> {
        let d = dgkf_nav::SoftwareDgSettings::default();
        let align = check_opt("[imu] align_speed_mps", self.imu.align_speed_mps, true)?
            .unwrap_or(d.align_speed_mps);
        let stop = check_opt("[imu] stop_speed_mps", self.imu.stop_speed_mps, false)?
            .unwrap_or(d.stop_speed_mps);
        if stop >= align {
            return Err(format!(
                "[imu] stop_speed_mps ({stop}) must be below align_speed_mps ({align})"
            ));
        }
        let mounting = match &self.mounting {
            Some(m) => {
                for (key, v) in [
                    ("roll_deg", m.roll_deg),
                    ("pitch_deg", m.pitch_deg),
                    ("yaw_deg", m.yaw_deg),
                ] {
                    // An angle beyond a turn is a unit slip (radians ×, arcmin?), not a mounting.
                    if !v.is_finite() || v.abs() > 360.0 {
                        return Err(format!(
                            "[mounting] {key} must be an angle within ±360 degrees, got {}",
                            as_written(v)
                        ));
                    }
                }
                Some(dgkf_nav::Mounting::from_roll_pitch_yaw_deg(
                    m.roll_deg,
                    m.pitch_deg,
                    m.yaw_deg,
                ))
            }
            None => None,
        };
        let align_rate = check_opt(
            "[imu] align_max_course_rate_deg_s",
            self.imu.align_max_course_rate_deg_s,
            true,
        )?
        .unwrap_or(d.align_max_course_rate_degps);
        // 0 turns the check off.
        let outlier = match check_opt(
            "[imu] outlier_velocity_mps",
            self.imu.outlier_velocity_mps,
            false,
        )? {
            Some(v) => (v > 0.0).then_some(v),
            None => d.outlier_velocity_mps,
        };
        let lever_arm = self.gnss.antenna_lever_arm_m;
        if lever_arm.iter().any(|v| !v.is_finite() || v.abs() > 100.0) {
            return Err(format!(
                "[gnss] antenna_lever_arm_m must be finite and within 100 m, got {lever_arm:?}"
            ));
        }
        let imu = &self.imu;
        let hypotheses = imu.yaw_hypotheses.unwrap_or(d.bank.hypotheses);
        if !(4..=72).contains(&hypotheses) {
            return Err(format!(
                "[imu] yaw_hypotheses must be between 4 and 72, got {hypotheses}"
            ));
        }
        let deg = |key, v: Option<f64>, default_rad: f64| {
            Ok::<_, String>(check_opt(key, v, true)?.map_or(default_rad, |v| v * DEG))
        };
        let bank = dgkf_nav::BankSettings {
            hypotheses,
            acquire_sigma_rad: deg(
                "[imu] acquire_heading_sigma_deg",
                imu.acquire_heading_sigma_deg,
                d.bank.acquire_sigma_rad,
            )?,
            ..d.bank
        };
        // The bank's sigma is of a circular mean: above 30° it says nothing about the heading.
        if bank.acquire_sigma_rad > 30.0 * DEG {
            return Err(format!(
                "[imu] acquire_heading_sigma_deg must be at most 30, got {}",
                bank.acquire_sigma_rad / DEG
            ));
        }
        // The window must hold several samples of any IMU and stay short next to a rest.
        let window_s =
            check_opt("[imu] rest_window_s", imu.rest_window_s, true)?.unwrap_or(d.rest.window_s);
        if !(0.2..=10.0).contains(&window_s) {
            return Err(format!(
                "[imu] rest_window_s must be between 0.2 and 10 s, got {window_s}"
            ));
        }
        let rest = dgkf_nav::RestSettings {
            window_s,
            gyro_std_max_radps: deg(
                "[imu] rest_gyro_std_max_deg_s",
                imu.rest_gyro_std_max_deg_s,
                d.rest.gyro_std_max_radps,
            )?,
            accel_std_max_mps2: check_opt(
                "[imu] rest_accel_std_max_mps2",
                imu.rest_accel_std_max_mps2,
                true,
            )?
            .unwrap_or(d.rest.accel_std_max_mps2),
            ..d.rest
        };
        let alignment = match imu.alignment {
            Some(AlignmentKey::Course) => dgkf_nav::AlignmentMethod::Course,
            Some(AlignmentKey::YawBank) => dgkf_nav::AlignmentMethod::YawBank,
            None => d.alignment,
        };
        let course_aid = match imu.course_aid {
            Some(CourseAidKey::Auto) => dgkf_nav::CourseAid::Auto,
            Some(CourseAidKey::Always) => dgkf_nav::CourseAid::Always,
            Some(CourseAidKey::Never) => dgkf_nav::CourseAid::Never,
            None => d.course_aid,
        };
        let max_imu_gap_s =
            check_opt("[imu] max_gap_s", imu.max_gap_s, true)?.unwrap_or(d.max_imu_gap_s);
        if !(0.05..=60.0).contains(&max_imu_gap_s) {
            return Err(format!(
                "[imu] max_gap_s must be between 0.05 and 60 s, got {max_imu_gap_s}"
            ));
        }
        Ok(dgkf_nav::SoftwareDgSettings {
            max_imu_gap_s,
            // `[gnss] velocity_lag_s` or the log's estimate, set before the run
            // (crate::latency).
            velocity_lag_s: 0.0,
            // `[gnss] velocity_sigma_scale` and `position_sigma_scale` or the innovations'
            // estimates, set before the run (crate::latency::noise_scales).
            velocity_sigma_scale: 1.0,
            position_sigma_scale: 1.0,
            velocity_sigma_per_accel_s: 0.0,
            alignment,
            course_aid,
            bank,
            rest,
            lever_arm_m: lever_arm,
            outlier_velocity_mps: outlier,
            align_max_course_rate_degps: align_rate,
            align_speed_mps: align,
            stop_speed_mps: stop,
            mounting,
            use_positions: self.gnss.use_positions,
            position_sigma_max_m: check(
                "[gnss] position_sigma_max_m",
                self.gnss.position_sigma_max_m,
                true,
            )?,
            position_sigma_floor_m: check(
                "[gnss] position_sigma_floor_m",
                self.gnss.position_sigma_floor_m.unwrap_or(0.0),
                false,
            )?,
        })
    }

    /// `[model]`, `[gyro]`, `[accel]` and `[initial]` in SI (checked by the caller).
    fn dg_params(&self) -> DgParams {
        DgParams {
            gravity_mps2: self.model.gravity_mps2,
            earth_radius_m: self.model.earth_radius_m,
            earth_rate_radps: self.model.earth_rate_radps,
            gyro_x_random_sigma_radps: self.gyro.x_random_sigma_deg_h * DEG_H,
            gyro_x_random_tau_s: self.gyro.x_random_tau_s,
            gyro_z_random_sigma_radps: self.gyro.z_random_sigma_deg_h * DEG_H,
            gyro_z_random_tau_s: self.gyro.z_random_tau_s,
            gyro_x_systematic_sigma0_radps: self.gyro.x_systematic_sigma0_deg_h * DEG_H,
            gyro_z_systematic_sigma0_radps: self.gyro.z_systematic_sigma0_deg_h * DEG_H,
            accel_random_sigma_mps2: self.accel.random_sigma_mps2,
            accel_random_tau_s: self.accel.random_tau_s,
            accel_systematic_sigma0_mps2: self.accel.systematic_sigma0_mps2,
            accel_noise_sigma_mps2: self.accel.noise_sigma_mps2,
            initial_beta_sigma_rad: self.initial.beta_sigma_arcmin * ARCMIN,
            initial_gamma_sigma_rad: self.initial.gamma_sigma_arcmin * ARCMIN,
            initial_velocity_sigma_mps: self.initial.velocity_sigma_mps,
        }
    }

    /// The east channel in SI: `[gyro] y_*`, `[accel_east]` and the east priors, each unset key
    /// falling back to its H-channel counterpart (checked by the caller).
    fn east_params(&self) -> EastParams {
        let (g, a, i) = (&self.gyro, &self.accel_east, &self.initial);
        EastParams {
            gyro_y_random_sigma_radps: g.y_random_sigma_deg_h.unwrap_or(g.x_random_sigma_deg_h)
                * DEG_H,
            gyro_y_random_tau_s: g.y_random_tau_s.unwrap_or(g.x_random_tau_s),
            gyro_y_systematic_sigma0_radps: g
                .y_systematic_sigma0_deg_h
                .unwrap_or(g.x_systematic_sigma0_deg_h)
                * DEG_H,
            accel_random_sigma_mps2: a.random_sigma_mps2.unwrap_or(self.accel.random_sigma_mps2),
            accel_random_tau_s: a.random_tau_s.unwrap_or(self.accel.random_tau_s),
            accel_systematic_sigma0_mps2: a
                .systematic_sigma0_mps2
                .unwrap_or(self.accel.systematic_sigma0_mps2),
            accel_noise_sigma_mps2: a.noise_sigma_mps2.unwrap_or(self.accel.noise_sigma_mps2),
            initial_alpha_sigma_rad: i.alpha_sigma_arcmin.unwrap_or(i.beta_sigma_arcmin) * ARCMIN,
            initial_velocity_sigma_mps: i.east_velocity_sigma_mps.unwrap_or(i.velocity_sigma_mps),
        }
    }

    /// Validates and converts to SI; `name` is used in messages.
    pub fn settings(&self, name: &str) -> Result<Settings, ConfigError> {
        let invalid = |message: String| ConfigError::Invalid {
            path: name.to_string(),
            message,
        };
        check_numbers(self).map_err(invalid)?;
        // A `[gnss] *_sigma_scale`: above 0, at most 10.
        let sigma_scale = |key: &str, v: Option<f64>| match v {
            Some(v) if !(v > 0.0 && v <= 10.0) => Err(invalid(format!(
                "[gnss] {key} must be above 0 and at most 10, got {v}"
            ))),
            v => Ok(v),
        };
        let kind = self.model.kind;
        let params = self.dg_params();
        params.validate().map_err(invalid)?;
        let east = self.east_params();
        dgkf_filter::dg15::Dg15Params { dg: params, east }
            .validate()
            .map_err(invalid)?;
        let sv = self.gnss.velocity_sigma_mps;
        if !(sv.is_finite() && sv > 0.0) {
            return Err(invalid(format!(
                "[gnss] velocity_sigma_mps must be positive, got {sv}"
            )));
        }
        let gate = self.gnss.gate_sigma;
        if !(gate.is_finite() && gate >= 0.0) {
            return Err(invalid(format!(
                "[gnss] gate_sigma must be 0 (off) or positive, got {gate}"
            )));
        }
        let tau = self.gnss.accel_filter_tau_s;
        if !(tau.is_finite() && tau >= 0.0) {
            return Err(invalid(format!(
                "[gnss] accel_filter_tau_s must be 0 or positive, got {tau}"
            )));
        }
        Ok(Settings {
            kind,
            accel_filter_tau_s: tau,
            params,
            east,
            ins: self.ins_params().map_err(invalid)?,
            software: self.software_dg().map_err(invalid)?,
            default_velocity_sigma_mps: sv,
            gate_sigma: gate,
            topics: dgkf_reader::Topics {
                dg: self.topics.dg.clone(),
                gnss: self.topics.gnss.clone(),
                imu: self.topics.imu.clone(),
                truth: self.topics.truth.clone(),
                gnss_fix: self.topics.gnss_fix.clone(),
                tf_static: self.topics.tf_static.clone(),
            },
            imu_time_offset_ns: offset_ns(
                "[imu] time_offset_s",
                self.imu.time_offset_s.unwrap_or(0.0),
            )
            .map_err(invalid)?,
            gnss_time_offset_ns: offset_ns("[gnss] time_offset_s", self.gnss.time_offset_s)
                .map_err(invalid)?,
            gnss_latency_s: match self.gnss.latency_s {
                Some(v) if !(0.0..=2.0).contains(&v) => {
                    return Err(invalid(format!(
                        "[gnss] latency_s must be within 0..2 s, got {v}"
                    )))
                }
                v => v,
            },
            gnss_velocity_lag_s: match self.gnss.velocity_lag_s {
                Some(v) if !(0.0..=1.0).contains(&v) => {
                    return Err(invalid(format!(
                        "[gnss] velocity_lag_s must be within 0..1 s, got {v}"
                    )))
                }
                v => v,
            },
            gnss_velocity_sigma_scale: sigma_scale(
                "velocity_sigma_scale",
                self.gnss.velocity_sigma_scale,
            )?,
            gnss_position_sigma_scale: sigma_scale(
                "position_sigma_scale",
                self.gnss.position_sigma_scale,
            )?,
            gnss_velocity_sigma_per_accel_s: match self.gnss.velocity_sigma_per_accel_s {
                Some(v) if !(0.0..=1.0).contains(&v) => {
                    return Err(invalid(format!(
                        "[gnss] velocity_sigma_per_accel_s must be within 0..1 s, got {v}"
                    )))
                }
                v => v,
            },
            imu_gate: self.imu.gate.unwrap_or(true),
            imu_gate_look_ahead: match self.imu.gate_look_ahead {
                Some(n) if n > MAX_GATE_LOOK_AHEAD => {
                    return Err(invalid(format!(
                        "[imu] gate_look_ahead must be 0 to {MAX_GATE_LOOK_AHEAD} updates, got {n}"
                    )))
                }
                n => n.unwrap_or(DEFAULT_GATE_LOOK_AHEAD),
            },
            source: self.clone(),
        })
    }

    /// The configuration as TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_key_is_named() {
        let e = Config::parse("[gyro]\nx_random_sigma_deg = 1.0\n", "c.toml").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("x_random_sigma_deg") && msg.contains("c.toml"),
            "{msg}"
        );
        let e = Config::parse("[gyros]\n", "c.toml").unwrap_err();
        assert!(e.to_string().contains("gyros"));
    }

    #[test]
    fn defaults_come_from_the_models() {
        let s = Config::default().settings("default").unwrap();
        assert_eq!(s.params, DgParams::default());
        assert_eq!(s.east, EastParams::like(&DgParams::default()));
        assert_eq!(s.ins, dgkf_filter::ins::InsParams::default());
        assert_eq!(s.software, dgkf_nav::SoftwareDgSettings::default());
        // The sections show the defaults in their own units, as written in INTERFACES.md.
        let c = Config::default();
        assert_eq!(
            [
                c.gyro.x_random_sigma_deg_h,
                c.gyro.x_systematic_sigma0_deg_h
            ],
            [0.5, 2.0]
        );
        assert_eq!(
            [c.initial.beta_sigma_arcmin, c.initial.gamma_sigma_arcmin],
            [10.0, 120.0]
        );
    }

    #[test]
    fn defaults_and_units() {
        let c = Config::parse("[gyro]\nx_random_sigma_deg_h = 0.7\n", "c").unwrap();
        let s = c.settings("c").unwrap();
        assert!((s.params.gyro_x_random_sigma_radps - 0.7 * DEG_H).abs() < 1e-20);
        assert_eq!(s.gate_sigma, 5.0);
        assert_eq!(Config::parse("", "c").unwrap(), Config::default());
        let round = Config::parse(&c.to_toml(), "c").unwrap();
        assert_eq!(round, c);
    }

    #[test]
    fn imu_section_converts_to_si() {
        let c = Config::parse(
            "[imu]\ngyro_noise_deg_rt_h = [0.3, 1.0, 0.15]\naccel_noise_mps_rt_h = 1.2\n\
             gyro_bias_walk_deg_h_rt_h = 6.0\ngyro_bias_sigma0_deg_h = 5.0\n\
             heading_sigma0_deg = 0.4\nalign_speed_mps = 4.0\nstop_speed_mps = 0.3\n\
             time_offset_s = -0.125\noutlier_velocity_mps = 0.0\n[gnss]\nuse_positions = false\ntime_offset_s = 0.01\n\
             antenna_lever_arm_m = [1.0, 0.5, 1.2]\n\
             [mounting]\nroll_deg = 180.0\nyaw_deg = 90.0\n",
            "c",
        )
        .unwrap();
        let s = c.settings("c").unwrap();
        let i = s.ins;
        assert!((i.gyro_noise_rad_per_rt_s[1] - 1.0 * DEG / 60.0).abs() < 1e-15);
        assert!((i.accel_noise_mps_per_rt_s - 0.02).abs() < 1e-15);
        assert!((i.gyro_bias_walk_radps_per_rt_s - 0.1 * DEG_H).abs() < 1e-18);
        assert!((i.initial_gyro_bias_sigma_radps - 5.0 * DEG_H).abs() < 1e-18);
        assert!((i.initial_heading_sigma_rad - 0.4 * DEG).abs() < 1e-15);
        // Unset keys keep the defaults.
        let d = dgkf_filter::ins::InsParams::default();
        assert_eq!(i.initial_tilt_sigma_rad, d.initial_tilt_sigma_rad);
        let sw = s.software;
        assert_eq!((sw.align_speed_mps, sw.stop_speed_mps), (4.0, 0.3));
        assert!(!sw.use_positions);
        assert_eq!(sw.outlier_velocity_mps, None);
        assert_eq!(sw.lever_arm_m, [1.0, 0.5, 1.2]);
        assert_eq!(
            dgkf_nav::SoftwareDgSettings::default().outlier_velocity_mps,
            Some(2.0)
        );
        assert_eq!(s.imu_time_offset_ns, -125_000_000);
        assert_eq!(s.gnss_time_offset_ns, 10_000_000);
        // [mounting] z-y-x: yaw 90° then roll 180°: IMU x → base y, IMU y → base x.
        let m = sw.mounting.unwrap().matrix();
        assert!((m[(1, 0)] - 1.0).abs() < 1e-12 && (m[(0, 1)] - 1.0).abs() < 1e-12);
        assert!((m[(2, 2)] + 1.0).abs() < 1e-12);
        assert_eq!(Config::parse(&c.to_toml(), "c").unwrap(), c);
        // No [mounting]: from /tf_static.
        assert!(Config::default()
            .settings("c")
            .unwrap()
            .software
            .mounting
            .is_none());
    }

    #[test]
    fn bad_imu_values_name_their_key() {
        for (text, key) in [
            (
                "[imu]\ngyro_noise_deg_rt_h = [0.3, -1.0, 0.1]\n",
                "gyro_noise_deg_rt_h",
            ),
            (
                "[imu]\naccel_noise_mps_rt_h = 0.0\n",
                "accel_noise_mps_rt_h",
            ),
            ("[imu]\nstop_speed_mps = 6.0\n", "stop_speed_mps"),
            ("[imu]\ntime_offset_s = 2e9\n", "time_offset_s"),
            (
                "[gnss]\nposition_sigma_max_m = -1.0\n",
                "position_sigma_max_m",
            ),
            ("[mounting]\nroll_deg = nan\n", "roll_deg"),
            (
                "[gnss]\nantenna_lever_arm_m = [0.0, 1e3, 0.0]\n",
                "antenna_lever_arm_m",
            ),
        ] {
            let e = Config::parse(text, "c.toml")
                .unwrap()
                .settings("c.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains(key) && e.contains("c.toml"), "{text}: {e}");
        }
        let e = Config::parse("[mounting]\nroll = 1.0\n", "c.toml").unwrap_err();
        assert!(e.to_string().contains("roll"), "{e}");
    }

    #[test]
    fn bad_values_are_errors() {
        let e = Config::parse("[model]\nkind = \"dg99\"\n", "c").unwrap_err();
        let e = e.to_string();
        assert!(e.contains("dg99") && e.contains("dg15-consistent"), "{e}");
        let c = Config::parse("[accel]\nrandom_tau_s = 0.0\n", "c").unwrap();
        assert!(c.settings("c").is_err());
        let c = Config::parse("[initial]\ngamma_sigma_arcmin = 0.0\n", "c").unwrap();
        assert!(c.settings("c").is_err());
    }

    /// Overflowing and negative values are refused by key with the value as written (before:
    /// numerical failures naming no key, or a prior sigma named by its state in SI units);
    /// a vector of four numbers is not taken as three.
    #[test]
    fn numbers_are_checked_by_key_as_written() {
        for (text, expected) in [
            (
                "[gyro]\nx_random_sigma_deg_h = 1e308\n",
                "c.toml: [gyro] x_random_sigma_deg_h = 1e308 is out of range",
            ),
            (
                "[imu]\ngyro_bias_walk_deg_h_rt_h = 2e-12\n",
                "[imu] gyro_bias_walk_deg_h_rt_h = 2e-12 is out of range",
            ),
            (
                "[gyro]\nz_systematic_sigma0_deg_h = -2.5\n",
                "[gyro] z_systematic_sigma0_deg_h must be positive, got -2.5",
            ),
            (
                "[accel_east]\nrandom_sigma_mps2 = -0.001\n",
                "[accel_east] random_sigma_mps2 must be 0 or positive, got -0.001",
            ),
            (
                "[initial]\nbeta_sigma_arcmin = 0.0\n",
                "[initial] beta_sigma_arcmin must be positive, got 0",
            ),
            (
                "[imu]\ngate_look_ahead = 11\n",
                "[imu] gate_look_ahead must be 0 to 10 updates, got 11",
            ),
            (
                "[mounting]\nroll_deg = 0\npitch_deg = 0\nyaw_deg = 5400\n",
                "[mounting] yaw_deg must be an angle within ±360 degrees, got 5400",
            ),
        ] {
            let e = Config::parse(text, "c.toml")
                .unwrap()
                .settings("c.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains(expected), "{text}: {e}");
        }
        for text in [
            "[gnss]\nantenna_lever_arm_m = [1.0, 0.5, 1.2, 7.0]\n",
            "[imu]\ngyro_noise_deg_rt_h = [0.3, 0.3]\n",
        ] {
            let e = Config::parse(text, "c.toml").unwrap_err().to_string();
            assert!(e.contains("expected 3 numbers [x, y, z]"), "{text}: {e}");
        }
        // The defaults pass, and 0 where a key allows it.
        let s = Config::parse("[imu]\ngate = false\n", "c")
            .unwrap()
            .settings("c")
            .unwrap();
        assert!(!s.imu_gate);
        assert!(Config::default().settings("d").unwrap().imu_gate);
        assert_eq!(
            Config::default().settings("d").unwrap().imu_gate_look_ahead,
            DEFAULT_GATE_LOOK_AHEAD
        );
        assert!(Config::parse("[imu]\ngate = 1\n", "c").is_err());
        let c = Config::parse("[gnss]\ngate_sigma = 0.0\ntime_offset_s = 0\n", "c").unwrap();
        assert!(c.settings("c").is_ok());
    }
}
