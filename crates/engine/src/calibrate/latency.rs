//! The GNSS velocity latency, found from the log itself (issue 13): a receiver's velocity is
//! valid some 0.1–0.3 s before its stamp (its filtering and the serial link), and a strapdown
//! filter that compares it with the mechanised velocity at the stamp sees every acceleration
//! as a velocity error — worth 0.5–1.6° of heading on the flights.
//!
//! The latency that explains the log best is the one whose innovations are smallest in the
//! filter's own terms: forward-only probe runs of the software DG over the first
//! [`PROBE_SPAN_S`] of the log, with the GNSS records moved back by each latency of
//! [`LAGS_S`], give a mean NIS each; the estimate is the minimum of the parabola through the
//! best lag and its neighbours (the grid's edge when the minimum is there). `[gnss] latency_s`
//! fixes it instead.
//!
//! A receiver's velocity may also lag its own position (issue 17): the real drive's is the
//! velocity 0.12 s before the record whose position is at its stamp (an interval-mean
//! velocity), which the whole-record latency cannot explain — the positions would be off by
//! as much. With positions in the log, a second set of probes at the chosen latency moves only
//! the velocities back (the mechanisation's velocity that long before the stamp is compared,
//! `SoftwareDgSettings::velocity_lag_s`); its minimum is taken when it lowers the mean NIS by
//! at least [`VELOCITY_LAG_GAIN`] against no lag. `[gnss] velocity_lag_s` fixes it instead.
//! Without positions the two are the same thing and only the latency is probed.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::path::Path;
use std::sync::Arc;

use dgkf_core::units::{ns_to_s, s_to_ns};
use dgkf_filter::ins::{Ins, M, N};
use dgkf_filter::model::ForwardFilter;
use dgkf_nav::{EpochSource, Mounting, SoftwareDg, TfMounting};
use dgkf_reader::{Frames, McapSource, Sample, SampleStream, StreamOptions};
use nalgebra::SMatrix;
use serde::Serialize;

use crate::config::Settings;
use crate::error::ProcessError;

/// The latencies tried, s.
pub const LAGS_S: [f64; 11] = [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5];
/// Each probe runs over this much of the log after its first epoch, s.
pub const PROBE_SPAN_S: f64 = 600.0;
/// The probes' NIS counts from this long after the last of them acquired its heading, s.
const SETTLE_S: f64 = 10.0;
/// A velocity lag is taken when its mean NIS is at most this share of no lag's.
pub const VELOCITY_LAG_GAIN: f64 = 0.8;

/// The estimate and what it rests on.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LatencyEstimate {
    /// The latency applied, s (GNSS records moved back by it).
    pub latency_s: f64,
    /// `estimated` (from the probes), `config` (`[gnss] latency_s`) or `default` (no probe
    /// could be compared: 0 s).
    pub source: &'static str,
    /// Mean NIS of each probe: `[latency s, NIS]` (empty when fixed by config).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub nis_by_latency: Vec<[f64; 2]>,
    /// The GNSS velocity's lag behind its record's position, s (after the latency).
    pub velocity_lag_s: f64,
    /// `estimated`, `config` (`[gnss] velocity_lag_s`), `no-gain` (the best lag did not lower
    /// the NIS enough: 0), `no-positions` (the same as the latency: 0) or `default` (no probe
    /// could be compared: 0).
    pub velocity_lag_source: &'static str,
    /// Mean NIS of each velocity-lag probe: `[lag s, NIS]`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub nis_by_velocity_lag: Vec<[f64; 2]>,
}

