//! The estimate stage: epochs from the source through the forward filter (and onto the
//! smoother's tape), the observability checks, the GNSS accounting and the truth metrics; then
//! the backward pass.

use std::path::Path;

use dgkf_core::epoch::MAX_DG_GAP_NS;
use dgkf_core::units::ns_to_s;
use dgkf_core::{Epoch, GnssMeasurement};
use dgkf_filter::gate::nis_threshold;
use dgkf_filter::kalman::{Estimate, UpdateOutcome};
use dgkf_filter::model::{ForwardFilter, Model, Verdict};
use dgkf_filter::observability::{of_model, Observability};
use dgkf_filter::smoother::{record_len, RtsSmoother, Tape};
use dgkf_filter::FilterError;
use dgkf_nav::{AlignmentMethod, SourceCounts};
use dgkf_reader::samples::Role;
use dgkf_reader::{ReadError, SampleStream};
use nalgebra::SMatrix;

use crate::channel::BatchSender;
use crate::config::Settings;
use crate::epochs::{EpochStage, Outages};
use crate::error::ProcessError;
use crate::read::{ReadItem, ReaderStage};
use crate::report::{ErrorStats, GnssReport, ReferenceReport, Summary, TruthReport, OBS_TOLERANCE};
use crate::tape::FileTape;
use crate::write::{corrected_heading_deg, Estimated, OutRecord, Track, UpdateRecord};

/// Evaluate observability every this many epochs.
pub const OBS_EVERY: usize = 100;

/// Smoothed epochs per block sent to the writer.
const SMOOTHED_BLOCK: usize = 1024;

/// The worst observability over the log, checked every [`OBS_EVERY`] measured epochs.
struct ObservabilityWatch<const N: usize> {
    worst: Option<(Observability<N>, i64)>,
    rank_max: usize,
    evaluated: usize,
}

impl<const N: usize> ObservabilityWatch<N> {
    fn check<Mo: Model<N, M>, const M: usize>(
        &mut self,
        model: &Mo,
        e: &Epoch,
        g: &GnssMeasurement,
    ) -> Result<(), FilterError> {
        let o = of_model(model, e, g, OBS_TOLERANCE)?;
        self.rank_max = self.rank_max.max(o.rank);
        self.evaluated += 1;
        if self.worst.as_ref().is_none_or(|(w, _)| o.rank < w.rank) {
            self.worst = Some((o, e.time_ns));
        }
        Ok(())
    }
}

/// Epochs further apart than this (1 day) are a clock that jumped or logs joined, not a gap
/// a heading is carried over: the run ends, naming the jump.
const MAX_EPOCH_INTERVAL_NS: i64 = 86_400 * 1_000_000_000;

/// `[imu] gate` applies from this long after the first epoch, ns.
const IMU_GATE_SETTLE_NS: i64 = 10_000_000_000;
/// `[imu] gate`: after this many updates rejected in a row the next is taken whatever its
/// NIS. In the closed loop a rejected update is not fed back, so the next innovation is
/// larger by the drift in between: without a limit one rejection in a hard turn grew into
/// a run of 20 and an error of 4 m/s.
pub const IMU_GATE_MAX_REJECTED_IN_A_ROW: usize = 2;
/// `[imu] gate_look_ahead`: the updates that judge a group of rejections must come within this
/// long of its first (else it stays rejected: across a GNSS outage the linear branch that used
/// it is not carried), ns.
const IMU_GATE_LOOK_AHEAD_MAX_WAIT_NS: i64 = 5_000_000_000;

/// The forward pass over the log: filter, tape, accounting.
struct Estimator<'a, Mo, const N: usize, const M: usize> {
    model: &'a Mo,
    kf: ForwardFilter<Mo, N, M>,
    smoother: Option<RtsSmoother<FileTape, N, { Track::LEN }>>,
    /// The smoother tape's largest temporary file, bytes.
    tape_disk_bytes: Option<std::sync::Arc<std::sync::atomic::AtomicU64>>,
    settings: &'a Settings,
    path: &'a Path,
    smooth: bool,
    gnss: GnssReport,
    nis_sum: f64,
    epochs: usize,
    raw_err: ErrorStats,
    fwd_err: ErrorStats,
    /// The forward heading against the on-board estimator's.
    fwd_ref: ErrorStats,
    last_measured_ns: Option<i64>,
    /// Updates the gate rejected since the last one it took.
    rejected_in_a_row: usize,
    /// Forward records held while the look-ahead gate waits for its verdict on a rejection.
    held: Vec<OutRecord<N, M>>,
    span_ns: Option<(i64, i64)>,
    observability: ObservabilityWatch<N>,
    last: Option<Estimate<N>>,
}

