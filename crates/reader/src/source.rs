//! Streaming access to the raw messages of an MCAP file.

use std::borrow::Cow;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use mcap::read::ChannelAccumulator;
use mcap::records::{op, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;

use crate::{ReadError, Result};

/// A chunk that decompresses to more than this is refused (it is held in memory whole); a
/// record longer than the file is corruption (the reader's limit is the file's length).
pub const DECOMPRESSED_CHUNK_LIMIT: u64 = 4 << 30;

/// A message's serialised bytes: its own, or a range of the decompressed chunk it was read
/// from (shared, so reading a chunk copies none of its messages; the chunk's buffer is freed,
/// or reused for the next chunk, when the last of them is dropped). Derefs to the bytes.
#[derive(Clone)]
pub struct Payload(PayloadBytes);

#[derive(Clone)]
enum PayloadBytes {
    Owned(Vec<u8>),
    InChunk {
        chunk: Arc<Vec<u8>>,
        start: usize,
        end: usize,
    },
}

impl Payload {
    /// Bytes `start..end` of a chunk's decompressed records.
    fn in_chunk(chunk: &Arc<Vec<u8>>, start: usize, end: usize) -> Self {
        debug_assert!(start <= end && end <= chunk.len());
        Payload(PayloadBytes::InChunk {
            chunk: Arc::clone(chunk),
            start,
            end,
        })
    }

    /// Makes the bytes its own, letting go of the chunk they were read from (for a message
    /// kept longer than its chunk is read: held, it would keep the whole chunk in memory).
    pub fn detach(&mut self) {
        if let PayloadBytes::InChunk { .. } = self.0 {
            self.0 = PayloadBytes::Owned(self.to_vec());
        }
    }
}

impl From<Vec<u8>> for Payload {
    fn from(bytes: Vec<u8>) -> Self {
        Payload(PayloadBytes::Owned(bytes))
    }
}

impl std::ops::Deref for Payload {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match &self.0 {
            PayloadBytes::Owned(v) => v,
            PayloadBytes::InChunk { chunk, start, end } => &chunk[*start..*end],
        }
    }
}

impl std::fmt::Debug for Payload {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        <[u8] as std::fmt::Debug>::fmt(self, f)
    }
}

/// One message as stored, with its channel.
#[derive(Clone, Debug)]
pub struct RawMessage {
    /// The channel (topic, schema, encoding).
    pub channel: Arc<mcap::Channel<'static>>,
    /// MCAP sequence number.
    pub sequence: u32,
    /// MCAP log time, ns.
    pub log_time_ns: u64,
    /// MCAP publish time, ns.
    pub publish_time_ns: u64,
    /// The serialised message.
    pub data: Payload,
    /// It was read from a chunk (the one last yielded as [`SourceItem::Chunk`], when chunks
    /// are captured), not from a message record outside chunks.
    pub chunked: bool,
}

/// A chunk record of the input, kept as it is (still compressed) for verbatim pass-through,
/// with what a writer needs to index and declare it.
#[derive(Clone, Debug)]
pub struct InputChunk {
    /// The whole record: opcode, length and body, as read.
    pub record: Vec<u8>,
    /// Earliest message log time, ns (from the chunk header).
    pub message_start_time: u64,
    /// Latest message log time, ns (from the chunk header).
    pub message_end_time: u64,
    /// Length of its records decompressed, bytes.
    pub uncompressed_size: u64,
    /// Length of its records as stored, bytes.
    pub compressed_size: u64,
    /// Its compression ("", "zstd" or "lz4").
    pub compression: String,
    /// Per channel id, (log time ns, offset in the decompressed records) of each message.
    pub index: BTreeMap<u16, Vec<(u64, u64)>>,
    /// Every channel the chunk defines or has messages on (with its schema).
    pub channels: Vec<Arc<mcap::Channel<'static>>>,
    /// Every schema the chunk defines.
    pub schemas: Vec<Arc<mcap::Schema<'static>>>,
    /// The largest channel or schema id the chunk defines or uses.
    pub max_id: u16,
    /// Its messages were not read (nor the chunk decompressed): every channel it has
    /// messages on is one the reader was told it may pass over
    /// ([`McapSource::pass_over_chunks`]). Its index, channels and schemas come from the
    /// message index records after it and the summary, and its message count is the index's.
    pub passed_over: bool,
}

/// Decides whether a chunk may be passed over unread (see [`McapSource::pass_over_chunks`]).
pub type PassOver = Box<dyn Fn(&InputChunk) -> bool + Send>;

/// What [`McapSource::next_item`] yields.
#[derive(Clone, Debug)]
pub enum SourceItem {
    /// A message, in file order.
    Message(RawMessage),
    /// A chunk, just before its messages (only when chunks are captured).
    Chunk(Box<InputChunk>),
}

/// Opens `path` unless it is a FIFO, a socket or a device: opening a FIFO blocks until a
/// writer comes, and an MCAP is read with seeks anyway.
pub(crate) fn open_regular(path: &Path) -> std::io::Result<File> {
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir()) {
        return Err(std::io::Error::other("is not a regular file"));
    }
    File::open(path)
}

/// A pipe, a socket or a device (`/dev/stdin` from a pipe): an MCAP is read with seeks
/// (summary, chunk indexes), so it must be a file.
fn not_a_file(path: PathBuf) -> ReadError {
    ReadError::Io {
        path,
        source: std::io::Error::other(
            "is not a regular file (a pipe or a device); save the log to a file first",
        ),
    }
}

/// A file that counts the bytes read from it (for progress), and hashes them when asked to
/// ([`McapSource::hash_input`]).
struct Counted {
    file: File,
    read: Arc<AtomicU64>,
    /// The SHA-256 of every byte read so far, in file order.
    hasher: Option<sha2::Sha256>,
}

impl std::io::Read for Counted {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = std::io::Read::read(&mut self.file, buf)?;
        self.read.fetch_add(n as u64, Ordering::Relaxed);
        if let Some(h) = self.hasher.as_mut() {
            sha2::Digest::update(h, &buf[..n]);
        }
        Ok(n)
    }
}

