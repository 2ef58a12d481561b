//! `dgkf process`: MCAP in → epochs → forward filter (+ RTS smoother) → MCAP out, streaming,
//! on three threads (read, estimate, write) joined by bounded channels of batches.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use dgkf_core::epoch::{COAST_INTERVAL_NS, MAX_DG_GAP_NS};
use dgkf_filter::kind::ModelVisitor;
use dgkf_filter::model::Model;
use dgkf_nav::EpochSource;
use dgkf_nav::{EpochAssembler, SoftwareDg};
use dgkf_reader::samples::Role;
use dgkf_reader::{McapSource, SampleStream, StreamOptions};
use std::io::Write;

use dgkf_writer::{AtomicFile, WriteError};

use crate::calibrate;
use crate::channel::{BatchSender, BATCHES_IN_FLIGHT};
use crate::config::{ModelKind, Settings};
use crate::epochs::{EpochStage, Outages};
pub use crate::error::ProcessError;
use crate::estimate::produce;
use crate::progress::Progress;
use crate::read::{heading_source, read_loop, ReaderStage};
use crate::report::{Report, Summary};
use crate::write::{write_loop, Out, OutRecord};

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
    /// Also write the report (JSON) here; committed together with the output MCAP.
    pub report: Option<PathBuf>,
    /// No progress bar even on a terminal (`dgkf batch` draws one over the whole batch).
    pub no_progress: bool,
    /// The command that asked for the run, for the output's `dgkf` metadata record
    /// (`command_line`; unset: not recorded).
    pub command_line: Option<String>,
}

/// Refuses outputs that would destroy data: an output or report that is the input (another
/// spelling, a hard link, a symlink to it), a report that is the output, a symlink or a special
/// file as an output.
pub fn check_outputs(
    input: &Path,
    output: &Path,
    report: Option<&Path>,
) -> Result<(), ProcessError> {
    dgkf_writer::atomic::check_output(output, &[input])?;
    if let Some(r) = report {
        if dgkf_writer::atomic::same_file(r, output) {
            return Err(WriteError::Refused {
                path: r.to_path_buf(),
                reason: format!("is the output MCAP {}", output.display()),
            }
            .into());
        }
        dgkf_writer::atomic::check_output(r, &[input])?;
    }
    Ok(())
}

/// Commits the finished output MCAP and the report together: both are written out under
/// their temporary names first; if the report cannot be renamed into place after the MCAP was,
/// the MCAP is removed again, so a run leaves both or neither.
fn commit_together(
    output: &Path,
    mcap: AtomicFile,
    report: &Report,
    report_file: Option<AtomicFile>,
) -> Result<(), ProcessError> {
    let report_file = match report_file {
        Some(mut f) => {
            let text = serde_json::to_vec_pretty(report).map_err(WriteError::Json)?;
            f.write_all(&text).map_err(|source| WriteError::Io {
                path: f.path().to_path_buf(),
                source,
            })?;
            f.flush_all()?;
            Some(f)
        }
        None => None,
    };
    mcap.commit()?;
    if let Some(f) = report_file {
        if let Err(e) = f.commit() {
            let _ = std::fs::remove_file(output);
            return Err(e.into());
        }
    }
    Ok(())
}

