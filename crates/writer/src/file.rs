//! A sequential MCAP writer built for throughput: messages go into an in-memory chunk that is
//! compressed in one call when full (zstd level 1 through a reused context), and chunks read
//! from an input file can be copied in verbatim — still compressed — so passing a log's
//! channels through costs a copy, not a decompress-recompress.
//!
//! The layout is the one the `mcap` crate writes and every MCAP reader indexes: magic, header,
//! schema and channel records in the data section before their first use, chunks each followed
//! by one message index record per channel, metadata, data end (with the data section CRC),
//! then a summary (schemas, channels, statistics, chunk indexes, metadata indexes, summary
//! offsets), the footer (with the summary CRC) and the closing magic. Records are encoded here
//! by hand from the [MCAP specification](https://mcap.dev/spec); the tests read every output
//! back through the `mcap` crate's validating readers.

use std::collections::BTreeMap;
use std::io::{self, Write};

use dgkf_reader::InputChunk;

mod summary;

/// MCAP opcodes used here.
mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const ATTACHMENT: u8 = 0x09;
    pub const ATTACHMENT_INDEX: u8 = 0x0A;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

/// Uncompressed bytes per chunk (the `mcap` crate's default).
pub const CHUNK_SIZE: usize = 768 * 1024;

/// zstd level of our chunks (level 1: the fastest of the standard levels).
const ZSTD_LEVEL: i32 = 1;

/// zstd hash table size (log2 entries) for our chunks: level 1 uses 14; on dgkf's JSON output
/// 12 compresses ~10 % faster and 2.5 % smaller (`zstd -b1 --zstd=hlog=12` on the decompressed
/// chunks of a `process --smooth` output: 506 vs 460 MB/s, ratio 4.48 vs 4.37), the table
/// staying in L1/L2 cache.
const ZSTD_HASH_LOG: u32 = 12;

/// Per channel, the (log time ns, offset in the chunk's records) of its messages.
pub type ChunkMessageIndex = BTreeMap<u16, Vec<(u64, u64)>>;

struct SchemaRecord {
    id: u16,
    name: String,
    encoding: String,
    data: Vec<u8>,
}

struct ChannelRecord {
    id: u16,
    schema_id: u16,
    topic: String,
    message_encoding: String,
    metadata: BTreeMap<String, String>,
}

struct ChunkIndex {
    message_start_time: u64,
    message_end_time: u64,
    chunk_start_offset: u64,
    chunk_length: u64,
    message_index_offsets: BTreeMap<u16, u64>,
    message_index_length: u64,
    compression: String,
    compressed_size: u64,
    uncompressed_size: u64,
}

/// The chunk being filled.
#[derive(Default)]
struct OpenChunk {
    records: Vec<u8>,
    index: ChunkMessageIndex,
    start: u64,
    end: u64,
}

/// The file end of a [`ChunkedWriter`]: compresses chunks and writes every record, on its
/// own thread.
struct FileSink<W: Write> {
    w: W,
    /// Bytes written so far.
    pos: u64,
    /// CRC of the data section (magic included), while it lasts.
    crc: crc32fast::Hasher,
    schemas: Vec<SchemaRecord>,
    channels: Vec<ChannelRecord>,
    chunk_indexes: Vec<ChunkIndex>,
    metadata_indexes: Vec<(u64, u64, String)>,
    /// Attachment records written, for their index records in the summary.
    attachment_indexes: Vec<AttachmentIndex>,
    channel_message_counts: BTreeMap<u16, u64>,
    message_bounds: Option<(u64, u64)>,
    compressor: zstd::bulk::Compressor<'static>,
    compressed: Vec<u8>,
    scratch: Vec<u8>,
    /// Where written chunk buffers go back to the front end, for reuse.
    recycle: Option<std::sync::mpsc::SyncSender<Vec<u8>>>,
}

