#!/usr/bin/env python3
"""Re-encodes a ROS 2 MCAP (`cdr` messages, `ros2msg` schemas) as a ROS 1 MCAP (`ros1`
messages, `ros1msg` schemas named `pkg/Type`), as a ROS 1 bag converted to MCAP looks.

An independent writer for dgkf's ROS 1 reader: the bytes come from the `rosbags` package's
own CDR → ROS 1 conversion and its ROS 1 (Noetic) message definitions, not from dgkf.

    python3 -m venv target/refenv && target/refenv/bin/pip install mcap rosbags
    target/refenv/bin/python scripts/ros1_from_ros2.py ../shared/data/drive_0708.mcap target/drive_ros1.mcap
"""
import sys

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

# The ROS 1 store lacks tf2_msgs; its definition (tf2_msgs/TFMessage.msg in ROS 1) is one line.
TF_MESSAGE = "geometry_msgs/TransformStamped[] transforms"


def main(src: str, dst: str) -> None:
    ros2 = get_typestore(Stores.ROS2_HUMBLE)
    ros1 = get_typestore(Stores.ROS1_NOETIC)
    for store in (ros1, ros2):
        if "tf2_msgs/msg/TFMessage" not in store.fielddefs:
            store.register(get_types_from_msg(TF_MESSAGE, "tf2_msgs/msg/TFMessage"))
    channels = {}
    with open(src, "rb") as f, open(dst, "wb") as o:
        writer = Writer(o, compression=CompressionType.ZSTD)
        writer.start(profile="ros1", library="rosbags via dgkf/scripts/ros1_from_ros2.py")
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            if channel.id not in channels:
                typename = schema.name  # pkg/msg/Type
                msgdef, md5 = ros1.generate_msgdef(typename)
                name = typename.replace("/msg/", "/")
                sid = writer.register_schema(name, "ros1msg", msgdef.encode())
                cid = writer.register_channel(channel.topic, "ros1", sid, {"md5sum": md5})
                channels[channel.id] = (cid, typename)
            cid, typename = channels[channel.id]
            data = ros2.cdr_to_ros1(message.data, typename)
            writer.add_message(cid, message.log_time, data, message.publish_time, message.sequence)
        writer.finish()


if __name__ == "__main__":
    main(*sys.argv[1:3])
