#!/usr/bin/env python3
"""ROS 1 bags through rosbags (rosbags.rosbag1, typestore ROS1_NOETIC): the
peer of meshwatch's ROS 1 reader (ingest/tests/it/ros1_peer.rs).

Usage:
  rosbag1_peer.py write OUT.bag none|bz2|lz4 [CHUNK_BYTES] [STEPS]
  rosbag1_peer.py read BAG

`write` writes STEPS (default 12) rounds of messages: nav_msgs/Odometry on
/robot3/odom, geometry_msgs/PoseStamped on /ground_truth/robot3/pose (log
times a little before the odometry's, so that chunks overlap in time),
tf2_msgs/TFMessage on /tf, meshwatch_msgs/Broadcast on /robot3/received,
meshwatch_test/Probe (time, duration, byte, char, arrays) on /probe,
std_msgs/String on /chatter from two publishers (two connections of one
topic), and one std_msgs/Empty on /empty; chunks of CHUNK_BYTES (default
2048) uncompressed. `read` prints what rosbags reads of a bag: its
connections and, per topic, every message in log-time order with its
serialized bytes (hex) and its fields, and its chunks (position, messages).
"""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Reader, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

# ROS 1 definitions written out here, apart from meshwatch's on purpose.
BROADCAST = """
Header header
string sender
string receiver
geometry_msgs/Point position
geometry_msgs/Vector3 velocity
geometry_msgs/Point[] obstacles
string[] neighbors
"""
TF_MESSAGE = "geometry_msgs/TransformStamped[] transforms\n"
PROBE = """
time t
duration d
byte b
char c
uint8[] raw
byte[] signed
bool flag
int16[3] fixed
float32 ratio
uint64 big
string text
string[] words
"""


def typestore():
    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg(BROADCAST, "meshwatch_msgs/msg/Broadcast"))
    ts.register(get_types_from_msg(PROBE, "meshwatch_test/msg/Probe"))
    # Not in rosbags' Noetic store.
    ts.register(get_types_from_msg(TF_MESSAGE, "tf2_msgs/msg/TFMessage"))
    return ts