fn put_u16(b: &mut Vec<u8>, v: u16) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn put_u32(b: &mut Vec<u8>, v: u32) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn put_u64(b: &mut Vec<u8>, v: u64) {
    b.extend_from_slice(&v.to_le_bytes());
}
/// A length-prefixed (u32) string or byte array.
fn put_bytes(b: &mut Vec<u8>, v: &[u8]) -> io::Result<()> {
    let len = u32::try_from(v.len()).map_err(|_| io::Error::other("field longer than 4 GiB"))?;
    put_u32(b, len);
    b.extend_from_slice(v);
    Ok(())
}
/// A map, prefixed by its length in bytes (u32).
fn put_map(
    b: &mut Vec<u8>,
    entries: impl FnOnce(&mut Vec<u8>) -> io::Result<()>,
) -> io::Result<()> {
    let at = b.len();
    put_u32(b, 0);
    entries(b)?;
    let len = u32::try_from(b.len() - at - 4).map_err(|_| io::Error::other("map too long"))?;
    b[at..at + 4].copy_from_slice(&len.to_le_bytes());
    Ok(())
}
/// A map from channel id to a u64 (statistics' counts, a chunk index's offsets).
fn put_id_map(b: &mut Vec<u8>, m: &BTreeMap<u16, u64>) -> io::Result<()> {
    put_map(b, |b| {
        for (&id, &v) in m {
            put_u16(b, id);
            put_u64(b, v);
        }
        Ok(())
    })
}
fn put_string_map(b: &mut Vec<u8>, m: &BTreeMap<String, String>) -> io::Result<()> {
    put_map(b, |b| {
        for (k, v) in m {
            put_bytes(b, k.as_bytes())?;
            put_bytes(b, v.as_bytes())?;
        }
        Ok(())
    })
}
/// Opcode, length and body `f` into `b`.
fn put_record(
    b: &mut Vec<u8>,
    opcode: u8,
    f: impl FnOnce(&mut Vec<u8>) -> io::Result<()>,
) -> io::Result<()> {
    b.push(opcode);
    let at = b.len();
    put_u64(b, 0);
    f(b)?;
    let len = (b.len() - at - 8) as u64;
    b[at..at + 8].copy_from_slice(&len.to_le_bytes());
    Ok(())
}

impl<W: Write> FileSink<W> {
    /// Starts the stream: magic and header (`profile`, `library`).
    fn new(w: W, profile: &str, library: &str) -> io::Result<Self> {
        let mut s = FileSink {
            w,
            pos: 0,
            crc: crc32fast::Hasher::new(),
            schemas: Vec::new(),
            channels: Vec::new(),
            chunk_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
            attachment_indexes: Vec::new(),
            channel_message_counts: BTreeMap::new(),
            message_bounds: None,
            compressor: {
                let mut c = zstd::bulk::Compressor::new(ZSTD_LEVEL)?;
                c.set_parameter(zstd::zstd_safe::CParameter::HashLog(ZSTD_HASH_LOG))?;
                c
            },
            compressed: Vec::new(),
            scratch: Vec::new(),
            recycle: None,
        };
        let mut b = mcap::MAGIC.to_vec();
        put_record(&mut b, op::HEADER, |b| {
            put_bytes(b, profile.as_bytes())?;
            put_bytes(b, library.as_bytes())
        })?;
        s.emit(&b)?;
        Ok(s)
    }

    /// Writes bytes to the data section.
    fn emit(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.w.write_all(bytes)?;
        self.crc.update(bytes);
        self.pos += bytes.len() as u64;
        Ok(())
    }

    /// Writes a record built in the scratch buffer to the data section.
    fn emit_record(
        &mut self,
        opcode: u8,
        f: impl FnOnce(&mut Vec<u8>) -> io::Result<()>,
    ) -> io::Result<()> {
        let mut b = std::mem::take(&mut self.scratch);
        b.clear();
        let r = put_record(&mut b, opcode, f).and_then(|_| self.emit(&b));
        self.scratch = b;
        r
    }

    fn schema(&mut self, s: SchemaRecord) -> io::Result<()> {
        self.emit_record(op::SCHEMA, |b| schema_body(b, &s))?;
        self.schemas.push(s);
        Ok(())
    }

    fn channel(&mut self, c: ChannelRecord) -> io::Result<()> {
        self.emit_record(op::CHANNEL, |b| channel_body(b, &c))?;
        self.channels.push(c);
        Ok(())
    }

    fn run(&mut self, cmd: Cmd) -> io::Result<()> {
        match cmd {
            Cmd::Schema(s) => self.schema(s),
            Cmd::Channel(c) => self.channel(c),
            Cmd::Chunk(c) => self.chunk(c),
            Cmd::Raw(c) => self.raw_chunk(&c),
            Cmd::Metadata(name, entries) => self.metadata(&name, &entries),
            Cmd::Attachment(a) => self.attachment(a),
            Cmd::Finish => Ok(()),
        }
    }

