//! Reads MCAP logs for dgkf: streams the file record by record (never the whole file),
//! decodes the native `dgkf.*` JSON channels, finds each channel's role by schema name (or by
//! a configured topic), puts samples in sensor-time order and pairs GNSS epochs with the
//! directional-gyro record interpolated at their time.
#![deny(missing_docs)]

pub mod epochs;
pub mod info;
pub mod samples;
pub mod source;

pub use epochs::{DgAt, Epoch, EpochAssembler};
pub use samples::{
    ChannelStats, DgSample, GnssSample, Role, RoleFinder, Sample, SampleStream, StreamOptions,
    Topics, TruthSample,
};
pub use source::{McapSource, RawMessage};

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
    #[error("{path}: not a readable MCAP file")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the MCAP parser found.
        #[source]
        source: mcap::McapError,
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

/// Result type of this crate.
pub type Result<T> = std::result::Result<T, ReadError>;
