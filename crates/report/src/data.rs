//! The series a report plots, read back from a dgkf output MCAP (streamed, thinned to a
//! bounded number of points per channel).

use std::collections::{BTreeMap, HashSet};
use std::path::Path;

use dgkf_reader::{McapSource, SourceItem};
use serde::Deserialize;

use crate::ReportError;

/// At most this many points of one channel are kept (every `n`-th message when the summary
/// says there are more); rejected updates and coasted epochs are kept apart, up to
/// [`MAX_MARKS`].
pub const MAX_POINTS: u64 = 4000;
/// At most this many rejected or coasted epochs are marked.
pub const MAX_MARKS: usize = 20_000;
/// At most this many truth samples are kept for the truth error (16 bytes each).
pub const MAX_TRUTH: usize = 4_000_000;

/// One heading track (`dgkf.Heading`).
#[derive(Clone, Debug, Default)]
pub struct HeadingSeries {
    /// Time since the first forward epoch, s.
    pub t_s: Vec<f64>,
    /// Corrected heading, deg.
    pub heading_deg: Vec<f64>,
    /// One-sigma heading uncertainty, deg.
    pub sigma_deg: Vec<f64>,
    /// The DG's (or the mechanisation's) own heading, deg.
    pub raw_deg: Vec<f64>,
    /// Epoch times, ns (for the truth error).
    pub time_ns: Vec<i64>,
    /// Messages in all (before thinning).
    pub messages: u64,
}

/// The updates (`dgkf.Innovation`).
#[derive(Clone, Debug, Default)]
pub struct InnovationSeries {
    /// Time, s.
    pub t_s: Vec<f64>,
    /// Per component, its values (m/s or m/s²).
    pub components: Vec<Vec<f64>>,
    /// NIS.
    pub nis: Vec<f64>,
    /// Rejected updates: time s, NIS.
    pub rejected: Vec<(f64, f64)>,
    /// Rejected updates in all.
    pub rejected_count: u64,
    /// The gate's NIS threshold (the last one seen; `None` with the gate off).
    pub gate_nis: Option<f64>,
    /// Updates in all.
    pub messages: u64,
    /// Sum of NIS over all updates (for its mean).
    pub nis_sum: f64,
}

/// Everything the report shows.
#[derive(Clone, Debug, Default)]
pub struct LogData {
    /// First forward epoch, ns (the time origin).
    pub t0_ns: Option<i64>,
    /// `/dgkf/forward/heading`.
    pub forward: HeadingSeries,
    /// `/dgkf/smoothed/heading` (empty without `--smooth`).
    pub smoothed: HeadingSeries,
    /// `/dgkf/innovation`.
    pub innovation: InnovationSeries,
    /// Forward epochs without an update (coasted), s.
    pub coasted_s: Vec<f64>,
    /// Coasted epochs in all.
    pub coasted_count: u64,
    /// `/dgkf/pose`: east, north of the first fix, m.
    pub track_m: Vec<(f64, f64)>,
    /// `/truth` (`dgkf.Truth`): time ns, true heading deg.
    pub truth: Vec<(i64, f64)>,
    /// Truth samples beyond [`MAX_TRUTH`] (the truth plot is then left out).
    pub truth_dropped: bool,
    /// `/dgkf/log` messages (the run summary, warnings, skipped input records): their count.
    pub log_count: u64,
    /// The first [`LOG_LINES`] texts of `/dgkf/log`.
    pub log_lines: Vec<String>,
    /// The `dgkf` metadata record's entries.
    pub metadata: BTreeMap<String, String>,
    /// The `report.json` attachment, when present and readable.
    pub report: Option<serde_json::Value>,
}

/// How many `/dgkf/log` texts are listed.
pub const LOG_LINES: usize = 20;

#[derive(Deserialize)]
struct Stamp {
    sec: i64,
    nsec: i64,
}

impl Stamp {
    fn ns(&self) -> i64 {
        self.sec * 1_000_000_000 + self.nsec
    }
}

#[derive(Deserialize)]
struct HeadingMsg {
    timestamp: Stamp,
    heading_deg: f64,
    heading_sigma_deg: f64,
    raw_heading_deg: f64,
}

