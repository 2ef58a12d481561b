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

use std::path::Path;

use dgkf_core::units::{ns_to_s, s_to_ns};
use dgkf_filter::ins::{Ins, M, N};
use dgkf_filter::model::ForwardFilter;
use dgkf_nav::{EpochSource, Mounting, SoftwareDg, TfMounting};
use dgkf_reader::{McapSource, SampleStream, StreamOptions};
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

/// One probe's (time ns, NIS) per update, or why it failed.
type ProbeResult = Result<Vec<(i64, f64)>, ProcessError>;

/// The latency and the velocity lag for a software-DG run: `[gnss] latency_s` and
/// `velocity_lag_s` when set, else estimated.
pub(crate) fn latency(input: &Path, settings: &Settings) -> Result<LatencyEstimate, ProcessError> {
    let (latency_s, source, nis_by_latency) = match settings.gnss_latency_s {
        Some(latency_s) => (latency_s, "config", Vec::new()),
        None => {
            // A configured velocity lag is part of every latency probe (without positions the
            // two add up: probing at no lag would count it twice).
            let velocity_lag_s = settings.gnss_velocity_lag_s.unwrap_or(0.0);
            let nis = sweep(input, settings, |lag| (lag, velocity_lag_s))?;
            // No probe measured over a common span (a log too short, or one that never
            // aligns): nothing was estimated, and the latency stays 0.
            match minimum(&nis) {
                Some(v) => (v, "estimated", nis),
                None => (0.0, "default", nis),
            }
        }
    };
    let (velocity_lag_s, velocity_lag_source, nis_by_velocity_lag) =
        match settings.gnss_velocity_lag_s {
            Some(v) => (v, "config", Vec::new()),
            None if !settings.software.use_positions || !has_positions(input, settings)? => {
                (0.0, "no-positions", Vec::new())
            }
            None => {
                let nis = sweep(input, settings, |lag| (latency_s, lag))?;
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

/// Whether the log's GNSS records carry positions the software DG would use (the first
/// [`PROBE_SPAN_S`] of GNSS records).
fn has_positions(input: &Path, settings: &Settings) -> Result<bool, ProcessError> {
    let mut stream = SampleStream::new(McapSource::open(input)?, settings.stream_options());
    let mut first_ns = None;
    while let Some(sample) = stream.next_sample() {
        if let Ok(dgkf_reader::Sample::Gnss(g)) = sample {
            if g.position_sigma_m
                .is_some_and(|s| s <= settings.software.position_sigma_max_m)
            {
                return Ok(true);
            }
            let first = *first_ns.get_or_insert(g.time_ns);
            if ns_to_s(g.time_ns - first) > PROBE_SPAN_S {
                break;
            }
        }
    }
    Ok(false)
}

/// One probe per lag of [`LAGS_S`], `at(lag)` giving its (latency, velocity lag): the mean
/// NIS of each over the span they all cover, `[lag, NIS]`.
fn sweep(
    input: &Path,
    settings: &Settings,
    at: impl Fn(f64) -> (f64, f64) + Sync,
) -> Result<Vec<[f64; 2]>, ProcessError> {
    // One probe per core at a time: each holds a reader's chunks in memory (11 at once
    // peaked at 218 MB on a 73 min log with 4 MB chunks; the probes are CPU-bound, so more
    // threads than cores gain nothing).
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, LAGS_S.len());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut probes: Vec<Option<ProbeResult>> = (0..LAGS_S.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                let (next, at) = (&next, &at);
                scope.spawn(move || {
                    let mut done = Vec::new();
                    loop {
                        let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(&lag) = LAGS_S.get(k) else {
                            return done;
                        };
                        let (latency_s, velocity_lag_s) = at(lag);
                        done.push((k, probe(input, settings, latency_s, velocity_lag_s)));
                    }
                })
            })
            .collect();
        for h in handles {
            // A probe that panicked is a bug: not hidden as a probe with no NIS.
            match h.join() {
                Ok(done) => done.into_iter().for_each(|(k, p)| probes[k] = Some(p)),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
    });
    let probes = probes
        .into_iter()
        .map(|p| p.expect("every lag probed"))
        .collect::<Result<Vec<_>, _>>()?;
    // The probes acquire their heading at slightly different times: each is weighed over the
    // span they all cover, from SETTLE_S after the last one's start.
    let start = probes.iter().filter_map(|p| p.first().map(|x| x.0)).max();
    let end = probes.iter().filter_map(|p| p.last().map(|x| x.0)).min();
    let mut nis = Vec::new();
    if let (Some(start), Some(end)) = (start, end) {
        let from = start + s_to_ns(SETTLE_S);
        for (lag, p) in LAGS_S.iter().zip(&probes) {
            let v: Vec<f64> = p
                .iter()
                .filter(|x| x.0 >= from && x.0 <= end)
                .map(|x| x.1)
                .collect();
            if !v.is_empty() {
                nis.push([*lag, v.iter().sum::<f64>() / v.len() as f64]);
            }
        }
    }
    Ok(nis)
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

/// A forward-only run of the software DG with the GNSS records moved back by `lag_s` and their
/// velocities `velocity_lag_s` behind them: the NIS of its updates with their (unmoved) times
/// (empty: none, or the filter failed — the real run will say why).
fn probe(
    input: &Path,
    settings: &Settings,
    lag_s: f64,
    velocity_lag_s: f64,
) -> Result<Vec<(i64, f64)>, ProcessError> {
    let mut stream = SampleStream::new(
        McapSource::open(input)?,
        StreamOptions {
            gnss_time_offset_ns: settings.gnss_time_offset_ns - s_to_ns(lag_s),
            ..settings.stream_options()
        },
    );
    let ins = Ins {
        params: settings.ins,
    };
    let software = dgkf_nav::SoftwareDgSettings {
        velocity_lag_s,
        ..settings.software
    };
    let mut source = SoftwareDg::new(software, ins, settings.default_velocity_sigma_mps);
    let mut kf = ForwardFilter::<Ins, N, M>::new(&ins, None);
    let (mut frames, mut first_ns) = (0, None);
    let mut nis = Vec::new();
    let lag_ns = s_to_ns(lag_s);
    // Bad records are the real run's business (skipped or, with --strict, an error).
    while let Some(sample) = stream.next_sample() {
        let Ok(sample) = sample else { continue };
        if stream.frames().version != frames {
            frames = stream.frames().version;
            // A bad transform is the real run's error.
            if let Ok(TfMounting::Found { mounting, .. }) = Mounting::from_frames(stream.frames()) {
                source.tf_mounting(mounting);
            }
        }
        source.push(&sample);
        while let Some(e) = source.pop() {
            let first = *first_ns.get_or_insert(e.time_ns);
            if first == e.time_ns {
                if let Some(p) = source.take_prior().filter(|p| p.len() == N * N) {
                    kf.set_initial_covariance(SMatrix::<f64, N, N>::from_column_slice(&p));
                }
            }
            let Ok(step) = kf.step(&e) else {
                return Ok(Vec::new());
            };
            source.feedback(kf.take_state().as_slice());
            if let Some(u) = step.update {
                nis.push((e.time_ns + lag_ns, u.nis));
            }
            if ns_to_s(e.time_ns - first) > PROBE_SPAN_S {
                return Ok(nis);
            }
        }
    }
    Ok(nis)
}

#[cfg(test)]
mod tests {
    use super::*;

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