/// Runs `process` on `input`, writing `output` (atomically) and returning the report.
pub fn process(
    input: &Path,
    output: &Path,
    settings: &Settings,
    options: &ProcessOptions,
) -> Result<Report, ProcessError> {
    check_outputs(input, output, options.report.as_deref())?;
    // The report's file is made first: a report that cannot be written (a missing folder, a
    // read-only one) fails the run before it starts.
    let report_file = options
        .report
        .as_ref()
        .map(AtomicFile::create)
        .transpose()?;
    // A strapdown IMU log (an IMU channel and no DG channel) is processed by the software DG
    // whatever the configured DG model; the DG models need a DG.
    let strapdown = settings.kind == ModelKind::Ins
        || heading_source(input, &settings.topics)? == Some(Role::Imu);
    // The software DG's IMU noise, GNSS latency and noise, from the log unless configured.
    let calibration = if strapdown {
        Some(calibrate::run(input, settings)?)
    } else {
        None
    };
    let settings = calibration.as_ref().map_or(settings, |c| &c.settings);
    let (kind, source): (_, Box<dyn EpochSource>) = if strapdown {
        (
            ModelKind::Ins,
            Box::new(SoftwareDg::new(
                settings.software,
                dgkf_filter::ins::Ins {
                    params: settings.ins,
                },
                settings.default_velocity_sigma_mps,
            )),
        )
    } else {
        (
            settings.kind,
            Box::new(EpochAssembler::new(
                MAX_DG_GAP_NS,
                COAST_INTERVAL_NS,
                settings.default_velocity_sigma_mps,
                settings.accel_filter_tau_s,
            )),
        )
    };
    let (mut report, mcap) = kind.visit(
        &settings.model_params(),
        Run {
            source,
            kind,
            input,
            output,
            settings,
            options,
        },
    )?;
    if strapdown {
        report.rest_periods_s.get_or_insert_with(Vec::new);
    }
    let (noise, velocity_noise, position_noise, latency) = match calibration {
        Some(c) => (
            Some(c.imu_noise),
            Some(c.velocity_noise),
            c.position_noise,
            Some(c.latency),
        ),
        None => (None, None, None, None),
    };
    report.gnss.latency = latency;
    report.gnss.velocity_noise = velocity_noise;
    report.gnss.position_noise = position_noise;
    report.imu_noise = noise;
    let mcap = mcap.finish(input, &report)?;
    commit_together(output, mcap, &report, report_file)?;
    Ok(report)
}

/// The output once its channels are written: the provenance still to add, then the summary.
pub(crate) struct Unfinished {
    mcap: dgkf_writer::McapOut<AtomicFile>,
    /// The `dgkf` metadata record's entries so far.
    meta: BTreeMap<String, String>,
    output: PathBuf,
    /// The first epoch's time, ns: the attachments' log time.
    first_ns: i64,
    /// `/dgkf/log`'s channel, for the run's summary line.
    log_channel: u16,
    /// The input's file name (the log messages' `file`).
    input_name: String,
    /// The input's SHA-256 as the run read it (None: it was not read front to back whole).
    input_sha256: Option<[u8; 32]>,
}

impl Unfinished {
    /// Adds the provenance — the `dgkf` metadata record with the input's SHA-256, and the
    /// configuration and report as attachments — and writes the summary. The attached report
    /// is the one `--report` writes without `output` and `peak_rss_kb`: those depend on the
    /// run, not on the data, and would make two runs' outputs differ.
    fn finish(mut self, input: &Path, report: &Report) -> Result<AtomicFile, ProcessError> {
        let output = self.output.clone();
        let at_output = |e| at_output(&output, e);
        let sha256 = match self.input_sha256 {
            Some(digest) => hex(&digest),
            None => sha256_hex(input)?,
        };
        self.meta.insert("input_sha256".to_string(), sha256);
        self.meta
            .insert("input_bytes".to_string(), report.input_bytes.to_string());
        let mut mcap = self.mcap;
        // The run's summary line and warnings on /dgkf/log, at the last epoch (Foxglove's Log
        // panel shows them beside any skipped input records).
        let last_ns = (report.time_span_s[1] * 1e9).round().max(0.0) as i64;
        let summary = format!(
            "dgkf {} ({}): {}",
            report.version,
            report.model,
            report.summary()
        );
        let lines = std::iter::once((2, summary))
            .chain(report.warnings.iter().map(|w| (3, format!("warning: {w}"))));
        for (level, message) in lines {
            mcap.json(
                self.log_channel,
                last_ns as u64,
                &dgkf_writer::messages::Log {
                    timestamp: dgkf_writer::Time::from_ns(last_ns),
                    level,
                    message: &message,
                    name: "dgkf",
                    file: &self.input_name,
                    line: 0,
                },
            )
            .map_err(at_output)?;
        }
        mcap.metadata("dgkf", self.meta).map_err(at_output)?;
        let log_time_ns = self.first_ns.max(0) as u64;
        let mut attached = serde_json::to_value(report).map_err(WriteError::Json)?;
        if let Some(fields) = attached.as_object_mut() {
            fields.remove("output");
            fields.remove("peak_rss_kb");
        }
        for (name, media_type, data) in [
            (
                "config.toml",
                "application/toml",
                report.config.clone().into_bytes(),
            ),
            (
                "report.json",
                "application/json",
                serde_json::to_vec_pretty(&attached).map_err(WriteError::Json)?,
            ),
        ] {
            mcap.attachment(dgkf_writer::Attachment {
                log_time_ns,
                create_time_ns: 0,
                name: name.to_string(),
                media_type: media_type.to_string(),
                data,
            })
            .map_err(at_output)?;
        }
        Ok(mcap.finish().map_err(at_output)?)
    }
}

