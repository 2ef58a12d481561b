//! The estimate stage: epochs from the source through the forward filter (and into the
//! smoother's tape), the observability checks and the GNSS accounting; then the backward pass.

use std::path::Path;

use dgkf_filter::gate::nis_threshold;
use dgkf_filter::kalman::Estimate;
use dgkf_filter::model::{EpochInput, ForwardFilter, Model};
use dgkf_filter::observability::{analyse, Observability};
use dgkf_filter::smoother::{record_len, RtsSmoother, Tape};
use dgkf_nav::{EpochExtra, EpochSource};
use dgkf_reader::samples::Role;
use dgkf_reader::{Epoch, ReadError, SampleStream};
use dgkf_writer::WriteError;

use crate::batch::Batcher;
use crate::config::Settings;
use crate::process::{ProcessError, ProcessOptions, Summary};
use crate::read::{ReadItem, ReaderStage};
use crate::report::{ErrorStats, GnssReport, TruthReport, TruthTrack};
use crate::tape::FileTape;
use crate::write::{corrected_heading_deg, OutRecord, AUX, AUX_RAW_HEADING, AUX_TRUTH_HEADING};
use dgkf_core::epoch::MAX_DG_GAP_NS;

/// The `--gnss-outage` windows, anchored at the first GNSS record once it is seen.
#[derive(Clone, Debug, Default)]
pub(crate) struct Outages {
    pub(crate) windows_s: Vec<(f64, f64)>,
    pub(crate) first_gnss_ns: Option<i64>,
}

impl Outages {
    /// Is `t_ns` inside a window?
    pub(crate) fn contains(&self, t_ns: i64) -> bool {
        let Some(first) = self.first_gnss_ns else {
            return false;
        };
        let rel_s = (t_ns - first) as f64 * 1e-9;
        self.windows_s
            .iter()
            .any(|&(start, duration)| rel_s >= start && rel_s < start + duration)
    }
}

/// Evaluate observability every this many epochs.
pub const OBS_EVERY: usize = 100;

/// Relative tolerance of the observability rank.
pub const OBS_TOLERANCE: f64 = 1e-9;

pub(crate) fn epoch_input(e: &Epoch, default_sigma: f64) -> EpochInput {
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

/// Reads, filters and (optionally) smooths, sending everything to be written to `sink`.
pub(crate) fn produce<Mo: Model<N, M>, S: EpochSource, const N: usize, const M: usize>(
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

/// Backward pass: smoothed epochs come out last-to-first. They go to the writer in blocks of
/// [`SMOOTHED_BLOCK`] epochs, each block in time order, the latest block first — so the
/// writer serialises while the backward pass goes on, in bounded memory. (MCAP readers order
/// messages by log time through the chunk indexes; within a chunk the messages are in order.)
pub(crate) fn smooth_out<T: Tape, const N: usize, const M: usize>(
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
pub(crate) const SMOOTHED_BLOCK: usize = 1024;
