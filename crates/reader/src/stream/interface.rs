//! The stream's public types besides the samples: its options, the per-channel counts it
//! keeps, the frames it has read, and the items it yields.

use std::collections::BTreeMap;

use crate::samples::{Role, Sample, Topics};
use crate::source::{InputChunk, RawMessage};

/// Per-channel counts kept while streaming.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ChannelStats {
    /// Schema name ("" when none).
    pub schema: String,
    /// Role of the channel, if it has one.
    pub role: Option<Role>,
    /// Messages seen.
    pub messages: u64,
    /// Messages decoded and used.
    pub used: u64,
    /// Skipped messages by reason.
    pub skipped: BTreeMap<String, u64>,
    /// GNSS velocities derived from this channel's fixes ([`crate::decode::derive`]).
    pub derived_velocities: u64,
    /// Attitude samples taken from this IMU channel's orientations ([`crate::samples::attitude`]).
    pub imu_orientations: u64,
}

/// Options of [`SampleStream`].
#[derive(Clone, Debug)]
pub struct StreamOptions {
    /// Topic overrides.
    pub topics: Topics,
    /// Reordering window, ns: samples may arrive this much out of sensor-time order.
    pub reorder_window_ns: i64,
    /// Turn the first bad record into an error.
    pub strict: bool,
    /// Added to every IMU sample's time, ns.
    pub imu_time_offset_ns: i64,
    /// Added to every GNSS record's time, ns.
    pub gnss_time_offset_ns: i64,
}

impl Default for StreamOptions {
    fn default() -> Self {
        StreamOptions {
            topics: Topics::default(),
            reorder_window_ns: 2_000_000_000,
            strict: false,
            imu_time_offset_ns: 0,
            gnss_time_offset_ns: 0,
        }
    }
}

/// What the IMU's mounting is found from: the `/tf_static` transforms read so far and the
/// `header.frame_id` of the IMU channel's first message (ROS IMUs only).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frames {
    /// Every transform read, in file order (a later one for the same child replaces it).
    pub transforms: Vec<crate::decode::cdr::RosTransform>,
    /// The IMU's frame (None: no ROS IMU message yet).
    pub imu_frame: Option<String>,
    /// Counts the changes: a reader that has seen this version has seen everything above.
    pub version: u64,
}

/// What [`SampleStream`] yields: every raw message as it is read (for pass-through) and every
/// decoded sample once its time is settled, in sensor-time order.
#[derive(Clone, Debug)]
pub enum Item {
    /// A message as stored in the file.
    Raw(RawMessage),
    /// A chunk as stored in the file, before its messages (when the source captures chunks).
    Chunk(Box<InputChunk>),
    /// A decoded sample.
    Sample(Sample),
}
