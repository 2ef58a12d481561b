//! `[imu]`: the strapdown IMU's error model and the software DG's thresholds, alignment and
//! gate (IMU logs), with their range checks and their conversion to
//! [`dgkf_filter::ins::InsParams`] and [`dgkf_nav::SoftwareDgSettings`] (defaults from
//! those).

use dgkf_core::units::{DEG, DEG_PER_H as DEG_H, RT_H};
use serde::{Deserialize, Serialize};

use super::gnss::GnssSection;
use super::model::ModelSection;
use super::mounting::MountingSection;
use super::numbers::{check, check_opt, offset_ns, three_numbers_opt};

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

/// `[imu] gate_look_ahead` by default: a rejection is judged by the next two updates the gate
/// passes (docs/strapdown.md, "The gate on IMU logs").
pub const DEFAULT_GATE_LOOK_AHEAD: usize = 2;
/// `[imu] gate_look_ahead` at most: the branch that used a rejection is linear in the
/// filter's own, so it should not be carried long.
const MAX_GATE_LOOK_AHEAD: usize = 10;

impl ImuSection {
    /// The software DG's error model in SI (`[imu]` over the defaults, `[model]` constants).
    pub(super) fn ins_params(
        &self,
        model: &ModelSection,
    ) -> Result<dgkf_filter::ins::InsParams, String> {
        let d = dgkf_filter::ins::InsParams::default();
        let i = self;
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
            gravity_mps2: model.gravity_mps2,
            earth_radius_m: model.earth_radius_m,
            earth_rate_radps: model.earth_rate_radps,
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
    pub(super) fn software_dg(
        &self,
        mounting: Option<&MountingSection>,
        gnss: &GnssSection,
    ) -> Result<dgkf_nav::SoftwareDgSettings, String> {
        let d = dgkf_nav::SoftwareDgSettings::default();
        let align = check_opt("[imu] align_speed_mps", self.align_speed_mps, true)?
            .unwrap_or(d.align_speed_mps);
        let stop = check_opt("[imu] stop_speed_mps", self.stop_speed_mps, false)?
            .unwrap_or(d.stop_speed_mps);
        if stop >= align {
            return Err(format!(
                "[imu] stop_speed_mps ({stop}) must be below align_speed_mps ({align})"
            ));
        }
        let mounting = mounting.map(MountingSection::mounting).transpose()?;
        let align_rate = check_opt(
            "[imu] align_max_course_rate_deg_s",
            self.align_max_course_rate_deg_s,
            true,
        )?
        .unwrap_or(d.align_max_course_rate_degps);
        // 0 turns the check off.
        let outlier = match check_opt(
            "[imu] outlier_velocity_mps",
            self.outlier_velocity_mps,
            false,
        )? {
            Some(v) => (v > 0.0).then_some(v),
            None => d.outlier_velocity_mps,
        };
        let lever_arm = gnss.antenna_lever_arm_m()?;
        let imu = self;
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
            // (crate::calibrate).
            velocity_lag_s: 0.0,
            // `[gnss] velocity_sigma_scale` and `position_sigma_scale` or the innovations'
            // estimates, set before the run (crate::calibrate).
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
            use_positions: gnss.use_positions,
            position_sigma_max_m: gnss.position_sigma_max_m()?,
            position_sigma_floor_m: gnss.position_sigma_floor_m()?,
        })
    }

    /// `time_offset_s` in ns (unset: 0).
    pub(super) fn time_offset_ns(&self) -> Result<i64, String> {
        offset_ns("[imu] time_offset_s", self.time_offset_s.unwrap_or(0.0))
    }

    /// `gate` (unset: on).
    pub(super) fn gate(&self) -> bool {
        self.gate.unwrap_or(true)
    }

    /// `gate_look_ahead`, at most [`MAX_GATE_LOOK_AHEAD`] (unset: [`DEFAULT_GATE_LOOK_AHEAD`]).
    pub(super) fn gate_look_ahead(&self) -> Result<usize, String> {
        match self.gate_look_ahead {
            Some(n) if n > MAX_GATE_LOOK_AHEAD => Err(format!(
                "[imu] gate_look_ahead must be 0 to {MAX_GATE_LOOK_AHEAD} updates, got {n}"
            )),
            n => Ok(n.unwrap_or(DEFAULT_GATE_LOOK_AHEAD)),
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::config::Config;
    use dgkf_core::units::{DEG, DEG_PER_H as DEG_H};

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
}
