//! Synthetic directional-gyro logs with known truth.
//!
//! The truth error state follows the dg9 model of MODEL.md exactly (same discretisation as
//! the filter, at the DG record rate), started from a draw of the prior; the DG outputs are
//! `heading = true + gamma`, `accel = g·beta + dan_c + dan_r + noise`, and the integrator output
//! is the seed's projection idealisation `v_N − v_E·gamma + dv_n`; the GNSS velocity is the
//! true velocity plus white noise with a per-record sigma. An optional feedback
//! `u = k ∘ x_true[beta, gamma, dv_n]` is applied and recorded in each `/dg` record's control.
#![deny(missing_docs)]

pub mod rng;

use std::path::Path;

use dgkf_filter::dg9::{Dg9, DgParams};
use dgkf_filter::disc::discretize;
use dgkf_filter::model::{EpochInput, Model};
use dgkf_writer::messages::Time;
use dgkf_writer::{AtomicFile, McapOut};
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use rng::Rng;

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// Unknown built-in scenario and no such file.
    #[error("scenario `{0}` is neither a built-in ({1}) nor a readable file")]
    UnknownScenario(String, String),
    /// Bad scenario file.
    #[error("{path}: {message}")]
    BadScenario {
        /// File.
        path: String,
        /// Problem.
        message: String,
    },
    /// Writing failed.
    #[error(transparent)]
    Write(#[from] dgkf_writer::WriteError),
    /// Discretisation failed.
    #[error(transparent)]
    Filter(#[from] dgkf_filter::FilterError),
}

/// A simulation scenario (TOML; every key optional). Units in the names.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Length of the log, s.
    pub duration_s: f64,
    /// Latitude at the start, deg.
    pub latitude_deg: f64,
    /// Northward latitude drift, deg/s (keeps the record's latitude moving a little).
    pub latitude_rate_deg_s: f64,
    /// Longitude, deg.
    pub longitude_deg: f64,
    /// Speed, m/s.
    pub speed_mps: f64,
    /// Heading `base + amplitude·sin(2π t / period)`, deg.
    pub heading_base_deg: f64,
    /// Heading oscillation amplitude, deg (0 = straight leg).
    pub heading_amplitude_deg: f64,
    /// Heading oscillation period, s.
    pub heading_period_s: f64,
    /// DG record period, s.
    pub dg_period_s: f64,
    /// First DG record, s (relative to the scenario start).
    pub dg_start_s: f64,
    /// GNSS record period, s.
    pub gnss_period_s: f64,
    /// First GNSS record, s.
    pub gnss_start_s: f64,
    /// GNSS velocity sigma range (uniform per record), m/s.
    pub gnss_sigma_min_mps: f64,
    /// Upper end of that range, m/s.
    pub gnss_sigma_max_mps: f64,
    /// Write the sigma into records whose index is not a multiple of 3 (exercises the default).
    pub gnss_sigma_in_records: bool,
    /// Every this-many GNSS records gets a velocity outlier (0 = none).
    pub gnss_outlier_every: usize,
    /// Size of the outlier added to the north velocity, m/s.
    pub gnss_outlier_mps: f64,
    /// GNSS outages: `[start_s, duration_s]` windows with no GNSS record.
    pub gnss_outages: Vec<[f64; 2]>,
    /// Feedback gains on the true [beta, gamma, dv_n] (1/s), applied and recorded as control.
    pub control_gains: [f64; 3],
    /// Start time of the log, Unix s.
    pub start_unix_s: f64,
    /// Error model: steady-state sigma of the random gyro drifts, deg/h.
    pub gyro_random_sigma_deg_h: [f64; 2],
    /// Their correlation times, s.
    pub gyro_random_tau_s: [f64; 2],
    /// Sigma of the systematic drifts drawn at start, deg/h.
    pub gyro_systematic_sigma_deg_h: [f64; 2],
    /// Random accelerometer error sigma, m/s², and correlation time, s.
    pub accel_random_sigma_mps2: f64,
    /// Its correlation time, s.
    pub accel_random_tau_s: f64,
    /// Systematic accelerometer error sigma, m/s².
    pub accel_systematic_sigma_mps2: f64,
    /// Accelerometer white noise, m/s².
    pub accel_noise_sigma_mps2: f64,
    /// Initial tilt sigma, arcmin.
    pub initial_beta_sigma_arcmin: f64,
    /// Initial azimuth error sigma, arcmin.
    pub initial_gamma_sigma_arcmin: f64,
    /// Initial integrator error sigma, m/s.
    pub initial_velocity_sigma_mps: f64,
}

