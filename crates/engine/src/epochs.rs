//! The epochs stage: decoded samples → [`Epoch`]s, from the log's epoch source (the
//! hardware-DG assembler or the software DG, `crates/nav`), with the `--gnss-outage` windows
//! cut in and the true heading attached where the log has `/truth`.
//!
//! It runs on the estimate thread, called sample by sample: the software DG takes the filter's
//! estimate back after every epoch (closed loop), so no epoch can be made ahead of the filter.

use dgkf_core::units::{lerp_heading_deg, ns_to_s};
use dgkf_core::Epoch;
use dgkf_nav::{EpochSource, Mounting, SourceCounts, TfError, TfMounting};
use dgkf_reader::Frames;
use dgkf_reader::Sample;

/// The `--gnss-outage` windows, anchored at the first GNSS record once it is seen.
#[derive(Clone, Debug, Default)]
pub(crate) struct Outages {
    windows_s: Vec<(f64, f64)>,
    first_gnss_ns: Option<i64>,
}

impl Outages {
    /// Windows `(start s, duration s)` from the first GNSS record.
    pub(crate) fn new(windows_s: Vec<(f64, f64)>) -> Self {
        Outages {
            windows_s,
            first_gnss_ns: None,
        }
    }

    /// The windows as given.
    pub(crate) fn windows_s(&self) -> &[(f64, f64)] {
        &self.windows_s
    }

    /// Is `t_ns` inside a window?
    pub(crate) fn contains(&self, t_ns: i64) -> bool {
        let Some(first) = self.first_gnss_ns else {
            return false;
        };
        let rel_s = ns_to_s(t_ns - first);
        self.windows_s
            .iter()
            .any(|&(start, duration)| rel_s >= start && rel_s < start + duration)
    }
}

/// The true heading at epoch times, interpolated between `/truth` records. It keeps the records
/// back to the oldest epoch not yet handled: coast epochs inside a GNSS outage are handled
/// only when the outage ends (bounded by the outage's length, like the coast epochs).
#[derive(Clone, Debug, Default)]
struct TruthTrack {
    records: std::collections::VecDeque<(i64, f64)>,
}

impl TruthTrack {
    fn push(&mut self, time_ns: i64, heading_deg: f64) {
        self.records.push_back((time_ns, heading_deg));
    }

    /// The heading at `t` (epochs come in time order), or None when `t` is outside the
    /// records; records before the one at or just before `t` are dropped. An epoch at most one
    /// record interval after the newest record (a GNSS epoch moved back by the latency comes
    /// before the truth record after it has been read) gets the heading extrapolated from the
    /// two newest records: at the simulator's 100 Hz that is off by half the yaw acceleration
    /// times (10 ms)², 0.2′ at 60°/s², where the interpolation would have been exact.
    fn at(&mut self, t: i64) -> Option<f64> {
        while self.records.len() >= 3 && self.records[1].0 <= t {
            self.records.pop_front();
        }
        let n = self.records.len();
        if n >= 2 && self.records[n - 1].0 < t {
            let ((t0, h0), (t1, h1)) = (self.records[n - 2], self.records[n - 1]);
            let u = (t - t0) as f64 / (t1 - t0).max(1) as f64;
            return (u <= 2.0).then(|| lerp_heading_deg(h0, h1, u));
        }
        let k = self.records.partition_point(|r| r.0 <= t);
        match (
            k.checked_sub(1).map(|i| self.records[i]),
            self.records.get(k),
        ) {
            (Some((t0, h0)), _) if t0 == t => Some(h0),
            (Some((t0, h0)), Some(&(t1, h1))) if t1 > t0 => {
                Some(lerp_heading_deg(h0, h1, (t - t0) as f64 / (t1 - t0) as f64))
            }
            _ => None,
        }
    }
}

/// Two /tf_static mountings closer than this are the same (1e-6 rad, 0.2″).
const TF_SAME_RAD: f64 = 1e-6;

