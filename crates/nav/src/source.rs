//! Epoch sources: what turns time-ordered samples into epochs for the estimator — the
//! hardware DG's records interpolated at GNSS epochs ([`EpochAssembler`]) or the software DG
//! mechanised from IMU samples ([`crate::SoftwareDg`]), which also takes the filter's estimate
//! back after every epoch (closed loop).

use dgkf_reader::cdr::RosTransform;
use dgkf_reader::epochs::Dropped;
use dgkf_reader::{Epoch, EpochAssembler, Sample};

/// What a heading source adds to an epoch beyond the DG record (the software DG's).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EpochExtra {
    /// Body → platform rotation, row-major.
    pub body_to_platform: [f64; 9],
    /// Zero-angular-rate update (residual rad/s, sigma rad/s).
    pub zero_rate: Option<(f64, f64)>,
    /// Horizontal acceleration (east, north) from the mechanisation, m/s²; `None` = from GNSS
    /// velocity differences.
    pub accel_enu_mps2: Option<[f64; 2]>,
    /// A GNSS position measurement: mechanised minus GNSS (north, east) m, and sigma m.
    pub position_residual: Option<([f64; 2], f64)>,
    /// First epoch of a software DG: the attitude at levelling, heading-corrected, row-major.
    pub levelled_attitude: Option<[f64; 9]>,
}

/// What a source could not use or used beyond the epochs, counted for the report.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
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
}

/// Turns samples into epochs.
pub trait EpochSource {
    /// Feeds one sample (in time order).
    fn push(&mut self, sample: &Sample);
    /// The next ready epoch.
    fn pop(&mut self) -> Option<(Epoch, EpochExtra)>;
    /// Static transforms seen so far (the IMU mounting).
    fn transforms(&mut self, _transforms: &[RosTransform]) {}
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
}

impl EpochSource for EpochAssembler {
    fn push(&mut self, sample: &Sample) {
        EpochAssembler::push(self, sample)
    }
    fn pop(&mut self) -> Option<(Epoch, EpochExtra)> {
        EpochAssembler::pop(self).map(|e| (e, EpochExtra::default()))
    }
    fn finish(&mut self) -> SourceCounts {
        EpochAssembler::finish(self);
        let mut counts = SourceCounts::default();
        for (_, why) in self.take_dropped() {
            match why {
                Dropped::BeforeFirstDg => counts.dropped_before_first_dg += 1,
                Dropped::AfterLastDg => counts.dropped_after_last_dg += 1,
                Dropped::DgGap => counts.dropped_in_dg_gap += 1,
            }
        }
        counts
    }
}
