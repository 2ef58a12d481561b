//! The IMU noise of a strapdown log, from the log itself ([`dgkf_nav::scatter`]) unless
//! `[imu] accel_noise_mps_rt_h` / `gyro_noise_deg_rt_h` set it: for each, the larger of the
//! measured scatter and the default floor.

use std::path::Path;

use dgkf_core::units::{DEG, RT_H};
use dgkf_nav::scatter::{Scatter, VelocityScatter};
use dgkf_nav::{Mounting, TfMounting};
use dgkf_reader::{McapSource, Sample, SampleStream};
use nalgebra::Vector3;
use serde::Serialize;

use crate::config::Settings;
use crate::error::ProcessError;

/// The random walks used and where they came from (report `imu_noise`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ImuNoise {
    /// Velocity random walk used, m/s/√h.
    pub accel_noise_mps_rt_h: f64,
    /// `measured` (the log's scatter, above the floor), `floor` (the log's scatter, below
    /// the default) or `config`.
    pub accel_source: &'static str,
    /// The log's accelerometer scatter, m/s/√h (None: set by config, or no IMU window).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub accel_measured_mps_rt_h: Option<f64>,
    /// Angle random walk used per base_link axis (x, y, z), deg/√h.
    pub gyro_noise_deg_rt_h: [f64; 3],
    /// As `accel_source`, per axis.
    pub gyro_source: [&'static str; 3],
    /// The log's gyro scatter per base_link axis, deg/√h.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gyro_measured_deg_rt_h: Option<[f64; 3]>,
}

/// The GNSS velocity sigma's scale used and where it came from (report
/// `gnss.velocity_noise`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct VelocityNoise {
    /// Every GNSS velocity sigma is taken times this.
    pub sigma_scale: f64,
    /// `innovations` (estimated from the run's innovations, [`super::innovations`]), `config`
    /// (`[gnss] velocity_sigma_scale`) or `stated` (1: the receiver's sigma as it states it,
    /// too few updates to estimate it). Not taken from the scatter below: second differences
    /// understate a smoothed receiver's error.
    pub source: &'static str,
    /// Innovation components the scale was estimated from (with `innovations`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub components: Option<usize>,
    /// Each velocity sigma grows with the horizontal acceleration: `σ² = (sigma_scale σ)² +
    /// (sigma_per_accel_s |a|)²`, s.
    pub sigma_per_accel_s: f64,
    /// As `source`, for `sigma_per_accel_s` (`stated`: 0).
    pub per_accel_source: &'static str,
    /// The records' white noise from their second differences, m/s (over the log's first
    /// 600 s; None: too few records at a steady interval).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured_mps: Option<f64>,
    /// The median stated sigma of the same records, m/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stated_mps: Option<f64>,
    /// The correlation of consecutive second differences (white noise: −2/3).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lag1_correlation: Option<f64>,
}

/// The GNSS velocity sigma's scale (`[gnss] velocity_sigma_scale`, else 1) and the log's
/// measured velocity noise beside it.
fn velocity_noise(fixed: Option<f64>, meter: &VelocityScatter) -> VelocityNoise {
    let m = meter.noise();
    VelocityNoise {
        sigma_scale: fixed.unwrap_or(1.0),
        source: if fixed.is_some() { "config" } else { "stated" },
        components: None,
        sigma_per_accel_s: 0.0,
        per_accel_source: "stated",
        measured_mps: m.map(|m| m.measured_mps),
        stated_mps: m.map(|m| m.stated_mps),
        lag1_correlation: m.map(|m| m.lag1_correlation),
    }
}