/// An MCAP file read front to back, one record at a time; a chunk's CRC is checked before
/// any of its messages is used.
pub struct McapSource {
    path: PathBuf,
    file: BufReader<Counted>,
    reader: LinearReader,
    /// What is read, and what reading it needs (disjoint from the reader, which holds the
    /// record being read).
    rec: Records,
    /// The summary section's records, read once at open (None: none readable).
    summary: Option<Arc<[Record<'static>]>>,
    /// File offset of the next record the reader yields.
    offset: u64,
    capture_chunks: bool,
    past_data_end: bool,
    failed: bool,
    read: Arc<AtomicU64>,
    len: u64,
    /// Chunks that overlap in log time: read through the summary's chunk indexes instead.
    merge: Option<Merge>,
    /// Chunks overlap, but the file also has messages outside chunks: not merged.
    merge_refused: bool,
}

/// How [`McapSource`] reads a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReadOrder {
    /// Front to back (its chunks do not overlap in log time, or it has no chunk index).
    FileOrder,
    /// Its overlapping chunks merged by log time through the chunk indexes.
    Merged,
    /// Front to back although its chunks overlap: it also has messages outside chunks.
    LooseMessages,
}

/// Chunks whose log times overlap by more than this (a reorder window's worth) are read in
/// log-time order through the summary's chunk indexes ([`Merge`]).
pub const MERGE_OVERLAP_NS: u64 = 2_000_000_000;

/// Reading a file whose chunks overlap in log time (records grouped by topic, or chunks
/// written by several writers): chunks are loaded in order of their first log time, and
/// their messages merged by log time — a chunk is loaded once the messages held reach its
/// first log time, so only the chunks that overlap are in memory at once.
struct Merge {
    file: File,
    /// The chunk indexes by first log time (then file offset).
    order: Vec<mcap::records::ChunkIndex>,
    next: usize,
    /// The loaded messages, by (log time, load order).
    heap: std::collections::BinaryHeap<std::cmp::Reverse<ByLogTime>>,
    arrival: u64,
}

/// A message keyed for [`Merge`]'s heap.
struct ByLogTime(u64, u64, RawMessage);

impl PartialEq for ByLogTime {
    fn eq(&self, other: &Self) -> bool {
        (self.0, self.1) == (other.0, other.1)
    }
}
impl Eq for ByLogTime {}
impl PartialOrd for ByLogTime {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for ByLogTime {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.0, self.1).cmp(&(other.0, other.1))
    }
}

/// The summary section's records (None: no summary, or one that cannot be read: the file is
/// then read front to back and any problem reported there).
pub(crate) fn summary_records(path: &Path) -> Option<Vec<Record<'static>>> {
    use std::io::{Read, Seek, SeekFrom};
    // Footer: opcode, length, summary start, summary offset start, CRC; then the magic.
    const FOOTER: u64 = 1 + 8 + 8 + 8 + 4;
    let mut f = open_regular(path).ok()?;
    let len = f.metadata().ok()?.len();
    let tail = FOOTER + mcap::MAGIC.len() as u64;
    if len < tail + mcap::MAGIC.len() as u64 {
        return None;
    }
    let mut end = vec![0u8; tail as usize];
    f.seek(SeekFrom::Start(len - tail)).ok()?;
    f.read_exact(&mut end).ok()?;
    if end[0] != mcap::records::op::FOOTER || end[FOOTER as usize..] != mcap::MAGIC[..] {
        return None;
    }
    let summary_start = u64::from_le_bytes(end[9..17].try_into().ok()?);
    let summary_len = (len - tail).checked_sub(summary_start)?;
    if summary_start == 0 || summary_len > 64 << 20 {
        return None;
    }
    let mut summary = vec![0u8; summary_len as usize];
    f.seek(SeekFrom::Start(summary_start)).ok()?;
    f.read_exact(&mut summary).ok()?;
    framed_records(&summary)
        .map(|r| {
            let (_, op, body) = r.ok()?;
            Some(mcap::parse_record(op, body).ok()?.into_owned())
        })
        .collect()
}

/// Adds the schemas and channels `records` (a summary's) define to `channels`, for chunks
/// that use definitions made elsewhere; conflicting ones are the chunks' to report, when they
/// are read.
fn add_definitions(channels: &mut ChannelAccumulator<'static>, records: &[Record<'static>]) {
    for r in records {
        let _ = match r {
            Record::Schema { header, data } => channels.add_schema(header.clone(), data.clone()),
            Record::Channel(c) => channels.add_channel(c.clone()),
            _ => Ok(()),
        };
    }
}

/// Has the data section message records outside chunks (record headers read, bodies
/// skipped)? A file that cannot be walked so counts as having them.
fn has_loose_messages(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = open_regular(path) else {
        return true;
    };
    let mut at = mcap::MAGIC.len() as u64;
    let mut header = [0u8; 9];
    loop {
        if f.seek(SeekFrom::Start(at)).is_err() || f.read_exact(&mut header).is_err() {
            return true;
        }
        let len = u64::from_le_bytes(header[1..9].try_into().expect("8 bytes"));
        match header[0] {
            mcap::records::op::MESSAGE => return true,
            mcap::records::op::DATA_END | mcap::records::op::FOOTER => return false,
            _ => at = at.saturating_add(9).saturating_add(len),
        }
    }
}