impl<'a, Mo: Model<N, M> + Clone, const N: usize, const M: usize> Estimator<'a, Mo, N, M> {
    fn new(
        model: &'a Mo,
        closed_loop: bool,
        settings: &'a Settings,
        smooth: bool,
        outages: &Outages,
        path: &'a Path,
    ) -> Result<Self, ProcessError> {
        // The software DG is gated unless `[imu] gate = false` (issue 17): with the GNSS
        // noise matched to the log's innovations (crate::calibrate::innovations) the NIS is
        // near its dimension. The gate waits for the filter to settle, skips epochs at rest and
        // takes the update after a run of rejections (see `epoch`); docs/strapdown.md lists
        // what it rejects on the real drive. Gross GNSS errors are rejected against the
        // mechanisation in any case (`[imu] outlier_velocity_mps`).
        let gate_nis = if closed_loop && !settings.imu_gate {
            None
        } else {
            nis_threshold(settings.gate_sigma, M)
        };
        let (smoother, tape_disk_bytes) = if smooth {
            let bytes_per_epoch = record_len(N, Track::LEN) * 8;
            let tape = FileTape::new(record_len(N, Track::LEN)).map_err(|cause| {
                ProcessError::TempDir {
                    dir: std::env::temp_dir(),
                    bytes_per_epoch,
                    cause,
                }
            })?;
            let bytes = tape.peak_disk_bytes();
            (Some(RtsSmoother::new(tape)), Some(bytes))
        } else {
            (None, None)
        };
        let gnss = GnssReport {
            gate_nis,
            outages_s: outages.windows_s().iter().map(|&(a, d)| [a, d]).collect(),
            ..Default::default()
        };
        let mut kf = ForwardFilter::new(model, gate_nis);
        if closed_loop && gate_nis.is_some() {
            kf.set_look_ahead(
                settings.imu_gate_look_ahead,
                IMU_GATE_LOOK_AHEAD_MAX_WAIT_NS,
            );
        }
        Ok(Estimator {
            model,
            kf,
            smoother,
            tape_disk_bytes,
            settings,
            path,
            smooth,
            gnss,
            nis_sum: 0.0,
            epochs: 0,
            raw_err: ErrorStats::new(!outages.windows_s().is_empty()),
            fwd_err: ErrorStats::new(!outages.windows_s().is_empty()),
            fwd_ref: ErrorStats::default(),
            last_measured_ns: None,
            rejected_in_a_row: 0,
            held: Vec::new(),
            span_ns: None,
            observability: ObservabilityWatch {
                worst: None,
                rank_max: 0,
                evaluated: 0,
            },
            last: None,
        })
    }