/// A failed write of the output stream, named by the output file.
fn at_output(output: &Path, e: WriteError) -> WriteError {
    match e {
        WriteError::Stream(source) => WriteError::Io {
            path: output.to_path_buf(),
            source,
        },
        other => other,
    }
}

/// The SHA-256 of a file, lowercase hex, read again for it (from the page cache, ~1 GB/s):
/// when the run did not read it front to back whole.
fn sha256_hex(path: &Path) -> Result<String, ProcessError> {
    use sha2::Digest;
    let read_err = |source| {
        ProcessError::Read(dgkf_reader::ReadError::Io {
            path: path.to_path_buf(),
            source,
        })
    };
    let mut file = std::fs::File::open(path).map_err(read_err)?;
    let mut hasher = sha2::Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = match std::io::Read::read(&mut file, &mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(read_err(e)),
        };
        hasher.update(&buf[..n]);
    }
    Ok(hex(&hasher.finalize()))
}

/// Bytes as lowercase hex.
fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// `process` with the kind's model.
struct Run<'a> {
    source: Box<dyn EpochSource>,
    kind: ModelKind,
    input: &'a Path,
    output: &'a Path,
    settings: &'a Settings,
    options: &'a ProcessOptions,
}

impl ModelVisitor for Run<'_> {
    type Output = Result<(Report, Unfinished), ProcessError>;
    fn visit<Mo: Model<N, M> + Clone + 'static, const N: usize, const M: usize>(
        self,
        model: &Mo,
    ) -> Self::Output {
        let mut epochs = EpochStage::new(
            self.source,
            Outages::new(self.options.gnss_outages.clone()),
            self.settings.software.mounting,
        );
        run(
            model,
            &mut epochs,
            self.kind.name(),
            self.input,
            self.output,
            self.settings,
            self.options,
        )
    }
}