impl Merge {
    /// The merge for `path` when its summary has chunk indexes that overlap by more than
    /// [`MERGE_OVERLAP_NS`] (in file order), with the summary's schemas and channels added
    /// to `channels` (a chunk may use those another chunk defines).
    fn plan(
        path: &Path,
        records: &[Record<'static>],
        channels: &mut ChannelAccumulator<'static>,
        refused: &mut bool,
    ) -> Option<Merge> {
        let mut chunks: Vec<mcap::records::ChunkIndex> = records
            .iter()
            .filter_map(|r| match r {
                Record::ChunkIndex(c) => Some(c.clone()),
                _ => None,
            })
            .collect();
        chunks.sort_by_key(|c| c.chunk_start_offset);
        let mut latest_end = 0u64;
        let overlapping = chunks.iter().any(|c| {
            let late = c.message_start_time.saturating_add(MERGE_OVERLAP_NS) < latest_end;
            latest_end = latest_end.max(c.message_end_time);
            late
        });
        if !overlapping {
            return None;
        }
        if has_loose_messages(path) {
            *refused = true;
            return None;
        }
        add_definitions(channels, records);
        chunks.sort_by_key(|c| (c.message_start_time, c.chunk_start_offset));
        Some(Merge {
            file: open_regular(path).ok()?,
            order: chunks,
            next: 0,
            heap: Default::default(),
            arrival: 0,
        })
    }
}

impl McapSource {
    /// Opens `path`.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        // A FIFO is refused before it is opened: opening one blocks until a writer comes.
        if std::fs::metadata(&path).is_ok_and(|m| !m.is_file() && !m.is_dir()) {
            return Err(not_a_file(path));
        }
        let file = File::open(&path).map_err(|source| ReadError::Io {
            path: path.clone(),
            source,
        })?;
        let meta = file.metadata().map_err(|source| ReadError::Io {
            path: path.clone(),
            source,
        })?;
        if meta.is_dir() {
            return Err(ReadError::Io {
                path,
                source: std::io::Error::other("is a directory"),
            });
        }
        if !meta.is_file() {
            return Err(not_a_file(path));
        }
        if meta.len() == 0 {
            return Err(ReadError::Io {
                path,
                source: std::io::Error::other("file is empty"),
            });
        }
        // A clear message for files that are not MCAP at all (before the parser's own).
        let mut magic = [0u8; 8];
        let n = std::io::Read::read(&mut (&file), &mut magic).map_err(|source| ReadError::Io {
            path: path.clone(),
            source,
        })?;
        if magic[..n] != mcap::MAGIC[..n] || n < mcap::MAGIC.len() {
            return Err(ReadError::Io {
                path,
                source: std::io::Error::other(
                    "not an MCAP file (it does not start with the MCAP magic bytes)",
                ),
            });
        }
        let mut file = file;
        std::io::Seek::rewind(&mut file).map_err(|source| ReadError::Io {
            path: path.clone(),
            source,
        })?;
        let options = LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_record_length_limit(usize::try_from(meta.len()).unwrap_or(usize::MAX));
        let read = Arc::new(AtomicU64::new(0));
        let decompressor = zstd::bulk::Decompressor::new().map_err(|source| ReadError::Io {
            path: path.clone(),
            source,
        })?;
        Ok(McapSource {
            path,
            file: BufReader::with_capacity(
                1 << 16,
                Counted {
                    file,
                    read: Arc::clone(&read),
                    hasher: None,
                },
            ),
            reader: LinearReader::new_with_options(options),
            rec: Records {
                channels: ChannelAccumulator::default(),
                decompressor,
                chunk_buf: None,
                pending: VecDeque::new(),
                out: VecDeque::new(),
                chunk_indexes: BTreeMap::new(),
                summary_channels: ChannelAccumulator::default(),
                summary_max_id: 0,
                pass_over: None,
                passing: None,
                summary: None,
            },
            summary: None,
            offset: mcap::MAGIC.len() as u64,
            capture_chunks: false,
            past_data_end: false,
            failed: false,
            read,
            len: meta.len(),
            merge: None,
            merge_refused: false,
        })
        .map(|mut s: McapSource| {
            s.summary = summary_records(&s.path).map(Arc::from);
            if let Some(records) = s.summary.clone() {
                s.merge = Merge::plan(&s.path, &records, &mut s.rec.channels, &mut s.merge_refused);
                let rec = &mut s.rec;
                rec.summary = Some(Arc::clone(&records));
                for r in records.iter() {
                    // A summary that defines an id twice is not used to pass chunks over.
                    let added = match r {
                        Record::Schema { header, data } => {
                            rec.summary_max_id = rec.summary_max_id.max(header.id);
                            rec.summary_channels
                                .add_schema(header.clone(), data.clone())
                                .map(|_| ())
                        }
                        Record::Channel(c) => {
                            rec.summary_max_id = rec.summary_max_id.max(c.id).max(c.schema_id);
                            rec.summary_channels.add_channel(c.clone()).map(|_| ())
                        }
                        Record::ChunkIndex(c) => {
                            rec.chunk_indexes.insert(c.chunk_start_offset, c.clone());
                            Ok(())
                        }
                        _ => Ok(()),
                    };
                    if added.is_err() {
                        rec.chunk_indexes.clear();
                        break;
                    }
                }
            }
            s
        })
    }

    /// The summary section's records, when the file has a readable one.
    pub fn summary(&self) -> Option<&[Record<'static>]> {
        self.summary.as_deref()
    }

    /// Lets chunks be passed over without being decompressed or read (when chunks are
    /// captured, and the file is read front to back): a chunk the summary indexes, whose
    /// channels the summary defines, is handed to `may` as an [`InputChunk`] with an empty
    /// `record` and `index`; if `may` says yes, it is yielded [`InputChunk::passed_over`],
    /// its index taken from the message index records after it, and none of its messages is
    /// read. (Its CRC is then not checked: it is copied as it is.) If those records do not
    /// index every channel the summary says it has, it is read after all.
    pub fn pass_over_chunks(&mut self, may: PassOver) {
        self.rec.pass_over = Some(may);
    }

    /// How the file is read.
    pub fn read_order(&self) -> ReadOrder {
        match (self.merge.is_some(), self.merge_refused) {
            (true, _) => ReadOrder::Merged,
            (false, true) => ReadOrder::LooseMessages,
            (false, false) => ReadOrder::FileOrder,
        }
    }

    /// The next message in log-time order of a file whose chunks overlap ([`Merge`]).
    fn next_merged(&mut self) -> Option<Result<SourceItem>> {
        loop {
            let merge = self.merge.as_mut()?;
            let held = merge.heap.peek().map(|m| m.0 .0);
            let due = merge
                .order
                .get(merge.next)
                .filter(|c| held.is_none_or(|t| c.message_start_time <= t))
                .cloned();
            let Some(chunk) = due else {
                return merge
                    .heap
                    .pop()
                    .map(|std::cmp::Reverse(ByLogTime(_, _, m))| Ok(SourceItem::Message(m)));
            };
            merge.next += 1;
            if let Err(e) = self.load_chunk(&chunk) {
                return Some(Err(e));
            }
        }
    }

