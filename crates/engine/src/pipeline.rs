//! `dgkf process`: MCAP in → forward filter (+ RTS smoother) → MCAP out, streaming.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use dgkf_filter::dg15::{Dg15, Dg15Consistent, Dg15Params};
use dgkf_filter::dg9::{Dg9, Dg9Consistent};
use dgkf_filter::gate::nis_threshold;
use dgkf_filter::ins::Ins;
use dgkf_filter::kalman::Estimate;
use dgkf_filter::model::{EpochInput, ForwardFilter, Model};
use dgkf_filter::observability::{analyse, Observability};
use dgkf_filter::smoother::{record_len, RtsSmoother, Tape};
use dgkf_filter::FilterError;
use dgkf_reader::epochs::{heading_difference_deg, lerp_heading_deg};
use dgkf_reader::samples::{ChannelStats, Role, Skipped};
use dgkf_reader::{
    Epoch, EpochAssembler, McapSource, ReadError, Sample, SampleStream, StreamOptions,
};
use dgkf_writer::messages::{self, Heading, Time};
use dgkf_writer::{AtomicFile, McapOut, OwnIds, WriteError};
use serde::Serialize;

use crate::config::{ModelKind, Settings};
use crate::tape::FileTape;
use dgkf_core::epoch::{COAST_INTERVAL_NS, MAX_DG_GAP_NS};
use dgkf_nav::{EpochExtra, EpochSource};

/// How `process` runs.
#[derive(Clone, Debug, Default)]
pub struct ProcessOptions {
    /// Run the RTS smoother and write `/dgkf/smoothed/*`.
    pub smooth: bool,
    /// Do not copy input channels to the output.
    pub no_passthrough: bool,
    /// Turn the first bad record into an error.
    pub strict: bool,
    /// GNSS outages to cut in: `(start s, duration s)` from the first GNSS record; GNSS
    /// records inside are dropped (the filter coasts), as peer tools offer for testing.
    pub gnss_outages: Vec<(f64, f64)>,
}

/// The `--gnss-outage` windows, anchored at the first GNSS record once it is seen.
#[derive(Clone, Debug, Default)]
struct Outages {
    windows_s: Vec<(f64, f64)>,
    first_gnss_ns: Option<i64>,
}

impl Outages {
    /// Is `t_ns` inside a window?
    fn contains(&self, t_ns: i64) -> bool {
        let Some(first) = self.first_gnss_ns else {
            return false;
        };
        let rel_s = (t_ns - first) as f64 * 1e-9;
        self.windows_s
            .iter()
            .any(|&(start, duration)| rel_s >= start && rel_s < start + duration)
    }
}

/// Why `process` failed.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// Reading the input failed.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// Writing the output failed.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// A numerical failure at an epoch.
    #[error("{path}: at epoch t = {time_s:.3} s")]
    Filter {
        /// Input file.
        path: PathBuf,
        /// Epoch time, s.
        time_s: f64,
        /// Cause.
        #[source]
        source: FilterError,
    },
    /// A role the model needs has no channel.
    #[error("{path}: {missing}; channels in the file: {channels}")]
    MissingRole {
        /// Input file.
        path: PathBuf,
        /// The roles not found and what was looked for.
        missing: String,
        /// What the file has (topic and schema).
        channels: String,
    },
    /// The writer thread ended early (its error is reported in its place).
    #[error("the output writer stopped")]
    WriterStopped,
    /// The model needs the DG's east channel and a record has none.
    #[error("{path}: model {model} needs the DG's east channel (accel_east_mps2 and velocity_east_mps in every dgkf.DirectionalGyro record), the records at t = {time_s:.3} s have none; use kind \"dg9\" or \"dg9-consistent\" for this log")]
    NoEastChannel {
        /// Input file.
        path: PathBuf,
        /// The model kind.
        model: &'static str,
        /// Epoch time, s (sensor time).
        time_s: f64,
    },
    /// Both roles exist but no GNSS epoch could be paired with DG records.
    #[error("{path}: no usable epoch: {reason}")]
    NoEpochs {
        /// Input file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

/// Per-state observability in the report.
#[derive(Clone, Debug, Serialize)]
pub struct StateObservability {
    /// State name.
    pub name: &'static str,
    /// Whether its direction is observable.
    pub observable: bool,
}

/// The report's observability section.
#[derive(Clone, Debug, Serialize)]
pub struct ObservabilityReport {
    /// Lowest scaled rank over the evaluated epochs (the log's worst case).
    pub rank: usize,
    /// Highest scaled rank over the evaluated epochs.
    pub rank_max: usize,
    /// Number of states.
    pub states_total: usize,
    /// Relative singular-value tolerance.
    pub tolerance: f64,
    /// How states were scaled.
    pub scaling: &'static str,
    /// Epochs evaluated (every `OBS_EVERY`-th).
    pub evaluated_epochs: usize,
    /// Time of the worst epoch, s since the first epoch.
    pub worst_at_s: f64,
    /// States at the worst epoch.
    pub states: Vec<StateObservability>,
    /// Unobservable directions at the worst epoch, as (state, component) pairs in scaled units
    /// (components below 1e-6 omitted).
    pub unobservable_directions: Vec<BTreeMap<&'static str, f64>>,
}

/// GNSS epoch accounting.
#[derive(Clone, Debug, Default, Serialize)]
pub struct GnssReport {
    /// Measured epochs (a GNSS record paired with the DG).
    pub epochs: usize,
    /// Coast epochs written inside GNSS outages (prediction only).
    pub coast_epochs: usize,
    /// Updates rejected by the gate.
    pub rejected: usize,
    /// NIS threshold of the gate (None = off).
    pub gate_nis: Option<f64>,
    /// Mean NIS over accepted updates.
    pub nis_mean: f64,
    /// Longest interval between consecutive epochs, s.
    pub longest_gap_s: f64,
    /// GNSS records without a DG record before them.
    pub dropped_before_first_dg: usize,
    /// GNSS records after the last DG record.
    pub dropped_after_last_dg: usize,
    /// GNSS records inside a DG gap.
    pub dropped_in_dg_gap: usize,
    /// GNSS records dropped by `--gnss-outage`.
    pub dropped_in_outages: usize,
    /// Epochs with a GNSS position measurement (IMU logs; `[gnss] use_positions`).
    pub position_updates: usize,
    /// GNSS records rejected as outliers by the software DG (IMU logs; `[imu]
    /// outlier_velocity_mps`).
    pub outliers_rejected: usize,
    /// The `--gnss-outage` windows, `[start s, duration s]` from the first GNSS record.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub outages_s: Vec<[f64; 2]>,
}

/// Per-channel counts in the report.
#[derive(Clone, Debug, Serialize)]
pub struct ChannelReport {
    /// Role, if any.
    pub role: Option<&'static str>,
    /// Messages read.
    pub messages: u64,
    /// Messages decoded and used.
    pub used: u64,
    /// Skipped messages by reason.
    pub skipped: BTreeMap<String, u64>,
}

/// Heading error against `/truth` of one track.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct TruthMetric {
    /// RMS over all epochs with truth, arcmin.
    pub rms_arcmin: f64,
    /// Mean |error| over the last 50 s of epochs, arcmin (the paper's figure).
    pub mean_abs_last_50s_arcmin: f64,
    /// 95th percentile of |error| over all epochs with truth, arcmin, to within 1 % (a
    /// logarithmic histogram keeps the memory bounded: the bin's upper edge is reported).
    pub p95_arcmin: f64,
    /// Epochs compared.
    pub epochs: usize,
    /// RMS over the epochs inside `--gnss-outage` windows, arcmin.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outage_rms_arcmin: Option<f64>,
    /// Epochs inside those windows.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outage_epochs: Option<usize>,
}