/// The latency and the velocity lag for a software-DG run: `[gnss] latency_s` and
/// `velocity_lag_s` when set, else estimated.
pub(crate) fn latency(input: &Path, settings: &Settings) -> Result<LatencyEstimate, ProcessError> {
    // Whether the velocity lag is probed at all: only with positions the software DG uses.
    let lag_wanted = settings.gnss_velocity_lag_s.is_none() && settings.software.use_positions;
    let (latency_s, source, nis_by_latency, positions) = match settings.gnss_latency_s {
        Some(latency_s) => (latency_s, "config", Vec::new(), None),
        None => {
            // A configured velocity lag is part of every latency probe (without positions the
            // two add up: probing at no lag would count it twice).
            let velocity_lag_s = settings.gnss_velocity_lag_s.unwrap_or(0.0);
            let probes = LAGS_S.map(|lag| (lag, velocity_lag_s));
            let (results, positions) = sweep(input, settings, 0.0, &probes, lag_wanted)?;
            let nis = common_span_means(&LAGS_S, &results);
            // No probe measured over a common span (a log too short, or one that never
            // aligns): nothing was estimated, and the latency stays 0.
            match minimum(&nis) {
                Some(v) => (v, "estimated", nis, positions),
                None => (0.0, "default", nis, positions),
            }
        }
    };
    let positions = match positions {
        Some(p) => p,
        None => lag_wanted && has_positions(input, settings)?,
    };
    let (velocity_lag_s, velocity_lag_source, nis_by_velocity_lag) =
        match settings.gnss_velocity_lag_s {
            Some(v) => (v, "config", Vec::new()),
            None if !positions => (0.0, "no-positions", Vec::new()),
            None => {
                let probes = LAGS_S.map(|lag| (0.0, lag));
                let (results, _) = sweep(input, settings, latency_s, &probes, false)?;
                let nis = common_span_means(&LAGS_S, &results);
                match (minimum(&nis), nis.first()) {
                    (Some(v), Some(&[0.0, nis0])) => {
                        let best = nis.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
                        if best <= VELOCITY_LAG_GAIN * nis0 {
                            (v, "estimated", nis)
                        } else {
                            (0.0, "no-gain", nis)
                        }
                    }
                    _ => (0.0, "default", nis),
                }
            }
        };
    Ok(LatencyEstimate {
        latency_s,
        source,
        nis_by_latency,
        velocity_lag_s,
        velocity_lag_source,
        nis_by_velocity_lag,
    })
}

/// Watches the GNSS records for positions the software DG would use, over the first
/// [`PROBE_SPAN_S`] of GNSS records: Some(answer) once known.
#[derive(Default)]
struct PositionsSeen {
    first_ns: Option<i64>,
    answer: Option<bool>,
}

impl PositionsSeen {
    fn push(&mut self, sample: &Sample, settings: &Settings) {
        let Sample::Gnss(g) = sample else { return };
        if self.answer.is_some() {
            return;
        }
        if g.position_sigma_m
            .is_some_and(|s| s <= settings.software.position_sigma_max_m)
        {
            self.answer = Some(true);
            return;
        }
        let first = *self.first_ns.get_or_insert(g.time_ns);
        if ns_to_s(g.time_ns - first) > PROBE_SPAN_S {
            self.answer = Some(false);
        }
    }
}

/// Whether the log's GNSS records carry positions the software DG would use (the first
/// [`PROBE_SPAN_S`] of GNSS records).
fn has_positions(input: &Path, settings: &Settings) -> Result<bool, ProcessError> {
    let mut stream = SampleStream::new(McapSource::open(input)?, settings.stream_options());
    let mut seen = PositionsSeen::default();
    while let Some(sample) = stream.next_sample() {
        if let Ok(sample) = sample {
            seen.push(&sample, settings);
        }
        if let Some(answer) = seen.answer {
            return Ok(answer);
        }
    }
    Ok(false)
}

/// A sample as the probes get it: with its arrival (the order among samples of one time)
/// and the stream's frames when it was read.
struct Fed {
    sample: Sample,
    arrival: u64,
    frames: Arc<Frames>,
}

/// Samples sent to the probe workers at a time.
const FED_BATCH: usize = 1024;