    fn count(&mut self, (channel, n): (u16, u64), start: u64, end: u64) {
        *self.channel_message_counts.entry(channel).or_default() += n;
        self.message_bounds = Some(match self.message_bounds {
            Some((a, b)) => (a.min(start), b.max(end)),
            None => (start, end),
        });
    }

    /// Compresses and writes a chunk, its message indexes and its index entry.
    fn chunk(&mut self, chunk: OpenChunk) -> io::Result<()> {
        let OpenChunk {
            records,
            index,
            start,
            end,
        } = chunk;
        for (&channel, entries) in &index {
            self.count((channel, entries.len() as u64), start, end);
        }
        let uncompressed_crc = crc32fast::hash(&records);
        self.compressed.clear();
        self.compressed
            .reserve(zstd::zstd_safe::compress_bound(records.len()));
        self.compressor
            .compress_to_buffer(&records, &mut self.compressed)?;
        let mut head = Vec::with_capacity(64);
        head.push(op::CHUNK);
        let body_len = 8 + 8 + 8 + 4 + 4 + 4 + 8 + self.compressed.len() as u64;
        put_u64(&mut head, body_len);
        put_u64(&mut head, start);
        put_u64(&mut head, end);
        put_u64(&mut head, records.len() as u64);
        put_u32(&mut head, uncompressed_crc);
        put_bytes(&mut head, b"zstd")?;
        put_u64(&mut head, self.compressed.len() as u64);
        let chunk_start = self.pos;
        self.emit(&head)?;
        let compressed = std::mem::take(&mut self.compressed);
        let written = self.emit(&compressed);
        self.compressed = compressed;
        written?;
        let info = ChunkIndex {
            message_start_time: start,
            message_end_time: end,
            chunk_start_offset: chunk_start,
            chunk_length: self.pos - chunk_start,
            message_index_offsets: BTreeMap::new(),
            message_index_length: 0,
            compression: "zstd".into(),
            compressed_size: self.compressed.len() as u64,
            uncompressed_size: records.len() as u64,
        };
        self.message_indexes(info, &index)?;
        if let Some(r) = &self.recycle {
            // A full return channel only means the front end has buffers enough.
            let _ = r.try_send(records);
        }
        Ok(())
    }

    /// Writes the message index records after a chunk and records the chunk's index entry.
    fn message_indexes(
        &mut self,
        mut info: ChunkIndex,
        index: &ChunkMessageIndex,
    ) -> io::Result<()> {
        let start = self.pos;
        for (&channel, entries) in index {
            info.message_index_offsets.insert(channel, self.pos);
            self.emit_record(op::MESSAGE_INDEX, |b| {
                put_u16(b, channel);
                put_map(b, |b| {
                    for &(t, o) in entries {
                        put_u64(b, t);
                        put_u64(b, o);
                    }
                    Ok(())
                })
            })?;
        }
        info.message_index_length = self.pos - start;
        self.chunk_indexes.push(info);
        Ok(())
    }

    fn raw_chunk(&mut self, chunk: &InputChunk) -> io::Result<()> {
        let chunk_start = self.pos;
        self.emit(&chunk.record)?;
        for (&channel, entries) in &chunk.index {
            let n = entries.len() as u64;
            self.count(
                (channel, n),
                chunk.message_start_time,
                chunk.message_end_time,
            );
        }
        let info = ChunkIndex {
            message_start_time: chunk.message_start_time,
            message_end_time: chunk.message_end_time,
            chunk_start_offset: chunk_start,
            chunk_length: chunk.record.len() as u64,
            message_index_offsets: BTreeMap::new(),
            message_index_length: 0,
            compression: chunk.compression.clone(),
            compressed_size: chunk.compressed_size,
            uncompressed_size: chunk.uncompressed_size,
        };
        self.message_indexes(info, &chunk.index)
    }

    fn metadata(&mut self, name: &str, entries: &BTreeMap<String, String>) -> io::Result<()> {
        let start = self.pos;
        self.emit_record(op::METADATA, |b| {
            put_bytes(b, name.as_bytes())?;
            put_string_map(b, entries)
        })?;
        self.metadata_indexes
            .push((start, self.pos - start, name.to_string()));
        Ok(())
    }