/// `truth` in the report (present when the input has `/truth`).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct TruthReport {
    /// The DG's own reading.
    pub raw: TruthMetric,
    /// The forward-corrected heading.
    pub forward: TruthMetric,
    /// The smoothed heading (with `--smooth`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub smoothed: Option<TruthMetric>,
}

/// Accumulates heading errors (epochs in time order) for a [`TruthMetric`].
#[derive(Clone, Debug, Default)]
struct ErrorStats {
    sum_sq: f64,
    n: usize,
    /// (time, |error|) of the epochs in the last [`Self::WINDOW_NS`] before `newest_ns`.
    last: std::collections::VecDeque<(i64, f64)>,
    /// The latest epoch time added, ns.
    newest_ns: i64,
    /// Outage windows were given (the outage metric is reported even when empty).
    outages_given: bool,
    outage_sum_sq: f64,
    outage_n: usize,
    /// |error| counts in logarithmic bins ([`AbsHistogram`]).
    histogram: AbsHistogram,
}

/// Counts of |x| in logarithmic bins: bin k holds `(LOW·RATIO^(k−1), LOW·RATIO^k]`, bin 0
/// everything up to `LOW`, the last everything above; quantiles come back as the upper edge of
/// their bin (at most 1 % high), in a fixed ~20 kB whatever the log's length.
#[derive(Clone, Debug)]
struct AbsHistogram {
    counts: Vec<u64>,
    n: u64,
    max: f64,
}

impl AbsHistogram {
    const LOW: f64 = 1e-6;
    const RATIO: f64 = 1.01;
    /// Bins up to LOW·RATIO^BINS ≈ 1e5 (arcmin: far beyond any heading error).
    const BINS: usize = 2546;

    fn add(&mut self, x: f64) {
        let a = x.abs();
        if a.is_nan() {
            return;
        }
        let k = if a <= Self::LOW {
            0
        } else {
            ((a / Self::LOW).ln() / Self::RATIO.ln()).ceil() as usize
        };
        self.counts[k.min(Self::BINS)] += 1;
        self.n += 1;
        self.max = self.max.max(a);
    }

    /// The `q` quantile (0..1): the upper edge of the bin where the count reaches `q·n`
    /// (never above the largest value seen); None when empty.
    fn quantile(&self, q: f64) -> Option<f64> {
        let target = ((q * self.n as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (k, &c) in self.counts.iter().enumerate() {
            seen += c;
            if c > 0 && seen >= target {
                // The overflow bin has no upper edge: the largest value is.
                if k == Self::BINS {
                    return Some(self.max);
                }
                let edge = Self::LOW * Self::RATIO.powi(k as i32);
                return Some(edge.min(self.max));
            }
        }
        None
    }
}

impl Default for AbsHistogram {
    fn default() -> Self {
        AbsHistogram {
            counts: vec![0; Self::BINS + 1],
            n: 0,
            max: 0.0,
        }
    }
}

impl ErrorStats {
    const WINDOW_NS: i64 = 50_000_000_000;

    fn new(outages: &Outages) -> Self {
        ErrorStats {
            outages_given: !outages.windows_s.is_empty(),
            ..Default::default()
        }
    }

    /// Adds `estimate − truth` (deg, wrapped) at `time_ns`, also to the outage metric when
    /// `in_outage`; NaN truth is skipped. Epochs may come in any order (the smoother's come
    /// in blocks, latest block first).
    fn add(&mut self, time_ns: i64, estimate_deg: f64, truth_deg: f64, in_outage: bool) {
        if !truth_deg.is_finite() {
            return;
        }
        let err_arcmin = heading_difference_deg(estimate_deg, truth_deg) * 60.0;
        self.sum_sq += err_arcmin * err_arcmin;
        self.n += 1;
        self.histogram.add(err_arcmin);
        if in_outage {
            self.outage_sum_sq += err_arcmin * err_arcmin;
            self.outage_n += 1;
        }
        if self.n == 1 || time_ns > self.newest_ns {
            self.newest_ns = time_ns;
        }
        let window_start = self.newest_ns - Self::WINDOW_NS;
        if time_ns >= window_start {
            self.last.push_back((time_ns, err_arcmin.abs()));
        }
        while self.last.front().is_some_and(|&(t, _)| t < window_start) {
            self.last.pop_front();
        }
    }

    fn metric(&self) -> Option<TruthMetric> {
        (self.n > 0).then(|| TruthMetric {
            rms_arcmin: (self.sum_sq / self.n as f64).sqrt(),
            mean_abs_last_50s_arcmin: self.last.iter().map(|e| e.1).sum::<f64>()
                / self.last.len() as f64,
            p95_arcmin: self.histogram.quantile(0.95).unwrap_or(f64::NAN),
            epochs: self.n,
            outage_rms_arcmin: (self.outage_n > 0)
                .then(|| (self.outage_sum_sq / self.outage_n as f64).sqrt()),
            outage_epochs: self.outages_given.then_some(self.outage_n),
        })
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

    /// The heading at `t` (epochs come in time order), or NaN when `t` is outside the records;
    /// records before the one at or just before `t` are dropped.
    fn at(&mut self, t: i64) -> f64 {
        while self.records.len() >= 2 && self.records[1].0 <= t {
            self.records.pop_front();
        }
        match (self.records.front(), self.records.get(1)) {
            (Some(&(t0, h0)), _) if t0 == t => h0,
            (Some(&(t0, h0)), Some(&(t1, h1))) if t0 <= t && t <= t1 && t1 > t0 => {
                lerp_heading_deg(h0, h1, (t - t0) as f64 / (t1 - t0) as f64)
            }
            _ => f64::NAN,
        }
    }
}

/// The final estimate.
#[derive(Clone, Debug, Serialize)]
pub struct FinalReport {
    /// Forward gamma at the last epoch, arcmin.
    pub gamma_arcmin: f64,
    /// Its sigma, arcmin.
    pub gamma_sigma_arcmin: f64,
    /// Forward state at the last epoch (SI).
    pub x: Vec<f64>,
    /// Its sigma (SI).
    pub sigma: Vec<f64>,
}

/// The report JSON of one run (INTERFACES.md: `epochs`, `observability.rank`,
/// `observability.states`, …).
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Tool version.
    pub version: &'static str,
    /// Input file.
    pub input: String,
    /// Output file.
    pub output: String,
    /// Model kind.
    pub model: &'static str,
    /// State names.
    pub state_names: Vec<&'static str>,
    /// Epochs written: measured plus coast.
    pub epochs: usize,
    /// Whether smoothing ran.
    pub smoothed: bool,
    /// First and last epoch time, s (sensor time).
    pub time_span_s: [f64; 2],
    /// Observability.
    pub observability: ObservabilityReport,
    /// GNSS accounting.
    pub gnss: GnssReport,
    /// Per input topic.
    pub channels: BTreeMap<String, ChannelReport>,
    /// Final forward estimate.
    #[serde(rename = "final")]
    pub final_estimate: FinalReport,
    /// Heading errors against `/truth` (simulated logs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<TruthReport>,
    /// Peak resident memory of the process so far, kB (Linux `VmHWM`; None elsewhere).
    pub peak_rss_kb: Option<u64>,
}

/// The process's peak resident set size, kB, from `/proc/self/status` (Linux only).
pub fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Evaluate observability every this many epochs.
pub const OBS_EVERY: usize = 100;
/// Relative tolerance of the observability rank.
pub const OBS_TOLERANCE: f64 = 1e-9;

const RAD2DEG: f64 = 180.0 / std::f64::consts::PI;
const RAD2ARCMIN: f64 = RAD2DEG * 60.0;
const EARTH_RADIUS_FOR_POSE_M: f64 = 6_371_000.0;

/// The corrected heading `raw − γ̂` (deg, in [0, 360)) — the one formula behind the heading
/// channels and the truth metrics.
fn corrected_heading_deg(raw_heading_deg: f64, gamma_rad: f64) -> f64 {
    (raw_heading_deg - gamma_rad * RAD2DEG).rem_euclid(360.0)
}

/// Numbers carried through the smoother with each epoch.
const AUX: usize = 9;
const AUX_RAW_HEADING: usize = 0;
const AUX_LAT: usize = 1;
const AUX_LON: usize = 2;
const AUX_ALT: usize = 3;
const AUX_VE: usize = 4;
const AUX_VN: usize = 5;
const AUX_VU: usize = 6;
/// 1.0 for a measured epoch, 0.0 for a coast epoch.
const AUX_MEASURED: usize = 7;
/// True heading at the epoch from `/truth`, deg (NaN without truth).
const AUX_TRUTH_HEADING: usize = 8;

struct Channels {
    fwd_heading: u16,
    fwd_state: u16,
    innovation: u16,
    location: u16,
    pose: u16,
    log: u16,
    smoothed: Option<(u16, u16)>,
}

/// Writes the output channels of one epoch.
struct Out<'p> {
    mcap: McapOut<AtomicFile>,
    ch: Channels,
    origin: Option<[f64; 3]>,
    input_name: &'p str,
}

impl Out<'_> {
    fn heading_and_state<const N: usize>(
        &mut self,
        channels: (u16, u16),
        time_ns: i64,
        est_x: &[f64; N],
        est_sigma: &[f64; N],
        gamma_index: usize,
        raw_heading_deg: f64,
    ) -> Result<f64, WriteError> {
        let t = Time::from_ns(time_ns);
        let log_ns = time_ns.max(0) as u64;
        let gamma = est_x[gamma_index];
        let heading_deg = corrected_heading_deg(raw_heading_deg, gamma);
        self.mcap.json(
            channels.0,
            log_ns,
            &Heading {
                timestamp: t,
                heading_deg,
                heading_sigma_deg: est_sigma[gamma_index] * RAD2DEG,
                raw_heading_deg,
                gamma_arcmin: gamma * RAD2ARCMIN,
            },
        )?;
        self.mcap.json(
            channels.1,
            log_ns,
            &messages::ErrorState {
                timestamp: t,
                x: est_x,
                sigma: est_sigma,
            },
        )?;
        Ok(heading_deg)
    }

