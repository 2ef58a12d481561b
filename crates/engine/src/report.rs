//! The run report (`--report`): its JSON types, and the error statistics against truth.

use std::collections::BTreeMap;

use serde::Serialize;

use dgkf_core::units::{heading_difference_deg, ns_to_s, RAD2ARCMIN};
use dgkf_filter::kalman::Estimate;
use dgkf_filter::observability::Observability;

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
    /// Coast epochs written (prediction only): inside GNSS outages, and for IMU logs also after
    /// the last GNSS record to the end of the IMU data.
    pub coast_epochs: usize,
    /// Updates rejected by the gate (not counting those it reinstated).
    pub rejected: usize,
    /// Updates the gate rejected at their epoch and used late, because the updates after them
    /// agreed with them (IMU logs, `[imu] gate_look_ahead`); absent when none.
    #[serde(skip_serializing_if = "is_zero")]
    pub reinstated: usize,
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
    /// GNSS records while the IMU was silent longer than `[imu] max_gap_s` after the heading
    /// was found (an IMU that stops before the GNSS does); absent when none.
    #[serde(skip_serializing_if = "is_zero")]
    pub dropped_in_imu_gap: usize,
    /// GNSS records dropped by `--gnss-outage`.
    pub dropped_in_outages: usize,
    /// Epochs with a GNSS position measurement (IMU logs; `[gnss] use_positions`).
    pub position_updates: usize,
    /// GNSS records rejected as outliers by the software DG (IMU logs; `[imu]
    /// outlier_velocity_mps`).
    pub outliers_rejected: usize,
    /// GNSS positions not used by the software DG: their miss from the mechanisation jumped
    /// (a position glitch; the record's velocity is used); absent when none.
    #[serde(skip_serializing_if = "is_zero")]
    pub position_outliers: usize,
    /// The `--gnss-outage` windows, `[start s, duration s]` from the first GNSS record.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub outages_s: Vec<[f64; 2]>,
    /// IMU logs: the GNSS velocity latency applied, s, and how it was found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency: Option<crate::calibrate::latency::LatencyEstimate>,
    /// IMU logs: the scale on the GNSS velocity sigma, and how it was found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity_noise: Option<crate::calibrate::noise::VelocityNoise>,
    /// IMU logs whose positions are used: the GNSS position sigma's scale and where it came
    /// from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position_noise: Option<crate::calibrate::innovations::SigmaScale>,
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
    /// GNSS velocities derived from this channel's fixes (a log without a velocity topic).
    #[serde(skip_serializing_if = "is_zero")]
    pub derived_velocities: u64,
}

fn is_zero<T: Default + PartialEq>(n: &T) -> bool {
    *n == T::default()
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
    pub p95_arcmin: Option<f64>,
    /// Epochs compared.
    pub epochs: usize,
    /// RMS over the epochs inside `--gnss-outage` windows, arcmin.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outage_rms_arcmin: Option<f64>,
    /// Epochs inside those windows.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outage_epochs: Option<usize>,
}

/// Agreement of one heading track with the on-board estimator's, deg.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ReferenceMetric {
    /// RMS of dgkf − reference over the epochs with a reference, deg.
    pub rms_deg: f64,
    /// Mean of dgkf − reference, deg.
    pub mean_deg: f64,
    /// 95th percentile of |dgkf − reference|, deg (to within 1 %).
    pub p95_deg: Option<f64>,
    /// Epochs compared.
    pub epochs: usize,
}

/// `reference` in the report (present when the log carries an on-board attitude estimate).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ReferenceReport {
    /// The forward heading.
    pub forward: ReferenceMetric,
    /// The smoothed heading (with `--smooth`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub smoothed: Option<ReferenceMetric>,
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
pub(crate) struct ErrorStats {
    /// Sum of the errors, arcmin, and of their squares, arcmin².
    pub(crate) sum: f64,
    pub(crate) sum_sq: f64,
    pub(crate) n: usize,
    /// (time, |error|) of the epochs in the last [`Self::WINDOW_NS`] before `newest_ns`.
    pub(crate) last: std::collections::VecDeque<(i64, f64)>,
    /// The latest epoch time added, ns.
    pub(crate) newest_ns: i64,
    /// Outage windows were given (the outage metric is reported even when empty).
    pub(crate) outages_given: bool,
    pub(crate) outage_sum_sq: f64,
    pub(crate) outage_n: usize,
    /// |error| counts in logarithmic bins ([`AbsHistogram`]).
    pub(crate) histogram: AbsHistogram,
}

/// Counts of |x| in logarithmic bins: bin k holds `(LOW·RATIO^(k−1), LOW·RATIO^k]`, bin 0
/// everything up to `LOW`, the last everything above; quantiles come back as the upper edge of
/// their bin (at most 1 % high), in a fixed ~20 kB whatever the log's length.
#[derive(Clone, Debug)]
pub(crate) struct AbsHistogram {
    pub(crate) counts: Vec<u64>,
    pub(crate) n: u64,
    pub(crate) max: f64,
}