    /// An attachment record: times, name, media type, the data and a CRC of all of it.
    fn attachment(&mut self, a: Attachment) -> io::Result<()> {
        let start = self.pos;
        self.emit_record(op::ATTACHMENT, |b| {
            let at = b.len();
            put_u64(b, a.log_time_ns);
            put_u64(b, a.create_time_ns);
            put_bytes(b, a.name.as_bytes())?;
            put_bytes(b, a.media_type.as_bytes())?;
            put_u64(b, a.data.len() as u64);
            b.extend_from_slice(&a.data);
            let crc = crc32fast::hash(&b[at..]);
            put_u32(b, crc);
            Ok(())
        })?;
        self.attachment_indexes.push(AttachmentIndex {
            offset: start,
            length: self.pos - start,
            data_size: a.data.len() as u64,
            attachment: Attachment {
                data: Vec::new(),
                ..a
            },
        });
        Ok(())
    }

    /// Writes data end, summary, footer and magic, and returns the stream.
    fn finish(mut self) -> io::Result<W> {
        let data_crc = std::mem::take(&mut self.crc).finalize();
        self.emit_record(op::DATA_END, |b| {
            put_u32(b, data_crc);
            Ok(())
        })?;
        let s = self.summary()?;
        self.w.write_all(&s)?;
        self.w.flush()?;
        Ok(self.w)
    }
}

/// A file stored in the MCAP (an attachment record): dgkf's provenance, the run's
/// configuration and report.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Attachment {
    /// Time of the attachment, ns (dgkf: the first input record's).
    pub log_time_ns: u64,
    /// When it was made, ns.
    pub create_time_ns: u64,
    /// File name.
    pub name: String,
    /// Media type (`application/json`, ...).
    pub media_type: String,
    /// The file's bytes.
    pub data: Vec<u8>,
}

/// Where an attachment record sits, for its index record.
struct AttachmentIndex {
    offset: u64,
    length: u64,
    data_size: u64,
    /// Its times, name and media type (no data).
    attachment: Attachment,
}

/// What the front end asks the file sink to do, in order.
enum Cmd {
    Schema(SchemaRecord),
    Channel(ChannelRecord),
    Chunk(OpenChunk),
    Raw(Box<InputChunk>),
    Metadata(String, BTreeMap<String, String>),
    Attachment(Attachment),
    /// Write the summary and hand the stream back (without it the stream is abandoned).
    Finish,
}

/// Chunks queued at most for the file sink's thread (each up to [`CHUNK_SIZE`]).
const CHUNKS_IN_FLIGHT: usize = 2;

/// A writer of one MCAP stream (see the module documentation). Messages are gathered into
/// chunks here; a thread of its own compresses and writes them, so serialising the next
/// chunk overlaps compressing the last.
pub struct ChunkedWriter<W: Write + Send + 'static> {
    chunk: OpenChunk,
    /// Chunk buffers back from the sink (a fresh 800 kB buffer costs ~200 page faults).
    recycled: std::sync::mpsc::Receiver<Vec<u8>>,
    tx: Option<std::sync::mpsc::SyncSender<Cmd>>,
    sink: Option<std::thread::JoinHandle<io::Result<W>>>,
}

