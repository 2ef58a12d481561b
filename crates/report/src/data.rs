//! The series a report plots, read back from a dgkf output MCAP: streamed, each series
//! thinned as it grows (so its memory is bounded whatever the log's length, and no count in
//! the file's summary is trusted), every value checked to be one dgkf could have written.

use std::collections::{BTreeMap, HashSet};
use std::path::Path;

use dgkf_reader::{McapSource, SourceItem};
use serde::Deserialize;

use crate::ReportError;

/// A series keeps between this many and twice this many points (every n-th, n doubling).
pub const MAX_POINTS: usize = 4000;
/// At most this many rejected or coasted epochs are marked.
pub const MAX_MARKS: usize = 20_000;
/// At most this many truth samples are kept for the truth error (16 bytes each).
pub const MAX_TRUTH: usize = 4_000_000;
/// At most this many innovation components are read (dgkf's models have up to 6).
pub const MAX_COMPONENTS: usize = 16;
/// How many `/dgkf/log` warnings are listed.
pub const LOG_LINES: usize = 20;
/// A listed log text is cut at this many characters.
const LOG_CHARS: usize = 300;

/// A streamed series thinned to every `stride`-th item, the stride doubling whenever the
/// kept items reach `2 × MAX_POINTS`.
#[derive(Clone, Debug)]
pub struct Thinned<T> {
    /// The kept items, in arrival order.
    pub items: Vec<T>,
    stride: u64,
    seen: u64,
}

impl<T> Default for Thinned<T> {
    fn default() -> Self {
        Thinned {
            items: Vec::new(),
            stride: 1,
            seen: 0,
        }
    }
}

impl<T> Thinned<T> {
    /// Offers the next item.
    pub fn push(&mut self, item: T) {
        if self.seen.is_multiple_of(self.stride) {
            self.items.push(item);
            if self.items.len() >= 2 * MAX_POINTS {
                let mut k = 0;
                self.items.retain(|_| {
                    k += 1;
                    (k - 1) % 2 == 0
                });
                self.stride *= 2;
            }
        }
        self.seen += 1;
    }

    /// Items offered in all.
    pub fn seen(&self) -> u64 {
        self.seen
    }
}

/// One epoch of a heading track (`dgkf.Heading`).
#[derive(Clone, Copy, Debug)]
pub struct HeadingPoint {
    /// Epoch time, ns.
    pub time_ns: i64,
    /// Corrected heading, deg.
    pub heading_deg: f64,
    /// One-sigma heading uncertainty, deg.
    pub sigma_deg: f64,
    /// The DG's (or the mechanisation's) own heading, deg.
    pub raw_deg: f64,
}

/// One update (`dgkf.Innovation`).
#[derive(Clone, Debug)]
pub struct UpdatePoint {
    /// Time, ns.
    pub time_ns: i64,
    /// The innovation's components (masked ones are 0).
    pub innovation: Vec<f64>,
    /// NIS.
    pub nis: f64,
    /// Its dimension: the components measured (non-zero).
    pub dim: usize,
    /// Rejected by the gate (and not used late).
    pub rejected: bool,
}

/// Everything the report shows.
#[derive(Clone, Debug, Default)]
pub struct LogData {
    /// First forward epoch, ns (the time origin).
    pub t0_ns: Option<i64>,
    /// `/dgkf/forward/heading`.
    pub forward: Thinned<HeadingPoint>,
    /// `/dgkf/smoothed/heading` (empty without `--smooth`).
    pub smoothed: Thinned<HeadingPoint>,
    /// `/dgkf/innovation`.
    pub updates: Thinned<UpdatePoint>,
    /// Rejected updates: time ns, NIS (the first [`MAX_MARKS`]).
    pub rejected: Vec<(i64, f64)>,
    /// Rejected updates in all (not counting those used late).
    pub rejected_count: u64,
    /// Updates rejected at their epoch and used late (the look-ahead gate).
    pub reinstated_count: u64,
    /// Sum of NIS and of the dimension over the accepted updates.
    pub accepted_nis_dim: (f64, u64),
    /// Accepted updates in all.
    pub accepted_count: u64,
    /// The gate's NIS threshold (the last one seen; `None` with the gate off).
    pub gate_nis: Option<f64>,
    /// Innovation components seen (the longest innovation, up to [`MAX_COMPONENTS`]).
    pub components: usize,
    /// Forward epochs without an update (coasted): times ns (the first [`MAX_MARKS`]).
    pub coasted_ns: Vec<i64>,
    /// Coasted epochs in all.
    pub coasted_count: u64,
    /// `/dgkf/pose`: time ns, east and north of the first fix, m.
    pub track: Thinned<(i64, f64, f64)>,
    /// `/truth` (`dgkf.Truth`): time ns, true heading deg.
    pub truth: Vec<(i64, f64)>,
    /// Truth samples beyond [`MAX_TRUTH`] (the truth plot is then left out).
    pub truth_dropped: bool,
    /// `/dgkf/log` messages in all, and by level.
    pub log_count: u64,
    /// `/dgkf/log` messages by level (1 debug … 5 fatal).
    pub log_levels: BTreeMap<u8, u64>,
    /// The run's summary line (the last level-2 message).
    pub log_summary: Option<String>,
    /// The first [`LOG_LINES`] other messages: time ns, level, text.
    pub log_lines: Vec<(i64, u8, String)>,
    /// The `dgkf` metadata record's entries.
    pub metadata: BTreeMap<String, String>,
    /// The `report.json` attachment, when present and readable.
    pub report: Option<serde_json::Value>,
}

