//! Why `process` failed.

use std::path::PathBuf;

use dgkf_filter::FilterError;
use dgkf_reader::ReadError;
use dgkf_writer::WriteError;

/// Why `process` failed.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// Reading the input failed.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// Writing the output failed.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// A numerical failure at an epoch.
    #[error("{path}: at epoch t = {time_s:.3} s")]
    Filter {
        /// Input file.
        path: PathBuf,
        /// Epoch time, s.
        time_s: f64,
        /// Cause.
        #[source]
        source: FilterError,
    },
    /// A failure in the smoother's backward pass (its tape, or a covariance).
    #[error("{path}: in the smoother's backward pass")]
    Smoother {
        /// Input file.
        path: PathBuf,
        /// Cause.
        #[source]
        source: FilterError,
    },
    /// A role the model needs has no channel.
    #[error("{path}: {missing}; channels in the file: {channels}")]
    MissingRole {
        /// Input file.
        path: PathBuf,
        /// The roles not found and what was looked for.
        missing: String,
        /// What the file has (topic and schema).
        channels: String,
    },
    /// The writer thread ended early (its error is reported in its place).
    #[error("the output writer stopped")]
    WriterStopped,
    /// The model needs the DG's east channel and a record has none.
    #[error("{path}: model {model} needs the DG's east channel (accel_east_mps2 and velocity_east_mps in every dgkf.DirectionalGyro record), the records at t = {time_s:.3} s have none; use kind \"dg9\" or \"dg9-consistent\" for this log")]
    NoEastChannel {
        /// Input file.
        path: PathBuf,
        /// The model kind.
        model: &'static str,
        /// Epoch time, s (sensor time).
        time_s: f64,
    },
    /// Two epochs more than a day apart.
    #[error("{path}: the time jumps from t = {from_s:.3} s to t = {to_s:.3} s between two epochs ({days:.1} days): a clock that jumped, or logs joined into one, not a gap a heading can be carried over; split the log there", days = (to_s - from_s) / 86400.0)]
    TimeJump {
        /// Input file.
        path: PathBuf,
        /// The last epoch before the jump, s.
        from_s: f64,
        /// The first after it, s.
        to_s: f64,
    },
    /// The smoother's temporary file cannot be made.
    #[error("the smoother's temporary file cannot be made in {dir} (the system temporary folder; TMPDIR sets it): {cause}; set TMPDIR to a writable folder with room for {bytes_per_epoch} bytes per epoch")]
    TempDir {
        /// The folder.
        dir: PathBuf,
        /// The tape's bytes per epoch (beyond the first 8 MB, kept in memory).
        bytes_per_epoch: usize,
        /// Cause.
        cause: std::io::Error,
    },
    /// `/tf_static` cannot give the IMU's mounting.
    #[error("{path}: {cause}")]
    Mounting {
        /// Input file.
        path: PathBuf,
        /// Cause.
        cause: dgkf_nav::TfError,
    },
    /// The IMU stopped for longer than the mechanisation may bridge after the heading was found.
    #[error("{path}: the IMU has no sample for {gap_s:.1} s from t = {from_s:.3} s (more than [imu] max_gap_s = {max_gap_s} s): the heading cannot be carried over the gap; split the log there, or raise [imu] max_gap_s to bridge it with a stale attitude")]
    ImuGap {
        /// Input file.
        path: PathBuf,
        /// The last IMU sample before the gap, s (sensor time).
        from_s: f64,
        /// The gap (to the next IMU sample), s.
        gap_s: f64,
        /// The bound, s.
        max_gap_s: f64,
    },
    /// Both roles exist but no GNSS epoch could be paired with DG records.
    #[error("{path}: no usable epoch: {reason}")]
    NoEpochs {
        /// Input file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}
