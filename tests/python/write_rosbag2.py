#!/usr/bin/env python3
"""Write a rosbag2 bag with rosbags, the reverse of check_rosbag2.py.

Usage: write_rosbag2.py OUT_DIR sqlite3|mcap [VERSION]

Writes 10 messages on each of /robot3/odom (nav_msgs/msg/Odometry),
/ground_truth/robot3/pose (geometry_msgs/msg/PoseStamped), /robot3/received
(meshwatch_msgs/msg/Broadcast) and /robot3/status (meshwatch_msgs/msg/Status),
metadata version VERSION (8 or 9, the versions rosbags writes; default 9), custom_data mission/mission.toml. Prints what it wrote
as JSON: {"custom_data": {...}, "messages": {topic: [{"t": ns, "msg": {...}}]}}.
"""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

# The log schema's definitions, written out here apart from meshwatch's
# bundled copy on purpose.
BROADCAST = """
std_msgs/Header header
string sender
string receiver
geometry_msgs/Point position
geometry_msgs/Vector3 velocity
geometry_msgs/Point[] obstacles
string[] neighbors
"""
STATUS = """
std_msgs/Header header
string robot
string mode
string[] compromised
geometry_msgs/Point object_estimate
"""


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


def main(out, storage, version=9):
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg(BROADCAST, "meshwatch_msgs/msg/Broadcast"))
    ts.register(get_types_from_msg(STATUS, "meshwatch_msgs/msg/Status"))
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]
    Point = T["geometry_msgs/msg/Point"]
    Vector3 = T["geometry_msgs/msg/Vector3"]
    Quaternion = T["geometry_msgs/msg/Quaternion"]
    Pose = T["geometry_msgs/msg/Pose"]

    def header(k, frame):
        return Header(stamp=Time(sec=100 + k, nanosec=123_456_789 - k), frame_id=frame)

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
                pose=pose(k), covariance=np.arange(36, dtype=np.float64) * 0.5 + k
            ),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](
                    linear=Vector3(x=0.22, y=0.0, z=0.0),
                    angular=Vector3(x=0.0, y=0.0, z=-0.3 * k),
                ),
                covariance=-np.arange(36, dtype=np.float64) / 7.0,
            ),
        )

    def pose_stamped(k):
        return T["geometry_msgs/msg/PoseStamped"](header=header(k, "world"), pose=pose(k))

    def broadcast(k):
        return T["meshwatch_msgs/msg/Broadcast"](
            header=header(k, "world"),
            sender=f"robot{k % 4 + 1}",
            receiver="" if k % 3 == 0 else "robot3",
            position=Point(x=1.0 / 3.0 + k, y=2.0, z=0.0),
            velocity=Vector3(x=-0.5, y=0.25 * k, z=0.0),
            obstacles=[Point(x=float(i), y=-float(i), z=0.0) for i in range(k % 4)],
            neighbors=[f"robot{i}" for i in range(1, k % 3 + 1)],
        )

    def status(k):
        return T["meshwatch_msgs/msg/Status"](
            header=header(k, "world"),
            robot="robot3",
            mode="hidden" if k % 2 else "primary",
            compromised=["robot4"] * (k % 2),
            object_estimate=Point(x=5.5, y=-1.0 * k, z=0.0),
        )

    topics = [
        ("/robot3/odom", "nav_msgs/msg/Odometry", odometry),
        ("/ground_truth/robot3/pose", "geometry_msgs/msg/PoseStamped", pose_stamped),
        ("/robot3/received", "meshwatch_msgs/msg/Broadcast", broadcast),
        ("/robot3/status", "meshwatch_msgs/msg/Status", status),
    ]
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    written = {}
    custom = {"mission/mission.toml": "[model]\ndt = 0.1\n"}
    with Writer(Path(out), version=version, storage_plugin=plugin) as writer:
        for key, value in custom.items():
            writer.set_custom_data(key, value)
        conns = [(t, ty, make, writer.add_connection(t, ty, typestore=ts)) for t, ty, make in topics]
        for k in range(10):
            for i, (topic, ty, make, conn) in enumerate(conns):
                t = 5_000_000_000 + k * 100_000_000 + i
                msg = make(k)
                writer.write(conn, t, ts.serialize_cdr(msg, ty))
                written.setdefault(topic, []).append({"t": t, "msg": to_json(msg)})
    json.dump({"custom_data": custom, "messages": written}, sys.stdout, indent=1, sort_keys=True)
    print()


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4) or sys.argv[2] not in ("sqlite3", "mcap"):
        print("usage: write_rosbag2.py OUT_DIR sqlite3|mcap [8|9]", file=sys.stderr)
        sys.exit(2)
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]) if len(sys.argv) == 4 else 9)