/// Probes of one sweep: each moves the GNSS records `base_shift_s` + its own shift back and
/// gives its velocities its velocity lag (`probes`: (shift s, velocity lag s)); the updates of
/// each, in probe order. One read of the log feeds them all (moved by `base_shift_s`), on one
/// worker per core; with `positions`, it also says whether the log has positions
/// ([`has_positions`], read from the same samples).
pub(crate) fn sweep(
    input: &Path,
    settings: &Settings,
    base_shift_s: f64,
    probes: &[(f64, f64)],
    positions: bool,
) -> Result<(Vec<Vec<Probed>>, Option<bool>), ProcessError> {
    let mut stream = SampleStream::new(
        McapSource::open(input)?,
        StreamOptions {
            gnss_time_offset_ns: settings.gnss_time_offset_ns - s_to_ns(base_shift_s),
            ..settings.stream_options()
        },
    );
    // The probes are CPU-bound: more workers than cores gain nothing.
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, probes.len());
    let mut seen = positions.then(PositionsSeen::default);
    let results: Vec<Vec<Probed>> = std::thread::scope(|scope| {
        let mut senders = Vec::new();
        let mut handles = Vec::new();
        for w in 0..workers {
            let (tx, rx) = std::sync::mpsc::sync_channel::<Arc<[Fed]>>(8);
            senders.push(Some(tx));
            let mine: Vec<(usize, Probe)> = probes
                .iter()
                .enumerate()
                .filter(|(k, _)| k % workers == w)
                .map(|(k, &(shift_s, velocity_lag_s))| {
                    (
                        k,
                        Probe::new(settings, base_shift_s, shift_s, velocity_lag_s),
                    )
                })
                .collect();
            handles.push(scope.spawn(move || {
                let mut mine = mine;
                for batch in rx {
                    for (_, p) in mine.iter_mut() {
                        p.feed(&batch);
                    }
                    if mine.iter().all(|(_, p)| p.done) {
                        break;
                    }
                }
                mine.into_iter()
                    .map(|(k, mut p)| (k, p.finish()))
                    .collect::<Vec<_>>()
            }));
        }
        let mut frames = Arc::new(stream.frames().clone());
        let mut batch = Vec::with_capacity(FED_BATCH);
        let send = |batch: Vec<Fed>, senders: &mut Vec<Option<_>>| {
            let batch: Arc<[Fed]> = batch.into();
            for s in senders.iter_mut() {
                let gone =
                    s.as_ref()
                        .is_some_and(|tx: &std::sync::mpsc::SyncSender<Arc<[Fed]>>| {
                            tx.send(batch.clone()).is_err()
                        });
                if gone {
                    *s = None;
                }
            }
        };
        // Bad records are the real run's business (skipped or, with --strict, an error).
        while let Some(sample) = stream.next_sample() {
            let Ok(sample) = sample else { continue };
            if let Some(seen) = seen.as_mut() {
                seen.push(&sample, settings);
            }
            if stream.frames().version != frames.version {
                frames = Arc::new(stream.frames().clone());
            }
            batch.push(Fed {
                sample,
                arrival: stream.last_arrival(),
                frames: frames.clone(),
            });
            if batch.len() == FED_BATCH {
                send(std::mem::take(&mut batch), &mut senders);
                let answered = seen.as_ref().is_none_or(|s| s.answer.is_some());
                if answered && senders.iter().all(Option::is_none) {
                    break;
                }
            }
        }
        if !batch.is_empty() {
            send(batch, &mut senders);
        }
        drop(senders);
        let mut results: Vec<Vec<Probed>> = vec![Vec::new(); probes.len()];
        for h in handles {
            // A probe that panicked is a bug: not hidden as a probe with no NIS.
            match h.join() {
                Ok(done) => done.into_iter().for_each(|(k, nis)| results[k] = nis),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
        results
    });
    let positions = seen.map(|s| s.answer.unwrap_or(false));
    Ok((results, positions))
}

/// The span every probe's NIS is weighed over, ns: the probes acquire their heading at
/// slightly different times, so from SETTLE_S after the last one's first update to the first
/// one's last (probes without updates do not count; None: no probe has any).
pub(crate) fn common_span(results: &[Vec<Probed>]) -> Option<(i64, i64)> {
    let start = results
        .iter()
        .filter_map(|p| p.first())
        .map(|x| x.time_ns)
        .max()?;
    let end = results
        .iter()
        .filter_map(|p| p.last())
        .map(|x| x.time_ns)
        .min()?;
    Some((start + s_to_ns(SETTLE_S), end))
}

/// Each probe's mean NIS over the [`common_span`], `[lag, NIS]` with the lags of `lags`.
fn common_span_means(lags: &[f64], results: &[Vec<Probed>]) -> Vec<[f64; 2]> {
    let mut nis = Vec::new();
    if let Some((from, to)) = common_span(results) {
        for (lag, p) in lags.iter().zip(results) {
            let v: Vec<f64> = p
                .iter()
                .filter(|x| (from..=to).contains(&x.time_ns))
                .map(|x| x.nis)
                .collect();
            if !v.is_empty() {
                nis.push([*lag, v.iter().sum::<f64>() / v.len() as f64]);
            }
        }
    }
    nis
}

/// The minimum of the parabola through the best point and its neighbours (the best point
/// itself at the grid's edge or when the three do not curve upwards).
fn minimum(points: &[[f64; 2]]) -> Option<f64> {
    let k = (0..points.len()).min_by(|&a, &b| points[a][1].total_cmp(&points[b][1]))?;
    if k == 0 || k + 1 == points.len() {
        return Some(points[k][0]);
    }
    let ([x0, y0], [x1, y1], [x2, y2]) = (points[k - 1], points[k], points[k + 1]);
    // Vertex of the parabola through three points.
    let d = (x0 - x1) * (x0 - x2) * (x1 - x2);
    let a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / d;
    let b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / d;
    if a > 0.0 && a.is_finite() {
        Some((-b / (2.0 * a)).clamp(x0, x2))
    } else {
        Some(x1)
    }
}

/// One update of a probe.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Probed {
    /// The update's time (unmoved), ns.
    pub time_ns: i64,
    pub nis: f64,
    /// Its GNSS components' terms for covariance matching ([`super::innovations`]).
    pub matching: Matching,
}