    /// Location and pose of a measured epoch (a coast epoch has no GNSS fix: none written).
    fn location_and_pose(
        &mut self,
        time_ns: i64,
        heading_deg: f64,
        aux: &[f64; AUX],
    ) -> Result<(), WriteError> {
        if aux[AUX_MEASURED] == 0.0 {
            return Ok(());
        }
        let t = Time::from_ns(time_ns);
        let log_ns = time_ns.max(0) as u64;
        let heading = heading_deg.to_radians();
        let (lat, lon, alt) = (aux[AUX_LAT], aux[AUX_LON], aux[AUX_ALT]);
        let fix = messages::LocationFix {
            timestamp: t,
            frame_id: "gnss",
            latitude: lat,
            longitude: lon,
            altitude: alt,
            position_covariance: [0.0; 9],
            position_covariance_type: 0,
            heading,
            velocity: messages::Vector3 {
                x: aux[AUX_VE],
                y: aux[AUX_VN],
                z: aux[AUX_VU],
            },
        };
        self.mcap.json(self.ch.location, log_ns, &fix)?;
        let o = *self.origin.get_or_insert([lat, lon, alt]);
        // Local ENU about the first fix (flat-Earth, metres).
        let position = messages::Vector3 {
            x: (lon - o[1]).to_radians() * o[0].to_radians().cos() * EARTH_RADIUS_FOR_POSE_M,
            y: (lat - o[0]).to_radians() * EARTH_RADIUS_FOR_POSE_M,
            z: alt - o[2],
        };
        let pose = messages::PoseInFrame {
            timestamp: t,
            frame_id: "enu",
            pose: messages::Pose {
                position,
                orientation: messages::enu_orientation(heading),
            },
        };
        self.mcap.json(self.ch.pose, log_ns, &pose)
    }

    fn log_skipped(&mut self, s: &Skipped) -> Result<(), WriteError> {
        let text = format!("skipped a record on {}: {}", s.topic, s.reason);
        self.mcap.json(
            self.ch.log,
            s.log_time_ns,
            &messages::Log {
                timestamp: Time::from_ns(s.log_time_ns.min(i64::MAX as u64) as i64),
                level: 3,
                message: &text,
                name: "dgkf",
                file: self.input_name,
                line: 0,
            },
        )
    }
}

/// Runs `process` on `input`, writing `output` (atomically) and returning the report.
pub fn process(
    input: &Path,
    output: &Path,
    settings: &Settings,
    options: &ProcessOptions,
) -> Result<Report, ProcessError> {
    let params = settings.params;
    let params15 = Dg15Params {
        dg: params,
        east: settings.east,
    };
    // A strapdown IMU log (an IMU channel and no DG channel) is processed by the software DG
    // whatever the configured DG model; the DG models need a DG.
    let strapdown = settings.kind == ModelKind::Ins
        || heading_source(input, &settings.topics)? == Some(Role::Imu);
    let kind = if strapdown {
        ModelKind::Ins
    } else {
        settings.kind
    };
    let name = kind.name();
    let dg = || EpochAssembler::new(MAX_DG_GAP_NS, COAST_INTERVAL_NS);
    // One call per model type (run is generic over the model's size).
    macro_rules! go {
        ($model:expr, $source:expr) => {
            run(&$model, $source, name, input, output, settings, options)
        };
    }
    match kind {
        ModelKind::Dg9 => go!(Dg9 { params }, dg()),
        ModelKind::Dg9Consistent => go!(Dg9Consistent { params }, dg()),
        ModelKind::Dg15 => go!(Dg15 { params: params15 }, dg()),
        ModelKind::Dg15Consistent => go!(Dg15Consistent { params: params15 }, dg()),
        ModelKind::Ins => go!(
            Ins {
                params: settings.ins,
            },
            dgkf_nav::SoftwareDg::new(settings.software)
        ),
    }
}

/// The log's heading source: from its summary, DG if a DG channel has messages, else IMU if
/// an IMU channel has; without a summary that says either (a truncated recording), the first
/// DG or IMU record decoded in file order, so only the start of the log is read. None: neither.
fn heading_source(
    input: &Path,
    topics: &dgkf_reader::Topics,
) -> Result<Option<Role>, ProcessError> {
    if let Some(roles) = dgkf_reader::info::summary_roles(input, topics) {
        for role in [Role::Dg, Role::Imu] {
            if roles.contains(&role) {
                return Ok(Some(role));
            }
        }
    }
    let mut stream = SampleStream::new(
        McapSource::open(input)?,
        StreamOptions {
            topics: topics.clone(),
            ..Default::default()
        },
    );
    // Bad records are the real pass's business (skipped or, with --strict, an error).
    while stream.next_raw().is_some() {
        let first = stream
            .queued()
            .filter(|s| matches!(s, Sample::Dg(_) | Sample::Imu(_)))
            .min_by_key(|s| s.time_ns());
        match first {
            Some(Sample::Dg(_)) => return Ok(Some(Role::Dg)),
            Some(_) => return Ok(Some(Role::Imu)),
            None => {}
        }
    }
    Ok(None)
}

