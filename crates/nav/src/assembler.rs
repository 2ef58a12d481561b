//! The hardware DG's epoch source: each GNSS record paired with the DG record interpolated
//! at its time, coast epochs inside GNSS outages, and the vehicle acceleration from GNSS
//! velocity differences that the consistent-form models read.

use std::collections::VecDeque;

use dgkf_core::epoch::CoastClock;
use dgkf_core::units::{lerp_heading_deg, seconds};
use dgkf_core::{DgReading, EastChannel, Epoch};
use dgkf_filter::accel::AccelFromGnss;
use dgkf_reader::{DgSample, GnssSample, Sample};

use crate::source::{EpochSource, SourceCounts};

/// Why a GNSS record produced no epoch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dropped {
    /// No DG record before it (GNSS starts before the DG).
    BeforeFirstDg,
    /// No DG record after it (the log ends).
    AfterLastDg,
    /// The bracketing DG records are further apart than the allowed gap.
    DgGap,
}

/// Linear interpolation of two DG records at `t_ns` (`a.time_ns ≤ t_ns ≤ b.time_ns`), the
/// heading across the 0/360 wrap; the east channel only when both records have one.
pub fn interpolate(a: &DgSample, b: &DgSample, t_ns: i64) -> DgReading {
    let (ta, tb, t) = (seconds(a.time_ns), seconds(b.time_ns), seconds(t_ns));
    let w = if tb > ta { (t - ta) / (tb - ta) } else { 1.0 };
    let lerp = |x: f64, y: f64| x + w * (y - x);
    let (a, b) = (&a.dg, &b.dg);
    DgReading {
        heading_deg: lerp_heading_deg(a.heading_deg, b.heading_deg, w),
        accel_mps2: lerp(a.accel_mps2, b.accel_mps2),
        velocity_mps: lerp(a.velocity_mps, b.velocity_mps),
        control: [
            lerp(a.control[0], b.control[0]),
            lerp(a.control[1], b.control[1]),
            lerp(a.control[2], b.control[2]),
        ],
        east: match (a.east, b.east) {
            (Some(x), Some(y)) => Some(EastChannel {
                accel_mps2: lerp(x.accel_mps2, y.accel_mps2),
                velocity_mps: lerp(x.velocity_mps, y.velocity_mps),
            }),
            _ => None,
        },
    }
}

/// Coast epochs held for the next GNSS epoch at most (an outage of 1000 s at 10 Hz).
const MAX_COASTING: usize = 10_000;

/// Turns time-ordered samples into epochs. A GNSS record waits for the first DG record at or
/// after its time, then is interpolated between it and the one before.
#[derive(Debug)]
pub struct EpochAssembler {
    max_dg_gap_ns: i64,
    /// When the next coast epoch is due.
    coast: CoastClock,
    default_velocity_sigma_mps: f64,
    /// The last measured epoch's GNSS record (coast epochs hold its position).
    last_gnss: Option<GnssSample>,
    /// Coast epochs wait for the next GNSS epoch: only gaps *between* GNSS records are
    /// coasted (after the last record nothing is written).
    coasting: VecDeque<Epoch>,
    previous_dg: Option<DgSample>,
    waiting: VecDeque<GnssSample>,
    ready: VecDeque<Epoch>,
    dropped: Vec<(GnssSample, Dropped)>,
    /// Vehicle acceleration (east, north) from GNSS velocity differences.
    accel: [AccelFromGnss; 2],
}

impl EpochAssembler {
    /// An assembler that refuses to interpolate across DG gaps longer than `max_dg_gap_ns`
    /// and, when no GNSS record comes for `coast_interval_ns`, emits a coast epoch at the next
    /// DG record (and at the GNSS record interval after, [`CoastClock`]), so outages are
    /// coasted through. GNSS records without a velocity sigma get
    /// `default_velocity_sigma_mps`; the acceleration is low-passed with time constant
    /// `accel_filter_tau_s`.
    pub fn new(
        max_dg_gap_ns: i64,
        coast_interval_ns: i64,
        default_velocity_sigma_mps: f64,
        accel_filter_tau_s: f64,
    ) -> Self {
        EpochAssembler {
            max_dg_gap_ns,
            coast: CoastClock::new(coast_interval_ns),
            default_velocity_sigma_mps,
            last_gnss: None,
            coasting: VecDeque::new(),
            previous_dg: None,
            waiting: VecDeque::new(),
            ready: VecDeque::new(),
            dropped: Vec::new(),
            accel: [AccelFromGnss::new(accel_filter_tau_s); 2],
        }
    }

