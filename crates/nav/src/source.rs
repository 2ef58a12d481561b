//! Epoch sources: what turns time-ordered samples into epochs for the estimator — the
//! hardware DG's records interpolated at GNSS epochs ([`crate::EpochAssembler`]) or the software DG
//! mechanised from IMU samples ([`crate::SoftwareDg`]), which also takes the filter's estimate
//! back after every epoch (closed loop).

use dgkf_core::Epoch;
use dgkf_reader::Sample;

/// How and when the heading was first found (software DG).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Alignment {
    /// `yaw-bank` or `course`.
    pub method: &'static str,
    /// Time of the first epoch, ns.
    pub time_ns: i64,
    /// The heading's sigma then, deg.
    pub heading_sigma_deg: f64,
    /// Levelled in motion (no rest), not at rest.
    pub levelled_in_motion: bool,
}

/// What a source could not use or used beyond the epochs, counted for the report.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SourceCounts {
    /// GNSS records before the first DG record.
    pub dropped_before_first_dg: usize,
    /// GNSS records after the last DG record.
    pub dropped_after_last_dg: usize,
    /// GNSS records inside a DG gap.
    pub dropped_in_dg_gap: usize,
    /// Epochs with a GNSS position measurement.
    pub position_updates: usize,
    /// GNSS records rejected as outliers against the mechanisation.
    pub outliers_rejected: usize,
    /// GNSS positions not used: their miss from the mechanisation jumped from the epoch
    /// before's (a position glitch; the velocity is still used).
    pub position_outliers: usize,
    /// How the heading was found (software DG).
    pub alignment: Option<Alignment>,
    /// The yaw bank's smallest combined yaw sigma while the heading was not acquired, deg.
    pub acquisition_best_sigma_deg: Option<f64>,
    /// The GNSS updates the yaw bank had then, and the number it needs before it decides.
    pub acquisition_updates: (usize, usize),
    /// Levelled in motion (no rest before the vehicle moved).
    pub levelled_in_motion: bool,
    /// Rest periods found from the IMU (and GNSS): (start, end), ns.
    pub rest_periods_ns: Vec<(i64, i64)>,
    /// GNSS records that reached the source (software DG).
    pub gnss_received: usize,
    /// GNSS records while the IMU was silent for longer than `[imu] max_gap_s` after the
    /// heading was found (software DG: an IMU that stops before the GNSS does).
    pub dropped_in_imu_gap: usize,
}

/// Turns samples into epochs.
pub trait EpochSource {
    /// Feeds one sample (in time order).
    fn push(&mut self, sample: &Sample);
    /// An IMU gap the source cannot bridge (software DG, after the heading was found): the
    /// last sample before it and the first after it, ns. The run ends.
    fn imu_gap_ns(&self) -> Option<(i64, i64)> {
        None
    }
    /// The next ready epoch.
    fn pop(&mut self) -> Option<Epoch>;
    /// The IMU mounting `/tf_static` gives ([`crate::Mounting::from_frames`]).
    fn tf_mounting(&mut self, _mounting: crate::Mounting) {}
    /// End of input: releases what waits, and counts what could not be used.
    fn finish(&mut self) -> SourceCounts {
        SourceCounts::default()
    }
    /// Does the source take the estimate back after each epoch (and the filter reset)?
    fn closed_loop(&self) -> bool {
        false
    }
    /// Applies the estimate as a correction (closed-loop sources).
    fn feedback(&mut self, _x: &[f64]) {}
    /// The prior covariance for the filter's first epoch, when the source knows it better
    /// than the model's `P0` (the software DG's yaw bank), N×N column-major. Taken once.
    fn take_prior(&mut self) -> Option<Vec<f64>> {
        None
    }
}