/// Weighted least-squares sums of a group of innovation components for covariance matching
/// (Mehra 1970): with the model right, a component's innovation `ν = y − H x⁻` has `E[ν²] =
/// (H P⁻ Hᵀ) + R`, so `z = ν² − (S − R)` is what it shows of the measurement noise. The
/// model fitted is `z ≈ α r + β a²` (`r`: the noise assumed without the acceleration term,
/// `a`: the horizontal acceleration, m/s²), each component weighted by `1 / R²`: the fit is
/// about R, and the terms are summed normalised by it (`r / R`, `a² / R`, `z / R`), so that
/// they are of order 1 whatever the sigma's size.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Sums {
    /// Components summed.
    pub n: usize,
    /// Σ w r², Σ w r a², Σ w a⁴.
    pub rr: f64,
    pub ra: f64,
    pub aa: f64,
    /// Σ w z r, Σ w z a².
    pub zr: f64,
    pub za: f64,
}

impl Sums {
    /// A component: innovation `nu`, its `S` and `R` entries, `r` of `R` without the
    /// acceleration term, and the acceleration squared `a2`.
    pub(crate) fn add(&mut self, nu: f64, s: f64, big_r: f64, r: f64, a2: f64) {
        let (z, r, a2) = ((nu * nu - (s - big_r)) / big_r, r / big_r, a2 / big_r);
        // A component whose terms are not finite (a sigma of 0, or one that overflows) says
        // nothing about the noise: left out.
        if !(z.is_finite() && r.is_finite() && a2.is_finite()) {
            return;
        }
        self.n += 1;
        self.rr += r * r;
        self.ra += r * a2;
        self.aa += a2 * a2;
        self.zr += z * r;
        self.za += z * a2;
    }

    pub fn merge(&mut self, o: &Sums) {
        self.n += o.n;
        self.rr += o.rr;
        self.ra += o.ra;
        self.aa += o.aa;
        self.zr += o.zr;
        self.za += o.za;
    }
}

/// An update's velocity (north, east) and position (north, east; when used) terms.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Matching {
    pub velocity: Sums,
    pub position: Sums,
    /// The update measured a position (floored or not).
    pub position_used: bool,
}

impl Matching {
    /// From an update of [`Ins`] at epoch `e` (rows: [`dgkf_filter::ins::row`]), whose
    /// velocity sigma has the acceleration term `per_accel_s` (s) and whose position sigma is
    /// at least `position_floor_m` (a floored position is left out: its R does not scale).
    fn of(
        u: &dgkf_filter::kalman::UpdateOutcome<M>,
        e: &dgkf_core::Epoch,
        per_accel_s: f64,
        position_floor_m: f64,
    ) -> Self {
        use dgkf_filter::ins::row;
        let mut m = Matching::default();
        let Some(g) = e.gnss else { return m };
        let [a_e, a_n] = e.accel_en_mps2;
        let a2 = a_e * a_e + a_n * a_n;
        let big_r = g.velocity_sigma_mps * g.velocity_sigma_mps;
        let r = (big_r - per_accel_s * per_accel_s * a2).max(0.0);
        for i in [row::V_N, row::V_E] {
            m.velocity.add(u.innovation[i], u.s[(i, i)], big_r, r, a2);
        }
        m.position_used = g.position_residual.is_some();
        if let Some(p) = g.position_residual.filter(|p| p.sigma_m > position_floor_m) {
            let big_r = p.sigma_m * p.sigma_m;
            for i in [row::P_N, row::P_E] {
                m.position
                    .add(u.innovation[i], u.s[(i, i)], big_r, big_r, 0.0);
            }
        }
        m
    }
}

