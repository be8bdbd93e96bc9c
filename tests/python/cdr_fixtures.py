#!/usr/bin/env python3
"""CDR fixtures serialized by rosbags, for meshwatch's dynamic decoder.

Usage: cdr_fixtures.py

Prints JSON: {"cases": [{"name", "type", "defs": {type: msg text},
"le": hex, "be": hex, "value": {...}}]}, each case one message serialized
little- and big-endian (XCDR1) by rosbags' own serializer, and the message as
rosbags holds it.
"""

import dataclasses
import json
import sys

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

DEFS = {
    "fixture_msgs/msg/StrF64": "string s\nfloat64 x\n",
    "fixture_msgs/msg/Prims": (
        "bool b\nbyte y\nchar c\nint8 i8\nuint8 u8\nint16 i16\nuint16 u16\n"
        "int32 i32\nuint32 u32\nint64 i64\nuint64 u64\nfloat32 f32\nfloat64 f64\n"
    ),
    "fixture_msgs/msg/Seqs": (
        "int32[] empty\nfloat64[] one\nstring[] names\ngeometry_msgs/Point[] pts\n"
        "uint8[] data\nbool[3] flags\nfloat64[2] pair\nstring[2] two\n"
        "geometry_msgs/Point[2] fixed_pts\nStrF64[] nested\n"
    ),
    "fixture_msgs/msg/Tail": "string s\nuint8 a\n",
    "fixture_msgs/msg/Bounded": "string<=5 s\nint16[<=3] small\nuint8 TOP=7\nfloat64 d 1.5\n",
}


def to_json(value):
    if dataclasses.is_dataclass(value):
        return {
            f.name: to_json(getattr(value, f.name))
            for f in dataclasses.fields(value)
            # rosbags keeps constants as (upper-case) fields too; they are
            # not on the wire.
            if not f.name.startswith("__") and not f.name.isupper()
        }
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [to_json(v) for v in value]
    return value


def main():
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in DEFS.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    T = ts.types
    Point = T["geometry_msgs/msg/Point"]
    StrF64 = T["fixture_msgs/msg/StrF64"]
    cases = [
        ("string_then_float64", StrF64(s="abcde", x=2.5)),
        ("string_then_float64_short", StrF64(s="", x=-1.25)),
        (
            "every_primitive",
            T["fixture_msgs/msg/Prims"](
                b=True, y=0x2B, c=ord("z"), i8=-3, u8=250, i16=-30000, u16=60000,
                i32=-2_000_000_000, u32=4_000_000_000, i64=-(2**62), u64=2**63 + 5,
                f32=0.5, f64=1.0 / 3.0,
            ),
        ),
        (
            "sequences_and_arrays",
            T["fixture_msgs/msg/Seqs"](
                empty=np.array([], dtype=np.int32),
                one=np.array([7.25], dtype=np.float64),
                names=["a", "", "robot10"],
                pts=[Point(x=1.0, y=2.0, z=3.0), Point(x=-1.0, y=0.0, z=0.5)],
                data=np.array([0, 1, 255], dtype=np.uint8),
                flags=np.array([True, False, True]),
                pair=np.array([1e300, -0.0], dtype=np.float64),
                two=["x", "yz"],
                fixed_pts=[Point(x=0.0, y=0.0, z=0.0), Point(x=9.0, y=8.0, z=7.0)],
                nested=[StrF64(s="n", x=1.0), StrF64(s="nested", x=2.0)],
            ),
        ),
        ("trailing_padding", T["fixture_msgs/msg/Tail"](s="ab", a=9)),
        ("bounded", T["fixture_msgs/msg/Bounded"](s="abc", small=np.array([1, -2], dtype=np.int16), d=1.5)),
        ("empty_message", T["std_msgs/msg/Empty"]()),
    ]
    # A standard nested type, from the typestore's own definitions.
    Odom = T["nav_msgs/msg/Odometry"]
    H = T["std_msgs/msg/Header"]
    Tm = T["builtin_interfaces/msg/Time"]
    P = T["geometry_msgs/msg/Pose"]
    Q = T["geometry_msgs/msg/Quaternion"]
    V = T["geometry_msgs/msg/Vector3"]
    odom = Odom(
        header=H(stamp=Tm(sec=-1, nanosec=999_999_999), frame_id="odom"),
        child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](
            pose=P(position=Point(x=1.0, y=2.0, z=0.0), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0)),
            covariance=np.arange(36, dtype=np.float64),
        ),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=V(x=0.1, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.2)),
            covariance=-np.arange(36, dtype=np.float64),
        ),
    )
    cases.append(("odometry", odom))
    out = []
    for name, msg in cases:
        ty = msg.__msgtype__
        out.append({
            "name": name,
            "type": ty,
            "defs": DEFS,
            "le": bytes(ts.serialize_cdr(msg, ty, little_endian=True)).hex(),
            "be": bytes(ts.serialize_cdr(msg, ty, little_endian=False)).hex(),
            "value": to_json(msg),
        })
    json.dump({"cases": out}, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