/// The stage.
pub(crate) struct EpochStage {
    source: Box<dyn EpochSource>,
    truth: TruthTrack,
    /// The on-board estimator's heading, tracked as the truth is.
    reference: TruthTrack,
    /// `[mounting]`: the Imu orientation's IMU frame is carried to base_link with it.
    mounting: Option<Mounting>,
    /// Else the mounting `/tf_static` gave for the IMU's frame.
    tf_mounting: Option<Mounting>,
    /// It, until the source has it (with the next IMU sample).
    tf_pending: Option<Mounting>,
    /// Why `/tf_static` gave none, for the report (the latest reason).
    tf_identity_why: Option<String>,
    /// The vehicle frame the mounting found is relative to, when it is not base_link.
    tf_root: Option<String>,
    /// The IMU's frame, once an IMU message named it.
    imu_frame: Option<String>,
    /// Epochs handed on so far.
    popped: usize,
    /// `/tf_static` does not name the IMU's frame (an error at the end unless it comes).
    tf_unnamed: Option<TfError>,
    outages: Outages,
    /// GNSS records dropped inside the outage windows.
    pub(crate) dropped_in_outages: usize,
}

impl EpochStage {
    /// Epochs from `source`, with GNSS dropped inside `outages`; `mounting` is the configured
    /// IMU mounting (None: `/tf_static`'s).
    pub(crate) fn new(
        source: Box<dyn EpochSource>,
        outages: Outages,
        mounting: Option<Mounting>,
    ) -> Self {
        EpochStage {
            source,
            truth: TruthTrack::default(),
            reference: TruthTrack::default(),
            mounting,
            tf_mounting: None,
            tf_pending: None,
            tf_identity_why: None,
            tf_root: None,
            imu_frame: None,
            popped: 0,
            tf_unnamed: None,
            outages,
            dropped_in_outages: 0,
        }
    }

    /// The static transforms and IMU frame read so far: unless `[mounting]` is configured,
    /// the IMU's mounting from them ([`Mounting::from_frames`]; handed to the source with the
    /// next IMU sample). A later transform for the IMU replaces it (tf2's rule) until the
    /// heading is found; after that, one that changes it is an error.
    pub(crate) fn set_frames(&mut self, frames: &Frames) -> Result<(), TfError> {
        if self.mounting.is_some() {
            return Ok(());
        }
        if let Some(used) = self.tf_mounting {
            // Only a transform for the IMU that changes its mounting matters now (a later
            // message for other frames, even a broken one, does not stop the run).
            return match Mounting::from_frames(frames) {
                Ok(TfMounting::Found { mounting, chain }) => {
                    let angle_rad = used.base_from_imu.angle_to(&mounting.base_from_imu);
                    // The same rotation from two publishers may differ in its last digits.
                    if angle_rad <= TF_SAME_RAD {
                        Ok(())
                    } else if self.popped > 0 {
                        Err(TfError::Changed {
                            chain: chain.join(" → "),
                            angle_deg: angle_rad.to_degrees(),
                        })
                    } else {
                        self.tf_root = chain
                            .first()
                            .filter(|f| f.as_str() != dgkf_nav::mounting::BASE_FRAME)
                            .map(|_| chain.join(" → "));
                        self.tf_mounting = Some(mounting);
                        self.tf_pending = Some(mounting);
                        Ok(())
                    }
                }
                _ => Ok(()),
            };
        }
        self.imu_frame.clone_from(&frames.imu_frame);
        match Mounting::from_frames(frames)? {
            TfMounting::Found { chain, .. } if self.popped > 0 => {
                return Err(TfError::Late {
                    chain: chain.join(" → "),
                })
            }
            TfMounting::Found { mounting, chain } => {
                if chain
                    .first()
                    .is_some_and(|f| f != dgkf_nav::mounting::BASE_FRAME)
                {
                    self.tf_root = Some(chain.join(" → "));
                }
                self.tf_mounting = Some(mounting);
                self.tf_pending = Some(mounting);
                self.tf_identity_why = None;
                self.tf_unnamed = None;
            }
            TfMounting::Identity { why } => self.tf_identity_why = Some(why),
            TfMounting::Unnamed(e) => self.tf_unnamed = Some(e),
            TfMounting::Unknown => {}
        }
        Ok(())
    }

    /// `/tf_static` never named the IMU's frame: its mounting is unknown (end of input).
    pub(crate) fn take_tf_unnamed(&mut self) -> Option<TfError> {
        self.tf_unnamed.take()
    }