impl LogData {
    /// Seconds since the first forward epoch.
    pub fn t_s(&self, ns: i64) -> f64 {
        (ns as f64 - self.t0_ns.unwrap_or(0) as f64) * 1e-9
    }
}

#[derive(Deserialize)]
struct Stamp {
    sec: i64,
    nsec: i64,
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
    #[serde(default)]
    reinstated: bool,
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
    timestamp: Stamp,
    pose: PoseBody,
}

#[derive(Deserialize)]
struct TruthMsg {
    timestamp: Stamp,
    heading_deg: f64,
}

#[derive(Deserialize)]
struct LogMsg {
    timestamp: Stamp,
    level: u8,
    message: String,
}

const FORWARD: &str = "/dgkf/forward/heading";
const SMOOTHED: &str = "/dgkf/smoothed/heading";
const INNOVATION: &str = "/dgkf/innovation";
const POSE: &str = "/dgkf/pose";
const LOG: &str = "/dgkf/log";

/// Bounds a value dgkf writes stays inside; beyond them the file was not written by dgkf.
const ANGLE_DEG: f64 = 1e6;
const POSITION_M: f64 = 1e9;
const INNOVATION_MAX: f64 = 1e9;
const NIS_MAX: f64 = 1e15;

/// A value outside `±limit` (or not finite), named for the error.
fn check(name: &str, v: f64, limit: f64) -> Result<f64, String> {
    if v.is_finite() && v.abs() <= limit {
        Ok(v)
    } else {
        Err(format!(
            "{name} = {v} is not a value dgkf writes (beyond ±{limit:e})"
        ))
    }
}

fn stamp_ns(s: &Stamp) -> Result<i64, String> {
    (0..=999_999_999)
        .contains(&s.nsec)
        .then(|| s.sec.checked_mul(1_000_000_000)?.checked_add(s.nsec))
        .flatten()
        .filter(|ns| *ns >= 0)
        .ok_or_else(|| {
            format!(
                "timestamp {}.{:09} s is not a time dgkf writes",
                s.sec, s.nsec
            )
        })
}