/// A sample waiting in a probe, ordered as the stream orders: (time, truth first, arrival).
struct Held {
    time_ns: i64,
    rank: u8,
    arrival: u64,
    sample: Sample,
    frames: Arc<Frames>,
}

impl Held {
    fn key(&self) -> (i64, u8, u64) {
        (self.time_ns, self.rank, self.arrival)
    }
}

impl PartialEq for Held {
    fn eq(&self, other: &Self) -> bool {
        self.key() == other.key()
    }
}
impl Eq for Held {}
impl PartialOrd for Held {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Held {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.key().cmp(&other.key())
    }
}

/// A forward-only run of the software DG with the GNSS records moved back by its shift (on
/// top of the sweep's) and their velocities its velocity lag behind them: the NIS of its
/// updates with their (unmoved) times (empty: none, or the filter failed — the real run will
/// say why). It holds the samples back by its shift, so the records it moves back go in
/// between them as the stream would have put them.
struct Probe {
    shift_ns: i64,
    /// Added to an update's time for its unmoved time: the sweep's shift and this probe's.
    unmove_ns: i64,
    source: SoftwareDg,
    kf: ForwardFilter<Ins, N, M>,
    frames: u64,
    first_ns: Option<i64>,
    nis: Vec<Probed>,
    /// The velocity sigma's acceleration term, s, and the position sigma's floor, m
    /// (`SoftwareDgSettings`).
    per_accel_s: f64,
    position_floor_m: f64,
    held: BinaryHeap<Reverse<Held>>,
    done: bool,
}

impl Probe {
    fn new(settings: &Settings, base_shift_s: f64, shift_s: f64, velocity_lag_s: f64) -> Self {
        let ins = Ins {
            params: settings.ins,
        };
        let software = dgkf_nav::SoftwareDgSettings {
            velocity_lag_s,
            ..settings.software
        };
        Probe {
            shift_ns: s_to_ns(shift_s),
            unmove_ns: s_to_ns(base_shift_s + shift_s),
            source: SoftwareDg::new(software, ins, settings.default_velocity_sigma_mps),
            kf: ForwardFilter::<Ins, N, M>::new(&ins, None),
            frames: 0,
            first_ns: None,
            nis: Vec::new(),
            per_accel_s: settings.software.velocity_sigma_per_accel_s,
            position_floor_m: settings.software.position_sigma_floor_m,
            held: BinaryHeap::new(),
            done: false,
        }
    }

    /// Takes a batch of the sweep's samples (in the stream's order) and runs what is settled.
    fn feed(&mut self, batch: &[Fed]) {
        for f in batch {
            if self.done {
                return;
            }
            let mut sample = f.sample;
            if let Sample::Gnss(g) = &mut sample {
                g.time_ns = g.time_ns.saturating_sub(self.shift_ns);
            }
            let time_ns = sample.time_ns();
            self.held.push(Reverse(Held {
                time_ns,
                rank: u8::from(!matches!(sample, Sample::Truth(_))),
                arrival: f.arrival,
                sample,
                frames: f.frames.clone(),
            }));
            // Later samples are at or after this one's time, so no moved record can come
            // before (its time − the shift): what is older is settled.
            let settled = f.sample.time_ns().saturating_sub(self.shift_ns);
            while self
                .held
                .peek()
                .is_some_and(|Reverse(h)| h.time_ns < settled)
            {
                let Some(Reverse(h)) = self.held.pop() else {
                    break;
                };
                self.run(h);
                if self.done {
                    return;
                }
            }
        }
    }

    /// The end of the samples: the rest, then the updates.
    fn finish(&mut self) -> Vec<Probed> {
        while !self.done {
            let Some(Reverse(h)) = self.held.pop() else {
                break;
            };
            self.run(h);
        }
        std::mem::take(&mut self.nis)
    }

