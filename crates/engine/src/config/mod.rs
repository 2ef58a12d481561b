//! The TOML configuration (INTERFACES.md): every key optional, unknown keys rejected by name.
//! One module per section holds the section's keys, their defaults, range checks and
//! conversion to SI (`model`; `dg` for `[gyro]`, `[accel]`, `[accel_east]` and `[initial]`;
//! `gnss`, `imu`, `mounting`, `topics`); `numbers` the checks they share; this module the
//! whole file ([`Config`]), its loading and the validated [`Settings`].

use std::path::Path;

use dgkf_filter::dg15::EastParams;
use dgkf_filter::dg9::DgParams;
pub use dgkf_filter::kind::ModelKind;
use serde::{Deserialize, Serialize};

mod dg;
mod gnss;
mod imu;
mod model;
mod mounting;
mod numbers;
mod topics;

pub use dg::{AccelEastSection, AccelSection, GyroSection, InitialSection};
pub use gnss::GnssSection;
pub use imu::{AlignmentKey, CourseAidKey, ImuSection, DEFAULT_GATE_LOOK_AHEAD};
pub use model::ModelSection;
pub use mounting::MountingSection;
pub use topics::TopicsSection;

use numbers::check_numbers;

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

    /// Validates and converts to SI; `name` is used in messages.
    pub fn settings(&self, name: &str) -> Result<Settings, ConfigError> {
        let invalid = |message: String| ConfigError::Invalid {
            path: name.to_string(),
            message,
        };
        check_numbers(self).map_err(invalid)?;
        let kind = self.model.kind;
        let (params, east) = dg::params(
            &self.model,
            &self.gyro,
            &self.accel,
            &self.accel_east,
            &self.initial,
        )
        .map_err(invalid)?;
        let sv = self.gnss.velocity_sigma_mps().map_err(invalid)?;
        let gate = self.gnss.gate_sigma().map_err(invalid)?;
        let tau = self.gnss.accel_filter_tau_s().map_err(invalid)?;
        Ok(Settings {
            kind,
            accel_filter_tau_s: tau,
            params,
            east,
            ins: self.imu.ins_params(&self.model).map_err(invalid)?,
            software: self
                .imu
                .software_dg(self.mounting.as_ref(), &self.gnss)
                .map_err(invalid)?,
            default_velocity_sigma_mps: sv,
            gate_sigma: gate,
            topics: self.topics.topics(),
            imu_time_offset_ns: self.imu.time_offset_ns().map_err(invalid)?,
            gnss_time_offset_ns: self.gnss.time_offset_ns().map_err(invalid)?,
            gnss_latency_s: self.gnss.latency_s().map_err(invalid)?,
            gnss_velocity_lag_s: self.gnss.velocity_lag_s().map_err(invalid)?,
            gnss_velocity_sigma_scale: self.gnss.velocity_sigma_scale().map_err(invalid)?,
            gnss_position_sigma_scale: self.gnss.position_sigma_scale().map_err(invalid)?,
            gnss_velocity_sigma_per_accel_s: self
                .gnss
                .velocity_sigma_per_accel_s()
                .map_err(invalid)?,
            imu_gate: self.imu.gate(),
            imu_gate_look_ahead: self.imu.gate_look_ahead().map_err(invalid)?,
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
    use dgkf_core::units::DEG_PER_H as DEG_H;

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