fn epoch_input(e: &Epoch, default_sigma: f64) -> EpochInput {
    EpochInput {
        time_ns: e.time_ns,
        time_s: dgkf_reader::epochs::seconds(e.time_ns),
        latitude_rad: e.gnss.latitude_deg.to_radians(),
        gnss_velocity_north_mps: e.gnss.velocity_north_mps,
        gnss_velocity_east_mps: e.gnss.velocity_east_mps,
        gnss_velocity_sigma_mps: e.gnss.velocity_sigma_mps.unwrap_or(default_sigma),
        dg_accel_mps2: e.dg.accel_mps2,
        dg_velocity_mps: e.dg.velocity_mps,
        control: e.dg.control,
        accel_east_mps2: 0.0,
        dg_accel_east_mps2: e.dg.east.map_or(0.0, |a| a[0]),
        dg_velocity_east_mps: e.dg.east.map_or(0.0, |a| a[1]),
        ..Default::default()
    }
}

fn run<Mo: Model<N, M>, S: EpochSource, const N: usize, const M: usize>(
    model: &Mo,
    mut source: S,
    kind_name: &'static str,
    input: &Path,
    output: &Path,
    settings: &Settings,
    options: &ProcessOptions,
) -> Result<Report, ProcessError> {
    let path = input.to_path_buf();
    let mut mcap_source = McapSource::open(input)?;
    // Input chunks are copied into the output as they are (still compressed).
    mcap_source.capture_chunks(!options.no_passthrough);
    let stream = SampleStream::new(
        mcap_source,
        StreamOptions {
            topics: settings.topics.clone(),
            strict: options.strict,
            imu_time_offset_ns: settings.imu_time_offset_ns,
            gnss_time_offset_ns: settings.gnss_time_offset_ns,
            ..Default::default()
        },
    );
    let input_name = input
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut mcap = McapOut::with_ids(AtomicFile::create(output)?, OwnIds::Reserved)?;
    let ch = Channels {
        fwd_heading: mcap.channel("/dgkf/forward/heading", "dgkf.Heading")?,
        fwd_state: mcap.channel("/dgkf/forward/state", "dgkf.ErrorState")?,
        innovation: mcap.channel("/dgkf/innovation", "dgkf.Innovation")?,
        location: mcap.channel("/dgkf/location", "foxglove.LocationFix")?,
        pose: mcap.channel("/dgkf/pose", "foxglove.PoseInFrame")?,
        log: mcap.channel("/dgkf/log", "foxglove.Log")?,
        smoothed: if options.smooth {
            Some((
                mcap.channel("/dgkf/smoothed/heading", "dgkf.Heading")?,
                mcap.channel("/dgkf/smoothed/state", "dgkf.ErrorState")?,
            ))
        } else {
            None
        },
    };
    let out = Out {
        mcap,
        ch,
        origin: None,
        input_name: &input_name,
    };
    let gamma_index = model.gamma_index();
    let names = model.state_names();

    // Stages: a reader thread reads, decompresses and decodes; this thread filters (and
    // smooths); a writer thread serialises into chunks, which the MCAP writer's own thread
    // compresses and writes. Items cross in batches over bounded channels, so memory stays
    // bounded whatever the log's length.
    let progress = Progress::new(&path, stream.progress_bytes().1);
    let (produced, written) = std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<OutRecord<N, M>>>(BATCHES_IN_FLIGHT);
        let spawn_err = |source| WriteError::Io {
            path: output.to_path_buf(),
            source,
        };
        let writer = std::thread::Builder::new()
            .name("dgkf-writer".into())
            .spawn_scoped(scope, move || write_loop(out, rx, gamma_index))
            .map_err(spawn_err)?;
        let (read_tx, read_rx) = std::sync::mpsc::sync_channel(BATCHES_IN_FLIGHT);
        let bar = progress.0.clone();
        let reader = std::thread::Builder::new()
            .name("dgkf-reader".into())
            .spawn_scoped(scope, move || {
                read_loop(stream, read_tx, bar, !options.no_passthrough)
            })
            .map_err(spawn_err)?;
        let mut sink = Batcher::new(tx);
        let produced = produce(
            model,
            &mut source,
            ReaderStage {
                rx: read_rx,
                handle: reader,
                progress: &progress,
            },
            &mut sink,
            settings,
            options,
            &path,
        );
        let flushed = sink.flush();
        drop(sink);
        let written = writer.join().unwrap_or_else(|_| {
            Err(WriteError::Io {
                path: output.to_path_buf(),
                source: std::io::Error::other("the writer thread panicked"),
            })
        });
        Ok::<_, WriteError>((produced.and_then(|p| flushed.map(|_| p)), written))
    })?;
    // A writer failure explains a producer's "writer stopped" error, so it comes first.
    // A failed write of the stream names the output file.
    let at_output = |e: WriteError| match e {
        WriteError::Stream(source) => WriteError::Io {
            path: output.to_path_buf(),
            source,
        },
        other => other,
    };
    let mut out = written.map_err(at_output)?;
    let (summary, stream) = produced?;
    drop(progress);

    let mut meta = BTreeMap::new();
    meta.insert("version".to_string(), crate::VERSION.to_string());
    meta.insert("model".to_string(), kind_name.to_string());
    meta.insert("state_names".to_string(), names.join(","));
    meta.insert("config".to_string(), settings.source.to_toml());
    meta.insert("input".to_string(), input_name.clone());
    meta.insert("smooth".to_string(), options.smooth.to_string());
    out.mcap.metadata("dgkf", meta).map_err(at_output)?;
    out.mcap.finish().map_err(at_output)?.commit()?;

    let channels = stream
        .stats()
        .iter()
        .map(|(topic, st): (&String, &ChannelStats)| {
            (
                topic.clone(),
                ChannelReport {
                    role: st.role.map(Role::name),
                    messages: st.messages,
                    used: st.used,
                    skipped: st.skipped.clone(),
                },
            )
        })
        .collect();
    let Summary {
        epochs,
        truth,
        gnss,
        first_ns: t_first,
        last_ns: t_last,
        last,
        worst: (worst_obs, worst_t),
        rank_max,
        evaluated,
    } = summary;
    let gi = gamma_index;
    let sigma = last.sigma();
    Ok(Report {
        version: crate::VERSION,
        input: input.display().to_string(),
        output: output.display().to_string(),
        model: kind_name,
        state_names: names.to_vec(),
        epochs,
        smoothed: options.smooth,
        time_span_s: [t_first as f64 * 1e-9, t_last as f64 * 1e-9],
        observability: ObservabilityReport {
            rank: worst_obs.rank,
            rank_max,
            states_total: N,
            tolerance: OBS_TOLERANCE,
            scaling: "states scaled by their prior sigmas",
            evaluated_epochs: evaluated,
            worst_at_s: (worst_t - t_first) as f64 * 1e-9,
            states: names
                .iter()
                .zip(worst_obs.state_observable)
                .map(|(&name, observable)| StateObservability { name, observable })
                .collect(),
            unobservable_directions: worst_obs
                .unobservable_directions
                .iter()
                .map(|d| named_components(&names, d.as_slice()))
                .collect(),
        },
        gnss,
        channels,
        final_estimate: FinalReport {
            gamma_arcmin: last.x[gi] * RAD2ARCMIN,
            gamma_sigma_arcmin: sigma[gi] * RAD2ARCMIN,
            x: last.x.iter().copied().collect(),
            sigma: sigma.iter().copied().collect(),
        },
        truth,
        peak_rss_kb: peak_rss_kb(),
    })
}