    /// Feeds one sample (in time order). Truth and IMU samples are ignored here.
    pub fn push(&mut self, s: &Sample) {
        match s {
            Sample::Gnss(g) => {
                if self.previous_dg.is_some() {
                    self.waiting.push_back(*g);
                } else {
                    self.dropped.push((*g, Dropped::BeforeFirstDg));
                }
            }
            Sample::Dg(d) => {
                while let Some(g) = self.waiting.front().copied() {
                    if g.time_ns > d.time_ns {
                        break;
                    }
                    self.waiting.pop_front();
                    let a = self.previous_dg.expect("waiting implies a previous DG");
                    if d.time_ns - a.time_ns > self.max_dg_gap_ns {
                        self.dropped.push((g, Dropped::DgGap));
                    } else {
                        // A coast epoch made at a DG record of this record's time (samples of
                        // one time come DG first) gives way to it.
                        self.coasting.retain(|c| c.time_ns < g.time_ns);
                        self.ready.append(&mut self.coasting);
                        self.ready.push_back(Epoch {
                            time_ns: g.time_ns,
                            nav: g.nav(),
                            gnss: Some(g.measurement(self.default_velocity_sigma_mps)),
                            dg: interpolate(&a, d, g.time_ns),
                            ..Default::default()
                        });
                        self.last_gnss = Some(g);
                        self.coast.measured(g.time_ns);
                    }
                }
                // Samples arrive in time order, so no GNSS record before d is still to come.
                if let Some(g) = self.last_gnss {
                    if self.waiting.is_empty() && self.coast.due(d.time_ns) {
                        self.coasting.push_back(Epoch {
                            time_ns: d.time_ns,
                            nav: g.nav(),
                            gnss: None,
                            dg: d.dg,
                            ..Default::default()
                        });
                        self.coast.coasted(d.time_ns);
                        // A long outage: the oldest wait no longer (memory stays bounded; if
                        // the log then ends without GNSS, they are written after its last
                        // record).
                        if self.coasting.len() > MAX_COASTING {
                            self.ready.extend(self.coasting.pop_front());
                        }
                    }
                }
                self.previous_dg = Some(*d);
            }
            Sample::Truth(_) | Sample::Imu(_) | Sample::Attitude(_) => {}
        }
    }

    /// Marks the end of input: GNSS records still waiting have no DG after them, and coast
    /// epochs after the last GNSS record are dropped.
    pub fn finish(&mut self) {
        self.coasting.clear();
        while let Some(g) = self.waiting.pop_front() {
            self.dropped.push((g, Dropped::AfterLastDg));
        }
    }

    /// The next complete epoch, with the vehicle acceleration from the GNSS velocities up to
    /// it (held at a coast epoch).
    pub fn pop(&mut self) -> Option<Epoch> {
        let mut e = self.ready.pop_front()?;
        let [east, north] = &mut self.accel;
        e.accel_en_mps2 = match &e.gnss {
            Some(g) => {
                let t = seconds(e.time_ns);
                [
                    east.update(t, g.velocity_east_mps),
                    north.update(t, g.velocity_north_mps),
                ]
            }
            None => [east.current(), north.current()],
        };
        Some(e)
    }

    /// Takes the GNSS records dropped since the last call.
    pub fn take_dropped(&mut self) -> Vec<(GnssSample, Dropped)> {
        std::mem::take(&mut self.dropped)
    }
}