def to_json(value):
    if dataclasses.is_dataclass(value):
        return {
            f.name: to_json(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if not f.name.startswith("__")
        }
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [to_json(v) for v in value]
    return value


def write(out, compression, chunk_bytes=2048, steps=12):
    ts = typestore()
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    Duration = T["builtin_interfaces/msg/Duration"]
    Header = T["std_msgs/msg/Header"]
    Point = T["geometry_msgs/msg/Point"]
    Vector3 = T["geometry_msgs/msg/Vector3"]
    Quaternion = T["geometry_msgs/msg/Quaternion"]
    Pose = T["geometry_msgs/msg/Pose"]
    base = 1_700_000_000

    def header(k, frame):
        return Header(seq=k, stamp=Time(sec=base + k, nanosec=123_456_789 - k), frame_id=frame)

    def pose(k):
        return Pose(
            position=Point(x=0.1 * k, y=-2.5, z=0.0),
            orientation=Quaternion(x=0.0, y=0.0, z=np.sin(0.05 * k), w=np.cos(0.05 * k)),
        )

    def odometry(k):
        return T["nav_msgs/msg/Odometry"](
            header=header(k, "odom"),
            child_frame_id="base_footprint",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=pose(k), covariance=np.arange(36, dtype=np.float64) / 64.0
            ),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](
                    linear=Vector3(x=0.2, y=0.0, z=0.0), angular=Vector3(x=0.0, y=0.0, z=-0.1 * k)
                ),
                covariance=-np.arange(36, dtype=np.float64) / 128.0,
            ),
        )

    def tf(k):
        Transform = T["geometry_msgs/msg/Transform"]
        stamped = T["geometry_msgs/msg/TransformStamped"](
            header=header(k, "odom"),
            child_frame_id="base_link",
            transform=Transform(
                translation=Vector3(x=1.0 * k, y=2.0, z=0.0),
                rotation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
            ),
        )
        return T["tf2_msgs/msg/TFMessage"](transforms=[stamped] * (k % 3))

    def broadcast(k):
        return T["meshwatch_msgs/msg/Broadcast"](
            header=header(k, "world"),
            sender=f"robot{k % 3 + 1}",
            receiver="robot3",
            position=Point(x=1.5 + k, y=-2.25 * k, z=0.0),
            velocity=Vector3(x=0.125, y=0.5 - k / 8.0, z=0.0),
            obstacles=[Point(x=float(i), y=4.0 + k, z=0.0) for i in range(k % 3)],
            neighbors=[f"robot{10 - i}" for i in range((k + 1) % 3)],
        )

    def probe(k):
        return T["meshwatch_test/msg/Probe"](
            t=Time(sec=base + k, nanosec=999_999_999),
            d=Duration(sec=-k, nanosec=500),
            b=-k,
            c=65 + k,
            raw=np.array([k, 255, 0], dtype=np.uint8),
            signed=np.array([-1, k], dtype=np.int8),
            flag=k % 2 == 1,
            fixed=np.array([-k, 0, k], dtype=np.int16),
            ratio=np.float32(0.25 * k),
            big=2**64 - 1 - k,
            text="ünïcode " * (k % 2),
            words=["a", "", "bc"][: k % 4],
        )

    String = T["std_msgs/msg/String"]
    written = {}
    w = Writer(out)
    if compression != "none":
        w.set_compression(getattr(Writer.CompressionFormat, compression.upper()))
    w.chunk_threshold = chunk_bytes
    with w:
        conns = {
            "/robot3/odom": w.add_connection("/robot3/odom", "nav_msgs/msg/Odometry", typestore=ts),
            "/ground_truth/robot3/pose": w.add_connection(
                "/ground_truth/robot3/pose", "geometry_msgs/msg/PoseStamped", typestore=ts
            ),
            "/tf": w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts, latching=0),
            "/robot3/received": w.add_connection(
                "/robot3/received", "meshwatch_msgs/msg/Broadcast", typestore=ts
            ),
            "/probe": w.add_connection("/probe", "meshwatch_test/msg/Probe", typestore=ts),
            "/chatter": w.add_connection(
                "/chatter", "std_msgs/msg/String", typestore=ts, callerid="/talker"
            ),
            "/chatter#2": w.add_connection(
                "/chatter", "std_msgs/msg/String", typestore=ts, callerid="/other_talker"
            ),
            "/empty": w.add_connection("/empty", "std_msgs/msg/Empty", typestore=ts),
        }

        def put(key, t, msg, msgtype):
            w.write(conns[key], t, ts.serialize_ros1(msg, msgtype))
            topic = key.split("#")[0]
            written.setdefault(topic, []).append({"t": t, "msg": to_json(msg)})

        for k in range(steps):
            t = (base + k) * 10**9 + 100_000_000
            put("/robot3/odom", t, odometry(k), "nav_msgs/msg/Odometry")
            pose_msg = T["geometry_msgs/msg/PoseStamped"](header=header(k, "world"), pose=pose(k))
            put("/ground_truth/robot3/pose", t - 700_000_000, pose_msg, "geometry_msgs/msg/PoseStamped")
            put("/tf", t + 1, tf(k), "tf2_msgs/msg/TFMessage")
            put("/robot3/received", t + 2_000, broadcast(k), "meshwatch_msgs/msg/Broadcast")
            put("/probe", t + 3_000, probe(k), "meshwatch_test/msg/Probe")
            put("/chatter#2" if k % 2 else "/chatter", t + 4_000, String(data=f"hello {k}"), "std_msgs/msg/String")
        put("/empty", (base + steps) * 10**9, T["std_msgs/msg/Empty"](), "std_msgs/msg/Empty")
    for msgs in written.values():
        msgs.sort(key=lambda m: m["t"])
    print(json.dumps({"messages": written}))


def read(path):
    ts = typestore()
    out = {"connections": [], "messages": {}}
    with Reader(path) as r:
        for c in r.connections:
            out["connections"].append(
                {
                    "topic": c.topic,
                    "type": c.msgtype,
                    "definition": c.msgdef.data,
                    "count": c.msgcount,
                    "callerid": c.ext.callerid,
                }
            )
        out["chunks"] = [
            {"pos": c.pos, "count": sum(c.connection_counts.values())} for c in r.chunk_infos
        ]
        out["message_count"] = r.message_count
        out["start_time"] = r.start_time
        out["end_time"] = r.end_time
        for c, t, raw in r.messages():
            msg = ts.deserialize_ros1(raw, c.msgtype)
            out["messages"].setdefault(c.topic, []).append(
                {"t": t, "type": c.msgtype, "raw": bytes(raw).hex(), "msg": to_json(msg)}
            )
    print(json.dumps(out))


if __name__ == "__main__":
    if sys.argv[1] == "write":
        args = sys.argv[2:]
        write(
            Path(args[0]),
            args[1],
            int(args[2]) if len(args) > 2 else 2048,
            int(args[3]) if len(args) > 3 else 12,
        )
    elif sys.argv[1] == "read":
        read(Path(sys.argv[2]))
    else:
        sys.exit(__doc__)