impl Default for Scenario {
    /// The `reference` scenario: the same trajectory and error class as
    /// `../shared/tools/dg9_reference.py make` (heading swinging across north, 18 m/s).
    fn default() -> Self {
        Scenario {
            duration_s: 400.0,
            latitude_deg: 49.5,
            latitude_rate_deg_s: 1e-5,
            longitude_deg: 36.2,
            speed_mps: 18.0,
            heading_base_deg: 350.0,
            heading_amplitude_deg: 60.0,
            heading_period_s: 300.0,
            dg_period_s: 0.05,
            dg_start_s: -0.5,
            gnss_period_s: 0.1,
            gnss_start_s: 0.013,
            gnss_sigma_min_mps: 0.08,
            gnss_sigma_max_mps: 0.14,
            gnss_sigma_in_records: true,
            gnss_outlier_every: 0,
            gnss_outlier_mps: 5.0,
            gnss_outages: Vec::new(),
            control_gains: [0.0; 3],
            start_unix_s: 1_750_000_000.0,
            gyro_random_sigma_deg_h: [0.7, 0.6],
            gyro_random_tau_s: [250.0, 350.0],
            gyro_systematic_sigma_deg_h: [1.5, 2.5],
            accel_random_sigma_mps2: 0.003,
            accel_random_tau_s: 120.0,
            accel_systematic_sigma_mps2: 0.02,
            accel_noise_sigma_mps2: 0.015,
            initial_beta_sigma_arcmin: 8.0,
            initial_gamma_sigma_arcmin: 90.0,
            initial_velocity_sigma_mps: 0.2,
        }
    }
}

/// Names of the built-in scenarios.
pub const BUILT_IN: [&str; 4] = ["reference", "reference-control", "sample", "bad-gnss"];

impl Scenario {
    /// A built-in scenario by name.
    pub fn built_in(name: &str) -> Option<Scenario> {
        let base = Scenario::default();
        match name {
            "reference" => Some(base),
            "reference-control" => Some(Scenario {
                control_gains: [-0.01, -0.02, -0.03],
                ..base
            }),
            // The README's sample: two minutes, small file.
            "sample" => Some(Scenario {
                duration_s: 120.0,
                heading_period_s: 120.0,
                ..base
            }),
            // GNSS velocity outliers (every 97th record, +5 m/s north) and two outages.
            "bad-gnss" => Some(Scenario {
                duration_s: 200.0,
                gnss_outlier_every: 97,
                gnss_outages: vec![[60.0, 20.0], [140.0, 5.0]],
                ..base
            }),
            _ => None,
        }
    }