    /// Reads, checks and decompresses one chunk (by its index) into the merge's heap.
    fn load_chunk(&mut self, chunk: &mcap::records::ChunkIndex) -> Result<()> {
        use std::io::{Read, Seek, SeekFrom};
        let at = chunk.chunk_start_offset;
        let io = |path: &Path, e: std::io::Error| {
            ReadError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::new(
                e.kind(),
                format!("the chunk the summary's chunk index puts at offset {at} ({} bytes) cannot be read ({e}): the index is corrupt; re-index the file (mcap recover)", chunk.chunk_length),
            ),
        }
        };
        let merge = self.merge.as_mut().expect("merging");
        let mut record = vec![
            0u8;
            usize::try_from(chunk.chunk_length)
                .unwrap_or(usize::MAX)
                .min(self.len as usize)
        ];
        merge
            .file
            .seek(SeekFrom::Start(chunk.chunk_start_offset))
            .and_then(|_| merge.file.read_exact(&mut record))
            .map_err(|e| io(&self.path, e))?;
        self.read.fetch_add(record.len() as u64, Ordering::Relaxed);
        let parsed = (|| {
            let (_, op, body) = framed_records(&record)
                .next()
                .ok_or(McapError::UnexpectedEof)??;
            match mcap::parse_record(op, body)? {
                Record::Chunk { header, .. }
                    if (header.message_start_time, header.message_end_time)
                        != (chunk.message_start_time, chunk.message_end_time) =>
                {
                    Err(McapError::BadIndex)
                }
                Record::Chunk { header, data } => {
                    self.rec.chunk(body, header, &data, false).map(|_| ())
                }
                _ => Err(McapError::BadIndex),
            }
        })();
        if let Err(cause) = parsed {
            return match self.fail(cause) {
                Some(Err(e)) => Err(e),
                _ => Ok(()),
            };
        }
        let merge = self.merge.as_mut().expect("merging");
        for mut m in self.rec.pending.drain(..) {
            // Held in the heap until its time comes: its own bytes, so that a chunk's buffer
            // is not kept whole for its latest message (and is reused for the next chunk).
            m.data.detach();
            merge.arrival += 1;
            merge.heap.push(std::cmp::Reverse(ByLogTime(
                m.log_time_ns,
                merge.arrival,
                m,
            )));
        }
        Ok(())
    }

    /// Also yield each chunk record as read ([`SourceItem::Chunk`]), for verbatim
    /// pass-through.
    pub fn capture_chunks(&mut self, on: bool) {
        self.capture_chunks = on;
    }

    /// Bytes read from the file so far and its length (for progress).
    pub fn progress_bytes(&self) -> (u64, u64) {
        (self.read.load(Ordering::Relaxed), self.len)
    }

    /// Hashes the file's bytes as they are read, for [`Self::input_sha256`] (the file is then
    /// not read a second time to hash it). Only before anything is read.
    pub fn hash_input(&mut self) {
        if self.read.load(Ordering::Relaxed) == 0 {
            self.file.get_mut().hasher = Some(sha2::Sha256::default());
        }
    }

    /// The SHA-256 of the whole file, when [`Self::hash_input`] was asked for and reading has
    /// gone front to back through every byte of it (None otherwise: a file read through its
    /// chunk indexes, or one read only in part).
    pub fn input_sha256(&self) -> Option<[u8; 32]> {
        let h = self.file.get_ref().hasher.as_ref()?;
        (self.merge.is_none() && self.read.load(Ordering::Relaxed) == self.len)
            .then(|| sha2::Digest::finalize(h.clone()).into())
    }

    /// The file being read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn fail(&mut self, cause: McapError) -> Option<Result<SourceItem>> {
        self.failed = true;
        self.rec.pending.clear();
        self.rec.out.clear();
        self.rec.passing = None;
        if let McapError::ChunkTooLarge(bytes) = cause {
            return Some(Err(ReadError::ChunkTooLarge {
                path: self.path.clone(),
                mb: bytes >> 20,
                limit_mb: DECOMPRESSED_CHUNK_LIMIT >> 20,
            }));
        }
        Some(Err(ReadError::Mcap {
            path: self.path.clone(),
            detail: crate::one_line(&cause),
            cause,
        }))
    }

    /// The next message, or chunk when chunks are captured, in file order.
    pub fn next_item(&mut self) -> Option<Result<SourceItem>> {
        if self.failed {
            return None;
        }
        if self.merge.is_some() {
            return self.next_merged();
        }
        loop {
            if let Some(item) = self.rec.out.pop_front() {
                return Some(Ok(item));
            }
            let Some(event) = self.reader.next_event() else {
                // The file ends after a chunk being passed over (its summary cut off).
                if self.rec.passing.is_some() {
                    if let Err(e) = self.rec.settle_passing(self.capture_chunks) {
                        return self.fail(e);
                    }
                    continue;
                }
                return None;
            };
            let event = match event {
                Ok(event) => event,
                Err(e) => return self.fail(e),
            };
            let (opcode, body) = match event {
                LinearReadEvent::ReadRequest(need) => match self.fill(need) {
                    Ok(()) => continue,
                    Err(e) => return self.fail(e),
                },
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            let at = self.offset;
            self.offset = at.saturating_add(9).saturating_add(body.len() as u64);
            if let Some(passing) = self.rec.passing.as_mut() {
                if opcode == op::MESSAGE_INDEX {
                    match mcap::parse_record(opcode, body) {
                        Ok(Record::MessageIndex(mi)) => {
                            passing.index.insert(
                                mi.channel_id,
                                mi.records.iter().map(|e| (e.log_time, e.offset)).collect(),
                            );
                            continue;
                        }
                        Ok(_) => {}
                        Err(e) => return self.fail(e),
                    }
                }
                // The chunk's message indexes have all come: it goes out before this record.
                if let Err(e) = self.rec.settle_passing(self.capture_chunks) {
                    return self.fail(e);
                }
            }
            let done = match opcode {
                // The summary repeats schemas and channels: not re-checked.
                op::DATA_END => {
                    self.past_data_end = true;
                    Ok(None)
                }
                _ if self.past_data_end => Ok(None),
                op::CHUNK => match self.rec.chunk_to_pass_over(at, body) {
                    Ok(Some(chunk)) => {
                        self.rec.passing = Some(chunk);
                        Ok(None)
                    }
                    Ok(None) => self.rec.record(opcode, body, self.capture_chunks),
                    Err(e) => Err(e),
                },
                _ => self.rec.record(opcode, body, self.capture_chunks),
            };
            match done {
                Ok(item) => self.rec.queue(item),
                Err(e) => return self.fail(e),
            }
        }
    }

    /// Reads what the reader asks for from the file (`need` bytes at most).
    fn fill(&mut self, need: usize) -> std::result::Result<(), McapError> {
        // `Read` says retry on `Interrupted`; zero bytes would mean EOF.
        let n = loop {
            match std::io::Read::read(&mut self.file, self.reader.insert(need)) {
                Ok(n) => break n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(McapError::Io(e)),
            }
        };
        self.reader.notify_read(n);
        Ok(())
    }
}

