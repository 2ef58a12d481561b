//! The data section's records read one by one: schemas and channels added, messages
//! yielded, chunks read ([`crate::source::chunk`]) and queued with their messages in file
//! order — or passed over unread when the summary indexes what they hold.

use std::borrow::Cow;
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use mcap::read::ChannelAccumulator;
use mcap::records::{op, Record};
use mcap::McapError;

use crate::source::chunk::{decompressed, ChunkContents};
use crate::source::items::{InputChunk, PassOver, Payload, RawMessage, SourceItem};
use crate::source::summary::add_definitions;

/// What reading a record needs and yields (all of the source but the reader, which holds
/// the record being read).
pub(super) struct Records {
    pub(super) channels: ChannelAccumulator<'static>,
    pub(super) decompressor: zstd::bulk::Decompressor<'static>,
    /// The decompressed records of the chunk read last, which its messages share.
    pub(super) chunk_buf: Option<Arc<Vec<u8>>>,
    /// Messages of the chunk being read, in file order (until queued in `out`).
    pub(super) pending: VecDeque<RawMessage>,
    /// What the source yields next, in order: each chunk (when captured) before its messages.
    pub(super) out: VecDeque<SourceItem>,
    /// The summary's chunk indexes by chunk offset.
    pub(super) chunk_indexes: BTreeMap<u64, mcap::records::ChunkIndex>,
    /// The summary's schemas and channels.
    pub(super) summary_channels: ChannelAccumulator<'static>,
    /// The largest channel or schema id the summary defines.
    pub(super) summary_max_id: u16,
    pub(super) pass_over: Option<PassOver>,
    /// A chunk being passed over, collecting the message index records that follow it.
    pub(super) passing: Option<Box<InputChunk>>,
    /// The summary's records, its schemas and channels to be taken on (once) when a chunk
    /// is passed over: it may define channels that later chunks use.
    pub(super) summary: Option<Arc<[Record<'static>]>>,
}

impl Records {
    /// One record of the data section (`body` its body): schemas and channels are added, a
    /// message is returned, a chunk is checked and its messages queued (the chunk itself is
    /// returned when `capture`); other records are passed over.
    pub(super) fn record(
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
    pub(super) fn chunk(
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
    pub(super) fn chunk_to_pass_over(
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
    pub(super) fn settle_passing(&mut self, capture: bool) -> std::result::Result<(), McapError> {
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
    pub(super) fn queue(&mut self, item: Option<SourceItem>) {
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