impl<W: Write + Send + 'static> ChunkedWriter<W> {
    /// Starts the stream: magic and header (`profile`, `library`).
    pub fn new(w: W, profile: &str, library: &str) -> io::Result<Self> {
        let mut sink = FileSink::new(w, profile, library)?;
        let (tx, rx) = std::sync::mpsc::sync_channel::<Cmd>(CHUNKS_IN_FLIGHT);
        let (recycle, recycled) = std::sync::mpsc::sync_channel(CHUNKS_IN_FLIGHT + 1);
        sink.recycle = Some(recycle);
        let handle = std::thread::Builder::new()
            .name("dgkf-compress".into())
            .spawn(move || loop {
                match rx.recv() {
                    Ok(Cmd::Finish) => return sink.finish(),
                    Ok(cmd) => sink.run(cmd)?,
                    // Dropped unfinished (a failed run): the stream is dropped here, which
                    // for an AtomicFile deletes its temporary file.
                    Err(_) => return Err(io::Error::other("MCAP stream abandoned")),
                }
            })?;
        let mut chunk = OpenChunk::default();
        chunk.records.reserve(CHUNK_SIZE + 64 * 1024);
        Ok(ChunkedWriter {
            chunk,
            recycled,
            tx: Some(tx),
            sink: Some(handle),
        })
    }

    /// The sink thread's result (its error, when a send found it gone).
    fn join(&mut self) -> io::Result<W> {
        self.tx = None;
        match self.sink.take().map(|h| h.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(io::Error::other("the MCAP writer thread panicked")),
            None => Err(io::Error::other("the MCAP writer has already stopped")),
        }
    }

    fn send(&mut self, cmd: Cmd) -> io::Result<()> {
        let sent = match &self.tx {
            Some(tx) => tx.send(cmd).is_ok(),
            None => false,
        };
        if sent {
            return Ok(());
        }
        // The sink stopped: its error says why.
        Err(match self.join() {
            Err(e) => e,
            Ok(_) => io::Error::other("the MCAP writer thread stopped early"),
        })
    }

    /// Declares schema `id` (a schema record in the data section now, and in the summary).
    pub fn add_schema(
        &mut self,
        id: u16,
        name: &str,
        encoding: &str,
        data: &[u8],
    ) -> io::Result<()> {
        self.send(Cmd::Schema(SchemaRecord {
            id,
            name: name.to_string(),
            encoding: encoding.to_string(),
            data: data.to_vec(),
        }))
    }

    /// Declares channel `id` (a channel record in the data section now, and in the summary).
    pub fn add_channel(
        &mut self,
        id: u16,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> io::Result<()> {
        self.send(Cmd::Channel(ChannelRecord {
            id,
            schema_id,
            topic: topic.to_string(),
            message_encoding: message_encoding.to_string(),
            metadata: metadata.clone(),
        }))
    }

    /// Adds a message on a declared channel to the open chunk (written when it is full).
    pub fn message(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> io::Result<()> {
        let c = &mut self.chunk;
        if c.records.is_empty() {
            c.start = log_time;
            c.end = log_time;
        } else {
            c.start = c.start.min(log_time);
            c.end = c.end.max(log_time);
        }
        let offset = c.records.len() as u64;
        c.index.entry(channel).or_default().push((log_time, offset));
        let r = &mut c.records;
        r.push(op::MESSAGE);
        put_u64(r, 22 + data.len() as u64);
        put_u16(r, channel);
        put_u32(r, sequence);
        put_u64(r, log_time);
        put_u64(r, publish_time);
        r.extend_from_slice(data);
        if self.chunk.records.len() >= CHUNK_SIZE {
            self.flush_chunk()?;
        }
        Ok(())
    }

    /// Hands the open chunk (if it holds anything) to be compressed and written.
    pub fn flush_chunk(&mut self) -> io::Result<()> {
        if self.chunk.records.is_empty() {
            return Ok(());
        }
        let mut next = OpenChunk {
            records: self.recycled.try_recv().unwrap_or_default(),
            ..Default::default()
        };
        next.records.clear();
        next.records.reserve(CHUNK_SIZE + 64 * 1024);
        let full = std::mem::replace(&mut self.chunk, next);
        self.send(Cmd::Chunk(full))
    }

    /// Copies a chunk record read from another file, as it is. Every channel its messages use
    /// must have been declared here with the same id (and its schema with the same id).
    pub fn raw_chunk(&mut self, chunk: Box<InputChunk>) -> io::Result<()> {
        self.send(Cmd::Raw(chunk))
    }

    /// Writes a metadata record (and indexes it in the summary).
    pub fn metadata(&mut self, name: &str, entries: &BTreeMap<String, String>) -> io::Result<()> {
        self.send(Cmd::Metadata(name.to_string(), entries.clone()))
    }

    /// Writes an attachment record (and indexes it in the summary).
    pub fn attachment(&mut self, a: Attachment) -> io::Result<()> {
        self.send(Cmd::Attachment(a))
    }

    /// Writes the last chunk, data end, summary, footer and magic, and returns the stream.
    pub fn finish(mut self) -> io::Result<W> {
        self.flush_chunk()?;
        self.send(Cmd::Finish)?;
        self.join()
    }
}

impl<W: Write + Send + 'static> Drop for ChunkedWriter<W> {
    /// An unfinished writer waits for its thread to drop the stream (so a temporary output
    /// file is gone before the process can exit).
    fn drop(&mut self) {
        self.tx = None;
        if let Some(h) = self.sink.take() {
            let _ = h.join();
        }
    }
}