/// Reads what a report needs from the output MCAP at `path`, front to back.
pub fn read(path: &Path) -> Result<LogData, ReportError> {
    let mut source = McapSource::open(path)?;
    let mut d = LogData::default();
    let mut updated: HashSet<i64> = HashSet::new();
    let mut forward_times: Vec<i64> = Vec::new();
    while let Some(item) = source.next_item() {
        let m = match item? {
            SourceItem::Message(m) => m,
            SourceItem::Chunk(_) => continue,
        };
        let topic = m.channel.topic.as_str();
        let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
        let bad = |detail: String| ReportError::Message {
            path: path.to_path_buf(),
            topic: topic.to_string(),
            log_time_s: m.log_time_ns as f64 * 1e-9,
            detail,
        };
        let json = |e: serde_json::Error| bad(e.to_string());
        match (topic, schema) {
            (FORWARD, "dgkf.Heading") | (SMOOTHED, "dgkf.Heading") => {
                let h: HeadingMsg = serde_json::from_slice(&m.data).map_err(json)?;
                let p = HeadingPoint {
                    time_ns: stamp_ns(&h.timestamp).map_err(bad)?,
                    heading_deg: check("heading_deg", h.heading_deg, ANGLE_DEG).map_err(bad)?,
                    sigma_deg: check("heading_sigma_deg", h.heading_sigma_deg, ANGLE_DEG)
                        .map_err(bad)?
                        .abs(),
                    raw_deg: check("raw_heading_deg", h.raw_heading_deg, ANGLE_DEG).map_err(bad)?,
                };
                if topic == FORWARD {
                    d.t0_ns.get_or_insert(p.time_ns);
                    forward_times.push(p.time_ns);
                    d.forward.push(p);
                } else {
                    d.smoothed.push(p);
                }
            }
            (INNOVATION, "dgkf.Innovation") => {
                let u: InnovationMsg = serde_json::from_slice(&m.data).map_err(json)?;
                let time_ns = stamp_ns(&u.timestamp).map_err(bad)?;
                let nis = check("nis", u.nis, NIS_MAX).map_err(bad)?.abs();
                if let Some(g) = u.gate_nis {
                    d.gate_nis = Some(check("gate_nis", g, NIS_MAX).map_err(bad)?);
                }
                let mut innovation = u.innovation;
                innovation.truncate(MAX_COMPONENTS);
                for v in &innovation {
                    check("an innovation component", *v, INNOVATION_MAX).map_err(bad)?;
                }
                let dim = innovation.iter().filter(|v| **v != 0.0).count();
                d.components = d.components.max(innovation.len());
                updated.insert(time_ns);
                // Used late: neither rejected nor among the updates taken at their epoch
                // (whose NIS the report's `nis_mean` averages).
                let rejected = u.rejected && !u.reinstated;
                if u.reinstated {
                    d.reinstated_count += 1;
                } else if rejected {
                    d.rejected_count += 1;
                    if d.rejected.len() < MAX_MARKS {
                        d.rejected.push((time_ns, nis));
                    }
                } else {
                    d.accepted_count += 1;
                    d.accepted_nis_dim.0 += nis;
                    d.accepted_nis_dim.1 += dim as u64;
                }
                d.updates.push(UpdatePoint {
                    time_ns,
                    innovation,
                    nis,
                    dim,
                    rejected,
                });
            }
            (POSE, "foxglove.PoseInFrame") => {
                let p: PoseMsg = serde_json::from_slice(&m.data).map_err(json)?;
                let t = stamp_ns(&p.timestamp).map_err(bad)?;
                let x = check("pose.position.x", p.pose.position.x, POSITION_M).map_err(bad)?;
                let y = check("pose.position.y", p.pose.position.y, POSITION_M).map_err(bad)?;
                d.track.push((t, x, y));
            }
            (_, "dgkf.Truth") => {
                if d.truth.len() >= MAX_TRUTH {
                    d.truth_dropped = true;
                    continue;
                }
                let t: TruthMsg = serde_json::from_slice(&m.data).map_err(json)?;
                let ns = stamp_ns(&t.timestamp).map_err(bad)?;
                d.truth.push((
                    ns,
                    check("heading_deg", t.heading_deg, ANGLE_DEG).map_err(bad)?,
                ));
            }
            (LOG, "foxglove.Log") => {
                let l: LogMsg = serde_json::from_slice(&m.data).map_err(json)?;
                d.log_count += 1;
                *d.log_levels.entry(l.level).or_insert(0) += 1;
                let text: String = l.message.chars().take(LOG_CHARS).collect();
                if l.level == 2 && text.starts_with("dgkf ") {
                    d.log_summary = Some(text);
                } else if d.log_lines.len() < LOG_LINES {
                    let t = stamp_ns(&l.timestamp).unwrap_or(0);
                    d.log_lines.push((t, l.level, text));
                }
            }
            _ => {}
        }
    }
    if forward_times.is_empty() {
        return Err(ReportError::NotAnOutput {
            path: path.to_path_buf(),
        });
    }
    for ns in forward_times {
        if !updated.contains(&ns) {
            d.coasted_count += 1;
            if d.coasted_ns.len() < MAX_MARKS {
                d.coasted_ns.push(ns);
            }
        }
    }
    d.truth.sort_by_key(|(t, _)| *t);
    d.track.items.sort_by_key(|p| p.0);
    let (metadata, _) = dgkf_reader::info::metadata_and_attachments(path);
    if let Some(m) = metadata.into_iter().find(|m| m.name == "dgkf") {
        d.metadata = m.entries;
    }
    d.report = dgkf_reader::info::attachment_data(path, "report.json", 64 << 20)
        .and_then(|bytes| serde_json::from_slice(&bytes).ok());
    Ok(d)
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

    #[test]
    fn thinning_keeps_an_even_spread_within_its_bound() {
        for n in [10u64, 7999, 8000, 100_000, 1_000_003] {
            let mut t = Thinned::default();
            (0..n).for_each(|i| t.push(i));
            assert!(t.items.len() < 2 * MAX_POINTS, "{n}");
            assert!(t.items.len() >= MAX_POINTS.min(n as usize), "{n}");
            let step = t.items[1] - t.items[0];
            assert!(t.items.windows(2).all(|w| w[1] - w[0] == step), "{n}");
            assert_eq!(t.items[0], 0);
            assert_eq!(t.seen(), n);
        }
    }

    #[test]
    fn values_dgkf_never_writes_are_refused() {
        assert!(check("x", -4e9, ANGLE_DEG).is_err());
        assert!(check("x", f64::INFINITY, ANGLE_DEG).is_err());
        assert_eq!(check("x", 359.9, ANGLE_DEG), Ok(359.9));
        assert!(stamp_ns(&Stamp {
            sec: 9_223_372_036,
            nsec: 900_000_000
        })
        .is_err());
        assert!(stamp_ns(&Stamp { sec: 1, nsec: -1 }).is_err());
        assert_eq!(stamp_ns(&Stamp { sec: 2, nsec: 5 }), Ok(2_000_000_005));
    }
}
