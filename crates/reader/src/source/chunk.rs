//! Chunk reading: a chunk's records decompressed and checked against its header's size and
//! CRC, then walked (schemas and channels added, messages queued sharing the chunk's bytes);
//! and the framing of records laid end to end, as in a chunk or the summary section.

use std::borrow::Cow;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::sync::Arc;

use mcap::read::ChannelAccumulator;
use mcap::records::{op, Record};
use mcap::McapError;

use crate::source::items::{InputChunk, Payload, RawMessage};

/// A chunk that decompresses to more than this is refused (it is held in memory whole); a
/// record longer than the file is corruption (the reader's limit is the file's length).
pub const DECOMPRESSED_CHUNK_LIMIT: u64 = 4 << 30;

/// A chunk's records, decompressed (or copied, when stored uncompressed) into `buf` and
/// checked against the chunk header's size and CRC.
pub(super) fn decompressed(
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
pub(super) struct ChunkContents {
    index: BTreeMap<u16, Vec<(u64, u64)>>,
    channel_ids: BTreeSet<u16>,
    schemas: Vec<Arc<mcap::Schema<'static>>>,
    max_id: u16,
}

impl ChunkContents {
    /// Walks a chunk's decompressed records: adds its schemas and channels and queues its
    /// messages.
    pub(super) fn read(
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
    pub(super) fn into_chunk(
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
}