/// What reading a record needs and yields (all of the source but the reader, which holds
/// the record being read).
struct Records {
    channels: ChannelAccumulator<'static>,
    decompressor: zstd::bulk::Decompressor<'static>,
    /// The decompressed records of the chunk read last, which its messages share.
    chunk_buf: Option<Arc<Vec<u8>>>,
    /// Messages of the chunk being read, in file order (until queued in `out`).
    pending: VecDeque<RawMessage>,
    /// What the source yields next, in order: each chunk (when captured) before its messages.
    out: VecDeque<SourceItem>,
    /// The summary's chunk indexes by chunk offset.
    chunk_indexes: BTreeMap<u64, mcap::records::ChunkIndex>,
    /// The summary's schemas and channels.
    summary_channels: ChannelAccumulator<'static>,
    /// The largest channel or schema id the summary defines.
    summary_max_id: u16,
    pass_over: Option<PassOver>,
    /// A chunk being passed over, collecting the message index records that follow it.
    passing: Option<Box<InputChunk>>,
    /// The summary's records, its schemas and channels to be taken on (once) when a chunk
    /// is passed over: it may define channels that later chunks use.
    summary: Option<Arc<[Record<'static>]>>,
}

impl Records {
    /// One record of the data section (`body` its body): schemas and channels are added, a
    /// message is returned, a chunk is checked and its messages queued (the chunk itself is
    /// returned when `capture`); other records are passed over.
    fn record(
        &mut self,
        opcode: u8,
        body: &[u8],
        capture: bool,
    ) -> std::result::Result<Option<SourceItem>, McapError> {
        match mcap::parse_record(opcode, body)? {
            Record::Schema { header, data } => self
                .channels
                .add_schema(header, Cow::Owned(data.into_owned()))
                .map(|_| None),
            Record::Channel(c) => self.channels.add_channel(c).map(|_| None),
            Record::Message { header, data } => match self.channels.get(header.channel_id) {
                Some(channel) => Ok(Some(SourceItem::Message(RawMessage {
                    channel,
                    sequence: header.sequence,
                    log_time_ns: header.log_time,
                    publish_time_ns: header.publish_time,
                    data: Payload::from(data.into_owned()),
                    chunked: false,
                }))),
                None => Err(McapError::UnknownChannel(
                    header.sequence,
                    header.channel_id,
                )),
            },
            Record::Chunk { header, data } => Ok(self
                .chunk(body, header, &data, capture)?
                .map(SourceItem::Chunk)),
            _ => Ok(None),
        }
    }

    /// Decompresses and checks one chunk, queues its messages, and returns the chunk as it is
    /// when `capture`.
    /// `body` is the whole record body, `data` its compressed records.
    fn chunk(
        &mut self,
        body: &[u8],
        header: mcap::records::ChunkHeader,
        data: &[u8],
        capture: bool,
    ) -> std::result::Result<Option<Box<InputChunk>>, McapError> {
        // The last chunk's buffer again, unless a message of it is still held.
        let mut buf = match self.chunk_buf.take().map(Arc::try_unwrap) {
            Some(Ok(buf)) => buf,
            _ => Vec::new(),
        };
        decompressed(&mut self.decompressor, &mut buf, &header, data)?;
        let records = Arc::new(buf);
        let contents =
            ChunkContents::read(&records, capture, &mut self.channels, &mut self.pending)?;
        self.chunk_buf = Some(records);
        if !capture {
            return Ok(None);
        }
        Ok(Some(contents.into_chunk(body, header, &self.channels)))
    }

    /// The chunk at file offset `at` (`body` its record body) as one to pass over, when the
    /// summary indexes it with what it holds, every channel it has messages on is in the
    /// summary, and [`McapSource::pass_over_chunks`]'s test says yes; its index is still to
    /// come.
    fn chunk_to_pass_over(
        &mut self,
        at: u64,
        body: &[u8],
    ) -> std::result::Result<Option<Box<InputChunk>>, McapError> {
        let (Some(may), Some(ci)) = (&self.pass_over, self.chunk_indexes.get(&at)) else {
            return Ok(None);
        };
        let Record::Chunk { header, .. } = mcap::parse_record(op::CHUNK, body)? else {
            return Ok(None);
        };
        let indexed = (
            ci.chunk_length,
            ci.message_start_time,
            ci.message_end_time,
            ci.compressed_size,
            ci.uncompressed_size,
            ci.compression.as_str(),
        ) == (
            9 + body.len() as u64,
            header.message_start_time,
            header.message_end_time,
            header.compressed_size,
            header.uncompressed_size,
            header.compression.as_str(),
        );
        let channels: Option<Vec<_>> = ci
            .message_index_offsets
            .keys()
            .map(|&id| self.summary_channels.get(id))
            .collect();
        let Some(channels) = channels.filter(|c| indexed && !c.is_empty()) else {
            return Ok(None);
        };
        let mut schemas: Vec<Arc<mcap::Schema<'static>>> = Vec::new();
        for s in channels.iter().filter_map(|c| c.schema.clone()) {
            if !schemas.iter().any(|k| k.id == s.id) {
                schemas.push(s);
            }
        }
        let mut chunk = Box::new(InputChunk {
            record: Vec::new(),
            message_start_time: header.message_start_time,
            message_end_time: header.message_end_time,
            uncompressed_size: header.uncompressed_size,
            compressed_size: header.compressed_size,
            compression: header.compression,
            index: BTreeMap::new(),
            channels,
            schemas,
            // The summary's: a definition inside the chunk (not read) is within it.
            max_id: self.summary_max_id,
            passed_over: true,
        });
        if !may(&chunk) {
            return Ok(None);
        }
        if let Some(records) = self.summary.take() {
            add_definitions(&mut self.channels, &records);
        }
        // Kept also when not captured: if its message indexes turn out incomplete it is read.
        chunk.record = Vec::with_capacity(9 + body.len());
        chunk.record.push(op::CHUNK);
        chunk
            .record
            .extend_from_slice(&(body.len() as u64).to_le_bytes());
        chunk.record.extend_from_slice(body);
        Ok(Some(chunk))
    }