    fn filter_error(&self, time_ns: i64) -> impl Fn(FilterError) -> ProcessError + '_ {
        move |source| ProcessError::Filter {
            path: self.path.to_path_buf(),
            time_s: ns_to_s(time_ns),
            source,
        }
    }

    /// One epoch: the filter step (and the closed loop's feedback), the accounting, the
    /// forward records and the smoother's tape.
    fn epoch(
        &mut self,
        e: Epoch,
        epochs: &mut EpochStage,
        sink: &mut BatchSender<OutRecord<N, M>>,
    ) -> Result<(), ProcessError> {
        if self.model.uses_east_channel() && e.dg.east.is_none() {
            return Err(ProcessError::NoEastChannel {
                path: self.path.to_path_buf(),
                model: self.settings.kind.name(),
                time_s: ns_to_s(e.time_ns),
            });
        }
        if self.epochs == 0 {
            // A source that knows the first epoch's prior better than the model's P0 (the
            // software DG's yaw bank hands over its winner's covariance).
            if let Some(p) = epochs.take_prior().filter(|p| p.len() == N * N) {
                self.kf
                    .set_initial_covariance(SMatrix::<f64, N, N>::from_column_slice(&p));
            }
        }
        if let Some((_, last_ns)) = self.span_ns {
            if e.time_ns - last_ns > MAX_EPOCH_INTERVAL_NS {
                return Err(ProcessError::TimeJump {
                    path: self.path.to_path_buf(),
                    from_s: ns_to_s(last_ns),
                    to_s: ns_to_s(e.time_ns),
                });
            }
        }
        if epochs.closed_loop() {
            // `[imu] gate`: not while the filter settles after the heading is found (its first
            // updates meet an alignment error P does not yet hold), nor at rest (a GNSS velocity
            // of zero is right; the mechanisation still moving is what is wrong).
            let settling = self
                .span_ns
                .is_none_or(|(first, _)| e.time_ns - first < IMU_GATE_SETTLE_NS);
            let stop = self.settings.software.stop_speed_mps;
            let at_rest = e.platform.and_then(|p| p.zero_rate).is_some()
                || e.gnss
                    .is_some_and(|g| g.velocity_north_mps.hypot(g.velocity_east_mps) < stop);
            let run_ends = self.rejected_in_a_row >= IMU_GATE_MAX_REJECTED_IN_A_ROW;
            self.kf.set_gate(
                self.gnss
                    .gate_nis
                    .filter(|_| !settling && !at_rest && !run_ends),
            );
        }
        // The gate this epoch's update meets, as /dgkf/innovation's `gate_nis` shows it.
        let applied_gate = self.kf.gate();
        let step = self.kf.step(&e).map_err(self.filter_error(e.time_ns))?;
        if let Some(u) = &step.update {
            self.rejected_in_a_row = if u.rejected {
                self.rejected_in_a_row + 1
            } else {
                0
            };
        }
        if epochs.closed_loop() {
            // The correction goes into the mechanisation; the filter restarts from zero error.
            // The posterior written and smoothed below is the pre-reset one.
            epochs.feedback(self.kf.take_state().as_slice());
        }
        self.epochs += 1;
        self.span_ns = Some(
            self.span_ns
                .map_or((e.time_ns, e.time_ns), |(a, _)| (a, e.time_ns)),
        );
        if let Some(g) = e
            .gnss
            .filter(|_| self.gnss.epochs.is_multiple_of(OBS_EVERY))
        {
            self.observability
                .check(self.model, &e, &g)
                .map_err(self.filter_error(e.time_ns))?;
        }
        self.account(e.time_ns, step.update.as_ref());

        let post = step.posterior;
        let track = Track::of(&e);
        let gamma_rad = post.x[self.model.gamma_index()];
        let in_outage = epochs.outages().contains(e.time_ns);
        self.raw_err.add(
            e.time_ns,
            track.raw_heading_deg,
            track.truth_heading_deg,
            in_outage,
        );
        let forward_deg = corrected_heading_deg(track.raw_heading_deg, gamma_rad);
        self.fwd_err
            .add(e.time_ns, forward_deg, track.truth_heading_deg, in_outage);
        self.fwd_ref
            .add(e.time_ns, forward_deg, track.reference_heading_deg, false);
        if let Some(s) = self.smoother.as_mut() {
            s.push(
                e.time_ns,
                step.transition.as_ref().map(|(phi, prior)| (phi, prior)),
                &post,
                track.to_tape(),
            )
            .map_err(|source| ProcessError::Filter {
                path: self.path.to_path_buf(),
                time_s: ns_to_s(e.time_ns),
                source,
            })?;
        }
        if let Some(v) = step.verdict {
            self.release(v == Verdict::Reinstated, sink)?;
        }
        let record = OutRecord::Forward {
            est: Estimated {
                time_ns: e.time_ns,
                x: post.x.into(),
                sigma: post.sigma().into(),
                track,
            },
            update: step.update.map(|u| UpdateRecord {
                innovation: u.innovation.into(),
                nis: u.nis,
                rejected: u.rejected,
                gate_nis: applied_gate,
                reinstated: false,
            }),
            best: !self.smooth,
        };
        if self.kf.waiting() {
            self.held.push(record);
        } else {
            sink.send(record)?;
        }
        self.last = Some(post);
        Ok(())
    }

    /// The look-ahead gate's verdict on the rejections among the held records: they stay
    /// rejected, or were used late (`reinstated`); the held records go to the writer.
    fn release(
        &mut self,
        reinstated: bool,
        sink: &mut BatchSender<OutRecord<N, M>>,
    ) -> Result<(), ProcessError> {
        for mut r in self.held.drain(..) {
            if let OutRecord::Forward {
                update: Some(u), ..
            } = &mut r
            {
                if u.rejected && reinstated {
                    u.reinstated = true;
                    self.gnss.rejected -= 1;
                    self.gnss.reinstated += 1;
                }
            }
            sink.send(r)?;
        }
        Ok(())
    }

    /// GNSS accounting of one epoch: measured or coasted, rejected, NIS, longest gap.
    fn account(&mut self, time_ns: i64, update: Option<&UpdateOutcome<M>>) {
        let Some(u) = update else {
            self.gnss.coast_epochs += 1;
            return;
        };
        if let Some(previous) = self.last_measured_ns {
            self.gnss.longest_gap_s = self.gnss.longest_gap_s.max(ns_to_s(time_ns - previous));
        }
        self.last_measured_ns = Some(time_ns);
        self.gnss.epochs += 1;
        if u.rejected {
            self.gnss.rejected += 1;
        } else {
            self.nis_sum += u.nis;
        }
    }

    /// End of input: what the source could not use, the errors that explain an empty result,
    /// the backward pass, the summary.
    fn finish(
        mut self,
        epochs: &mut EpochStage,
        stream: &SampleStream,
        sink: &mut BatchSender<OutRecord<N, M>>,
        progress: &crate::progress::Progress,
    ) -> Result<Summary<N>, ProcessError> {
        // A rejection still waiting for the look-ahead gate's updates stays rejected.
        self.release(false, sink)?;
        let counts = epochs.finish();
        if let Some(cause) = epochs.take_tf_unnamed() {
            return Err(ProcessError::Mounting {
                path: self.path.to_path_buf(),
                cause,
            });
        }
        let gnss = &mut self.gnss;
        gnss.dropped_in_outages = epochs.dropped_in_outages;
        gnss.dropped_before_first_dg = counts.dropped_before_first_dg;
        gnss.dropped_after_last_dg = counts.dropped_after_last_dg;
        gnss.dropped_in_dg_gap = counts.dropped_in_dg_gap;
        gnss.dropped_in_imu_gap = counts.dropped_in_imu_gap;
        gnss.position_updates = counts.position_updates;
        gnss.outliers_rejected = counts.outliers_rejected;
        gnss.position_outliers = counts.position_outliers;
        if let Some(e) = missing_roles(stream, self.settings, epochs.closed_loop(), self.path) {
            return Err(e);
        }
        let (Some((first_ns, last_ns)), Some(last), Some(worst)) =
            (self.span_ns, self.last, self.observability.worst.take())
        else {
            let imu_used = stream
                .claimed()
                .get(&Role::Imu)
                .and_then(|topic| stream.stats().get(topic))
                .is_some_and(|st| st.used > 0);
            let mut reason = if epochs.closed_loop() && !imu_used {
                "no IMU sample was usable: all were skipped".to_string()
            } else {
                no_epochs_reason(&self.gnss, self.settings, &counts, epochs.closed_loop())
            };
            reason.push_str(&skipped_by_reason(stream));
            return Err(ProcessError::NoEpochs {
                path: self.path.to_path_buf(),
                reason,
            });
        };
        // NIS over the updates taken at their epoch (not those used late).
        let accepted = self.gnss.epochs - self.gnss.rejected - self.gnss.reinstated;
        self.gnss.nis_mean = if accepted > 0 {
            self.nis_sum / accepted as f64
        } else {
            0.0
        };
        progress.phase("smoothing");
        let (smoothed_err, smoothed_ref) = match self.smoother.take() {
            Some(sm) => Some(smooth_out::<_, N, M>(
                sm,
                sink,
                self.path,
                self.model.gamma_index(),
                epochs.outages(),
            )?)
            .unzip(),
            None => (None, None),
        };
        let truth = match (self.raw_err.metric(), self.fwd_err.metric()) {
            (Some(raw), Some(forward)) => Some(TruthReport {
                raw,
                forward,
                smoothed: smoothed_err.and_then(|s| s.metric()),
            }),
            _ => None,
        };
        let reference = self
            .fwd_ref
            .reference_metric()
            .map(|forward| ReferenceReport {
                forward,
                smoothed: smoothed_ref.and_then(|s| s.reference_metric()),
            });
        Ok(Summary {
            alignment: counts.alignment,
            rest_periods_ns: counts.rest_periods_ns,
            epochs: self.epochs,
            truth,
            reference,
            gnss: self.gnss,
            first_ns,
            last_ns,
            last,
            worst,
            rank_max: self.observability.rank_max,
            evaluated: self.observability.evaluated,
            warnings: epochs.mounting_warnings(),
            smoother_temp_file_bytes: self
                .tape_disk_bytes
                .map(|b| b.load(std::sync::atomic::Ordering::Relaxed)),
        })
    }
}

