//! The decoders, the layer above the vocabulary ([`crate::samples`], the only part of the
//! crate they use besides each other): record bytes → samples, each format in its own module.
//!
//! - [`cdr`]: ROS 2 CDR (and ROS 1) reading of the fixed message types dgkf reads;
//!   [`ros2msg`] parses `.msg` schema text and [`dyncdr`] reads a CDR payload by it.
//! - [`json`]: the native `dgkf.*` JSON channels; [`ros`]: the ROS messages of fixed layout;
//!   [`px4`]: px4_msgs by the layout their schema text gives.
//! - [`check`]: the checks every decoder applies (finite, in range);
//!   [`derive`]: GNSS velocity derived from fixes.
//! - [`channel`]: the decoder a channel's schema calls for ([`ChannelDecoder`]).
//!
//! A new format (ULog, DataFlash) is one more module here, using [`check`] and the samples.

pub mod cdr;
pub mod channel;
pub mod check;
pub mod derive;
pub mod dyncdr;
pub mod json;
pub mod px4;
pub mod ros;
pub mod ros2msg;

pub use channel::ChannelDecoder;
pub use check::MAX_SPEED_MPS;
pub use json::decode;
pub use ros::{decode_ros, decode_ros_in, decode_twist_stamped, Ros, RosVelocity, NO_FIX};
