//! The DG scenarios: the [`Scenario`] type (TOML, every key optional), the built-ins, the
//! matching `dgkf process` configuration, validation, the error model as filter parameters and
//! the true motion.

use std::path::Path;

use dgkf_core::units::{ARCMIN, DEG_PER_H};
use dgkf_filter::dg15::{Dg15Params, EastParams};
use dgkf_filter::dg9::DgParams;
use dgkf_filter::kind::ModelKind;
use serde::{Deserialize, Serialize};

use crate::{imu, one_line, SimError};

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
    /// Speed oscillation `speed + amplitude·sin(2π t / period)`, m/s (0 = constant speed).
    pub speed_amplitude_mps: f64,
    /// Speed oscillation period, s.
    pub speed_period_s: f64,
    /// Start from rest: the speed profile is scaled by `(1 − cos(π t / T))/2` for `t < T`
    /// (a smooth acceleration from standstill over T seconds), 0 = at speed from the start.
    pub start_from_rest_s: f64,
    /// What the DG's horizontal-correction integrator outputs (MODEL.md): `projection` — the
    /// seed's idealisation, the true velocity projected on the current H axis,
    /// `v_N cos γ − v_E sin γ + dv_n`, its error state following the dg9 model; `linearised`
    /// — the same linearised, `v_N − v_E γ + dv_n`, i.e. exactly the dg9 measurement (for
    /// exactness tests); `physical` — `∫ f·h dt`, whose error follows the consistent form
    /// (`dv_n' = g β − a_E γ + …`), output `v_N + dv_n`.
    pub integrator: Integrator,
    /// Truth propagation steps per DG record (exact discretisation each; the default 3 at the
    /// default 20 Hz DG rate propagates the truth at 60 Hz).
    pub internal_substeps: usize,
    /// The closed-loop device's model (and the replay config's kind): `dg9`, `dg9-consistent`,
    /// or with `east_channel`, `dg15` / `dg15-consistent`.
    pub device_model: ModelKind,
    /// Give the DG a second horizontal-correction channel along the axis orthogonal to H: the
    /// truth gets its six error states (docs/model.md, "The east channel"; same error class as
    /// the H channel) and each `/dg` record `accel_east_mps2` and `velocity_east_mps`.
    pub east_channel: bool,
    /// The device's `[gnss] accel_filter_tau_s` (consistent device), s.
    pub device_accel_tau_s: f64,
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
    /// Scale of the GNSS velocity noise actually added (1 = as recorded in the sigma; 0 =
    /// noiseless velocities with the same recorded sigma, for exactness tests).
    pub gnss_noise_scale: f64,
    /// Every this-many GNSS records gets a velocity outlier (0 = none).
    pub gnss_outlier_every: usize,
    /// Size of the outlier added to the north velocity, m/s.
    pub gnss_outlier_mps: f64,
    /// GNSS outages: `[start_s, duration_s]` windows with no GNSS record.
    pub gnss_outages: Vec<[f64; 2]>,
    /// Feedback gains on the true [beta, gamma, dv_n] (1/s), applied and recorded as control.
    pub control_gains: [f64; 3],
    /// Closed-loop device (the paper's): gains on the device's own forward estimate
    /// `u = k ∘ x̂⁺[beta, gamma, dv_n]` (1/s), computed at each GNSS epoch with the project's
    /// filter and held to the next. Zero = open loop. Needs GNSS records at DG record times.
    pub closed_loop_gains: [f64; 3],
    /// With the closed loop, also compensate the systematic x drift: `u_beta −= x̂[wdx_c]`.
    pub compensate_x_drift: bool,
    /// The device filter's GNSS velocity sigma for records without one (and the replay
    /// config's `[gnss] velocity_sigma_mps`), m/s.
    pub device_velocity_sigma_mps: f64,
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
            speed_amplitude_mps: 0.0,
            speed_period_s: 120.0,
            start_from_rest_s: 0.0,
            integrator: Integrator::Projection,
            internal_substeps: 3,
            device_model: ModelKind::Dg9,
            east_channel: false,
            device_accel_tau_s: 1.0,
            dg_period_s: 0.05,
            dg_start_s: -0.5,
            gnss_period_s: 0.1,
            gnss_start_s: 0.013,
            gnss_sigma_min_mps: 0.08,
            gnss_sigma_max_mps: 0.14,
            gnss_sigma_in_records: true,
            gnss_noise_scale: 1.0,
            gnss_outlier_every: 0,
            gnss_outlier_mps: 5.0,
            gnss_outages: Vec::new(),
            control_gains: [0.0; 3],
            closed_loop_gains: [0.0; 3],
            compensate_x_drift: false,
            device_velocity_sigma_mps: 0.12,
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

