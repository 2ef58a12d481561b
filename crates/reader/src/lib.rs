//! Reads MCAP logs for dgkf: streams the file record by record (never the whole file),
//! decodes the native `dgkf.*` JSON channels, finds each channel's role by schema name (or by
//! a configured topic), puts samples in sensor-time order and pairs GNSS epochs with the
//! directional-gyro record interpolated at their time (crates/nav pairs them into epochs).
//!
//! The modules are layers, each naming only those below it (and this root's error types):
//! [`samples`], the vocabulary, and [`source`], the MCAP reading, at the bottom; the decoders
//! ([`decode`]) above the samples; the [`stream`] above the decoders and the source; [`info`]
//! on top. The decoders' modules are re-exported here as they were named before (`cdr`, `px4`,
//! `ros2msg`, `dyncdr`, `derive`, and `attitude` from the samples).
#![deny(missing_docs)]

pub mod decode;
pub mod info;
pub mod samples;
pub mod source;
pub mod stream;

pub use decode::{cdr, derive, dyncdr, px4, ros2msg};
pub use samples::attitude;

pub use samples::{
    AttitudeFrame, AttitudeSample, DgSample, GnssSample, ImuSample, Role, RoleFinder, Sample,
    Topics, TruthSample,
};
pub use source::{InputChunk, McapSource, RawMessage, SourceItem};
pub use stream::{ChannelStats, Frames, Item, SampleStream, StreamOptions};

use std::path::PathBuf;

/// Errors while reading a log.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a readable MCAP (bad magic, truncated, bad CRC, …).
    #[error("{path}: not a readable MCAP file: {detail}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The parser's error chain on one line (its parse errors carry multi-line traces).
        detail: String,
        /// What the MCAP parser found.
        cause: mcap::McapError,
    },
    /// A channel whose schema cannot be used (a px4_msgs definition that does not parse or
    /// lacks a field dgkf needs).
    #[error("{path}: topic {topic}: {source}")]
    Schema {
        /// The file.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// What is wrong with the schema.
        #[source]
        source: Box<decode::ros2msg::SchemaError>,
    },
    /// Which channel has a role cannot be told, or `[topics]` names an unusable one.
    #[error("{path}: {problem}")]
    Roles {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: Box<RoleProblem>,
    },
    /// A channel's stamps stepped back while its log times went on, or jumped ahead while
    /// its log times did not: its clock was reset.
    #[error("{path}: topic {topic}: the header stamps step {} {:.3} s after t = {stamp_s:.3} s ({records} records in a row stamped {}, while their log times {}): the sensor's clock was reset; split the log there, or re-stamp the records after it", if *step_s < 0.0 { "back" } else { "forward" }, step_s.abs(), if *step_s < 0.0 { "before the last one used" } else { "that far ahead of the last one used" }, if *step_s < 0.0 { "go on" } else { "do not jump with them" })]
    ClockStep {
        /// The file.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// How far, s (negative: back).
        step_s: f64,
        /// The last stamp used before the step, s.
        stamp_s: f64,
        /// The records in a row before it.
        records: usize,
    },
    /// Two channels' stamps are on different clocks (their offsets from the log times differ
    /// by more than a minute).
    #[error("{path}: the {what}'s header stamps and the {other}'s differ by {diff_s:.3} s against their log times: they are on different clocks (a boot clock, GPS time against UTC?) or one is logged that late; {}", if key.is_empty() { "re-stamp one of them".to_string() } else { format!("set {key} = {offset_s:.3} to put the {what} on the {other}'s clock") })]
    ClockMismatch {
        /// The file.
        path: PathBuf,
        /// The channel to move, in words.
        what: &'static str,
        /// The channel whose clock is kept.
        other: &'static str,
        /// How far apart, s.
        diff_s: f64,
        /// The key that moves it ("" when there is none).
        key: &'static str,
        /// The value to set, s.
        offset_s: f64,
    },
    /// Records come too far out of log-time order to be put back in order.
    #[error("{path}: topic {topic}: its records come more than the reorder window ({window_s:.0} s) after later records of other channels, 10 in a row: {}", match order {
        source::ReadOrder::Merged => "the file's chunks are read in log-time order, but the messages inside them are not in order; sort the file (mcap sort)",
        source::ReadOrder::LooseMessages => "the file's chunks overlap in log time and it also has messages outside chunks, which dgkf does not merge; sort the file (mcap sort)",
        source::ReadOrder::FileOrder => "the file is not in log-time order (records grouped by topic?) and has no summary with chunk indexes to read it in order; re-index it (mcap recover) or sort it (mcap sort)",
    })]
    FileOrder {
        /// The file.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// The window, s.
        window_s: f64,
        /// How the file was read.
        order: source::ReadOrder,
    },
    /// A chunk larger decompressed than dgkf holds in memory.
    #[error("{path}: a chunk decompresses to {mb} MB, more than dgkf's limit of {limit_mb} MB for one chunk (it is held in memory whole); rewrite the file with smaller chunks (mcap convert, or your recorder's chunk size)")]
    ChunkTooLarge {
        /// The file.
        path: PathBuf,
        /// The chunk's decompressed size, MB.
        mb: u64,
        /// The limit, MB.
        limit_mb: u64,
    },
    /// A record that could not be used (only an error in strict mode).
    #[error("{path}: topic {topic}, message at log time {log_time_ns} ns: {reason}")]
    BadRecord {
        /// The file.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// The message's MCAP log time, ns.
        log_time_ns: u64,
        /// What was wrong.
        reason: String,
    },
}

/// Why the channels' roles cannot be given ([`ReadError::Roles`]).
#[derive(Debug, thiserror::Error)]
pub enum RoleProblem {
    /// Two channels could have a role that one channel has, and `[topics]` does not say which.
    #[error("two channels could be the {what}: {first} ({first_schema}) and {second} ({second_schema}); set [topics] {key} = \"{first}\" (or the other) to choose")]
    Ambiguous {
        /// The role in words.
        what: &'static str,
        /// The channel that had it first.
        first: String,
        /// Its schema.
        first_schema: String,
        /// The other one.
        second: String,
        /// Its schema.
        second_schema: String,
        /// The `[topics]` key.
        key: &'static str,
    },
    /// A `[topics]` key names a channel whose schema the role cannot take.
    #[error("[topics] {key} = \"{topic}\" names a channel of schema {schema}; the {what} role takes {expected}")]
    TopicSchema {
        /// The `[topics]` key.
        key: &'static str,
        /// The topic.
        topic: String,
        /// Its schema.
        schema: String,
        /// The role in words.
        what: &'static str,
        /// The schemas the role takes.
        expected: String,
    },
}

/// An error and its causes on one line: the first line of each, joined by ": ".
pub fn one_line(e: &dyn std::error::Error) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut cur: Option<&dyn std::error::Error> = Some(e);
    while let Some(c) = cur {
        let text = c.to_string();
        let first = text
            .lines()
            .map(str::trim)
            .find(|l| !l.is_empty())
            .unwrap_or("");
        if !first.is_empty() && parts.last().map(String::as_str) != Some(first) {
            parts.push(first.to_string());
        }
        cur = c.source();
    }
    parts.join(": ")
}

/// Result type of this crate.
pub type Result<T> = std::result::Result<T, ReadError>;
