//! The summary section, read once when a file is opened: its records (schemas, channels,
//! statistics, chunk and metadata indexes), and the definitions it gives chunks that use ones
//! made elsewhere. Files are opened here unless they are pipes or devices.

use std::fs::File;
use std::path::Path;

use mcap::read::ChannelAccumulator;
use mcap::records::Record;

use crate::source::chunk::framed_records;

/// Opens `path` unless it is a FIFO, a socket or a device: opening a FIFO blocks until a
/// writer comes, and an MCAP is read with seeks anyway.
pub(crate) fn open_regular(path: &Path) -> std::io::Result<File> {
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir()) {
        return Err(std::io::Error::other("is not a regular file"));
    }
    File::open(path)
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
pub(super) fn add_definitions(
    channels: &mut ChannelAccumulator<'static>,
    records: &[Record<'static>],
) {
    for r in records {
        let _ = match r {
            Record::Schema { header, data } => channels.add_schema(header.clone(), data.clone()),
            Record::Channel(c) => channels.add_channel(c.clone()),
            _ => Ok(()),
        };
    }
}
