"""Regenerates the ROS 1 fixture pair from a simulated ROS 2 log, with an independent writer.

    python3 -m venv target/refenv && target/refenv/bin/pip install mcap rosbags
    cargo run --release -- simulate --scenario imu-drive-ros --seed 1 -o target/sim_ros.mcap
    target/refenv/bin/python tests/data/make_ros1.py target/sim_ros.mcap

writes tests/data/ros1_pair.ros2.mcap (the log's first 3 s of ROS topics, plus its GNSS
velocities again as geometry_msgs/msg/TwistStamped on /gps/vel) and tests/data/ros1_pair.ros1.mcap:
the same messages as `rosbags` serialises them for ROS 1 (scripts/ros1_from_ros2.py).
tests/ros.rs decodes both and checks every sample is the same.
"""
import os, sys

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "..", "scripts"))
import ros1_from_ros2  # noqa: E402

ros2 = get_typestore(Stores.ROS2_HUMBLE)
src = sys.argv[1]
pair2 = os.path.join(here, "ros1_pair.ros2.mcap")
with open(src, "rb") as f, open(pair2, "wb") as o:
    w = Writer(o, compression=CompressionType.ZSTD)
    w.start(profile="ros2", library="dgkf/tests/data/make_ros1.py")
    chans, t0 = {}, None
    for schema, ch, m in make_reader(f).iter_messages(log_time_order=True):
        if schema is None or schema.encoding != "ros2msg":
            continue
        t0 = m.log_time if t0 is None else t0
        if m.log_time - t0 > 3_000_000_000:
            break
        out = [(ch.topic, schema, m.data)]
        if ch.topic == "/gnss/fix_velocity":
            v = ros2.deserialize_cdr(m.data, schema.name)
            T = ros2.types["geometry_msgs/msg/TwistStamped"]
            ts = T(header=v.header, twist=v.twist.twist)
            out.append(("/gps/vel", "geometry_msgs/msg/TwistStamped",
                        ros2.serialize_cdr(ts, "geometry_msgs/msg/TwistStamped")))
        for topic, sch, data in out:
            if topic not in chans:
                name = sch if isinstance(sch, str) else sch.name
                text = b"" if isinstance(sch, str) else sch.data
                sid = w.register_schema(name, "ros2msg", text)
                chans[topic] = w.register_channel(topic, "cdr", sid)
            w.add_message(chans[topic], m.log_time, bytes(data), m.publish_time)
    w.finish()
ros1_from_ros2.main(pair2, os.path.join(here, "ros1_pair.ros1.mcap"))