fn schema_body(b: &mut Vec<u8>, s: &SchemaRecord) -> io::Result<()> {
    put_u16(b, s.id);
    put_bytes(b, s.name.as_bytes())?;
    put_bytes(b, s.encoding.as_bytes())?;
    put_bytes(b, &s.data)
}

fn channel_body(b: &mut Vec<u8>, c: &ChannelRecord) -> io::Result<()> {
    put_u16(b, c.id);
    put_u16(b, c.schema_id);
    put_bytes(b, c.topic.as_bytes())?;
    put_bytes(b, c.message_encoding.as_bytes())?;
    put_string_map(b, &c.metadata)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(chunk_every: Option<usize>) -> Vec<u8> {
        let mut w = ChunkedWriter::new(Vec::new(), "", "test").unwrap();
        w.add_schema(7, "S", "jsonschema", b"{}").unwrap();
        let mut meta = BTreeMap::new();
        meta.insert("k".to_string(), "v".to_string());
        w.add_channel(3, 7, "/a", "json", &meta).unwrap();
        w.add_channel(9, 0, "/b", "raw", &BTreeMap::new()).unwrap();
        for i in 0..5000u64 {
            let ch = if i.is_multiple_of(3) { 9 } else { 3 };
            let data = format!("{{\"i\":{i}}}");
            // Out of order within a chunk on purpose.
            let t = 1_000 + (i ^ 1) * 10;
            w.message(ch, i as u32, t, t + 1, data.as_bytes()).unwrap();
            if chunk_every.is_some_and(|n| i as usize % n == n - 1) {
                w.flush_chunk().unwrap();
            }
        }
        w.metadata("m", &meta).unwrap();
        w.attachment(Attachment {
            log_time_ns: 1_000,
            create_time_ns: 2_000,
            name: "config.toml".into(),
            media_type: "application/toml".into(),
            data: b"[gnss]\ngate_sigma = 5.0\n".to_vec(),
        })
        .unwrap();
        w.finish().unwrap()
    }

    #[test]
    fn mcap_crate_reads_it_back_with_every_check() {
        for every in [None, Some(700)] {
            let bytes = sample(every);
            let mut n = 0;
            for m in mcap::MessageStream::new(&bytes).unwrap() {
                let m = m.unwrap();
                let i: u64 = serde_json::from_slice::<serde_json::Value>(&m.data).unwrap()["i"]
                    .as_u64()
                    .unwrap();
                assert_eq!(m.sequence as u64, i);
                assert_eq!(
                    m.channel.topic,
                    if i.is_multiple_of(3) { "/b" } else { "/a" }
                );
                n += 1;
            }
            assert_eq!(n, 5000);
            let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
            let stats = summary.stats.as_ref().unwrap();
            assert_eq!(stats.message_count, 5000);
            assert_eq!(stats.channel_message_counts[&9], 1667);
            assert_eq!(stats.message_start_time, 1_000);
            assert_eq!(stats.message_end_time, 1_000 + 4999 * 10);
            assert_eq!(summary.channels[&3].metadata["k"], "v");
            assert_eq!(summary.channels[&3].schema.as_ref().unwrap().id, 7);
            assert_eq!(summary.metadata_indexes.len(), 1);
            // Indexed read: every chunk's message indexes point at its messages.
            let mut indexed = 0;
            for c in &summary.chunk_indexes {
                let idx = summary.read_message_indexes(&bytes, c).unwrap();
                for (ch, entries) in idx {
                    for e in entries {
                        let m = summary.seek_message(&bytes, c, &e).unwrap();
                        assert_eq!(m.channel.id, ch.id);
                        assert_eq!(m.log_time, e.log_time);
                        indexed += 1;
                    }
                }
            }
            assert_eq!(indexed, 5000);
            let meta = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
            assert_eq!(meta.name, "m");
            // The attachment through its index (the crate checks its CRC) and in the stats.
            assert_eq!(stats.attachment_count, 1);
            assert_eq!(summary.attachment_indexes.len(), 1);
            let a = mcap::read::attachment(&bytes, &summary.attachment_indexes[0]).unwrap();
            assert_eq!(
                (a.name.as_str(), a.media_type.as_str()),
                ("config.toml", "application/toml")
            );
            assert_eq!((a.log_time, a.create_time), (1_000, 2_000));
            assert_eq!(&a.data[..], b"[gnss]\ngate_sigma = 5.0\n");
        }
    }

    #[test]
    fn crcs_check_out() {
        let bytes = sample(Some(1000));
        // The mcap crate's streaming reader with every CRC validated.
        let mut r = mcap::io::MessageReader::new_with_options(Cursor(&bytes[..]), options_all());
        let mut n = 0;
        for m in &mut r {
            m.unwrap();
            n += 1;
        }
        assert_eq!(n, 5000);
        // A flipped byte in the summary is caught by its CRC.
        let mut bad = bytes.clone();
        let len = bad.len();
        bad[len - 40] ^= 0x55;
        let mut r = mcap::io::MessageReader::new_with_options(Cursor(&bad[..]), options_all());
        assert!(r.any(|m| m.is_err()));
    }

    fn options_all() -> mcap::sans_io::LinearReaderOptions {
        mcap::sans_io::LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
    }

    struct Cursor<'a>(&'a [u8]);
    impl std::io::Read for Cursor<'_> {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            self.0.read(buf)
        }
    }

    /// A stream that notes when it is dropped.
    struct Flagged(std::sync::Arc<std::sync::atomic::AtomicBool>);
    impl Write for Flagged {
        fn write(&mut self, b: &[u8]) -> io::Result<usize> {
            Ok(b.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }
    impl Drop for Flagged {
        fn drop(&mut self) {
            self.0.store(true, std::sync::atomic::Ordering::SeqCst);
        }
    }

    #[test]
    fn an_unfinished_writer_drops_its_stream_before_it_is_gone() {
        let dropped = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let mut w = ChunkedWriter::new(Flagged(dropped.clone()), "", "test").unwrap();
        w.add_channel(1, 0, "/a", "raw", &BTreeMap::new()).unwrap();
        w.message(1, 0, 5, 5, b"x").unwrap();
        drop(w);
        assert!(dropped.load(std::sync::atomic::Ordering::SeqCst));
    }

    #[test]
    fn raw_chunks_are_copied_and_indexed() {
        // Take the chunks of one file and copy them into another next to new messages.
        let src = sample(Some(1200));
        let summary = mcap::Summary::read(&src).unwrap().unwrap();
        let mut w = ChunkedWriter::new(Vec::new(), "", "test").unwrap();
        w.add_schema(7, "S", "jsonschema", b"{}").unwrap();
        w.add_channel(3, 7, "/a", "json", &BTreeMap::new()).unwrap();
        w.add_channel(9, 0, "/b", "raw", &BTreeMap::new()).unwrap();
        w.add_channel(100, 0, "/own", "raw", &BTreeMap::new())
            .unwrap();
        for (k, c) in summary.chunk_indexes.iter().enumerate() {
            let start = c.chunk_start_offset as usize;
            let record = src[start..start + c.chunk_length as usize].to_vec();
            let idx = summary.read_message_indexes(&src, c).unwrap();
            let index = idx
                .into_iter()
                .map(|(ch, e)| (ch.id, e.iter().map(|e| (e.log_time, e.offset)).collect()))
                .collect();
            w.raw_chunk(Box::new(InputChunk {
                record,
                message_start_time: c.message_start_time,
                message_end_time: c.message_end_time,
                uncompressed_size: c.uncompressed_size,
                compressed_size: c.compressed_size,
                compression: c.compression.clone(),
                index,
                channels: Vec::new(),
                schemas: Vec::new(),
                max_id: 9,
                passed_over: false,
            }))
            .unwrap();
            w.message(100, k as u32, c.message_start_time, 0, b"own")
                .unwrap();
        }
        let out = w.finish().unwrap();
        let n = mcap::MessageStream::new(&out).unwrap().count();
        assert_eq!(n, 5000 + summary.chunk_indexes.len());
        let s2 = mcap::Summary::read(&out).unwrap().unwrap();
        assert_eq!(s2.stats.as_ref().unwrap().message_count, n as u64);
        let mut indexed = 0;
        for c in &s2.chunk_indexes {
            for (_, entries) in s2.read_message_indexes(&out, c).unwrap() {
                for e in entries {
                    assert_eq!(s2.seek_message(&out, c, &e).unwrap().log_time, e.log_time);
                    indexed += 1;
                }
            }
        }
        assert_eq!(indexed, n);
    }
}