    /// A built-in name or a TOML file.
    pub fn resolve(name_or_file: &str) -> Result<Scenario, SimError> {
        if let Some(s) = Scenario::built_in(name_or_file) {
            return Ok(s);
        }
        let path = Path::new(name_or_file);
        let text = std::fs::read_to_string(path).map_err(|_| {
            SimError::UnknownScenario(name_or_file.to_string(), BUILT_IN.join(", "))
        })?;
        let s: Scenario = toml::from_str(&text).map_err(|e| SimError::BadScenario {
            path: name_or_file.to_string(),
            message: e
                .to_string()
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" "),
        })?;
        s.validate().map_err(|message| SimError::BadScenario {
            path: name_or_file.to_string(),
            message,
        })?;
        Ok(s)
    }

    fn validate(&self) -> Result<(), String> {
        for (n, v) in [
            ("duration_s", self.duration_s),
            ("dg_period_s", self.dg_period_s),
            ("gnss_period_s", self.gnss_period_s),
            ("heading_period_s", self.heading_period_s),
            (
                "gyro_random_tau_s",
                self.gyro_random_tau_s[0].min(self.gyro_random_tau_s[1]),
            ),
            ("accel_random_tau_s", self.accel_random_tau_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{n} must be positive, got {v}"));
            }
        }
        if self.duration_s / self.dg_period_s.min(self.gnss_period_s) > 5e7 {
            return Err("too many records (duration / period > 5e7)".into());
        }
        Ok(())
    }

    /// The error model as dg9 parameters (SI).
    pub fn params(&self) -> DgParams {
        const DEG_H: f64 = std::f64::consts::PI / 180.0 / 3600.0;
        const ARCMIN: f64 = std::f64::consts::PI / 180.0 / 60.0;
        DgParams {
            gyro_x_random_sigma_radps: self.gyro_random_sigma_deg_h[0] * DEG_H,
            gyro_x_random_tau_s: self.gyro_random_tau_s[0],
            gyro_z_random_sigma_radps: self.gyro_random_sigma_deg_h[1] * DEG_H,
            gyro_z_random_tau_s: self.gyro_random_tau_s[1],
            gyro_x_systematic_sigma0_radps: self.gyro_systematic_sigma_deg_h[0] * DEG_H,
            gyro_z_systematic_sigma0_radps: self.gyro_systematic_sigma_deg_h[1] * DEG_H,
            accel_random_sigma_mps2: self.accel_random_sigma_mps2,
            accel_random_tau_s: self.accel_random_tau_s,
            accel_systematic_sigma0_mps2: self.accel_systematic_sigma_mps2,
            accel_noise_sigma_mps2: self.accel_noise_sigma_mps2,
            initial_beta_sigma_rad: self.initial_beta_sigma_arcmin * ARCMIN,
            initial_gamma_sigma_rad: self.initial_gamma_sigma_arcmin * ARCMIN,
            initial_velocity_sigma_mps: self.initial_velocity_sigma_mps,
            ..DgParams::default()
        }
    }

    fn heading_deg(&self, t: f64) -> f64 {
        (self.heading_base_deg
            + self.heading_amplitude_deg
                * (2.0 * std::f64::consts::PI * t / self.heading_period_s).sin())
        .rem_euclid(360.0)
    }
}

/// What was written.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimStats {
    /// Simulated duration, s.
    pub duration_s: f64,
    /// DG records.
    pub dg_records: usize,
    /// GNSS records.
    pub gnss_records: usize,
    /// GNSS records with an injected outlier.
    pub gnss_outliers: usize,
}

/// `x = L n` with `L Lᵀ = Q` for a PSD (possibly singular) Q, via its eigen-decomposition.
fn sqrt_psd(q: &SMatrix<f64, 9, 9>) -> SMatrix<f64, 9, 9> {
    let e = q.symmetric_eigen();
    let d = SMatrix::<f64, 9, 9>::from_diagonal(&e.eigenvalues.map(|l| l.max(0.0).sqrt()));
    e.eigenvectors * d
}

