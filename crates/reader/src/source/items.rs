//! What [`crate::source`] yields: the messages as stored (their bytes shared with the chunk
//! they were read from), the chunk records kept for verbatim pass-through, and the test that
//! lets a chunk be passed over unread.

use std::collections::BTreeMap;
use std::sync::Arc;

/// A message's serialised bytes: its own, or a range of the decompressed chunk it was read
/// from (shared, so reading a chunk copies none of its messages; the chunk's buffer is freed,
/// or reused for the next chunk, when the last of them is dropped). Derefs to the bytes.
#[derive(Clone)]
pub struct Payload(pub(super) PayloadBytes);

#[derive(Clone)]
pub(super) enum PayloadBytes {
    Owned(Vec<u8>),
    InChunk {
        chunk: Arc<Vec<u8>>,
        start: usize,
        end: usize,
    },
}

impl Payload {
    /// Bytes `start..end` of a chunk's decompressed records.
    pub(super) fn in_chunk(chunk: &Arc<Vec<u8>>, start: usize, end: usize) -> Self {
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
