//! Streaming access to the raw messages of an MCAP file.
//!
//! Layers inside: [`items`] (what is yielded) at the bottom; [`chunk`] (chunk reading) and
//! [`summary`] (the summary section) above it; [`merge`] (overlapping chunks read through the
//! chunk indexes) and [`records`] (the data section record by record, chunks passed over)
//! above those; [`McapSource`] here on top.

mod chunk;
mod items;
mod merge;
mod records;
pub(crate) mod summary;

pub use chunk::DECOMPRESSED_CHUNK_LIMIT;
pub use items::{InputChunk, PassOver, Payload, RawMessage, SourceItem};
pub use merge::MERGE_OVERLAP_NS;

use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use mcap::read::ChannelAccumulator;
use mcap::records::{op, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;

use crate::source::chunk::framed_records;
use crate::source::merge::{ByLogTime, Merge};
use crate::source::records::Records;
use crate::source::summary::summary_records;
use crate::{ReadError, Result};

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
    use crate::source::items::PayloadBytes;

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