/// Simulates `scenario` with `seed` and writes `/dg`, `/gnss` and `/truth` to `output`.
pub fn simulate(scenario: &Scenario, seed: u64, output: &Path) -> Result<SimStats, SimError> {
    let mut rng = Rng::new(seed);
    let params = scenario.params();
    let model = Dg9 { params };
    let w = model.noise_intensity();
    let lat = scenario.latitude_deg.to_radians();
    let mut mcap = McapOut::new(AtomicFile::create(output)?)?;
    let ch_dg = mcap.channel("/dg", "dgkf.DirectionalGyro")?;
    let ch_gnss = mcap.channel("/gnss", "dgkf.GnssVelocity")?;
    let ch_truth = mcap.channel("/truth", "dgkf.Truth")?;
    let t0_ns = (scenario.start_unix_s * 1e9).round() as i64;
    let to_ns = |t: f64| t0_ns + (t * 1e9).round() as i64;

    let sigma0 = params.prior_sigmas();
    let mut x = SVector::<f64, 9>::from_fn(|i, _| sigma0[i] * rng.normal());
    let n_dg =
        ((scenario.duration_s - scenario.dg_start_s) / scenario.dg_period_s).floor() as usize + 40;
    let n_gnss = ((scenario.duration_s - scenario.gnss_start_s) / scenario.gnss_period_s)
        .ceil()
        .max(0.0) as usize;
    let mut next_gnss = 0usize;
    let k = scenario.control_gains;
    let (mut dg_records, mut gnss_records, mut gnss_outliers) = (0, 0, 0);
    for i in 0..n_dg {
        let t = scenario.dg_start_s + i as f64 * scenario.dg_period_s;
        // GNSS records up to this DG time come first (time order in the file).
        while next_gnss < n_gnss {
            let tg = scenario.gnss_start_s + next_gnss as f64 * scenario.gnss_period_s;
            if tg > t {
                break;
            }
            let index = next_gnss;
            next_gnss += 1;
            if scenario
                .gnss_outages
                .iter()
                .any(|w| tg >= w[0] && tg < w[0] + w[1])
            {
                continue;
            }
            let psi = scenario.heading_deg(tg).to_radians();
            let sig = scenario.gnss_sigma_min_mps
                + (scenario.gnss_sigma_max_mps - scenario.gnss_sigma_min_mps) * rng.uniform();
            let (mut vn, ve) = (
                scenario.speed_mps * psi.cos() + rng.normal() * sig,
                scenario.speed_mps * psi.sin() + rng.normal() * sig,
            );
            if scenario.gnss_outlier_every > 0
                && index % scenario.gnss_outlier_every == scenario.gnss_outlier_every - 1
            {
                vn += scenario.gnss_outlier_mps;
                gnss_outliers += 1;
            }
            let mut rec = serde_json::json!({
                "timestamp": Time::from_ns(to_ns(tg)),
                "latitude_deg": scenario.latitude_deg + scenario.latitude_rate_deg_s * tg,
                "longitude_deg": scenario.longitude_deg,
                "altitude_m": 150.0,
                "velocity_north_mps": vn, "velocity_east_mps": ve, "velocity_up_mps": 0.0,
            });
            if scenario.gnss_sigma_in_records && !index.is_multiple_of(3) {
                rec["velocity_sigma_mps"] = sig.into();
            }
            mcap.json(ch_gnss, to_ns(tg) as u64, &rec)?;
            gnss_records += 1;
        }
        let heading = scenario.heading_deg(t);
        let psi = heading.to_radians();
        let (vn, ve) = (
            scenario.speed_mps * psi.cos(),
            scenario.speed_mps * psi.sin(),
        );
        let u = [k[0] * x[0], k[1] * x[1], k[2] * x[2]];
        let mut rec = serde_json::json!({
            "timestamp": Time::from_ns(to_ns(t)),
            "heading_deg": (heading + x[1].to_degrees()).rem_euclid(360.0),
            "accel_mps2": params.gravity_mps2 * x[0] + x[7] + x[8] + rng.normal() * params.accel_noise_sigma_mps2,
            "velocity_mps": vn - ve * x[1] + x[2],
        });
        if k != [0.0; 3] {
            rec["control"] =
                serde_json::json!({"beta_radps": u[0], "gamma_radps": u[1], "velocity_mps2": u[2]});
        }
        mcap.json(ch_dg, to_ns(t) as u64, &rec)?;
        let truth = serde_json::json!({
            "timestamp": Time::from_ns(to_ns(t)),
            "heading_deg": heading,
            "x": x.as_slice(),
        });
        mcap.json(ch_truth, to_ns(t) as u64, &truth)?;
        dg_records += 1;
        // Propagate the truth to the next DG time with the exact discretisation.
        let e = EpochInput {
            latitude_rad: lat,
            gnss_velocity_east_mps: ve,
            control: u,
            ..Default::default()
        };
        let d = discretize(&model.system_matrix(&e), &w, scenario.dg_period_s)?;
        let noise = SVector::<f64, 9>::from_fn(|_, _| rng.normal());
        x = d.phi * x + d.integral * model.control(&e) + sqrt_psd(&d.qd) * noise;
    }
    mcap.finish()?.commit()?;
    Ok(SimStats {
        duration_s: scenario.duration_s,
        dg_records,
        gnss_records,
        gnss_outliers,
    })
}