/// The integrator truth (see [`Scenario::integrator`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// The seed's projection idealisation, `v_N cos γ − v_E sin γ + dv_n`.
    #[default]
    Projection,
    /// The same, linearised in γ: `v_N − v_E γ + dv_n` (the dg9 measurement exactly).
    Linearised,
    /// A real integrator of the specific force along H.
    Physical,
}
/// Names of the built-in scenarios.
pub const BUILT_IN: [&str; 16] = [
    "reference",
    "reference-control",
    "sample",
    "bad-gnss",
    "reference-open",
    "reference-closed",
    "paper-basic",
    "paper-compensated",
    "paper-drift-2degh",
    "paper-north",
    "paper-turns",
    "paper-basic-east",
    "paper-compensated-east",
    "paper-drift-2degh-east",
    "paper-north-east",
    "north-south-speed-east",
];

/// A scenario's DG with the east channel (docs/model.md), closed on the paper-form dg15.
fn with_east(s: Scenario) -> Scenario {
    Scenario {
        east_channel: true,
        device_model: ModelKind::Dg15,
        ..s
    }
}

/// The seed paper's case as dgkf reads it (docs/results.md explains every choice): a car
/// starting from rest, accelerating over 60 s to 20 m/s on a straight leg at 45°, 50° N, ten
/// minutes; a rough gyro (systematic drifts drawn with σ 1 deg/h, random 0.7 / 0.6 deg/h);
/// a mass-market receiver (velocity σ 0.08–0.14 m/s at 10 Hz, on the DG's record times); the
/// DG set up at rest (integrator zeroed: σ 0.02 m/s; azimuth from a rough alignment: σ 60′);
/// the paper's closed loop `u = k·x̂` with k = −0.05 1/s.
fn paper_basic() -> Scenario {
    Scenario {
        duration_s: 600.0,
        latitude_deg: 50.0,
        speed_mps: 20.0,
        heading_base_deg: 45.0,
        heading_amplitude_deg: 0.0,
        start_from_rest_s: 60.0,
        gnss_start_s: 0.0,
        closed_loop_gains: [-0.05; 3],
        gyro_systematic_sigma_deg_h: [1.0, 1.0],
        initial_gamma_sigma_arcmin: 60.0,
        initial_velocity_sigma_mps: 0.02,
        ..Scenario::default()
    }
}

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
            // The reference trajectory with GNSS on DG record times: open loop, and the same
            // device closed on its own estimate (the paper's loop, gains −0.05).
            "reference-open" => Some(Scenario {
                gnss_start_s: 0.0,
                ..base
            }),
            "reference-closed" => Some(Scenario {
                gnss_start_s: 0.0,
                closed_loop_gains: [-0.05; 3],
                ..base
            }),
            "paper-basic" => Some(paper_basic()),
            // The seed's second case: the x drift's estimate also fed back (`u_beta −= ŵdx_c`).
            "paper-compensated" => Some(Scenario {
                compensate_x_drift: true,
                ..paper_basic()
            }),
            // Its third: systematic drifts of 2 deg/h (with the compensation).
            "paper-drift-2degh" => Some(Scenario {
                compensate_x_drift: true,
                gyro_systematic_sigma_deg_h: [2.0, 2.0],
                ..paper_basic()
            }),
            // Its weakness: heading 0.5° from north, v_E ≈ 0.
            "paper-north" => Some(Scenario {
                heading_base_deg: 0.5,
                ..paper_basic()
            }),
            // Beyond the paper: the same device on a leg with turns (45° ± 30°, period 300 s)
            // and speed changes (20 ± 5 m/s, period 60 s).
            "paper-turns" => Some(Scenario {
                heading_amplitude_deg: 30.0,
                speed_amplitude_mps: 5.0,
                speed_period_s: 60.0,
                ..paper_basic()
            }),
            // The four paper cases with the east channel (issue: all headings).
            "paper-basic-east"
            | "paper-compensated-east"
            | "paper-drift-2degh-east"
            | "paper-north-east" => {
                Scenario::built_in(name.trim_end_matches("-east")).map(with_east)
            }
            // A north–south leg with speed changes on a physical integrator: heading is
            // learnt from north acceleration only through the east channel.
            "north-south-speed-east" => Some(Scenario {
                heading_base_deg: 0.0,
                speed_amplitude_mps: 5.0,
                speed_period_s: 60.0,
                integrator: Integrator::Physical,
                device_model: ModelKind::Dg15Consistent,
                ..with_east(paper_basic())
            }),
            _ => None,
        }
    }

    /// The `dgkf process` configuration that matches this scenario's error model and the
    /// closed-loop device's filter (gate off), so a replay reproduces the device's estimates.
    pub fn config_toml(&self) -> String {
        let p = DgParams::default();
        format!(
            "[model]\nkind = \"{kind}\"\ngravity_mps2 = {g}\nearth_radius_m = {r}\nearth_rate_radps = {u}\n\
             [gyro]\nx_random_sigma_deg_h = {xs}\nx_random_tau_s = {xt}\nz_random_sigma_deg_h = {zs}\nz_random_tau_s = {zt}\n\
             x_systematic_sigma0_deg_h = {xc}\nz_systematic_sigma0_deg_h = {zc}\n\
             [accel]\nrandom_sigma_mps2 = {as_}\nrandom_tau_s = {at}\nsystematic_sigma0_mps2 = {ac}\nnoise_sigma_mps2 = {an}\n\
             [gnss]\nvelocity_sigma_mps = {vs}\ngate_sigma = 0.0\naccel_filter_tau_s = {tau}\n\
             [initial]\nbeta_sigma_arcmin = {b0}\ngamma_sigma_arcmin = {g0}\nvelocity_sigma_mps = {v0}\n",
            kind = self.device_model,
            tau = self.device_accel_tau_s,
            g = p.gravity_mps2,
            r = p.earth_radius_m,
            u = p.earth_rate_radps,
            xs = self.gyro_random_sigma_deg_h[0],
            xt = self.gyro_random_tau_s[0],
            zs = self.gyro_random_sigma_deg_h[1],
            zt = self.gyro_random_tau_s[1],
            xc = self.gyro_systematic_sigma_deg_h[0],
            zc = self.gyro_systematic_sigma_deg_h[1],
            as_ = self.accel_random_sigma_mps2,
            at = self.accel_random_tau_s,
            ac = self.accel_systematic_sigma_mps2,
            an = self.accel_noise_sigma_mps2,
            vs = self.device_velocity_sigma_mps,
            b0 = self.initial_beta_sigma_arcmin,
            g0 = self.initial_gamma_sigma_arcmin,
            v0 = self.initial_velocity_sigma_mps,
        )
    }

    pub(crate) fn closed_loop(&self) -> bool {
        self.closed_loop_gains != [0.0; 3] || self.compensate_x_drift
    }

    /// A built-in name or a TOML file.
    pub fn resolve(name_or_file: &str) -> Result<Scenario, SimError> {
        if let Some(s) = Scenario::built_in(name_or_file) {
            return Ok(s);
        }
        let path = Path::new(name_or_file);
        let text = std::fs::read_to_string(path).map_err(|_| {
            let names: Vec<&str> = BUILT_IN.iter().chain(&imu::IMU_BUILT_IN).copied().collect();
            SimError::UnknownScenario(name_or_file.to_string(), names.join(", "))
        })?;
        let s: Scenario = toml::from_str(&text).map_err(|e| SimError::BadScenario {
            path: name_or_file.to_string(),
            message: one_line(&e),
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
            ("speed_period_s", self.speed_period_s),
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
        for (n, v) in [
            ("start_from_rest_s", self.start_from_rest_s),
            ("speed_amplitude_mps", self.speed_amplitude_mps),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{n} must be zero or positive, got {v}"));
            }
        }
        if self.duration_s / self.dg_period_s.min(self.gnss_period_s) > 5e7 {
            return Err("too many records (duration / period > 5e7)".into());
        }
        if self.internal_substeps == 0 || self.internal_substeps > 1000 {
            return Err(format!(
                "internal_substeps must be 1..=1000, got {}",
                self.internal_substeps
            ));
        }
        match (self.device_model, self.east_channel) {
            (ModelKind::Dg9 | ModelKind::Dg9Consistent, _)
            | (ModelKind::Dg15 | ModelKind::Dg15Consistent, true) => {}
            (ModelKind::Dg15 | ModelKind::Dg15Consistent, false) => {
                return Err(format!(
                    "device_model \"{}\" needs east_channel = true",
                    self.device_model
                ))
            }
            (ModelKind::Ins, _) => {
                return Err(
                    "device_model must be \"dg9\", \"dg9-consistent\", \"dg15\" or \"dg15-consistent\", got \"ins\" (the device is a hardware DG)"
                        .into(),
                )
            }
        }
        if self.closed_loop() && (self.control_gains != [0.0; 3]) {
            return Err(
                "closed_loop_gains and control_gains (feedback on the truth) exclude each other"
                    .into(),
            );
        }
        Ok(())
    }

    /// The error model as dg9 parameters (SI).
    pub fn params(&self) -> DgParams {
        DgParams {
            gyro_x_random_sigma_radps: self.gyro_random_sigma_deg_h[0] * DEG_PER_H,
            gyro_x_random_tau_s: self.gyro_random_tau_s[0],
            gyro_z_random_sigma_radps: self.gyro_random_sigma_deg_h[1] * DEG_PER_H,
            gyro_z_random_tau_s: self.gyro_random_tau_s[1],
            gyro_x_systematic_sigma0_radps: self.gyro_systematic_sigma_deg_h[0] * DEG_PER_H,
            gyro_z_systematic_sigma0_radps: self.gyro_systematic_sigma_deg_h[1] * DEG_PER_H,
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

    /// The error model with the east channel (same class as the H channel).
    pub fn params15(&self) -> Dg15Params {
        let dg = self.params();
        Dg15Params {
            dg,
            east: EastParams::like(&dg),
        }
    }

    /// True motion at `t`: heading (deg), velocity north/east (m/s), acceleration north/east
    /// (m/s²).
    pub(crate) fn motion(&self, t: f64) -> (f64, [f64; 2], [f64; 2]) {
        use std::f64::consts::PI;
        let heading = self.heading_deg(t);
        let psi = heading.to_radians();
        let wh = 2.0 * PI / self.heading_period_s;
        let psi_rate = self.heading_amplitude_deg.to_radians() * wh * (wh * t).cos();
        let ws = 2.0 * PI / self.speed_period_s;
        let cruise = self.speed_mps + self.speed_amplitude_mps * (ws * t).sin();
        let cruise_rate = self.speed_amplitude_mps * ws * (ws * t).cos();
        // Start from rest: scale (1 − cos(π t/T))/2 on 0 ≤ t < T, 0 before, 1 after.
        let ramp_s = self.start_from_rest_s;
        let (scale, scale_rate) = if ramp_s > 0.0 && t < ramp_s {
            let t = t.max(0.0);
            (
                0.5 * (1.0 - (PI * t / ramp_s).cos()),
                0.5 * PI / ramp_s * (PI * t / ramp_s).sin(),
            )
        } else {
            (1.0, 0.0)
        };
        let speed = scale * cruise;
        let speed_rate = scale * cruise_rate + scale_rate * cruise;
        let (s, c) = psi.sin_cos();
        (
            heading,
            [speed * c, speed * s],
            [
                speed_rate * c - speed * s * psi_rate,
                speed_rate * s + speed * c * psi_rate,
            ],
        )
    }

    fn heading_deg(&self, t: f64) -> f64 {
        dgkf_core::units::wrap_heading_deg(
            self.heading_base_deg
                + self.heading_amplitude_deg
                    * (2.0 * std::f64::consts::PI * t / self.heading_period_s).sin(),
        )
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    /// Every scenario file in `data/scenarios/` named like a built-in is that built-in.
    #[test]
    fn scenario_files_equal_their_built_ins() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/scenarios");
        let mut checked = 0;
        for name in BUILT_IN {
            let file = dir.join(format!("{name}.toml"));
            if !file.exists() {
                continue;
            }
            let from_file = Scenario::resolve(file.to_str().unwrap()).unwrap();
            assert_eq!(from_file, Scenario::built_in(name).unwrap(), "{name}");
            checked += 1;
        }
        assert!(checked >= 5, "only {checked} scenario files checked");
    }

    #[test]
    fn start_from_rest_is_a_smooth_ramp() {
        let sc = Scenario::built_in("paper-basic").unwrap();
        let (_, v0, _) = sc.motion(-0.5);
        assert_eq!(v0, [0.0, 0.0]);
        // The acceleration is the derivative of the velocity (central difference).
        for t in [1.0, 30.0, 59.0, 61.0] {
            let (_, _, a) = sc.motion(t);
            let (_, vp, _) = sc.motion(t + 1e-4);
            let (_, vm, _) = sc.motion(t - 1e-4);
            for i in 0..2 {
                assert!((a[i] - (vp[i] - vm[i]) / 2e-4).abs() < 1e-6, "t {t}");
            }
        }
        let (_, v, _) = sc.motion(100.0);
        assert!((v[0].hypot(v[1]) - 20.0).abs() < 1e-12);
    }
}