/// One run: the three stages on their threads, then the output's metadata, the commit of the
/// output file and the report.
pub(crate) fn run<Mo: Model<N, M> + Clone, const N: usize, const M: usize>(
    model: &Mo,
    epochs: &mut EpochStage,
    kind_name: &'static str,
    input: &Path,
    output: &Path,
    settings: &Settings,
    options: &ProcessOptions,
) -> Result<(Report, Unfinished), ProcessError> {
    let stream = open_stream(input, settings, options)?;
    let input_name = input
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let out = Out::create(output, &input_name, options.smooth)?;
    let progress = Progress::new(input, stream.progress_bytes().1, !options.no_progress);
    let (produced, written) = run_stages(
        model, epochs, stream, out, &progress, output, settings, options, input,
    )?;
    // A writer failure explains a producer's "writer stopped" error, so it comes first.
    let out = written.map_err(|e| at_output(output, e))?;
    let (summary, stream) = produced?;
    drop(progress);

    let names = model.state_names();
    let mut meta = BTreeMap::new();
    meta.insert("version".to_string(), crate::VERSION.to_string());
    meta.insert("model".to_string(), kind_name.to_string());
    meta.insert("state_names".to_string(), names.join(","));
    meta.insert("config".to_string(), settings.source.to_toml());
    meta.insert("input".to_string(), input_name.clone());
    meta.insert("smooth".to_string(), options.smooth.to_string());
    if let Some(line) = &options.command_line {
        meta.insert("command_line".to_string(), line.clone());
    }
    let first_ns = summary.first_ns;
    let mut report = Report::new(
        summary,
        &stream,
        &names,
        model.gamma_index(),
        kind_name,
        input,
        output,
        options.smooth,
    );
    report.config = settings.source.to_toml();
    Ok((
        report,
        Unfinished {
            log_channel: out.ch.log,
            mcap: out.mcap,
            meta,
            output: output.to_path_buf(),
            first_ns,
            input_name,
            input_sha256: stream.input_sha256(),
        },
    ))
}

/// The input's sample stream (input chunks captured for pass-through unless asked not to).
fn open_stream(
    input: &Path,
    settings: &Settings,
    options: &ProcessOptions,
) -> Result<SampleStream, ProcessError> {
    let mut mcap_source = McapSource::open(input)?;
    // Input chunks are copied into the output as they are (still compressed); one that
    // holds no channel dgkf could use is not even decompressed (without pass-through, it is
    // only counted).
    mcap_source.capture_chunks(!options.no_passthrough);
    // The output records the input's SHA-256: hashed as it is read, not read again for it.
    mcap_source.hash_input();
    let stream_options = StreamOptions {
        strict: options.strict,
        ..settings.stream_options()
    };
    let topics = stream_options.topics.clone();
    mcap_source.pass_over_chunks(Box::new(move |c| {
        crate::read::copied_verbatim(c)
            && !c.channels.iter().any(|ch| {
                let schema = ch.schema.as_ref().map_or("", |s| s.name.as_str());
                topics.could_have_role(&ch.topic, schema)
            })
    }));
    Ok(SampleStream::new(mcap_source, stream_options))
}

/// What the estimate stage returns (with the stream, for its statistics), and the writer.
type Stages<'p, const N: usize> = (
    Result<(Summary<N>, SampleStream), ProcessError>,
    Result<Out<'p>, WriteError>,
);

/// Stages: a reader thread reads, decompresses and decodes; this thread estimates (and
/// smooths); a writer thread serialises into chunks, which the MCAP writer's own thread
/// compresses and writes. Items cross in batches over bounded channels, so memory stays
/// bounded whatever the log's length.
#[allow(clippy::too_many_arguments)]
fn run_stages<'p, Mo: Model<N, M> + Clone, const N: usize, const M: usize>(
    model: &Mo,
    epochs: &mut EpochStage,
    stream: SampleStream,
    out: Out<'p>,
    progress: &Progress,
    output: &Path,
    settings: &Settings,
    options: &ProcessOptions,
    input: &Path,
) -> Result<Stages<'p, N>, WriteError> {
    let gamma_index = model.gamma_index();
    std::thread::scope(|scope| {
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
        let mut sink = BatchSender::new(tx);
        let produced = produce(
            model,
            epochs,
            ReaderStage {
                rx: read_rx,
                handle: reader,
                progress,
            },
            &mut sink,
            settings,
            options.smooth,
            input,
        );
        let flushed = sink.flush();
        drop(sink);
        let written = writer.join().unwrap_or_else(|_| {
            Err(WriteError::Io {
                path: output.to_path_buf(),
                source: std::io::Error::other("the writer thread panicked"),
            })
        });
        Ok((produced.and_then(|p| flushed.map(|_| p)), written))
    })
}
