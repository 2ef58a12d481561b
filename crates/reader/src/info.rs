//! A summary of any MCAP file: channels, counts, rates, time span, roles.

use std::collections::BTreeMap;
use std::path::Path;

use crate::samples::{Role, RoleFinder, Topics};
use crate::source::McapSource;
use crate::Result;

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
            (self.messages - 1) as f64 / ((self.last_ns - self.first_ns) as f64 * 1e-9)
        }
    }
}

/// Reads the whole file (streaming) and summarises its channels.
pub fn summarize(path: &Path, topics: &Topics) -> Result<Vec<ChannelInfo>> {
    let mut by_id: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
    let mut finder = RoleFinder::new(topics.clone());
    for m in McapSource::open(path)? {
        let m = m?;
        let ch = &m.channel;
        let entry = by_id.entry(ch.id).or_insert_with(|| {
            let schema = ch
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            let role = finder.assign(&ch.topic, &schema);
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
        entry.messages += 1;
        entry.first_ns = entry.first_ns.min(m.log_time_ns);
        entry.last_ns = entry.last_ns.max(m.log_time_ns);
    }
    Ok(by_id.into_values().collect())
}
