//! The summary section of a file: schemas, channels, statistics, chunk indexes and metadata
//! indexes, one group of records each, then the summary offsets (where each group is), the
//! footer (with the summary CRC) and the closing magic.

use std::io::{self, Write};

use super::{channel_body, schema_body, FileSink};
use super::{op, put_bytes, put_id_map, put_record, put_u16, put_u32, put_u64};

/// The summary being built: its bytes and where each group of records is.
struct Summary {
    /// File offset of the summary.
    start: u64,
    bytes: Vec<u8>,
    /// (opcode, file offset, length) of each group that has records.
    offsets: Vec<(u8, u64, u64)>,
}

impl Summary {
    fn new(start: u64) -> Self {
        Summary {
            start,
            bytes: Vec::new(),
            offsets: Vec::new(),
        }
    }

    /// Adds a group of records of one opcode, written by `records` (a group without records
    /// gets no summary offset).
    fn group(
        &mut self,
        opcode: u8,
        records: impl FnOnce(&mut Vec<u8>) -> io::Result<()>,
    ) -> io::Result<()> {
        let at = self.bytes.len();
        records(&mut self.bytes)?;
        let s = &self.bytes;
        if s.len() > at {
            self.offsets
                .push((opcode, self.start + at as u64, (s.len() - at) as u64));
        }
        Ok(())
    }

    /// The groups, their summary offsets, the footer and the closing magic: the bytes to write.
    fn close(self) -> io::Result<Vec<u8>> {
        let Summary {
            start: summary_start,
            bytes: mut s,
            offsets,
        } = self;
        let summary_offset_start = summary_start + s.len() as u64;
        for (opcode, start, length) in offsets {
            put_record(&mut s, op::SUMMARY_OFFSET, |b| {
                b.push(opcode);
                put_u64(b, start);
                put_u64(b, length);
                Ok(())
            })?;
        }
        // Footer: its CRC covers the summary and the footer up to the CRC field.
        s.push(op::FOOTER);
        put_u64(&mut s, 8 + 8 + 4);
        put_u64(&mut s, summary_start);
        put_u64(&mut s, summary_offset_start);
        let summary_crc = crc32fast::hash(&s);
        put_u32(&mut s, summary_crc);
        s.extend_from_slice(mcap::MAGIC);
        Ok(s)
    }
}

impl<W: Write> FileSink<W> {
    /// The summary, footer and closing magic of what has been written, to write after the
    /// data end record (at [`FileSink::pos`]).
    pub(super) fn summary(&self) -> io::Result<Vec<u8>> {
        let mut s = Summary::new(self.pos);
        s.group(op::SCHEMA, |s| self.schema_records(s))?;
        s.group(op::CHANNEL, |s| self.channel_records(s))?;
        s.group(op::STATISTICS, |s| self.statistics(s))?;
        s.group(op::CHUNK_INDEX, |s| self.chunk_index_records(s))?;
        s.group(op::ATTACHMENT_INDEX, |s| self.attachment_index_records(s))?;
        s.group(op::METADATA_INDEX, |s| self.metadata_index_records(s))?;
        s.close()
    }

    /// Every schema again.
    fn schema_records(&self, s: &mut Vec<u8>) -> io::Result<()> {
        for r in &self.schemas {
            put_record(s, op::SCHEMA, |b| schema_body(b, r))?;
        }
        Ok(())
    }

    /// Every channel again.
    fn channel_records(&self, s: &mut Vec<u8>) -> io::Result<()> {
        for c in &self.channels {
            put_record(s, op::CHANNEL, |b| channel_body(b, c))?;
        }
        Ok(())
    }

    /// The statistics record: counts of messages (in all and per channel) and of records, and
    /// the span of message log times.
    fn statistics(&self, s: &mut Vec<u8>) -> io::Result<()> {
        let (start, end) = self.message_bounds.unwrap_or((0, 0));
        put_record(s, op::STATISTICS, |b| {
            put_u64(b, self.channel_message_counts.values().sum());
            put_u16(b, self.schemas.len() as u16);
            put_u32(b, self.channels.len() as u32);
            put_u32(b, self.attachment_indexes.len() as u32);
            put_u32(b, self.metadata_indexes.len() as u32);
            put_u32(b, self.chunk_indexes.len() as u32);
            put_u64(b, start);
            put_u64(b, end);
            put_id_map(b, &self.channel_message_counts)
        })
    }

    /// One chunk index record per chunk written.
    fn chunk_index_records(&self, s: &mut Vec<u8>) -> io::Result<()> {
        for c in &self.chunk_indexes {
            put_record(s, op::CHUNK_INDEX, |b| {
                put_u64(b, c.message_start_time);
                put_u64(b, c.message_end_time);
                put_u64(b, c.chunk_start_offset);
                put_u64(b, c.chunk_length);
                put_id_map(b, &c.message_index_offsets)?;
                put_u64(b, c.message_index_length);
                put_bytes(b, c.compression.as_bytes())?;
                put_u64(b, c.compressed_size);
                put_u64(b, c.uncompressed_size);
                Ok(())
            })?;
        }
        Ok(())
    }

    /// One attachment index record per attachment record written.
    fn attachment_index_records(&self, s: &mut Vec<u8>) -> io::Result<()> {
        for i in &self.attachment_indexes {
            let a = &i.attachment;
            put_record(s, op::ATTACHMENT_INDEX, |b| {
                put_u64(b, i.offset);
                put_u64(b, i.length);
                put_u64(b, a.log_time_ns);
                put_u64(b, a.create_time_ns);
                put_u64(b, i.data_size);
                put_bytes(b, a.name.as_bytes())?;
                put_bytes(b, a.media_type.as_bytes())
            })?;
        }
        Ok(())
    }

    /// One metadata index record per metadata record written.
    fn metadata_index_records(&self, s: &mut Vec<u8>) -> io::Result<()> {
        for (offset, length, name) in &self.metadata_indexes {
            put_record(s, op::METADATA_INDEX, |b| {
                put_u64(b, *offset);
                put_u64(b, *length);
                put_bytes(b, name.as_bytes())
            })?;
        }
        Ok(())
    }
}