#[derive(Deserialize)]
struct InnovationMsg {
    timestamp: Stamp,
    innovation: Vec<f64>,
    nis: f64,
    rejected: bool,
    #[serde(default)]
    gate_nis: Option<f64>,
}

#[derive(Deserialize)]
struct Vec3 {
    x: f64,
    y: f64,
}

#[derive(Deserialize)]
struct PoseBody {
    position: Vec3,
}

#[derive(Deserialize)]
struct PoseMsg {
    pose: PoseBody,
}

#[derive(Deserialize)]
struct TruthMsg {
    timestamp: Stamp,
    heading_deg: f64,
}

#[derive(Deserialize)]
struct LogMsg {
    message: String,
}

/// Every `stride`-th message of a channel, by the summary's message counts.
struct Thinning {
    counts: BTreeMap<String, u64>,
    seen: BTreeMap<&'static str, u64>,
}

impl Thinning {
    fn keep(&mut self, topic: &'static str) -> bool {
        let total = self.counts.get(topic).copied().unwrap_or(0);
        let stride = total.div_ceil(MAX_POINTS).max(1);
        let n = self.seen.entry(topic).or_insert(0);
        *n += 1;
        (*n - 1).is_multiple_of(stride)
    }
}

const FORWARD: &str = "/dgkf/forward/heading";
const SMOOTHED: &str = "/dgkf/smoothed/heading";
const INNOVATION: &str = "/dgkf/innovation";
const POSE: &str = "/dgkf/pose";
const LOG: &str = "/dgkf/log";

/// Reads what a report needs from the output MCAP at `path`, front to back.
pub fn read(path: &Path) -> Result<LogData, ReportError> {
    let mut source = McapSource::open(path)?;
    let counts = message_counts(&source);
    let mut thin = Thinning {
        counts,
        seen: BTreeMap::new(),
    };
    let mut d = LogData::default();
    let mut updated: HashSet<i64> = HashSet::new();
    let mut forward_times: Vec<i64> = Vec::new();
    let mut has_forward_channel = false;
    while let Some(item) = source.next_item() {
        let m = match item? {
            SourceItem::Message(m) => m,
            SourceItem::Chunk(_) => continue,
        };
        let topic = m.channel.topic.as_str();
        let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
        let bad = |detail: serde_json::Error| ReportError::Message {
            path: path.to_path_buf(),
            topic: topic.to_string(),
            log_time_s: m.log_time_ns as f64 * 1e-9,
            detail: detail.to_string(),
        };
        match (topic, schema) {
            (FORWARD, "dgkf.Heading") | (SMOOTHED, "dgkf.Heading") => {
                has_forward_channel |= topic == FORWARD;
                let h: HeadingMsg = serde_json::from_slice(&m.data).map_err(bad)?;
                let ns = h.timestamp.ns();
                let t0 = *d.t0_ns.get_or_insert(ns);
                let series = if topic == FORWARD {
                    forward_times.push(ns);
                    &mut d.forward
                } else {
                    &mut d.smoothed
                };
                series.messages += 1;
                if thin.keep(if topic == FORWARD { FORWARD } else { SMOOTHED }) {
                    series.t_s.push((ns - t0) as f64 * 1e-9);
                    series.time_ns.push(ns);
                    series.heading_deg.push(h.heading_deg);
                    series.sigma_deg.push(h.heading_sigma_deg);
                    series.raw_deg.push(h.raw_heading_deg);
                }
            }
            (INNOVATION, "dgkf.Innovation") => {
                let u: InnovationMsg = serde_json::from_slice(&m.data).map_err(bad)?;
                let ns = u.timestamp.ns();
                let t = (ns - d.t0_ns.unwrap_or(ns)) as f64 * 1e-9;
                updated.insert(ns);
                let s = &mut d.innovation;
                s.messages += 1;
                s.nis_sum += u.nis;
                s.gate_nis = u.gate_nis;
                if u.rejected {
                    s.rejected_count += 1;
                    if s.rejected.len() < MAX_MARKS {
                        s.rejected.push((t, u.nis));
                    }
                }
                if thin.keep(INNOVATION) {
                    if s.components.len() < u.innovation.len() {
                        s.components.resize(u.innovation.len(), Vec::new());
                    }
                    s.t_s.push(t);
                    s.nis.push(u.nis);
                    for (c, v) in s.components.iter_mut().zip(&u.innovation) {
                        c.push(*v);
                    }
                }
            }
            (POSE, "foxglove.PoseInFrame") if thin.keep(POSE) => {
                let p: PoseMsg = serde_json::from_slice(&m.data).map_err(bad)?;
                d.track_m.push((p.pose.position.x, p.pose.position.y));
            }
            (_, "dgkf.Truth") => {
                if d.truth.len() >= MAX_TRUTH {
                    d.truth_dropped = true;
                    continue;
                }
                let t: TruthMsg = serde_json::from_slice(&m.data).map_err(bad)?;
                d.truth.push((t.timestamp.ns(), t.heading_deg));
            }
            (LOG, "foxglove.Log") => {
                d.log_count += 1;
                if d.log_lines.len() < LOG_LINES {
                    let l: LogMsg = serde_json::from_slice(&m.data).map_err(bad)?;
                    d.log_lines.push(l.message);
                }
            }
            _ => {}
        }
    }
    if !has_forward_channel {
        return Err(ReportError::NotAnOutput {
            path: path.to_path_buf(),
        });
    }
    let t0 = d.t0_ns.unwrap_or(0);
    for ns in forward_times {
        if !updated.contains(&ns) {
            d.coasted_count += 1;
            if d.coasted_s.len() < MAX_MARKS {
                d.coasted_s.push((ns - t0) as f64 * 1e-9);
            }
        }
    }
    d.truth.sort_by_key(|(t, _)| *t);
    let (metadata, _) = dgkf_reader::info::metadata_and_attachments(path);
    if let Some(m) = metadata.into_iter().find(|m| m.name == "dgkf") {
        d.metadata = m.entries;
    }
    d.report = dgkf_reader::info::attachment_data(path, "report.json", 64 << 20)
        .and_then(|bytes| serde_json::from_slice(&bytes).ok());
    Ok(d)
}