/// Measures the log's scatter (the first IMU samples of `settings`' topics, and the first GNSS
/// velocities) unless configured, and puts the values used into `settings.ins` and
/// `settings.software`.
pub(crate) fn measure(
    input: &Path,
    settings: &mut Settings,
) -> Result<(ImuNoise, VelocityNoise), ProcessError> {
    let (accel_fixed, gyro_fixed) = (
        settings.source.imu.accel_noise_mps_rt_h.is_some(),
        settings.source.imu.gyro_noise_deg_rt_h.is_some(),
    );
    let velocity_fixed = settings.gnss_velocity_sigma_scale;
    let (mut accel, mut gyro, mut velocity) =
        (Scatter::new(), Scatter::new(), VelocityScatter::new());
    if !(accel_fixed && gyro_fixed && velocity_fixed.is_some()) {
        let mut stream = SampleStream::new(McapSource::open(input)?, settings.stream_options());
        // The gyros are measured per base_link axis: the mounting as the software DG takes it
        // (config, else /tf_static's for the IMU's frame, else the identity).
        let mut mounting = settings.software.mounting;
        // Bad records are the real run's business.
        let default_sigma_mps = settings.default_velocity_sigma_mps;
        while let Some(sample) = stream.next_sample() {
            if let Ok(Sample::Gnss(g)) = &sample {
                let sigma = g.velocity_sigma_mps.unwrap_or(default_sigma_mps);
                velocity.push(g.time_ns, g.velocity_east_mps, g.velocity_north_mps, sigma);
            }
            if let Ok(Sample::Imu(s)) = sample {
                if mounting.is_none() {
                    // A bad transform is the real run's error.
                    if let Ok(TfMounting::Found { mounting: m, .. }) =
                        Mounting::from_frames(stream.frames())
                    {
                        mounting = Some(m);
                    }
                }
                let to_base = mounting.unwrap_or_else(Mounting::identity);
                let w = to_base.to_base(&Vector3::from(s.angular_velocity_radps));
                accel.push(s.time_ns, Vector3::from(s.linear_acceleration_mps2));
                gyro.push(s.time_ns, w);
                // The IMU's span bounds the pass: GNSS records after it are not needed
                // (the velocity noise is only reported).
                if accel.done() && gyro.done() {
                    break;
                }
            }
        }
    }
    let ins = &mut settings.ins;
    let (accel_used, accel_source, accel_measured) = choose(
        accel_fixed,
        accel.random_walk(),
        ins.accel_noise_mps_per_rt_s,
    );
    ins.accel_noise_mps_per_rt_s = accel_used;
    let measured = gyro.random_walk_per_axis();
    let chosen: [_; 3] = std::array::from_fn(|i| {
        let floor = ins.gyro_noise_rad_per_rt_s[i];
        choose(gyro_fixed, measured.map(|m| m[i]), floor)
    });
    ins.gyro_noise_rad_per_rt_s = chosen.map(|c| c.0);
    let deg_rt_h = |v: f64| v / DEG * RT_H;
    let velocity = velocity_noise(velocity_fixed, &velocity);
    // The configured GNSS noise, for the latency probes (what is not configured is matched to
    // the innovations after them, super::innovations).
    settings.software.velocity_sigma_scale = velocity.sigma_scale;
    if let Some(v) = settings.gnss_position_sigma_scale {
        settings.software.position_sigma_scale = v;
    }
    if let Some(v) = settings.gnss_velocity_sigma_per_accel_s {
        settings.software.velocity_sigma_per_accel_s = v;
    }
    let imu = ImuNoise {
        accel_noise_mps_rt_h: accel_used * RT_H,
        accel_source,
        accel_measured_mps_rt_h: accel_measured.map(|m| m * RT_H),
        gyro_noise_deg_rt_h: chosen.map(|c| deg_rt_h(c.0)),
        gyro_source: chosen.map(|c| c.1),
        gyro_measured_deg_rt_h: measured.map(|m| m.map(deg_rt_h)),
    };
    Ok((imu, velocity))
}

/// (value used, source, measured) from a configured flag, the measurement and the floor.
fn choose(fixed: bool, measured: Option<f64>, floor: f64) -> (f64, &'static str, Option<f64>) {
    match measured {
        _ if fixed => (floor, "config", None),
        Some(m) if m > floor => (m, "measured", Some(m)),
        m => (floor, "floor", m),
    }
}