    /// The chunk being passed over, its message index records read: queued as it is when
    /// they index every channel the summary says it has (an empty index: no message there,
    /// as older writers wrote), else read after all (`capture`: yielded before its messages).
    fn settle_passing(&mut self, capture: bool) -> std::result::Result<(), McapError> {
        let Some(mut chunk) = self.passing.take() else {
            return Ok(());
        };
        let indexed = chunk.index.len() == chunk.channels.len()
            && chunk
                .channels
                .iter()
                .all(|c| chunk.index.contains_key(&c.id));
        if indexed {
            if !capture {
                // Yielded only to be counted.
                chunk.record = Vec::new();
            }
            self.out.push_back(SourceItem::Chunk(chunk));
            return Ok(());
        }
        let body = &chunk.record[9..];
        let Record::Chunk { header, data } = mcap::parse_record(op::CHUNK, body)? else {
            return Err(McapError::BadIndex);
        };
        let read = self.chunk(body, header, &data, capture)?;
        self.queue(read.map(SourceItem::Chunk));
        Ok(())
    }

    /// Queues what a record gave (a chunk, or a message outside chunks) with the messages of
    /// the chunk just read, in file order: the chunk first.
    fn queue(&mut self, item: Option<SourceItem>) {
        match item {
            Some(SourceItem::Message(m)) => {
                self.out
                    .extend(self.pending.drain(..).map(SourceItem::Message));
                self.out.push_back(SourceItem::Message(m));
            }
            chunk => {
                self.out.extend(chunk);
                self.out
                    .extend(self.pending.drain(..).map(SourceItem::Message));
            }
        }
    }
}

/// A chunk's records, decompressed (or copied, when stored uncompressed) into `buf` and
/// checked against the chunk header's size and CRC.
fn decompressed(
    decompressor: &mut zstd::bulk::Decompressor<'static>,
    buf: &mut Vec<u8>,
    header: &mcap::records::ChunkHeader,
    data: &[u8],
) -> std::result::Result<(), McapError> {
    let size = header.uncompressed_size;
    if size > DECOMPRESSED_CHUNK_LIMIT {
        return Err(McapError::ChunkTooLarge(size));
    }
    let size = size as usize;
    buf.clear();
    match header.compression.as_str() {
        "" => buf.extend_from_slice(data),
        "zstd" => {
            buf.reserve(size);
            decompressor
                .decompress_to_buffer(data, &mut *buf)
                .map_err(|e| McapError::DecompressionError(e.to_string()))?;
        }
        "lz4" => {
            let decoder = lz4::Decoder::new(data)
                .map_err(|e| McapError::DecompressionError(e.to_string()))?;
            std::io::Read::read_to_end(&mut std::io::Read::take(decoder, size as u64 + 1), buf)
                .map_err(|e| McapError::DecompressionError(e.to_string()))?;
        }
        other => return Err(McapError::UnsupportedCompression(other.to_string())),
    };
    if buf.len() != size {
        return Err(McapError::DecompressionError(format!(
            "chunk decompressed to {} bytes, its header says {size}",
            buf.len()
        )));
    }
    if header.uncompressed_crc != 0 {
        let calculated = crc32fast::hash(buf);
        if calculated != header.uncompressed_crc {
            return Err(McapError::BadChunkCrc {
                saved: header.uncompressed_crc,
                calculated,
            });
        }
    }
    Ok(())
}

/// What a chunk defines and indexes, as a writer needs it to copy the chunk through (the
/// index, the channels and the schemas are collected only when capturing).
struct ChunkContents {
    index: BTreeMap<u16, Vec<(u64, u64)>>,
    channel_ids: BTreeSet<u16>,
    schemas: Vec<Arc<mcap::Schema<'static>>>,
    max_id: u16,
}

impl ChunkContents {
    /// Walks a chunk's decompressed records: adds its schemas and channels and queues its
    /// messages.
    fn read(
        records: &Arc<Vec<u8>>,
        capture: bool,
        channels: &mut ChannelAccumulator<'static>,
        pending: &mut VecDeque<RawMessage>,
    ) -> std::result::Result<Self, McapError> {
        let mut index: BTreeMap<u16, Vec<(u64, u64)>> = BTreeMap::new();
        let mut channel_ids = BTreeSet::new();
        let mut schemas = Vec::new();
        let mut max_id = 0u16;
        for record in framed_records(records) {
            let (at, op, body) = record?;
            match mcap::parse_record(op, body)? {
                Record::Schema { header, data } => {
                    max_id = max_id.max(header.id);
                    if capture {
                        schemas.push(Arc::new(mcap::Schema {
                            id: header.id,
                            name: header.name.clone(),
                            encoding: header.encoding.clone(),
                            data: Cow::Owned(data.to_vec()),
                        }));
                    }
                    channels.add_schema_from_slice(header, &data)?;
                }
                Record::Channel(c) => {
                    max_id = max_id.max(c.id).max(c.schema_id);
                    channel_ids.insert(c.id);
                    channels.add_channel(c)?;
                }
                Record::Message { header, data } => {
                    let Some(channel) = channels.get(header.channel_id) else {
                        return Err(McapError::UnknownChannel(
                            header.sequence,
                            header.channel_id,
                        ));
                    };
                    if capture {
                        max_id = max_id
                            .max(channel.id)
                            .max(channel.schema.as_ref().map_or(0, |s| s.id));
                        channel_ids.insert(channel.id);
                        index
                            .entry(channel.id)
                            .or_default()
                            .push((header.log_time, at as u64));
                    }
                    // A message record's body: channel id (2), sequence (4), log and publish
                    // times (8 each), then its data to the end.
                    let end = at + 9 + body.len();
                    let start = end - data.len();
                    pending.push_back(RawMessage {
                        channel,
                        sequence: header.sequence,
                        log_time_ns: header.log_time,
                        publish_time_ns: header.publish_time,
                        data: Payload::in_chunk(records, start, end),
                        chunked: true,
                    });
                }
                _ => {}
            }
        }
        Ok(ChunkContents {
            index,
            channel_ids,
            schemas,
            max_id,
        })
    }