/// Items per batch sent from the reader and to the writer thread (small enough that the
/// writer starts early, large enough that wake-ups stay rare).
const BATCH: usize = 256;
/// Batches queued at most between two threads.
const BATCHES_IN_FLIGHT: usize = 16;
/// A batch is sent early once it carries this many bytes of passed-through messages or chunks
/// (a log of camera images would otherwise queue gigabytes).
const BATCH_BYTES: usize = 1 << 20;

/// What the writer thread is asked to write.
enum OutRecord<const N: usize, const M: usize> {
    /// An input message to copy through.
    Copy(dgkf_reader::RawMessage),
    /// An input chunk to copy through as it is.
    Chunk(Box<dgkf_reader::InputChunk>),
    /// A skipped input record, for /dgkf/log.
    Skipped(Skipped),
    /// A forward epoch (heading, state, innovation, and location/pose when it is the best).
    Forward {
        time_ns: i64,
        x: [f64; N],
        sigma: [f64; N],
        /// Innovation, NIS, rejected (None for a coast epoch).
        update: Option<([f64; M], f64, bool)>,
        aux: [f64; AUX],
        best: bool,
    },
    /// A smoothed epoch (heading, state, location, pose).
    Smoothed {
        time_ns: i64,
        x: [f64; N],
        sigma: [f64; N],
        aux: [f64; AUX],
    },
}

/// How many bytes of passed-through data a batched item carries (batches are bounded by both
/// items and bytes).
trait Weigh {
    fn bytes(&self) -> usize;
}

impl<const N: usize, const M: usize> Weigh for OutRecord<N, M> {
    fn bytes(&self) -> usize {
        match self {
            OutRecord::Copy(m) => m.data.len(),
            OutRecord::Chunk(c) => c.record.len(),
            _ => 0,
        }
    }
}

impl Weigh for Result<ReadItem, ReadError> {
    fn bytes(&self) -> usize {
        match self {
            Ok(ReadItem::Item(dgkf_reader::Item::Raw(m))) => m.data.len(),
            Ok(ReadItem::Item(dgkf_reader::Item::Chunk(c))) => c.record.len(),
            _ => 0,
        }
    }
}

/// The sending end of a channel between two threads, in batches.
struct Batcher<T> {
    tx: std::sync::mpsc::SyncSender<Vec<T>>,
    batch: Vec<T>,
    /// Bytes of passed-through data in the batch.
    bytes: usize,
}

/// The receiving thread stopped (its own error is reported instead).
fn writer_stopped() -> ProcessError {
    ProcessError::WriterStopped
}

impl<T: Weigh> Batcher<T> {
    fn new(tx: std::sync::mpsc::SyncSender<Vec<T>>) -> Self {
        Batcher {
            tx,
            batch: Vec::with_capacity(BATCH),
            bytes: 0,
        }
    }
    fn send(&mut self, item: T) -> Result<(), ProcessError> {
        self.bytes += item.bytes();
        self.batch.push(item);
        if self.batch.len() >= BATCH || self.bytes >= BATCH_BYTES {
            self.flush()?;
        }
        Ok(())
    }
    fn flush(&mut self) -> Result<(), ProcessError> {
        if self.batch.is_empty() {
            return Ok(());
        }
        self.bytes = 0;
        let b = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        self.tx.send(b).map_err(|_| writer_stopped())
    }
}

fn write_loop<const N: usize, const M: usize>(
    mut out: Out<'_>,
    rx: std::sync::mpsc::Receiver<Vec<OutRecord<N, M>>>,
    gamma_index: usize,
) -> Result<Out<'_>, WriteError> {
    for batch in rx {
        for r in batch {
            match r {
                OutRecord::Copy(m) => out.mcap.copy(
                    &m.channel,
                    m.sequence,
                    m.log_time_ns,
                    m.publish_time_ns,
                    &m.data,
                )?,
                OutRecord::Chunk(c) => out.mcap.copy_chunk(c)?,
                OutRecord::Skipped(s) => out.log_skipped(&s)?,
                OutRecord::Forward {
                    time_ns,
                    x,
                    sigma,
                    update,
                    aux,
                    best,
                } => {
                    let channels = (out.ch.fwd_heading, out.ch.fwd_state);
                    let heading = out.heading_and_state(
                        channels,
                        time_ns,
                        &x,
                        &sigma,
                        gamma_index,
                        aux[AUX_RAW_HEADING],
                    )?;
                    if let Some((innovation, nis, rejected)) = update {
                        out.mcap.json(
                            out.ch.innovation,
                            time_ns.max(0) as u64,
                            &messages::Innovation {
                                timestamp: Time::from_ns(time_ns),
                                innovation: &innovation,
                                nis,
                                rejected,
                            },
                        )?;
                    }
                    if best {
                        out.location_and_pose(time_ns, heading, &aux)?;
                    }
                }
                OutRecord::Smoothed {
                    time_ns,
                    x,
                    sigma,
                    aux,
                } => {
                    let channels = out
                        .ch
                        .smoothed
                        .expect("smoothed records only when smoothing");
                    let heading = out.heading_and_state(
                        channels,
                        time_ns,
                        &x,
                        &sigma,
                        gamma_index,
                        aux[AUX_RAW_HEADING],
                    )?;
                    out.location_and_pose(time_ns, heading, &aux)?;
                }
            }
        }
    }
    Ok(out)
}

/// What the forward pass found, for the report.
struct Summary<const N: usize> {
    epochs: usize,
    truth: Option<TruthReport>,
    gnss: GnssReport,
    first_ns: i64,
    last_ns: i64,
    last: Estimate<N>,
    worst: (Observability<N>, i64),
    rank_max: usize,
    evaluated: usize,
}

