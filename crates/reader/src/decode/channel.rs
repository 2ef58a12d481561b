//! How each channel's messages are decoded, chosen once from its schema: native JSON, the
//! fixed ROS layouts, a TwistStamped, or a px4_msgs type by the layout its schema text gives.

use crate::decode::cdr::Wire;
use crate::decode::json::decode;
use crate::decode::ros::{decode_ros_in, decode_twist_stamped, Ros};
use crate::samples::{Bad, Role};

/// How a channel's messages are decoded, chosen once from its schema.
#[derive(Clone, Debug)]
pub enum ChannelDecoder {
    /// By the channel's role: native JSON, or the fixed ROS 2 layouts ([`decode_ros`]).
    ByRole,
    /// `geometry_msgs/msg/TwistStamped` ([`decode_twist_stamped`]).
    TwistStamped,
    /// A px4_msgs type, by the layout in the channel's schema text.
    Px4(Box<crate::decode::px4::Px4Decoder>),
}

impl ChannelDecoder {
    /// The decoder for a channel with `schema` (an error when a px4 schema cannot be used).
    pub fn for_schema(
        schema: Option<&mcap::Schema<'_>>,
    ) -> std::result::Result<ChannelDecoder, crate::decode::ros2msg::SchemaError> {
        Ok(match schema {
            Some(s) if crate::decode::px4::is_px4(&s.name) => ChannelDecoder::Px4(Box::new(
                crate::decode::px4::Px4Decoder::new(&s.name, &s.encoding, &s.data)?,
            )),
            Some(s)
                if crate::samples::ros2_schema_name(&s.name)
                    == crate::samples::schema::ROS_TWIST_STAMPED =>
            {
                ChannelDecoder::TwistStamped
            }
            _ => ChannelDecoder::ByRole,
        })
    }

    /// Decodes one message of `role` in `encoding` (`cdr` is ROS 2, `ros1` ROS 1, anything
    /// else native JSON, which rejects encodings other than `json`).
    pub fn decode(&self, role: Role, encoding: &str, data: &[u8]) -> std::result::Result<Ros, Bad> {
        match (self, Wire::of_encoding(encoding)) {
            (ChannelDecoder::ByRole, Some(wire)) => decode_ros_in(role, wire, data),
            (ChannelDecoder::ByRole, None) => decode(role, encoding, data).map(Ros::Sample),
            (ChannelDecoder::TwistStamped, Some(wire)) => decode_twist_stamped(wire, data),
            (ChannelDecoder::Px4(d), Some(Wire::Cdr)) => d.sample(data).map(Ros::Sample),
            (ChannelDecoder::Px4(_), Some(Wire::Ros1)) | (_, None) => Err(Bad::new(
                "unsupported encoding",
                format!("message encoding `{encoding}` (expected cdr)"),
            )),
        }
    }
}
