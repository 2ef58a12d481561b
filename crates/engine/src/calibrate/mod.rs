//! The self-calibration of a strapdown (software DG) run: before the final pass the log is read
//! again to find what the configuration leaves unset — the IMU noise from the log's scatter
//! ([`noise`]), the GNSS latency and velocity lag from sweeps of probe runs ([`latency`]) and
//! the GNSS sigma scales matched to the probes' innovations ([`innovations`]). `run` is the
//! one entry point the process stage calls: it returns the settings of the final pass and the
//! report's parts (`Calibration`), so that replacing the calibration (by estimating these
//! inside the estimator) is a change in this one place.

pub mod innovations;
pub mod latency;
pub mod noise;

use std::path::Path;

use crate::config::Settings;
use crate::error::ProcessError;
use innovations::SigmaScale;
use latency::LatencyEstimate;
use noise::{ImuNoise, VelocityNoise};

/// What the self-calibration found: the settings of the final pass and the report's parts.
pub(crate) struct Calibration {
    /// The settings with the IMU noise used, the GNSS clock moved back by the latency, and the
    /// velocity lag and GNSS sigma scales in place.
    pub(crate) settings: Settings,
    /// Report `imu_noise`.
    pub(crate) imu_noise: ImuNoise,
    /// Report `gnss.velocity_noise`.
    pub(crate) velocity_noise: VelocityNoise,
    /// Report `gnss.position_noise` (None: positions not used, or neither seen by the probes
    /// nor configured).
    pub(crate) position_noise: Option<SigmaScale>,
    /// Report `gnss.latency`.
    pub(crate) latency: LatencyEstimate,
}

/// The software DG's IMU noise, GNSS latency, velocity lag and GNSS noise, from the log unless
/// configured, in this order (each step runs on the settings the ones before it found).
pub(crate) fn run(input: &Path, settings: &Settings) -> Result<Calibration, ProcessError> {
    let mut s = settings.clone();
    let (noise, mut velocity_noise) = noise::measure(input, &mut s)?;
    let latency = latency::latency(input, &s)?;
    s.gnss_time_offset_ns -= dgkf_core::units::s_to_ns(latency.latency_s);
    s.software.velocity_lag_s = latency.velocity_lag_s;
    // The GNSS sigmas as the innovations at that latency show them.
    let gnss = innovations::noise_scales(input, &s)?;
    s.software.velocity_sigma_scale = gnss.velocity.sigma_scale;
    s.software.velocity_sigma_per_accel_s = gnss.velocity_per_accel.sigma_scale;
    s.software.position_sigma_scale = gnss.position.sigma_scale;
    velocity_noise.sigma_scale = gnss.velocity.sigma_scale;
    velocity_noise.source = gnss.velocity.source;
    velocity_noise.components = gnss
        .velocity
        .components
        .or(gnss.velocity_per_accel.components);
    velocity_noise.sigma_per_accel_s = gnss.velocity_per_accel.sigma_scale;
    velocity_noise.per_accel_source = gnss.velocity_per_accel.source;
    // The position's noise when positions are used: configured, or seen by the probes.
    let position = (s.software.use_positions
        && (gnss.positions_seen || gnss.position.source == "config"))
        .then_some(gnss.position);
    Ok(Calibration {
        settings: s,
        imu_noise: noise,
        velocity_noise,
        position_noise: position,
        latency,
    })
}