/// Names the non-negligible components of a direction.
fn named_components(names: &[&'static str], d: &[f64]) -> BTreeMap<&'static str, f64> {
    names
        .iter()
        .zip(d.iter())
        .filter(|(_, v)| v.abs() >= 1e-6)
        .map(|(&n, &v)| (n, v))
        .collect()
}

/// Reads, filters and (optionally) smooths, sending everything to be written to `sink`.
fn produce<Mo: Model<N, M>, S: EpochSource, const N: usize, const M: usize>(
    model: &Mo,
    source: &mut S,
    reader: ReaderStage<'_>,
    sink: &mut Batcher<OutRecord<N, M>>,
    settings: &Settings,
    options: &ProcessOptions,
    path: &Path,
) -> Result<(Summary<N>, SampleStream), ProcessError> {
    let progress = reader.progress;
    let filter_err = |time_ns: i64| {
        move |source| ProcessError::Filter {
            path: path.to_path_buf(),
            time_s: time_ns as f64 * 1e-9,
            source,
        }
    };
    // The software DG is not gated here: on real logs its innovations carry more than the
    // receiver's sigma (an unrecorded lever arm, IMU/GNSS timing), so a chi-square gate rejects
    // good updates by the hundred; it rejects gross GNSS errors itself, against the
    // mechanisation (`[imu] outlier_velocity_mps`, docs/strapdown.md).
    let gate_nis = if source.closed_loop() {
        None
    } else {
        nis_threshold(settings.gate_sigma, M)
    };
    let mut kf = ForwardFilter::new(model, gate_nis);
    let mut smoother = if options.smooth {
        let tape = FileTape::new(record_len(N, AUX)).map_err(|source| WriteError::Io {
            path: std::env::temp_dir(),
            source,
        })?;
        Some(RtsSmoother::<_, N, AUX>::new(tape))
    } else {
        None
    };
    let scale = model.initial_covariance().diagonal().map(f64::sqrt);

    let mut gnss = GnssReport {
        gate_nis,
        ..Default::default()
    };
    let mut nis_sum = 0.0;
    let mut accel = dgkf_filter::accel::AccelFromGnss::new(settings.accel_filter_tau_s);
    let mut accel_north = dgkf_filter::accel::AccelFromGnss::new(settings.accel_filter_tau_s);
    let needs_east = model.uses_east_channel();
    let mut epochs = 0usize;
    let mut truth_track = TruthTrack::default();
    let mut outages = Outages {
        windows_s: options.gnss_outages.clone(),
        first_gnss_ns: None,
    };
    gnss.outages_s = outages.windows_s.iter().map(|&(a, d)| [a, d]).collect();
    let (mut raw_err, mut fwd_err) = (ErrorStats::new(&outages), ErrorStats::new(&outages));
    let mut last_measured: Option<i64> = None;
    let mut first_last: Option<(i64, i64)> = None;
    let mut worst: Option<(Observability<N>, i64)> = None;
    let mut rank_max = 0;
    let mut evaluated = 0;
    let mut last_estimate: Option<Estimate<N>> = None;

    let mut handle_epoch = |(e, extra): (Epoch, EpochExtra),
                            source: &mut S,
                            sink: &mut Batcher<OutRecord<N, M>>,
                            truth_track: &mut TruthTrack,
                            outages: &Outages|
     -> Result<(), ProcessError> {
        let e = &e;
        if needs_east && e.dg.east.is_none() {
            return Err(ProcessError::NoEastChannel {
                path: path.to_path_buf(),
                model: settings.kind.name(),
                time_s: e.time_ns as f64 * 1e-9,
            });
        }
        let mut ei = epoch_input(e, settings.default_velocity_sigma_mps);
        ei.body_to_platform = extra.body_to_platform;
        ei.zero_rate = extra.zero_rate;
        ei.position_residual = extra.position_residual;
        ei.levelled_attitude = extra.levelled_attitude;
        (ei.accel_east_mps2, ei.accel_north_mps2) = if let Some([a_e, a_n]) = extra.accel_enu_mps2 {
            (a_e, a_n)
        } else if e.measured {
            (
                accel.update(ei.time_s, ei.gnss_velocity_east_mps),
                accel_north.update(ei.time_s, ei.gnss_velocity_north_mps),
            )
        } else {
            (accel.current(), accel_north.current())
        };
        let step = kf
            .step_with(&ei, e.measured)
            .map_err(filter_err(ei.time_ns))?;
        if source.closed_loop() {
            // The correction goes into the mechanisation; the filter restarts from zero error.
            // The posterior written and smoothed below is the pre-reset one.
            source.feedback(kf.take_state().as_slice());
        }
        epochs += 1;
        first_last =
            Some(first_last.map_or((ei.time_ns, ei.time_ns), |(first, _)| (first, ei.time_ns)));
        if e.measured && gnss.epochs.is_multiple_of(OBS_EVERY) {
            let o = analyse(
                &model.system_matrix(&ei),
                &model.measurement(&ei).h,
                &scale,
                OBS_TOLERANCE,
            );
            rank_max = rank_max.max(o.rank);
            evaluated += 1;
            if worst.as_ref().is_none_or(|(w, _)| o.rank < w.rank) {
                worst = Some((o, ei.time_ns));
            }
        }
        match &step.update {
            Some(u) => {
                if let Some(previous) = last_measured {
                    let gap_s = (ei.time_ns - previous) as f64 * 1e-9;
                    gnss.longest_gap_s = gnss.longest_gap_s.max(gap_s);
                }
                last_measured = Some(ei.time_ns);
                gnss.epochs += 1;
                if u.rejected {
                    gnss.rejected += 1;
                } else {
                    nis_sum += u.nis;
                }
            }
            None => gnss.coast_epochs += 1,
        }
        let post = step.posterior;
        let truth_heading = truth_track.at(ei.time_ns);
        let gi = model.gamma_index();
        let in_outage = outages.contains(ei.time_ns);
        raw_err.add(ei.time_ns, e.dg.heading_deg, truth_heading, in_outage);
        fwd_err.add(
            ei.time_ns,
            corrected_heading_deg(e.dg.heading_deg, post.x[gi]),
            truth_heading,
            in_outage,
        );
        let aux = [
            e.dg.heading_deg,
            e.gnss.latitude_deg,
            e.gnss.longitude_deg,
            e.gnss.altitude_m,
            e.gnss.velocity_east_mps,
            e.gnss.velocity_north_mps,
            e.gnss.velocity_up_mps,
            if e.measured { 1.0 } else { 0.0 },
            truth_heading,
        ];
        if let Some(s) = smoother.as_mut() {
            s.push(
                ei.time_ns,
                step.transition.as_ref().map(|(phi, prior)| (phi, prior)),
                &post,
                aux,
            )
            .map_err(filter_err(ei.time_ns))?;
        }
        sink.send(OutRecord::Forward {
            time_ns: ei.time_ns,
            x: post.x.into(),
            sigma: post.sigma().into(),
            update: step
                .update
                .map(|u| (u.innovation.into(), u.nis, u.rejected)),
            aux,
            best: !options.smooth,
        })?;
        last_estimate = Some(post);
        Ok(())
    };

    let mut transforms = Vec::new();
    for item in reader.rx.iter().flatten() {
        match item? {
            ReadItem::Skipped(s) => sink.send(OutRecord::Skipped(s))?,
            ReadItem::Transforms(t) => transforms = t,
            ReadItem::Item(dgkf_reader::Item::Raw(raw)) => sink.send(OutRecord::Copy(raw))?,
            ReadItem::Item(dgkf_reader::Item::Chunk(c)) => sink.send(OutRecord::Chunk(c))?,
            ReadItem::Item(dgkf_reader::Item::Sample(sample)) => {
                if let dgkf_reader::Sample::Truth(t) = &sample {
                    truth_track.push(t.time_ns, t.heading_deg);
                }
                if let dgkf_reader::Sample::Gnss(g) = &sample {
                    if outages.first_gnss_ns.is_none() {
                        outages.first_gnss_ns = Some(g.time_ns);
                    }
                    if outages.contains(g.time_ns) {
                        gnss.dropped_in_outages += 1;
                        continue;
                    }
                }
                if matches!(sample, dgkf_reader::Sample::Imu(_)) {
                    source.transforms(&transforms);
                }
                source.push(&sample);
                while let Some(e) = source.pop() {
                    handle_epoch(e, source, sink, &mut truth_track, &outages)?;
                }
            }
        }
    }
    let stream = reader.handle.join().map_err(|_| {
        ProcessError::Read(ReadError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other("the reader thread panicked"),
        })
    })?;
    let counts = source.finish();
    gnss.dropped_before_first_dg = counts.dropped_before_first_dg;
    gnss.dropped_after_last_dg = counts.dropped_after_last_dg;
    gnss.dropped_in_dg_gap = counts.dropped_in_dg_gap;
    gnss.position_updates = counts.position_updates;
    gnss.outliers_rejected = counts.outliers_rejected;

    let claimed = stream.claimed();
    let looked_for = |what: &str, schemas: &str, topic: &Option<String>| {
        let by_topic = topic
            .as_ref()
            .map(|t| format!(" or topic {t}"))
            .unwrap_or_default();
        format!("no {what} channel (looked for schema {schemas}{by_topic})")
    };
    let mut missing = Vec::new();
    if !claimed.contains_key(&Role::Gnss) {
        missing.push(looked_for(
            "GNSS velocity",
            &Role::Gnss.schemas().join(" or "),
            &settings.topics.gnss,
        ));
    }
    if source.closed_loop() {
        if !claimed.contains_key(&Role::Imu) {
            missing.push(looked_for(
                "IMU",
                &Role::Imu.schemas().join(" or "),
                &settings.topics.imu,
            ));
        }
    } else if !claimed.contains_key(&Role::Dg) {
        missing.push(match claimed.get(&Role::Imu) {
            Some(imu) => format!(
                "no directional-gyro channel (schema {}) for model {}: the IMU channel {imu} is recognised — use [model] kind = \"ins\" (the default for IMU logs)",
                Role::Dg.schema(),
                settings.kind.name()
            ),
            None => looked_for(
                "heading source",
                &format!("{} or {}", Role::Dg.schema(), Role::Imu.schemas().join(" or ")),
                &settings.topics.dg,
            ),
        });
    }
    if !missing.is_empty() {
        let channels: Vec<String> = stream
            .stats()
            .iter()
            .map(|(t, st)| {
                format!(
                    "{t} ({})",
                    if st.schema.is_empty() {
                        "no schema"
                    } else {
                        &st.schema
                    }
                )
            })
            .collect();
        return Err(ProcessError::MissingRole {
            path: path.to_path_buf(),
            missing: missing.join(" and "),
            channels: if channels.is_empty() {
                "none".into()
            } else {
                channels.join(", ")
            },
        });
    }
    let (Some((first_ns, last_ns)), Some(last), Some(worst)) = (first_last, last_estimate, worst)
    else {
        return Err(ProcessError::NoEpochs {
            path: path.to_path_buf(),
            reason: if source.closed_loop() {
                format!(
                    "the GNSS speed never exceeded {} m/s ([imu] align_speed_mps) on a steady course, so the software DG never took its initial heading from the GNSS course",
                    settings.software.align_speed_mps
                )
            } else {
                format!(
                    "no GNSS record falls between two DG records ({} before the first DG, {} after the last, {} in DG gaps > {} s)",
                    gnss.dropped_before_first_dg,
                    gnss.dropped_after_last_dg,
                    gnss.dropped_in_dg_gap,
                    MAX_DG_GAP_NS as f64 * 1e-9
                )
            },
        });
    };
    let accepted = gnss.epochs - gnss.rejected;
    gnss.nis_mean = if accepted > 0 {
        nis_sum / accepted as f64
    } else {
        0.0
    };
    progress.phase("smoothing");
    let smoothed_err = match smoother {
        Some(sm) => Some(smooth_out::<_, N, M>(
            sm,
            sink,
            path,
            model.gamma_index(),
            &outages,
        )?),
        None => None,
    };
    let truth = match (raw_err.metric(), fwd_err.metric()) {
        (Some(raw), Some(forward)) => Some(TruthReport {
            raw,
            forward,
            smoothed: smoothed_err.and_then(|s| s.metric()),
        }),
        _ => None,
    };
    Ok((
        Summary {
            epochs,
            truth,
            gnss,
            first_ns,
            last_ns,
            last,
            worst,
            rank_max,
            evaluated,
        },
        stream,
    ))
}

/// What the reader thread hands to the filter, in the order the stream yields it.
enum ReadItem {
    /// A decoded sample, or what to pass through: a chunk to copy as it is, or a message to
    /// copy on its own (one outside chunks, or from a chunk that cannot be copied verbatim).
    Item(dgkf_reader::Item),
    /// A record the reader skipped (for /dgkf/log), before the raw message it was.
    Skipped(Skipped),
    /// The static transforms read so far, whenever more have been read.
    Transforms(Vec<dgkf_reader::cdr::RosTransform>),
}

type ReadBatch = Vec<Result<ReadItem, ReadError>>;

/// The filter's end of the reader thread.
struct ReaderStage<'scope> {
    rx: std::sync::mpsc::Receiver<ReadBatch>,
    handle: std::thread::ScopedJoinHandle<'scope, SampleStream>,
    /// The run's progress bar (the reader thread moves it; the filter names the phases).
    progress: &'scope Progress,
}

