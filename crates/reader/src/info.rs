//! A summary of any MCAP file: channels, counts, rates, time span, roles.

use std::collections::BTreeMap;
use std::path::Path;

use crate::samples::{Role, RoleFinder, Topics};
use crate::source::McapSource;
use crate::Result;

pub use crate::stream::roles::{roles_in_summary, summary_roles};

/// One channel's summary.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelInfo {
    /// Topic.
    pub topic: String,
    /// Schema name ("" when none).
    pub schema: String,
    /// Message encoding.
    pub encoding: String,
    /// Message count.
    pub messages: u64,
    /// First and last MCAP log time, ns.
    pub first_ns: u64,
    /// Last MCAP log time, ns.
    pub last_ns: u64,
    /// The role dgkf would give it.
    pub role: Option<Role>,
}

impl ChannelInfo {
    /// Mean rate over the channel's span, Hz (0 with fewer than 2 messages).
    pub fn rate_hz(&self) -> f64 {
        if self.messages < 2 || self.last_ns <= self.first_ns {
            0.0
        } else {
            (self.messages - 1) as f64
                / dgkf_core::units::ns_to_s((self.last_ns - self.first_ns) as i64)
        }
    }
}

/// Reads the whole file (streaming) and summarises its channels. A chunk holding only
/// channels no role could take is not read: its channels are counted from its index.
pub fn summarize(path: &Path, topics: &Topics) -> Result<Vec<ChannelInfo>> {
    let mut by_id: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
    let mut finder = RoleFinder::new(topics.clone());
    let mut source = McapSource::open(path)?;
    let unused = topics.clone();
    source.pass_over_chunks(Box::new(move |c| {
        !c.channels.iter().any(|ch| {
            let schema = ch.schema.as_ref().map_or("", |s| s.name.as_str());
            unused.could_have_role(&ch.topic, schema)
        })
    }));
    let mut count = |ch: &mcap::Channel<'static>, times: &mut dyn Iterator<Item = u64>| {
        let entry = by_id.entry(ch.id).or_insert_with(|| {
            let schema = ch
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            let role = finder.assign(&ch.topic, &crate::samples::ros2_schema_name(&schema));
            ChannelInfo {
                topic: ch.topic.clone(),
                schema,
                encoding: ch.message_encoding.clone(),
                messages: 0,
                first_ns: u64::MAX,
                last_ns: 0,
                role,
            }
        });
        for t in times {
            entry.messages += 1;
            entry.first_ns = entry.first_ns.min(t);
            entry.last_ns = entry.last_ns.max(t);
        }
    };
    while let Some(item) = source.next_item() {
        match item? {
            crate::SourceItem::Message(m) => count(&m.channel, &mut std::iter::once(m.log_time_ns)),
            crate::SourceItem::Chunk(c) => {
                for ch in &c.channels {
                    let index = c.index.get(&ch.id).map_or(&[][..], Vec::as_slice);
                    count(ch, &mut index.iter().map(|&(t, _)| t));
                }
            }
        }
    }
    Ok(by_id.into_values().collect())
}

/// A metadata record of the file (from its summary's index).
#[derive(Clone, Debug, PartialEq)]
pub struct MetadataInfo {
    /// The record's name (`dgkf` for dgkf's provenance).
    pub name: String,
    /// Its entries.
    pub entries: BTreeMap<String, String>,
}

/// An attachment of the file (from its summary's index).
#[derive(Clone, Debug, PartialEq)]
pub struct AttachmentInfo {
    /// File name.
    pub name: String,
    /// Media type.
    pub media_type: String,
    /// Size of its data, bytes.
    pub bytes: u64,
    /// Its log time, ns.
    pub log_time_ns: u64,
}

/// The file's metadata records and attachments, as its summary indexes them (a file without
/// a readable summary: none listed).
pub fn metadata_and_attachments(path: &Path) -> (Vec<MetadataInfo>, Vec<AttachmentInfo>) {
    use mcap::records::{op, Record};
    let Some(records) = crate::source::summary::summary_records(path) else {
        return (Vec::new(), Vec::new());
    };
    let Some(mut file) = crate::source::summary::open_regular(path).ok() else {
        return (Vec::new(), Vec::new());
    };
    let file_len = file.metadata().map_or(0, |m| m.len());
    let mut metadata = Vec::new();
    let mut attachments = Vec::new();
    // A crafted summary could index one record many times, or bytes that are not a metadata
    // record: each offset is read once, and only a record whose own header says it is a
    // metadata record of the indexed length inside the file.
    let mut seen = std::collections::BTreeSet::new();
    for r in records {
        match r {
            Record::MetadataIndex(mi) => {
                if !seen.insert(mi.offset) {
                    continue;
                }
                let read =
                    match read_indexed(&mut file, file_len, mi.offset, mi.length, op::METADATA) {
                        Some(Record::Metadata(m)) => Some(MetadataInfo {
                            name: m.name,
                            entries: m.metadata,
                        }),
                        _ => None,
                    };
                metadata.extend(read);
            }
            Record::AttachmentIndex(ai) => attachments.push(AttachmentInfo {
                name: ai.name,
                media_type: ai.media_type,
                bytes: ai.data_size,
                log_time_ns: ai.log_time,
            }),
            _ => {}
        }
    }
    (metadata, attachments)
}

