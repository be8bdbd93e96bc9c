#!/usr/bin/env python3
"""Write an odometry-only rosbag2 bag with rosbags, from a meshwatch log.

Usage: odometry_bag.py IN.mcap OUT_DIR

Reads every Broadcast of IN.mcap with Foxglove's reader (one copy per
sender and stamp: what the sender's teammates heard, tampering included) and
writes, with rosbags' own writer and type store (ROS 2 Humble, sqlite3
storage), each sender's broadcasts as a standard nav_msgs/msg/Odometry on
/<sender>/odom: REP 105, the twist in the body frame (child
<sender>/base_footprint), the pose in the world frame, heading along the
velocity. Nothing meshwatch-specific goes into the bag: no Broadcast type,
no metadata. Prints {"robots": [...], "messages": N} as JSON.
"""

import json
import math
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore


def main(src, out):
    seen = set()
    rows = []
    with open(src, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, b in reader.iter_decoded_messages():
            if not channel.topic.endswith("/received"):
                continue
            stamp = b.header.stamp.sec * 1_000_000_000 + b.header.stamp.nanosec
            key = (b.sender, stamp)
            if key in seen:
                continue
            seen.add(key)
            rows.append((message.log_time, stamp, b))
    rows.sort(key=lambda r: (r[0], r[2].sender))

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    heading = {}
    robots = sorted({b.sender for _, _, b in rows})
    with Writer(Path(out), version=8, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = {
            r: writer.add_connection(f"/{r}/odom", "nav_msgs/msg/Odometry", typestore=ts)
            for r in robots
        }
        for log_time, stamp, b in rows:
            vx, vy = b.velocity.x, b.velocity.y
            speed = math.hypot(vx, vy)
            yaw = math.atan2(vy, vx) if speed > 1e-9 else heading.get(b.sender, 0.0)
            heading[b.sender] = yaw
            msg = T["nav_msgs/msg/Odometry"](
                header=T["std_msgs/msg/Header"](
                    stamp=T["builtin_interfaces/msg/Time"](
                        sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000
                    ),
                    frame_id="world",
                ),
                child_frame_id=f"{b.sender}/base_footprint",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=b.position.x, y=b.position.y, z=0.0),
                        orientation=T["geometry_msgs/msg/Quaternion"](
                            x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
                        ),
                    ),
                    covariance=np.zeros(36, dtype=np.float64),
                ),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](
                        linear=T["geometry_msgs/msg/Vector3"](x=speed, y=0.0, z=0.0),
                        angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                    ),
                    covariance=np.zeros(36, dtype=np.float64),
                ),
            )
            writer.write(conns[b.sender], log_time, ts.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
    json.dump({"robots": robots, "messages": len(rows)}, sys.stdout)
    print()


if __name__ == "__main__":
    if len(sys.argv) != 3:
        print("usage: odometry_bag.py IN.mcap OUT_DIR", file=sys.stderr)
        sys.exit(2)
    main(sys.argv[1], sys.argv[2])