    /// The chunk record as read (`body` its body), with its contents.
    fn into_chunk(
        self,
        body: &[u8],
        header: mcap::records::ChunkHeader,
        channels: &ChannelAccumulator<'static>,
    ) -> Box<InputChunk> {
        let ChunkContents {
            index,
            channel_ids,
            schemas,
            max_id,
        } = self;
        let mut record = Vec::with_capacity(9 + body.len());
        record.push(op::CHUNK);
        record.extend_from_slice(&(body.len() as u64).to_le_bytes());
        record.extend_from_slice(body);
        Box::new(InputChunk {
            compressed_size: header.compressed_size,
            record,
            message_start_time: header.message_start_time,
            message_end_time: header.message_end_time,
            uncompressed_size: header.uncompressed_size,
            compression: header.compression,
            index,
            channels: channel_ids
                .into_iter()
                .filter_map(|id| channels.get(id))
                .collect(),
            schemas,
            max_id,
            passed_over: false,
        })
    }
}

/// The records laid end to end in `buf` (a chunk's decompressed records, a summary section):
/// `(offset, opcode, body)` each; a record cut short is an error, and the last item.
pub(crate) fn framed_records(
    buf: &[u8],
) -> impl Iterator<Item = std::result::Result<(usize, u8, &[u8]), McapError>> {
    let mut at = 0usize;
    std::iter::from_fn(move || {
        if at >= buf.len() {
            return None;
        }
        let rest = &buf[at..];
        let body = rest.get(1..9).and_then(|len| {
            let len = usize::try_from(u64::from_le_bytes(len.try_into().ok()?)).ok()?;
            rest.get(9..9usize.checked_add(len)?)
        });
        let Some(body) = body else {
            at = buf.len();
            return Some(Err(McapError::UnexpectedEoc));
        };
        let item = (at, rest[0], body);
        at += 9 + body.len();
        Some(Ok(item))
    })
}

impl Iterator for McapSource {
    type Item = Result<RawMessage>;

    /// The next message (chunks, if captured, are skipped here).
    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.next_item()? {
                Ok(SourceItem::Message(m)) => return Some(Ok(m)),
                Ok(SourceItem::Chunk(_)) => {}
                Err(e) => return Some(Err(e)),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn framed_records_walk_a_buffer_and_stop_at_a_cut_record() {
        let mut buf = vec![0x0F];
        buf.extend_from_slice(&4u64.to_le_bytes());
        buf.extend_from_slice(&[1, 2, 3, 4]);
        buf.push(0x0C);
        buf.extend_from_slice(&0u64.to_le_bytes());
        let whole: Vec<_> = framed_records(&buf).map(|r| r.unwrap()).collect();
        assert_eq!(
            whole,
            vec![(0, 0x0F, &[1u8, 2, 3, 4][..]), (13, 0x0C, &[][..])]
        );
        // A length running past the end, then a header cut short: one error each, and the end.
        let mut long = buf.clone();
        long.push(0x05);
        long.extend_from_slice(&100u64.to_le_bytes());
        let items: Vec<_> = framed_records(&long).collect();
        assert_eq!(items.len(), 3);
        assert!(matches!(items[2], Err(McapError::UnexpectedEoc)));
        let cut = &buf[..buf.len() - 3];
        let items: Vec<_> = framed_records(cut).collect();
        assert!(items[0].is_ok() && items[1].is_err() && items.len() == 2);
        assert_eq!(framed_records(&u64::MAX.to_le_bytes()).count(), 1);
    }

    /// A file of three chunks: one on `/imu`, one on `/camera` (three messages each), which
    /// also defines `/late`, and one with a message on `/late`.
    fn two_chunks() -> Vec<u8> {
        let mut buf = Vec::new();
        let mut w = mcap::WriteOptions::new()
            .chunk_size(None)
            .create(std::io::Cursor::new(&mut buf))
            .unwrap();
        let raw = w.add_schema("raw", "", b"").unwrap();
        let mut late = 0;
        for (topic, t0) in [("/imu", 0u64), ("/camera", 10)] {
            let ch = w.add_channel(raw, topic, "raw", &BTreeMap::new()).unwrap();
            if topic == "/camera" {
                late = w
                    .add_channel(raw, "/late", "raw", &BTreeMap::new())
                    .unwrap();
            }
            for i in 0..3u64 {
                let header = mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: i as u32,
                    log_time: t0 + i,
                    publish_time: t0 + i,
                };
                w.write_to_known_channel(&header, &[i as u8; 100]).unwrap();
            }
            w.flush().unwrap();
        }
        let header = mcap::records::MessageHeader {
            channel_id: late,
            sequence: 0,
            log_time: 20,
            publish_time: 20,
        };
        w.write_to_known_channel(&header, b"late").unwrap();
        w.finish().unwrap();
        drop(w);
        buf
    }

