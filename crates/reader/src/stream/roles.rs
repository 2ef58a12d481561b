//! The roles of the channels a file's summary lists, known before any message is read: the
//! stream decides from them whether to derive GNSS velocities and which channels to wait for.

use std::collections::BTreeMap;
use std::path::Path;

use crate::samples::{Role, RoleFinder, Topics};

/// The roles of the channels an MCAP's summary lists with at least one message (by the same
/// rules as the stream: configured topics, else schema names). `None` when the file has no
/// readable summary (a truncated recording, say): then only reading it tells.
pub fn summary_roles(path: &Path, topics: &Topics) -> Option<std::collections::BTreeSet<Role>> {
    roles_in_summary(&crate::source::summary::summary_records(path)?, topics)
}

/// [`summary_roles`] from the summary's records ([`McapSource::summary`]).
pub fn roles_in_summary(
    records: &[mcap::records::Record<'static>],
    topics: &Topics,
) -> Option<std::collections::BTreeSet<Role>> {
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut channels: Vec<(u16, String, u16)> = Vec::new();
    let mut counts: Option<BTreeMap<u16, u64>> = None;
    for record in records {
        match record {
            mcap::records::Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name.clone());
            }
            mcap::records::Record::Channel(c) => {
                channels.push((c.id, c.topic.clone(), c.schema_id))
            }
            mcap::records::Record::Statistics(s) => counts = Some(s.channel_message_counts.clone()),
            _ => {}
        }
    }
    if channels.is_empty() {
        return None;
    }
    let mut finder = RoleFinder::new(topics.clone());
    let mut roles = std::collections::BTreeSet::new();
    for (id, topic, schema_id) in channels {
        if counts
            .as_ref()
            .is_some_and(|c| c.get(&id).copied().unwrap_or(0) == 0)
        {
            continue;
        }
        let schema = schemas.get(&schema_id).map(String::as_str).unwrap_or("");
        if let Some(role) = finder.assign(&topic, &crate::samples::ros2_schema_name(schema)) {
            roles.insert(role);
        }
    }
    Some(roles)
}

#[cfg(test)]
mod tests {
    use super::*;
    /// An MCAP with a DG channel (with or without messages) and an IMU channel with one.
    fn log(dg_messages: usize) -> Vec<u8> {
        let mut buf = Vec::new();
        let mut w = mcap::Writer::new(std::io::Cursor::new(&mut buf)).unwrap();
        let dg = w
            .add_schema("dgkf.DirectionalGyro", "jsonschema", b"{}")
            .unwrap();
        let dg = w.add_channel(dg, "/dg", "json", &BTreeMap::new()).unwrap();
        let imu = w.add_schema("sensor_msgs/msg/Imu", "ros2msg", b"").unwrap();
        let imu = w.add_channel(imu, "/imu", "cdr", &BTreeMap::new()).unwrap();
        let header = |channel_id| mcap::records::MessageHeader {
            channel_id,
            sequence: 0,
            log_time: 1,
            publish_time: 1,
        };
        w.write_to_known_channel(&header(imu), b"x").unwrap();
        for _ in 0..dg_messages {
            w.write_to_known_channel(&header(dg), b"{}").unwrap();
        }
        w.finish().unwrap();
        drop(w);
        buf
    }

    fn roles_of(bytes: &[u8]) -> Option<std::collections::BTreeSet<Role>> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("log.mcap");
        std::fs::write(&p, bytes).unwrap();
        summary_roles(&p, &Topics::default())
    }

    #[test]
    fn roles_come_from_the_summary_and_empty_channels_do_not_count() {
        let both = roles_of(&log(2)).unwrap();
        assert!(both.contains(&Role::Dg) && both.contains(&Role::Imu));
        let imu_only = roles_of(&log(0)).unwrap();
        assert!(!imu_only.contains(&Role::Dg) && imu_only.contains(&Role::Imu));
        // No summary readable: the caller must read the log itself.
        let full = log(2);
        assert_eq!(roles_of(&full[..full.len() - 20]), None);
        assert_eq!(
            roles_of(b"not an mcap at all, long enough to have a tail"),
            None
        );
    }
}
