//! Reading a file whose chunks overlap in log time through the summary's chunk indexes:
//! the plan (which chunks, in which order) and the heap their messages are merged in.

use std::fs::File;
use std::path::Path;

use mcap::read::ChannelAccumulator;
use mcap::records::Record;

use crate::source::items::RawMessage;
use crate::source::summary::{add_definitions, open_regular};

/// Chunks whose log times overlap by more than this (a reorder window's worth) are read in
/// log-time order through the summary's chunk indexes ([`Merge`]).
pub const MERGE_OVERLAP_NS: u64 = 2_000_000_000;

/// Reading a file whose chunks overlap in log time (records grouped by topic, or chunks
/// written by several writers): chunks are loaded in order of their first log time, and
/// their messages merged by log time — a chunk is loaded once the messages held reach its
/// first log time, so only the chunks that overlap are in memory at once.
pub(super) struct Merge {
    pub(super) file: File,
    /// The chunk indexes by first log time (then file offset).
    pub(super) order: Vec<mcap::records::ChunkIndex>,
    pub(super) next: usize,
    /// The loaded messages, by (log time, load order).
    pub(super) heap: std::collections::BinaryHeap<std::cmp::Reverse<ByLogTime>>,
    pub(super) arrival: u64,
}

/// A message keyed for [`Merge`]'s heap.
pub(super) struct ByLogTime(pub(super) u64, pub(super) u64, pub(super) RawMessage);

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
    pub(super) fn plan(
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