    /// A chunk's messages are ranges of its decompressed records, not copies; a message held
    /// past its chunk keeps its bytes (the next chunk gets a buffer of its own), and once a
    /// chunk's messages are gone its buffer is reused.
    #[test]
    fn messages_share_their_chunk_and_a_held_one_keeps_its_bytes() {
        let bytes = two_chunks();
        let path = std::env::temp_dir().join(format!("dgkf-payload-{}.mcap", std::process::id()));
        std::fs::write(&path, &bytes).unwrap();
        let chunk_of = |m: &RawMessage| match &m.data.0 {
            PayloadBytes::InChunk { chunk, .. } => Arc::as_ptr(chunk) as usize,
            PayloadBytes::Owned(_) => 0,
        };
        let buffer_of = |m: &RawMessage| match &m.data.0 {
            PayloadBytes::InChunk { chunk, .. } => chunk.as_ptr() as usize,
            PayloadBytes::Owned(_) => 0,
        };
        let mut source = McapSource::open(&path).unwrap();
        let first: Vec<RawMessage> = (&mut source).take(3).map(|m| m.unwrap()).collect();
        assert!(first.iter().all(|m| m.channel.topic == "/imu"));
        for (i, m) in first.iter().enumerate() {
            assert_eq!(&m.data[..], &[i as u8; 100][..]);
        }
        assert!(
            chunk_of(&first[0]) != 0 && first.iter().all(|m| chunk_of(m) == chunk_of(&first[0]))
        );
        // Held while the camera chunk is read: a buffer of its own, the /imu bytes intact.
        let camera = source.next().unwrap().unwrap();
        assert_eq!(camera.channel.topic, "/camera");
        assert_ne!(buffer_of(&camera), buffer_of(&first[0]));
        for (i, m) in first.iter().enumerate() {
            assert_eq!(&m.data[..], &[i as u8; 100][..]);
        }
        // A detached message owns its bytes.
        let mut held = first[1].clone();
        held.data.detach();
        assert_eq!((chunk_of(&held), &held.data[..]), (0, &[1u8; 100][..]));
        // The camera chunk's messages dropped: the /late chunk reuses its buffer.
        let camera_buffer = buffer_of(&camera);
        drop(camera);
        let rest: Vec<RawMessage> = (&mut source).take(2).map(|m| m.unwrap()).collect();
        assert_eq!(rest[0].channel.topic, "/camera");
        drop(rest);
        let late = source.next().unwrap().unwrap();
        assert_eq!(
            (late.channel.topic.as_str(), &late.data[..]),
            ("/late", &b"late"[..])
        );
        assert_eq!(buffer_of(&late), camera_buffer);
        assert!(source.next().is_none());
        std::fs::remove_file(&path).unwrap();
    }

    /// The SHA-256 hashed while reading is the file's when it was read whole (chunks passed
    /// over or not), and none before it has been read or when it was not asked for.
    #[test]
    fn the_input_is_hashed_as_it_is_read() {
        let bytes = two_chunks();
        let path = std::env::temp_dir().join(format!("dgkf-hash-{}.mcap", std::process::id()));
        std::fs::write(&path, &bytes).unwrap();
        let whole: [u8; 32] =
            sha2::Digest::finalize(sha2::Digest::chain_update(sha2::Sha256::default(), &bytes))
                .into();
        for pass_over in [false, true] {
            let mut source = McapSource::open(&path).unwrap();
            source.capture_chunks(true);
            if pass_over {
                source.pass_over_chunks(Box::new(|_| true));
            }
            source.hash_input();
            assert_eq!(source.input_sha256(), None, "nothing read yet");
            while let Some(item) = source.next_item() {
                item.unwrap();
            }
            assert_eq!(source.input_sha256(), Some(whole), "pass over {pass_over}");
        }
        let mut unhashed = McapSource::open(&path).unwrap();
        while unhashed.next_item().is_some() {}
        assert_eq!(unhashed.input_sha256(), None);
        std::fs::remove_file(&path).unwrap();
    }

    /// Reads `bytes` with chunks captured and `/camera`'s chunk allowed to be passed over:
    /// per item, a chunk's (topic, passed over, index length) or a message's topic.
    fn items(bytes: &[u8]) -> Vec<String> {
        items_captured(bytes, true)
    }

    /// [`items`], with chunks captured or not (then only passed-over chunks are yielded).
    fn items_captured(bytes: &[u8], capture: bool) -> Vec<String> {
        let path = std::env::temp_dir().join(format!(
            "dgkf-pass-over-{}-{}.mcap",
            std::process::id(),
            crc32fast::hash(bytes)
        ));
        std::fs::write(&path, bytes).unwrap();
        let mut source = McapSource::open(&path).unwrap();
        source.capture_chunks(capture);
        source.pass_over_chunks(Box::new(|c| {
            c.channels.iter().all(|ch| ch.topic == "/camera")
        }));
        let mut out = Vec::new();
        while let Some(item) = source.next_item() {
            out.push(match item.unwrap() {
                SourceItem::Chunk(c) => format!(
                    "chunk {} {} {}",
                    c.channels[0].topic,
                    c.passed_over,
                    c.index.values().map(Vec::len).sum::<usize>()
                ),
                SourceItem::Message(m) => m.channel.topic.clone(),
            });
        }
        std::fs::remove_file(&path).unwrap();
        out
    }

    #[test]
    fn a_chunk_of_unused_channels_is_passed_over_unless_its_index_is_missing() {
        let bytes = two_chunks();
        let imu = ["chunk /imu false 3", "/imu", "/imu", "/imu"];
        // `/late`, defined in the chunk passed over, is known from the summary.
        let late = ["chunk /late false 1", "/late"];
        assert_eq!(
            items(&bytes),
            [&imu[..], &["chunk /camera true 3"], &late[..]].concat()
        );
        // The camera chunk's message index record made one the reader does not know (same
        // length): the chunk is read after all, its messages yielded.
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let camera = summary.chunk_indexes[1].clone();
        let mut patched = bytes.clone();
        let at = camera.chunk_start_offset + camera.chunk_length;
        assert_eq!(patched[at as usize], op::MESSAGE_INDEX);
        patched[at as usize] = 0x80;
        let camera_read = ["chunk /camera false 3", "/camera", "/camera", "/camera"];
        assert_eq!(
            items(&patched),
            [&imu[..], &camera_read[..], &late[..]].concat()
        );
        // Not captured: the chunk passed over is yielded only to be counted, and one whose
        // index is missing is read all the same.
        let bare = |v: &[&str]| -> Vec<String> {
            v.iter()
                .filter(|i| !i.starts_with("chunk") || i.ends_with("true 3"))
                .map(|i| i.to_string())
                .collect()
        };
        assert_eq!(
            items_captured(&bytes, false),
            bare(&[&imu[..], &["chunk /camera true 3"], &late[..]].concat())
        );
        assert_eq!(
            items_captured(&patched, false),
            bare(&[&imu[..], &camera_read[..], &late[..]].concat())
        );
    }
}