impl AbsHistogram {
    const LOW: f64 = 1e-6;
    const RATIO: f64 = 1.01;
    /// Bins up to LOW·RATIO^BINS ≈ 1e5 (arcmin: far beyond any heading error).
    const BINS: usize = 2546;

    pub(crate) fn add(&mut self, x: f64) {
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
    pub(crate) fn quantile(&self, q: f64) -> Option<f64> {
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

    /// Statistics that also report the outage metric when `outages_given`.
    pub(crate) fn new(outages_given: bool) -> Self {
        ErrorStats {
            outages_given,
            ..Default::default()
        }
    }

    /// Adds `estimate − truth` (deg, wrapped) at `time_ns`, also to the outage metric when
    /// `in_outage`; epochs without truth are skipped. Epochs may come in any order (the smoother's come
    /// in blocks, latest block first).
    pub(crate) fn add(
        &mut self,
        time_ns: i64,
        estimate_deg: f64,
        truth_deg: Option<f64>,
        in_outage: bool,
    ) {
        let Some(truth_deg) = truth_deg else {
            return;
        };
        let err_arcmin = heading_difference_deg(estimate_deg, truth_deg) * 60.0;
        self.sum += err_arcmin;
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

    /// The statistics as an agreement with a reference, deg.
    pub(crate) fn reference_metric(&self) -> Option<ReferenceMetric> {
        (self.n > 0).then(|| ReferenceMetric {
            rms_deg: (self.sum_sq / self.n as f64).sqrt() / 60.0,
            mean_deg: self.sum / self.n as f64 / 60.0,
            p95_deg: self.histogram.quantile(0.95).map(|q| q / 60.0),
            epochs: self.n,
        })
    }

    pub(crate) fn metric(&self) -> Option<TruthMetric> {
        (self.n > 0).then(|| TruthMetric {
            rms_arcmin: (self.sum_sq / self.n as f64).sqrt(),
            mean_abs_last_50s_arcmin: self.last.iter().map(|e| e.1).sum::<f64>()
                / self.last.len() as f64,
            p95_arcmin: self.histogram.quantile(0.95),
            epochs: self.n,
            outage_rms_arcmin: (self.outage_n > 0)
                .then(|| (self.outage_sum_sq / self.outage_n as f64).sqrt()),
            outage_epochs: self.outages_given.then_some(self.outage_n),
        })
    }
}

/// What the forward pass found, for the report.
pub(crate) struct Summary<const N: usize> {
    pub(crate) alignment: Option<dgkf_nav::Alignment>,
    pub(crate) rest_periods_ns: Vec<(i64, i64)>,
    pub(crate) epochs: usize,
    pub(crate) truth: Option<TruthReport>,
    pub(crate) reference: Option<ReferenceReport>,
    pub(crate) gnss: GnssReport,
    pub(crate) first_ns: i64,
    pub(crate) last_ns: i64,
    pub(crate) last: Estimate<N>,
    pub(crate) worst: (Observability<N>, i64),
    pub(crate) rank_max: usize,
    pub(crate) evaluated: usize,
    pub(crate) warnings: Vec<String>,
    pub(crate) smoother_temp_file_bytes: Option<u64>,
}

/// Relative tolerance of the observability rank (stated in the report).
pub const OBS_TOLERANCE: f64 = 1e-9;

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
    /// Its size, bytes (`dgkf batch` reuses an output only for the same input size).
    pub input_bytes: u64,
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
    /// The configuration of the run as TOML (the output's `dgkf` metadata record holds the
    /// same; `dgkf batch` compares it to decide whether an output is up to date).
    pub config: String,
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
    /// dgkf's heading against the on-board estimator's (px4 VehicleAttitude, or an Imu
    /// orientation with `orientation_covariance[0] >= 0`), when the log carries one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference: Option<ReferenceReport>,
    /// How and when the heading was acquired (software DG).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alignment: Option<AlignmentReport>,
    /// Rest periods found from the IMU (quiet gyros and accelerometers, GNSS stopped):
    /// `[start, end]`, s (sensor time; software DG, where it is empty when there was none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rest_periods_s: Option<Vec<[f64; 2]>>,
    /// IMU logs: the accelerometer and gyro noise used and where they came from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub imu_noise: Option<crate::calibrate::noise::ImuNoise>,
    /// Peak resident memory of the process so far, kB (Linux `VmHWM`; None elsewhere).
    pub peak_rss_kb: Option<u64>,
    /// With `--smooth`: the largest size of the smoother's temporary file (in `TMPDIR`,
    /// deleted at the end), bytes; 0 when the tape fitted in memory (8 MB).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub smoother_temp_file_bytes: Option<u64>,
    /// What the run assumed that the user should know (also printed on stderr).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// How and when the heading was acquired.
#[derive(Clone, Debug, Serialize)]
pub struct AlignmentReport {
    /// `yaw-bank` (the Gaussian sum over yaw) or `course` (the GNSS course).
    pub method: &'static str,
    /// Time of the first epoch, s (sensor time).
    pub time_s: f64,
    /// The heading's sigma then, deg.
    pub heading_sigma_deg: f64,
    /// Levelled in motion (no rest of at least 1 s before the vehicle moved), not at rest.
    pub levelled_in_motion: bool,
}

impl Report {
    /// The run in one line: epochs measured, coasted and rejected, and the final heading
    /// correction (what `dgkf process` prints and `/dgkf/log` records).
    pub fn summary(&self) -> String {
        let g = &self.gnss;
        let late = if g.reinstated > 0 {
            format!(", {} used late", g.reinstated)
        } else {
            String::new()
        };
        format!(
            "{} epochs ({} measured, {} coasted; {} rejected by the gate{late}), final gamma {:.2} ± {:.2} arcmin",
            self.epochs,
            g.epochs,
            g.coast_epochs,
            g.rejected,
            self.final_estimate.gamma_arcmin,
            self.final_estimate.gamma_sigma_arcmin
        )
    }

    /// The report of a finished run.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new<const N: usize>(
        summary: Summary<N>,
        stream: &dgkf_reader::SampleStream,
        names: &[&'static str; N],
        gamma_index: usize,
        kind_name: &'static str,
        input: &std::path::Path,
        output: &std::path::Path,
        smoothed: bool,
    ) -> Report {
        let channels = stream
            .stats()
            .iter()
            .map(|(topic, st)| {
                (
                    topic.clone(),
                    ChannelReport {
                        role: st.role.map(dgkf_reader::Role::name),
                        messages: st.messages,
                        used: st.used,
                        skipped: st.skipped.clone(),
                        derived_velocities: st.derived_velocities,
                    },
                )
            })
            .collect();
        let Summary {
            alignment: summary_alignment,
            rest_periods_ns,
            epochs,
            truth,
            reference,
            gnss,
            first_ns: t_first,
            last_ns: t_last,
            last,
            worst: (worst_obs, worst_t),
            rank_max,
            evaluated,
            warnings,
            smoother_temp_file_bytes,
        } = summary;
        let gi = gamma_index;
        let sigma = last.sigma();
        Report {
            version: crate::VERSION,
            config: String::new(),
            input: input.display().to_string(),
            input_bytes: std::fs::metadata(input).map_or(0, |m| m.len()),
            output: output.display().to_string(),
            model: kind_name,
            state_names: names.to_vec(),
            epochs,
            smoothed,
            time_span_s: [ns_to_s(t_first), ns_to_s(t_last)],
            observability: ObservabilityReport {
                rank: worst_obs.rank,
                rank_max,
                states_total: N,
                tolerance: OBS_TOLERANCE,
                scaling: "states scaled by their prior sigmas",
                evaluated_epochs: evaluated,
                worst_at_s: ns_to_s(worst_t - t_first),
                states: names
                    .iter()
                    .zip(worst_obs.state_observable)
                    .map(|(&name, observable)| StateObservability { name, observable })
                    .collect(),
                unobservable_directions: worst_obs
                    .unobservable_directions
                    .iter()
                    .map(|d| named_components(names, d.as_slice()))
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
            reference,
            alignment: summary_alignment.map(|a| AlignmentReport {
                method: a.method,
                time_s: ns_to_s(a.time_ns),
                heading_sigma_deg: a.heading_sigma_deg,
                levelled_in_motion: a.levelled_in_motion,
            }),
            rest_periods_s: (!rest_periods_ns.is_empty()).then(|| {
                rest_periods_ns
                    .iter()
                    .map(|&(a, b)| [ns_to_s(a), ns_to_s(b)])
                    .collect()
            }),
            imu_noise: None,
            peak_rss_kb: peak_rss_kb(),
            smoother_temp_file_bytes,
            warnings,
        }
    }
}

/// The process's peak resident set size, kB, from `/proc/self/status` (Linux only).
pub fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Names the non-negligible components of a direction.
pub(crate) fn named_components(names: &[&'static str], d: &[f64]) -> BTreeMap<&'static str, f64> {
    names
        .iter()
        .zip(d.iter())
        .filter(|(_, v)| v.abs() >= 1e-6)
        .map(|(&n, &v)| (n, v))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::AbsHistogram;

    #[test]
    pub(crate) fn histogram_quantiles_are_at_most_one_percent_high() {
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