    fn run(&mut self, h: Held) {
        // A record moved back may carry frames newer than the samples run after it: the
        // frames only ever move forward, as in a stream of the probe's own.
        if h.frames.version > self.frames {
            self.frames = h.frames.version;
            // A bad transform is the real run's error.
            if let Ok(TfMounting::Found { mounting, .. }) = Mounting::from_frames(&h.frames) {
                self.source.tf_mounting(mounting);
            }
        }
        self.source.push(&h.sample);
        while let Some(e) = self.source.pop() {
            let first = *self.first_ns.get_or_insert(e.time_ns);
            if first == e.time_ns {
                if let Some(p) = self.source.take_prior().filter(|p| p.len() == N * N) {
                    self.kf
                        .set_initial_covariance(SMatrix::<f64, N, N>::from_column_slice(&p));
                }
            }
            let Ok(step) = self.kf.step(&e) else {
                self.nis.clear();
                self.done = true;
                return;
            };
            self.source.feedback(self.kf.take_state().as_slice());
            if let Some(u) = step.update {
                self.nis.push(Probed {
                    time_ns: e.time_ns + self.unmove_ns,
                    nis: u.nis,
                    matching: Matching::of(&u, &e, self.per_accel_s, self.position_floor_m),
                });
            }
            if ns_to_s(e.time_ns - first) > PROBE_SPAN_S {
                self.done = true;
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A probe fed by the sweep's one read gives exactly the NIS it gives on a stream of its
    /// own whose GNSS records are moved back by its lag (how each probe read the log before).
    #[test]
    fn one_read_feeds_every_probe_as_its_own_stream_would() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("drive.mcap");
        let mut scenario = dgkf_sim::imu::ImuScenario::built_in("imu-drive-ros").unwrap();
        scenario.legs.truncate(5);
        dgkf_sim::imu::simulate_imu(&scenario, 3, &log).unwrap();
        let settings = crate::Config::default().settings("default").unwrap();
        let probes = LAGS_S.map(|lag| (lag, 0.03));
        let (results, positions) = sweep(&log, &settings, 0.02, &probes, true).unwrap();
        let nis = common_span_means(&LAGS_S, &results);
        assert_eq!(positions, Some(true));
        assert_eq!(nis.len(), LAGS_S.len());
        // Every probe alone, on a stream of its own with the GNSS records moved back by the
        // sweep's shift and its own (how each probe read the log before).
        let mut alone_results = Vec::new();
        for &(lag, _) in &probes {
            let mut stream = SampleStream::new(
                McapSource::open(&log).unwrap(),
                StreamOptions {
                    gnss_time_offset_ns: settings.gnss_time_offset_ns - s_to_ns(0.02 + lag),
                    ..settings.stream_options()
                },
            );
            let mut alone = Probe::new(&settings, 0.02 + lag, 0.0, 0.03);
            let mut frames = Arc::new(Frames::default());
            while let Some(s) = stream.next_sample() {
                if stream.frames().version != frames.version {
                    frames = Arc::new(stream.frames().clone());
                }
                let fed = Fed {
                    sample: s.unwrap(),
                    arrival: stream.last_arrival(),
                    frames: frames.clone(),
                };
                alone.feed(std::slice::from_ref(&fed));
            }
            let alone = alone.finish();
            assert!(alone.len() > 100, "lag {lag}: {} updates", alone.len());
            alone_results.push(alone);
        }
        // The threaded sweep's table is exactly the table of the probes alone.
        assert_eq!(nis, common_span_means(&LAGS_S, &alone_results));
        // And the moved probes do differ from each other (the test is not vacuous).
        assert!(nis.windows(2).all(|w| w[0][1] != w[1][1]), "{nis:?}");
    }

    #[test]
    fn the_parabola_finds_a_minimum_between_grid_points() {
        let f = |x: f64| [x, 2.0 + 3.0 * (x - 0.23) * (x - 0.23)];
        let pts: Vec<[f64; 2]> = LAGS_S.iter().map(|&x| f(x)).collect();
        assert!((minimum(&pts).unwrap() - 0.23).abs() < 1e-9);
        // At the edge: the edge.
        let pts: Vec<[f64; 2]> = LAGS_S.iter().map(|&x| [x, x]).collect();
        assert_eq!(minimum(&pts), Some(0.0));
        assert_eq!(minimum(&[]), None);
    }
}
