//! The accelerometer noise of a strapdown log, from the log itself ([`dgkf_nav::scatter`])
//! unless `[imu] accel_noise_mps_rt_h` sets it: the larger of the measured vibration and the
//! default floor.

use std::path::Path;

use dgkf_core::units::RT_H;
use dgkf_reader::{McapSource, Sample, SampleStream, StreamOptions};
use nalgebra::Vector3;
use serde::Serialize;

use crate::config::Settings;
use crate::error::ProcessError;

/// The velocity random walk used and where it came from.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AccelNoise {
    /// Velocity random walk used, m/s/√h.
    pub accel_noise_mps_rt_h: f64,
    /// `measured` (the log's scatter, above the floor), `floor` (the log's scatter, below
    /// the default) or `config`.
    pub source: &'static str,
    /// The log's scatter, m/s/√h (None: set by config, or no IMU window).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured_mps_rt_h: Option<f64>,
}

/// The velocity random walk for a software-DG run, m/s/√s, and its account.
pub(crate) fn accel_noise(input: &Path, settings: &Settings) -> Result<AccelNoise, ProcessError> {
    let floor = settings.ins.accel_noise_mps_per_rt_s;
    if settings.source.imu.accel_noise_mps_rt_h.is_some() {
        return Ok(AccelNoise {
            accel_noise_mps_rt_h: floor * RT_H,
            source: "config",
            measured_mps_rt_h: None,
        });
    }
    let mut stream = SampleStream::new(
        McapSource::open(input)?,
        StreamOptions {
            topics: settings.topics.clone(),
            imu_time_offset_ns: settings.imu_time_offset_ns,
            ..Default::default()
        },
    );
    let mut meter = dgkf_nav::scatter::AccelScatter::new();
    // Bad records are the real run's business.
    while let Some(sample) = stream.next_sample() {
        if let Ok(Sample::Imu(s)) = sample {
            meter.push(s.time_ns, Vector3::from(s.linear_acceleration_mps2));
            if meter.done() {
                break;
            }
        }
    }
    let measured = meter.velocity_random_walk();
    let (used, source) = match measured {
        Some(m) if m > floor => (m, "measured"),
        _ => (floor, "floor"),
    };
    Ok(AccelNoise {
        accel_noise_mps_rt_h: used * RT_H,
        source,
        measured_mps_rt_h: measured.map(|m| m * RT_H),
    })
}