/// The reader thread: streams the log and sends what it yields in batches (stopping at the
/// first error, or when the filter has gone), then hands the stream back for its statistics.
/// Chunks come only when passing through (the source captures them then).
fn read_loop(
    mut stream: SampleStream,
    tx: std::sync::mpsc::SyncSender<ReadBatch>,
    bar: indicatif::ProgressBar,
    passthrough: bool,
) -> SampleStream {
    let mut out = Batcher::new(tx);
    // The messages of the last chunk read went through with it.
    let mut chunk_copied = false;
    let mut transforms = 0;
    let mut items = 0u64;
    let mut now = Vec::new();
    while let Some(item) = stream.next() {
        items += 1;
        if items.is_multiple_of(4096) {
            bar.set_position(stream.progress_bytes().0);
        }
        let failed = item.is_err();
        match item {
            Ok(dgkf_reader::Item::Raw(raw)) => {
                now.extend(
                    stream
                        .take_skipped()
                        .into_iter()
                        .map(|s| Ok(ReadItem::Skipped(s))),
                );
                if passthrough && !(raw.chunked && chunk_copied) {
                    now.push(Ok(ReadItem::Item(dgkf_reader::Item::Raw(raw))));
                }
            }
            Ok(dgkf_reader::Item::Chunk(c)) => {
                chunk_copied = dgkf_writer::verbatim_ok(c.max_id);
                if chunk_copied {
                    now.push(Ok(ReadItem::Item(dgkf_reader::Item::Chunk(c))));
                }
            }
            Ok(item) => {
                if stream.transforms().len() != transforms {
                    transforms = stream.transforms().len();
                    now.push(Ok(ReadItem::Transforms(stream.transforms().to_vec())));
                }
                now.push(Ok(ReadItem::Item(item)));
            }
            Err(e) => now.push(Err(e)),
        }
        // The filter has gone (its error is reported), or the log has failed: stop here.
        if now.drain(..).any(|i| out.send(i).is_err()) || failed {
            let _ = out.flush();
            return stream;
        }
    }
    let _ = out.flush();
    stream
}

/// Progress of a run on stderr — only when stderr is a terminal (batch jobs and CI logs get
/// nothing): the bytes of the input read, then the smoothing phase. Cleared when dropped.
struct Progress(indicatif::ProgressBar);

impl Progress {
    fn new(input: &Path, len: u64) -> Self {
        use std::io::IsTerminal;
        if !std::io::stderr().is_terminal() {
            return Progress(indicatif::ProgressBar::hidden());
        }
        let bar = indicatif::ProgressBar::new(len);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{msg} [{bar:30}] {bytes}/{total_bytes} ({eta})",
        ) {
            bar.set_style(style.progress_chars("=> "));
        }
        let name = input.file_name().unwrap_or_default().to_string_lossy();
        bar.set_message(format!("dgkf: reading {name}"));
        Progress(bar)
    }
    fn phase(&self, what: &str) {
        self.0.set_message(format!("dgkf: {what}"));
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}