/// Messages per topic, from the summary's statistics and channels (empty without them).
fn message_counts(source: &McapSource) -> BTreeMap<String, u64> {
    use mcap::records::Record;
    let mut topics = BTreeMap::new();
    let mut per_id = BTreeMap::new();
    for r in source.summary().unwrap_or(&[]) {
        match r {
            Record::Channel(c) => {
                topics.insert(c.id, c.topic.clone());
            }
            Record::Statistics(s) => per_id.clone_from(&s.channel_message_counts),
            _ => {}
        }
    }
    let mut counts = BTreeMap::new();
    for (id, n) in per_id {
        if let Some(t) = topics.get(&id) {
            *counts.entry(t.clone()).or_insert(0) += n;
        }
    }
    counts
}

/// The truth heading at `ns`, interpolated (across the 0/360 wrap); `None` outside the truth.
pub fn truth_at(truth: &[(i64, f64)], ns: i64) -> Option<f64> {
    let i = truth.partition_point(|(t, _)| *t < ns);
    let (t1, h1) = *truth.get(i)?;
    if t1 == ns {
        return Some(h1);
    }
    let (t0, h0) = *truth.get(i.checked_sub(1)?)?;
    let f = (ns - t0) as f64 / (t1 - t0) as f64;
    Some((h0 + f * wrap_deg(h1 - h0)).rem_euclid(360.0))
}

/// An angle difference into [-180, 180) deg.
pub fn wrap_deg(d: f64) -> f64 {
    (d + 180.0).rem_euclid(360.0) - 180.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truth_interpolates_across_north() {
        let truth = [(0, 359.0), (10, 1.0), (20, 3.0)];
        assert!((truth_at(&truth, 5).unwrap() - 0.0).abs() < 1e-12);
        assert!((truth_at(&truth, 15).unwrap() - 2.0).abs() < 1e-12);
        assert_eq!(truth_at(&truth, 10), Some(1.0));
        assert_eq!(truth_at(&truth, 21), None);
        assert_eq!(truth_at(&truth, -1), None);
        assert!((wrap_deg(359.0 - 1.0) + 2.0).abs() < 1e-12);
    }
}