    /// What the run assumed about the IMU's mounting: along base_link although the log has
    /// `/tf_static`, or relative to a root frame that is not base_link.
    pub(crate) fn mounting_warnings(&self) -> Vec<String> {
        let along = self.tf_identity_why.as_ref().map(|why| {
            format!(
                "{why}: the IMU is taken as mounted along base_link (set [mounting] if it is not)"
            )
        });
        // A ROS IMU in a frame of its own, and no transform read at all.
        let none = match (&self.imu_frame, self.mounting, self.tf_mounting, &self.tf_identity_why) {
            (Some(f), None, None, None) if !f.is_empty() && f != dgkf_nav::mounting::BASE_FRAME => {
                Some(format!("no /tf_static transform was read (the IMU's frame is {f}): the IMU is taken as mounted along base_link (set [mounting] if it is not)"))
            }
            _ => None,
        };
        let root = self.tf_root.as_ref().map(|chain| {
            format!("/tf_static has no base_link above the IMU: its mounting is taken relative to the root of its tree ({chain}); set [mounting] if that is not the vehicle frame")
        });
        along.into_iter().chain(none).chain(root).collect()
    }

    /// Feeds one sample: truth is tracked, GNSS inside an outage window dropped, the rest
    /// goes to the source; then [`EpochStage::pop`] the epochs it has ready.
    pub(crate) fn push(&mut self, sample: &Sample) {
        match sample {
            Sample::Truth(t) => self.truth.push(t.time_ns, t.heading_deg),
            Sample::Gnss(g) => {
                self.outages.first_gnss_ns.get_or_insert(g.time_ns);
                if self.outages.contains(g.time_ns) {
                    self.dropped_in_outages += 1;
                    return;
                }
            }
            Sample::Imu(_) => {
                if let Some(m) = self.tf_pending.take() {
                    self.source.tf_mounting(m);
                }
            }
            Sample::Dg(_) => {}
            // The on-board attitude estimate is a reference for the report, not an input.
            Sample::Attitude(a) => {
                let mounting = self.mounting.or(self.tf_mounting);
                if let Some(h) = a.heading_deg(mounting.map(|m| m.ros_quaternion())) {
                    self.reference.push(a.time_ns, h);
                }
                return;
            }
        }
        self.source.push(sample);
    }

    /// An IMU gap the source cannot bridge (see [`dgkf_nav::EpochSource::imu_gap_ns`]).
    pub(crate) fn imu_gap_ns(&self) -> Option<(i64, i64)> {
        self.source.imu_gap_ns()
    }

    /// The next ready epoch, with its true heading.
    pub(crate) fn pop(&mut self) -> Option<Epoch> {
        let mut e = self.source.pop()?;
        self.popped += 1;
        e.truth_heading_deg = self.truth.at(e.time_ns);
        e.reference_heading_deg = self.reference.at(e.time_ns);
        Some(e)
    }

    /// Does the source take the estimate back after each epoch (and the filter reset)?
    pub(crate) fn closed_loop(&self) -> bool {
        self.source.closed_loop()
    }

    /// Applies the estimate to the source (closed loop).
    pub(crate) fn feedback(&mut self, x: &[f64]) {
        self.source.feedback(x)
    }

    /// The source's prior for the filter's first epoch (column-major), taken once.
    pub(crate) fn take_prior(&mut self) -> Option<Vec<f64>> {
        self.source.take_prior()
    }

    /// The outage windows.
    pub(crate) fn outages(&self) -> &Outages {
        &self.outages
    }

    /// End of input: what the source could not use.
    pub(crate) fn finish(&mut self) -> SourceCounts {
        self.source.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::TruthTrack;

    #[test]
    fn truth_is_interpolated_and_extrapolated_by_at_most_one_record_interval() {
        let mut t = TruthTrack::default();
        for (k, h) in [(0, 350.0), (10, 0.0), (20, 10.0)] {
            t.push(k, h);
        }
        assert_eq!(t.at(-1), None);
        assert_eq!(t.at(0), Some(350.0));
        assert!((t.at(5).unwrap() - 355.0).abs() < 1e-12);
        assert!((t.at(15).unwrap() - 5.0).abs() < 1e-12);
        // After the newest record: from the two newest, for one interval.
        assert!((t.at(25).unwrap() - 15.0).abs() < 1e-12);
        assert!((t.at(30).unwrap() - 20.0).abs() < 1e-12);
        assert_eq!(t.at(31), None);
        // Records come later: interpolation again.
        t.push(30, 20.0);
        t.push(40, 30.0);
        assert!((t.at(35).unwrap() - 25.0).abs() < 1e-12);
    }
}