/// Backward pass: smoothed epochs come out last-to-first. They go to the writer in blocks of
/// [`SMOOTHED_BLOCK`] epochs, each block in time order, the latest block first — so the
/// writer serialises while the backward pass goes on, in bounded memory. (MCAP readers order
/// messages by log time through the chunk indexes; within a chunk the messages are in order.)
fn smooth_out<T: Tape, const N: usize, const M: usize>(
    smoother: RtsSmoother<T, N, AUX>,
    sink: &mut Batcher<OutRecord<N, M>>,
    path: &Path,
    gamma_index: usize,
    outages: &Outages,
) -> Result<ErrorStats, ProcessError> {
    let mut errors = ErrorStats::new(outages);
    let filter_err = |source| ProcessError::Filter {
        path: path.to_path_buf(),
        time_s: f64::NAN,
        source,
    };
    let mut block = Vec::with_capacity(SMOOTHED_BLOCK);
    let send = |block: &mut Vec<OutRecord<N, M>>, sink: &mut Batcher<OutRecord<N, M>>| {
        for r in block.drain(..).rev() {
            sink.send(r)?;
        }
        sink.flush()
    };
    for s in smoother.finish().map_err(filter_err)? {
        let s = s.map_err(filter_err)?;
        let x = s.estimate.x;
        errors.add(
            s.time_ns,
            corrected_heading_deg(s.aux[AUX_RAW_HEADING], x[gamma_index]),
            s.aux[AUX_TRUTH_HEADING],
            outages.contains(s.time_ns),
        );
        block.push(OutRecord::Smoothed {
            time_ns: s.time_ns,
            x: x.into(),
            sigma: s.estimate.sigma().into(),
            aux: s.aux,
        });
        if block.len() == SMOOTHED_BLOCK {
            send(&mut block, sink)?;
        }
    }
    send(&mut block, sink)?;
    Ok(errors)
}

/// Smoothed epochs per block sent to the writer.
const SMOOTHED_BLOCK: usize = 1024;

/// `dgkf observability`: the model's observability at one operating point, as text or JSON.
pub fn observability_text(
    settings: &Settings,
    latitude_deg: f64,
    speed_mps: f64,
    heading_deg: f64,
    accel_east_mps2: f64,
    accel_north_mps2: f64,
    json: bool,
) -> String {
    let psi = heading_deg.to_radians();
    let e = EpochInput {
        latitude_rad: latitude_deg.to_radians(),
        gnss_velocity_north_mps: speed_mps * psi.cos(),
        gnss_velocity_east_mps: speed_mps * psi.sin(),
        gnss_velocity_sigma_mps: settings.default_velocity_sigma_mps,
        accel_east_mps2,
        accel_north_mps2,
        ..Default::default()
    };
    fn at<Mo: Model<N, M>, const N: usize, const M: usize>(
        m: &Mo,
        e: &EpochInput,
    ) -> (Observability<N>, [&'static str; N]) {
        let scale = m.initial_covariance().diagonal().map(f64::sqrt);
        let h = m.measurement(e).h;
        (
            analyse(&m.system_matrix(e), &h, &scale, OBS_TOLERANCE),
            m.state_names(),
        )
    }
    let params = settings.params;
    let params15 = Dg15Params {
        dg: params,
        east: settings.east,
    };
    let name = settings.kind.name();
    // (rank, tolerance, singular values, per-state observability, named null directions)
    fn summary<const N: usize>((o, names): (Observability<N>, [&'static str; N])) -> ObsSummary {
        let dirs = o
            .unobservable_directions
            .iter()
            .map(|d| named_components(&names, d.as_slice()))
            .collect();
        ObsSummary {
            rank: o.rank,
            tolerance: o.tolerance,
            singular_values: o.singular_values,
            states: names.iter().copied().zip(o.state_observable).collect(),
            dirs,
        }
    }
    let o = match settings.kind {
        ModelKind::Dg9 => summary(at(&Dg9 { params }, &e)),
        ModelKind::Dg9Consistent => summary(at(&Dg9Consistent { params }, &e)),
        ModelKind::Dg15 => summary(at(&Dg15 { params: params15 }, &e)),
        ModelKind::Dg15Consistent => summary(at(&Dg15Consistent { params: params15 }, &e)),
        ModelKind::Ins => summary(at(
            &Ins {
                params: settings.ins,
            },
            &EpochInput {
                body_to_platform: level_heading(heading_deg),
                ..e
            },
        )),
    };
    let dirs = &o.dirs;
    let names: Vec<&str> = o.states.iter().map(|s| s.0).collect();
    if json {
        let v = serde_json::json!({
            "model": name,
            "latitude_deg": latitude_deg, "speed_mps": speed_mps, "heading_deg": heading_deg,
            "accel_east_mps2": accel_east_mps2, "accel_north_mps2": accel_north_mps2,
            "rank": o.rank, "states_total": names.len(), "tolerance": o.tolerance,
            "scaling": "states scaled by their prior sigmas",
            "singular_values": o.singular_values,
            "states": o.states.iter().map(|(n, ob)| serde_json::json!({"name": n, "observable": ob})).collect::<Vec<_>>(),
            "unobservable_directions": dirs,
        });
        return format!("{}\n", serde_json::to_string_pretty(&v).unwrap_or_default());
    }
    let mut s = format!(
        "model {name} at latitude {latitude_deg} deg, speed {speed_mps} m/s, heading {heading_deg} deg\n\
         rank {} of {} (states scaled by prior sigmas, singular values <= {:e} x largest are zero)\n",
        o.rank,
        names.len(),
        o.tolerance
    );
    s.push_str("singular values:");
    for v in &o.singular_values {
        s.push_str(&format!(" {v:.3e}"));
    }
    s.push('\n');
    for &(n, ob) in &o.states {
        s.push_str(&format!(
            "  {n:<8} {}\n",
            if ob {
                "observable"
            } else {
                "NOT observable alone"
            }
        ));
    }
    for (i, d) in dirs.iter().enumerate() {
        let parts: Vec<String> = d.iter().map(|(n, v)| format!("{v:+.4} {n}")).collect();
        s.push_str(&format!(
            "unobservable direction {}: {}\n",
            i + 1,
            parts.join(" ")
        ));
    }
    s
}

/// What `dgkf observability` prints, for any model size.
struct ObsSummary {
    rank: usize,
    tolerance: f64,
    singular_values: Vec<f64>,
    states: Vec<(&'static str, bool)>,
    dirs: Vec<BTreeMap<&'static str, f64>>,
}

/// `C_nb` of a level body at `heading_deg` (FLU body, ENU platform), row-major.
fn level_heading(heading_deg: f64) -> [f64; 9] {
    let (s, c) = heading_deg.to_radians().sin_cos();
    dgkf_filter::ins::row_major(&nalgebra::Matrix3::new(
        s, -c, 0.0, c, s, 0.0, 0.0, 0.0, 1.0,
    ))
}

#[cfg(test)]
mod tests {
    use super::AbsHistogram;

    #[test]
    fn histogram_quantiles_are_at_most_one_percent_high() {
        let mut h = AbsHistogram::default();
        assert_eq!(h.quantile(0.95), None);
        // |x| counts: the signs do not matter.
        for k in 1..=1000 {
            h.add(if k % 2 == 0 { k as f64 } else { -(k as f64) });
        }
        let p95 = h.quantile(0.95).unwrap();
        assert!((950.0..=950.0 * 1.01).contains(&p95), "{p95}");
        let p50 = h.quantile(0.5).unwrap();
        assert!((500.0..=505.0).contains(&p50), "{p50}");
        // Never above the largest value; tiny and huge values land in the end bins.
        assert_eq!(h.quantile(1.0), Some(1000.0));
        let mut z = AbsHistogram::default();
        for x in [0.0, 1e-9, f64::NAN, 1e9] {
            z.add(x);
        }
        assert_eq!(z.n, 3);
        assert_eq!(z.quantile(0.5), Some(1e-6));
        assert_eq!(z.quantile(1.0), Some(1e9));
    }
}