/// The data of the attachment named `name`, as the file's summary indexes it; `None` when
/// the file has no readable summary, no such attachment, or the indexed bytes are not an
/// attachment record of at most `max_bytes` inside the file (a crafted index is not followed).
pub fn attachment_data(path: &Path, name: &str, max_bytes: u64) -> Option<Vec<u8>> {
    use mcap::records::{op, Record};
    let records = crate::source::summary::summary_records(path)?;
    let mut file = crate::source::summary::open_regular(path).ok()?;
    let file_len = file.metadata().ok()?.len();
    records.into_iter().find_map(|r| match r {
        Record::AttachmentIndex(ai) if ai.name == name => {
            if ai.length > max_bytes.saturating_add(1024) {
                return None;
            }
            match read_indexed(&mut file, file_len, ai.offset, ai.length, op::ATTACHMENT)? {
                Record::Attachment { header, data, .. } if header.name == name => {
                    Some(data.into_owned())
                }
                _ => None,
            }
        }
        _ => None,
    })
}

/// The record a summary index points at (`offset`, `length`), when the bytes there are inside
/// the file and the record's own header says it is an `opcode` record of that length; `None`
/// otherwise, so that a crafted index is not followed.
fn read_indexed(
    file: &mut std::fs::File,
    file_len: u64,
    offset: u64,
    length: u64,
    opcode: u8,
) -> Option<mcap::records::Record<'static>> {
    use std::io::{Read, Seek, SeekFrom};
    let end = offset.checked_add(length)?;
    if end > file_len || length < 9 {
        return None;
    }
    let mut head = [0u8; 9];
    file.seek(SeekFrom::Start(offset)).ok()?;
    file.read_exact(&mut head).ok()?;
    let body_len = u64::from_le_bytes(head[1..9].try_into().ok()?);
    if head[0] != opcode || body_len.checked_add(9)? != length {
        return None;
    }
    let mut body = vec![0u8; usize::try_from(body_len).ok()?];
    file.read_exact(&mut body).ok()?;
    mcap::parse_record(head[0], &body)
        .ok()
        .map(|r| r.into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record: opcode, body length, body.
    fn record(op: u8, body: &[u8]) -> Vec<u8> {
        let mut r = vec![op];
        r.extend_from_slice(&(body.len() as u64).to_le_bytes());
        r.extend_from_slice(body);
        r
    }

    fn string(s: &str) -> Vec<u8> {
        let mut b = (s.len() as u32).to_le_bytes().to_vec();
        b.extend_from_slice(s.as_bytes());
        b
    }

    /// A summary that indexes one metadata record and 20 000 bogus ones (a huge length at the
    /// file's start, an offset past its end, a record of another kind): the real one is
    /// listed, the rest left out, without reading the file thousands of times over.
    #[test]
    fn a_crafted_metadata_index_is_not_followed() {
        let mut f = mcap::MAGIC.to_vec();
        f.extend(record(0x01, &[string(""), string("test")].concat()));
        let at = f.len() as u64;
        let meta = record(0x0C, &[string("m"), 0u32.to_le_bytes().to_vec()].concat());
        f.extend(&meta);
        f.extend(record(0x0F, &0u32.to_le_bytes()));
        let summary_start = f.len() as u64;
        let index = |offset: u64, length: u64, name: &str| {
            record(
                0x0D,
                &[
                    offset.to_le_bytes().to_vec(),
                    length.to_le_bytes().to_vec(),
                    string(name),
                ]
                .concat(),
            )
        };
        for k in 0..20_000u64 {
            f.extend(match k % 3 {
                0 => index(8, 1_000_000_000, "huge"),
                1 => index(u64::MAX - 4, 100, "past the end"),
                _ => index(8, 30, "the header record"),
            });
        }
        f.extend(index(at, meta.len() as u64, "m"));
        f.extend(record(
            0x02,
            &[summary_start.to_le_bytes(), 0u64.to_le_bytes()].concat()[..]
                .iter()
                .copied()
                .chain(0u32.to_le_bytes())
                .collect::<Vec<u8>>(),
        ));
        f.extend(mcap::MAGIC);
        let path = std::env::temp_dir().join(format!("dgkf-crafted-{}.mcap", std::process::id()));
        std::fs::write(&path, &f).unwrap();
        let started = std::time::Instant::now();
        let (metadata, attachments) = metadata_and_attachments(&path);
        let _ = std::fs::remove_file(&path);
        assert_eq!(metadata.len(), 1, "{metadata:?}");
        assert_eq!(metadata[0].name, "m");
        assert!(attachments.is_empty());
        // Generous: the unguarded read took 12 s here.
        assert!(started.elapsed().as_secs_f64() < 3.0);
    }
}
