//! The read stage: the reader thread that reads, decompresses and decodes the log.

use std::path::Path;

use dgkf_reader::samples::{Role, Skipped};
use dgkf_reader::{McapSource, ReadError, Sample, SampleStream, StreamOptions};

use crate::channel::{BatchSender, Weigh};
use crate::error::ProcessError;
use crate::progress::Progress;

/// The log's heading source: from its summary, DG if a DG channel has messages, else IMU if
/// an IMU channel has; without a summary that says either (a truncated recording), the first
/// DG or IMU record decoded in file order, so only the start of the log is read. None: neither.
pub(crate) fn heading_source(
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

/// What the reader thread hands to the filter, in the order the stream yields it.
pub(crate) enum ReadItem {
    /// A decoded sample, or what to pass through: a chunk to copy as it is, or a message to
    /// copy on its own (one outside chunks, or from a chunk that cannot be copied verbatim).
    Item(dgkf_reader::Item),
    /// A record the reader skipped (for /dgkf/log), before the raw message it was.
    Skipped(Skipped),
    /// The static transforms and IMU frame read so far, whenever they have changed.
    Frames(dgkf_reader::Frames),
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

pub(crate) type ReadBatch = Vec<Result<ReadItem, ReadError>>;

/// The filter's end of the reader thread.
pub(crate) struct ReaderStage<'scope> {
    pub(crate) rx: std::sync::mpsc::Receiver<ReadBatch>,
    pub(crate) handle: std::thread::ScopedJoinHandle<'scope, SampleStream>,
    /// The run's progress bar (the reader thread moves it; the filter names the phases).
    pub(crate) progress: &'scope Progress,
}

/// Is `topic` one of dgkf's own output channels (`/dgkf/…`)? An input that is an earlier
/// output (re-processing) has them; they are replaced, not passed through beside the new ones.
fn earlier_output(topic: &str) -> bool {
    topic.starts_with("/dgkf/")
}

/// Is `c` copied into the output as it is (else message by message)? Not when it holds an
/// earlier run's output (this run writes those channels anew), nor when its ids are not
/// ones the writer can keep.
pub(crate) fn copied_verbatim(c: &dgkf_reader::InputChunk) -> bool {
    dgkf_writer::verbatim_ok(c.max_id) && !c.channels.iter().any(|ch| earlier_output(&ch.topic))
}

/// The reader thread: streams the log and sends what it yields in batches (stopping at the
/// first error, or when the filter has gone), then hands the stream back for its statistics.
/// Chunks come only when passing through (the source captures them then).
pub(crate) fn read_loop(
    mut stream: SampleStream,
    tx: std::sync::mpsc::SyncSender<ReadBatch>,
    bar: indicatif::ProgressBar,
    passthrough: bool,
) -> SampleStream {
    let mut out = BatchSender::new(tx);
    // The messages of the last chunk read went through with it.
    let mut chunk_copied = false;
    let mut frames = 0;
    let mut items = 0u64;
    let mut now = Vec::new();
    while let Some(item) = stream.next() {
        items += 1;
        if items.is_multiple_of(4096) {
            bar.set_position(stream.progress_bytes().0);
        }
        let failed = item.is_err();
        match item {
            Ok(dgkf_reader::Item::Raw(mut raw)) => {
                now.extend(
                    stream
                        .take_skipped()
                        .into_iter()
                        .map(|s| Ok(ReadItem::Skipped(s))),
                );
                if passthrough
                    && !(raw.chunked && chunk_copied)
                    && !earlier_output(&raw.channel.topic)
                {
                    // Its own bytes: held in a batch, a range of its chunk would keep the
                    // whole chunk in memory.
                    raw.data.detach();
                    now.push(Ok(ReadItem::Item(dgkf_reader::Item::Raw(raw))));
                }
            }
            Ok(dgkf_reader::Item::Chunk(c)) => {
                // A chunk holding an earlier run's output is copied message by message, without
                // it: this run writes those channels anew.
                chunk_copied = copied_verbatim(&c);
                if passthrough && chunk_copied {
                    now.push(Ok(ReadItem::Item(dgkf_reader::Item::Chunk(c))));
                }
            }
            Ok(item) => {
                if stream.frames().version != frames {
                    frames = stream.frames().version;
                    now.push(Ok(ReadItem::Frames(stream.frames().clone())));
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