/// Reads, filters and (optionally) smooths, sending everything to be written to `sink`.
pub(crate) fn produce<Mo: Model<N, M> + Clone, const N: usize, const M: usize>(
    model: &Mo,
    epochs: &mut EpochStage,
    reader: ReaderStage<'_>,
    sink: &mut BatchSender<OutRecord<N, M>>,
    settings: &Settings,
    smooth: bool,
    path: &Path,
) -> Result<(Summary<N>, SampleStream), ProcessError> {
    let mut estimator = Estimator::new(
        model,
        epochs.closed_loop(),
        settings,
        smooth,
        epochs.outages(),
        path,
    )?;
    for item in reader.rx.iter().flatten() {
        match item? {
            ReadItem::Skipped(s) => sink.send(OutRecord::Skipped(s))?,
            ReadItem::Frames(f) => {
                epochs
                    .set_frames(&f)
                    .map_err(|cause| ProcessError::Mounting {
                        path: path.to_path_buf(),
                        cause,
                    })?
            }
            ReadItem::Item(dgkf_reader::Item::Raw(raw)) => sink.send(OutRecord::Copy(raw))?,
            ReadItem::Item(dgkf_reader::Item::Chunk(c)) => sink.send(OutRecord::Chunk(c))?,
            ReadItem::Item(dgkf_reader::Item::Sample(sample)) => {
                epochs.push(&sample);
                if let Some((from_ns, to_ns)) = epochs.imu_gap_ns() {
                    return Err(ProcessError::ImuGap {
                        path: path.to_path_buf(),
                        from_s: ns_to_s(from_ns),
                        gap_s: ns_to_s(to_ns - from_ns),
                        max_gap_s: settings.software.max_imu_gap_s,
                    });
                }
                while let Some(e) = epochs.pop() {
                    estimator.epoch(e, epochs, sink)?;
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
    let summary = estimator.finish(epochs, &stream, sink, reader.progress)?;
    Ok((summary, stream))
}

/// The error for a log without a channel the run needs, listing what the file has.
fn missing_roles(
    stream: &SampleStream,
    settings: &Settings,
    closed_loop: bool,
    path: &Path,
) -> Option<ProcessError> {
    let claimed = stream.claimed();
    let looked_for = |what: &str, schemas: &str, topic: &Option<String>| {
        let by_topic = topic
            .as_ref()
            .map(|t| format!(" or topic {t}"))
            .unwrap_or_default();
        format!("no {what} channel (looked for schema {schemas}{by_topic})")
    };
    let mut missing = Vec::new();
    // A `[topics]` key naming a topic the file does not have.
    for role in dgkf_reader::samples::ROLES {
        if let (Some(key), Some(topic)) = (role.topics_key(), settings.topics.get(role)) {
            if claimed.get(&role).map(String::as_str) != Some(topic) {
                missing.push(format!(
                    "[topics] {key} = \"{topic}\" names no channel with messages in the file"
                ));
            }
        }
    }
    // Velocities derived from a NavSatFix-only log's fixes stand in for a velocity channel.
    if !claimed.contains_key(&Role::Gnss) && stream.derived_velocities() == 0 {
        missing.push(looked_for(
            "GNSS velocity",
            &Role::Gnss.schemas().join(" or "),
            &settings.topics.gnss,
        ));
    }
    if closed_loop {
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
    if missing.is_empty() {
        return None;
    }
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
    Some(ProcessError::MissingRole {
        path: path.to_path_buf(),
        missing: missing.join(" and "),
        channels: if channels.is_empty() {
            "none".into()
        } else {
            channels.join(", ")
        },
    })
}

/// Why a log with every channel gave no epoch.
fn no_epochs_reason(
    gnss: &GnssReport,
    settings: &Settings,
    counts: &SourceCounts,
    closed_loop: bool,
) -> String {
    let sw = &settings.software;
    let (updates, min_updates) = counts.acquisition_updates;
    if let (Some(best), true) = (counts.acquisition_best_sigma_deg, updates < min_updates) {
        format!(
            "the software DG never acquired the heading: the yaw bank had {updates} GNSS updates before the log ended, and it decides after {min_updates} (its combined yaw sigma was down to {best:.1}°) — the log moves too little after the IMU levelled"
        )
    } else if let Some(best) = counts.acquisition_best_sigma_deg {
        format!(
            "the software DG never acquired the heading: the yaw bank's combined yaw sigma got down to {best:.1}° only, above the {:.1}° it needs — the vehicle never accelerated horizontally enough for its heading to show in the GNSS velocity (`[imu] alignment = \"course\"` takes the heading from the GNSS course instead, for a vehicle that points where it moves)",
            sw.bank.acquire_sigma_rad.to_degrees()
        )
    } else if closed_loop && sw.alignment == AlignmentMethod::Course {
        format!(
            "the GNSS speed never exceeded {} m/s ([imu] align_speed_mps) on a steady course, so the software DG never took its initial heading from the GNSS course",
            sw.align_speed_mps
        )
    } else if closed_loop && counts.gnss_received == 0 {
        "no GNSS record reached the software DG: all were skipped (the report's `channels` says why; `--strict` names the first) or the log has none inside the IMU's time span".to_string()
    } else if closed_loop && counts.rest_periods_ns.is_empty() {
        format!(
            "the software DG never levelled: the IMU was never at rest and never filled a {} s window ([imu] rest_window_s) to level in motion",
            sw.rest.window_s
        )
    } else if closed_loop {
        "the vehicle never moved: the IMU stayed at rest through the whole log, and without a magnetometer the heading is found only from motion".to_string()
    } else {
        format!(
            "no GNSS record falls between two DG records ({} before the first DG, {} after the last, {} in DG gaps > {} s)",
            gnss.dropped_before_first_dg,
            gnss.dropped_after_last_dg,
            gnss.dropped_in_dg_gap,
            ns_to_s(MAX_DG_GAP_NS)
        )
    }
}

/// The records skipped, by topic and reason (`"; records skipped: /t: 3 no fix, …"`; empty
/// when none were): what an empty result's reason may lie in.
fn skipped_by_reason(stream: &SampleStream) -> String {
    let per_topic: Vec<String> = stream
        .stats()
        .iter()
        .filter(|(_, st)| !st.skipped.is_empty())
        .map(|(topic, st)| {
            let reasons: Vec<String> = st
                .skipped
                .iter()
                .map(|(reason, n)| format!("{n} {reason}"))
                .collect();
            format!("{topic}: {}", reasons.join(", "))
        })
        .collect();
    if per_topic.is_empty() {
        String::new()
    } else {
        format!("; records skipped: {}", per_topic.join("; "))
    }
}

/// Backward pass: smoothed epochs come out last-to-first. They go to the writer in blocks of
/// [`SMOOTHED_BLOCK`] epochs, each block in time order, the latest block first — so the
/// writer serialises while the backward pass goes on, in bounded memory. (MCAP readers order
/// messages by log time through the chunk indexes; within a chunk the messages are in order.)
fn smooth_out<T: Tape, const N: usize, const M: usize>(
    smoother: RtsSmoother<T, N, { Track::LEN }>,
    sink: &mut BatchSender<OutRecord<N, M>>,
    path: &Path,
    gamma_index: usize,
    outages: &Outages,
) -> Result<(ErrorStats, ErrorStats), ProcessError> {
    let mut errors = ErrorStats::new(!outages.windows_s().is_empty());
    let mut reference = ErrorStats::default();
    let filter_err = |source| ProcessError::Smoother {
        path: path.to_path_buf(),
        source,
    };
    let mut block = Vec::with_capacity(SMOOTHED_BLOCK);
    let send = |block: &mut Vec<OutRecord<N, M>>, sink: &mut BatchSender<OutRecord<N, M>>| {
        for r in block.drain(..).rev() {
            sink.send(r)?;
        }
        sink.flush()
    };
    for s in smoother.finish().map_err(filter_err)? {
        let s = s.map_err(filter_err)?;
        let x = s.estimate.x;
        let track = Track::from_tape(&s.aux);
        let smoothed_deg = corrected_heading_deg(track.raw_heading_deg, x[gamma_index]);
        errors.add(
            s.time_ns,
            smoothed_deg,
            track.truth_heading_deg,
            outages.contains(s.time_ns),
        );
        reference.add(s.time_ns, smoothed_deg, track.reference_heading_deg, false);
        block.push(OutRecord::Smoothed(Estimated {
            time_ns: s.time_ns,
            x: x.into(),
            sigma: s.estimate.sigma().into(),
            track,
        }));
        if block.len() == SMOOTHED_BLOCK {
            send(&mut block, sink)?;
        }
    }
    send(&mut block, sink)?;
    Ok((errors, reference))
}