impl EpochSource for EpochAssembler {
    fn push(&mut self, sample: &Sample) {
        EpochAssembler::push(self, sample)
    }
    fn pop(&mut self) -> Option<Epoch> {
        EpochAssembler::pop(self)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn dg(t: i64, h: f64) -> DgSample {
        DgSample {
            time_ns: t,
            dg: DgReading {
                heading_deg: h,
                accel_mps2: t as f64,
                velocity_mps: 0.0,
                control: [0.0, 1.0, 0.0],
                east: None,
            },
        }
    }
    fn gnss(t: i64) -> GnssSample {
        GnssSample {
            time_ns: t,
            latitude_deg: 0.0,
            longitude_deg: 0.0,
            altitude_m: 0.0,
            velocity_north_mps: 0.0,
            velocity_east_mps: 0.0,
            velocity_up_mps: 0.0,
            velocity_sigma_mps: None,
            position_sigma_m: None,
        }
    }

    #[test]
    fn heading_wraps_through_north() {
        let at = interpolate(&dg(0, 359.0), &dg(10, 3.0), 5);
        assert!((at.heading_deg - 1.0).abs() < 1e-12);
        let at = interpolate(&dg(0, 1.0), &dg(10, 357.0), 5);
        assert!((at.heading_deg - 359.0).abs() < 1e-12);
        assert_eq!(at.accel_mps2, 5.0);
    }

    /// An assembler for which `outage_ns` without GNSS is an outage, with DG records at 0
    /// and 10 and GNSS records at 5 and 15 (an interval of 10).
    fn two_records_then_outages_of(outage_ns: i64) -> EpochAssembler {
        let mut a = EpochAssembler::new(100, outage_ns, 0.1, 0.0);
        a.push(&Sample::Dg(dg(0, 10.0)));
        a.push(&Sample::Gnss(gnss(5)));
        a.push(&Sample::Dg(dg(10, 10.0)));
        a.push(&Sample::Gnss(gnss(15)));
        a
    }

    /// The epochs after the end of input: (time, measured).
    fn epoch_times(mut a: EpochAssembler) -> Vec<(i64, bool)> {
        a.finish();
        std::iter::from_fn(|| a.pop())
            .map(|e| (e.time_ns, e.measured()))
            .collect()
    }

    #[test]
    fn coasts_through_gnss_outages() {
        let mut a = two_records_then_outages_of(30);
        for t in (20..=100).step_by(10) {
            a.push(&Sample::Dg(dg(t, 10.0)));
        }
        a.push(&Sample::Gnss(gnss(105)));
        a.push(&Sample::Dg(dg(110, 10.0)));
        for t in (120..=200).step_by(10) {
            a.push(&Sample::Dg(dg(t, 10.0)));
        }
        let times = epoch_times(a);
        // Coasted inside the gap: the first epoch 30 after the last record, then at the
        // GNSS records' interval (10); nothing after the last GNSS record.
        assert_eq!(
            times,
            [
                (5, true),
                (15, true),
                (50, false),
                (60, false),
                (70, false),
                (80, false),
                (90, false),
                (100, false),
                (105, true)
            ]
        );
    }

    #[test]
    fn a_gnss_record_at_a_coast_time_is_the_epoch_there() {
        // GNSS every 10 after 5, 15; then nothing until 60, a DG record's time: the coast
        // epoch made at the DG record of 60 gives way to the GNSS epoch at 60.
        let mut a = two_records_then_outages_of(30);
        for t in (20..=60).step_by(10) {
            a.push(&Sample::Dg(dg(t, 10.0)));
        }
        a.push(&Sample::Gnss(gnss(60)));
        a.push(&Sample::Dg(dg(70, 10.0)));
        let times = epoch_times(a);
        assert_eq!(times, [(5, true), (15, true), (50, false), (60, true)]);
    }

    #[test]
    fn pairs_and_drops() {
        let mut a = EpochAssembler::new(100, i64::MAX, 0.1, 0.0);
        a.push(&Sample::Gnss(gnss(0)));
        a.push(&Sample::Dg(dg(1, 10.0)));
        a.push(&Sample::Gnss(gnss(5)));
        a.push(&Sample::Dg(dg(11, 20.0)));
        a.push(&Sample::Gnss(gnss(400)));
        a.push(&Sample::Dg(dg(500, 20.0)));
        a.push(&Sample::Gnss(gnss(600)));
        a.finish();
        let e = a.pop().unwrap();
        assert_eq!(e.time_ns, 5);
        assert!((e.dg.heading_deg - 14.0).abs() < 1e-12);
        assert!(a.pop().is_none());
        let d: Vec<_> = a.take_dropped().into_iter().map(|x| x.1).collect();
        assert_eq!(
            d,
            [Dropped::BeforeFirstDg, Dropped::DgGap, Dropped::AfterLastDg]
        );
    }
}
