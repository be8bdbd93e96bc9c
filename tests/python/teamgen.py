#!/usr/bin/env python3
"""teamgen: one meshwatch run, written the ways real teams record it.

Input: a schema MCAP `meshwatch simulate` wrote (received profile:
`/<r>/received` meshwatch_msgs/msg/Broadcast, `/<r>/odom`, `/<r>/status`,
`/ground_truth/<r>/pose`, the mission and ground truth as MCAP metadata).
It is read with Foxglove's `mcap` reader and decoded with rosbags' CDR
deserializer, the types taken from the schemas the MCAP embeds (meshwatch's
bundled definitions, ingest/src/bundled.rs).

Outputs, in --out-dir (--outputs picks some; default all):

  mission.toml        the mission the log embeds (metadata meshwatch/mission),
                      for `--mission`: no team log carries it.
  team_ros2/          team types, ROS 2: a rosbag2 bag (rosbags' Writer,
                      storage mcap, metadata version 9; file team_ros2.mcap):
                        /<r>/swarm/peers            teamnav_msgs/msg/PeerStates
                        /<r>/odom                   nav_msgs/msg/Odometry (the
                                                    CDR bytes unchanged)
                        /vrpn_client_node/<r>/pose  geometry_msgs/msg/PoseStamped
                                                    (from /ground_truth/<r>/pose)
                      no /status topic, no metadata.
  team_<c>.bag        the same in ROS 1 (rosbags' rosbag1 Writer), chunk
                      compression <c> (--compression none|bz2|lz4, repeatable).
  schema_<c>.bag      the schema-typed run, every topic of the input, in ROS 1
                      (meshwatch_msgs/Broadcast and Status as ROS 1 types:
                      std_msgs/Header with seq).
  schema_ros1.mcap    the same as an MCAP with `ros1` message encoding and
                      `ros1msg` schemas (what `mcap convert` makes of a .bag),
                      serialised with rosbags' serialize_ros1; unlike mcap
                      convert's output it keeps the input's metadata records
                      (mission, ground truth), so it is analysed and scored
                      without --mission.
  control.mcap        the team run's content in the schema's own types: the
                      broadcasts in the team run's order (one receiver's
                      packed broadcasts together), no /status, the motion
                      capture on /ground_truth/<r>/pose, no metadata. It
                      reads today, without a mapping: it tells a difference
                      the packing itself makes from one the mapping makes.

PeerStates (ROS 2; ROS 1 the same with std_msgs/Header's seq and `time`):
    std_msgs/Header header                 stamp: the log time; frame_id: the
                                           broadcasts' (one per message)
    teamnav_msgs/PeerState[] states
PeerState:
    uint16 id                              the sender: robot4 -> 4 (--robot-ids)
    builtin_interfaces/Time stamp          the broadcast's header.stamp
    geometry_msgs/Point position
    geometry_msgs/Vector3 velocity
    uint16[] neighbor_ids
    geometry_msgs/Point[] obstacles

Packing: the broadcasts one receiver got, consecutive in its topic and with
the same log time, are one PeerStates at that log time, in their order. The
simulator's synchronous timing delivers every broadcast of a step to a
receiver at one log time (all grouped); its asynchronous timing gives each
broadcast its own log time (nothing grouped, one state per message). A packed
message takes the place of its first broadcast in the record order.

Every ROS 1 Header's seq counts the messages of its topic from 0.

--check reads every output back (rosbags' AnyReader for the bags, which
decodes with the definitions the bag embeds; the mcap reader with types
parsed from the file's own schemas for the MCAPs) and compares every
broadcast, odometry, true pose and status record, with its log time, with
the input's; it exits 1 on the first difference.

Prints a JSON summary on stdout: the outputs written, the counts and how
many broadcasts were packed with others (`grouped_fraction`).

    python teamgen.py RUN.mcap --out-dir DIR [--outputs team-ros2,team-bag,...]
                      [--compression bz2 --compression lz4] [--robot-ids robot{id}] [--check]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import re
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

SEPARATOR = "=" * 80
OUTPUTS = ("team-ros2", "team-bag", "schema-bag", "schema-ros1-mcap", "control")
COMPRESSIONS = ("none", "bz2", "lz4")

BROADCAST = "meshwatch_msgs/msg/Broadcast"
STATUS = "meshwatch_msgs/msg/Status"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE = "geometry_msgs/msg/PoseStamped"
PEER_STATES = "teamnav_msgs/msg/PeerStates"
PEER_STATE = "teamnav_msgs/msg/PeerState"

PEER_STATE_ROS2 = """\
uint16 id
builtin_interfaces/Time stamp
geometry_msgs/Point position
geometry_msgs/Vector3 velocity
uint16[] neighbor_ids
geometry_msgs/Point[] obstacles
"""
PEER_STATE_ROS1 = PEER_STATE_ROS2.replace("builtin_interfaces/Time stamp", "time stamp")
PEER_STATES_TEXT = """\
std_msgs/Header header
teamnav_msgs/PeerState[] states
"""

CALLERID = "/teamgen"


def fail(why: str) -> None:
    print(f"teamgen: {why}", file=sys.stderr)
    sys.exit(1)


# --------------------------------------------------------------------------
# Reading the schema log
# --------------------------------------------------------------------------

@dataclass
class Record:
    """One record of the schema log, in file order."""
    topic: str
    role: str               # received | odometry | status | ground_truth
    robot: str
    log_time: int           # ns
    msgtype: str            # ROS 2 name, pkg/msg/Type
    data: bytes             # CDR, as the input holds it
    msg: object             # decoded (rosbags, ROS 2 types)


@dataclass
class Run:
    records: list[Record]
    schemas: dict[str, str]                 # msgtype -> ros2msg text, as embedded
    metadata: list[tuple[str, dict[str, str]]]
    mission: str


def role_of(topic: str) -> tuple[str, str]:
    """The log schema's role of `topic` and its robot (README, the log schema)."""
    m = re.fullmatch(r"/ground_truth/([^/]+)/pose", topic)
    if m:
        return "ground_truth", m.group(1)
    m = re.fullmatch(r"/([^/]+)/(received|odom|status)", topic)
    if m:
        return {"received": "received", "odom": "odometry", "status": "status"}[m.group(2)], m.group(1)
    fail(f"{topic}: not a topic of the received profile (an odometry-profile or transformed log?)")
    raise AssertionError


def types_of_schema(text: str, name: str) -> dict:
    """The types a ros2msg/ros1msg schema defines: its own, then every
    `MSG: pkg/Type` section."""
    sections = text.split(SEPARATOR + "\n")
    types = get_types_from_msg(sections[0], name)
    for section in sections[1:]:
        head, _, body = section.partition("\n")
        types.update(get_types_from_msg(body, full_name(head.removeprefix("MSG: ").strip())))
    return types


def full_name(name: str) -> str:
    """`pkg/msg/Type` for `pkg/Type` (ROS 1, and a schema's sections) or itself."""
    if "/msg/" in name:
        return name
    pkg, leaf = name.split("/")
    return f"{pkg}/msg/{leaf}"


def read_schema_log(path: Path) -> Run:
    typestore = get_typestore(Stores.EMPTY)
    records: list[Record] = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            fail(f"{path}: no summary (a cut file?)")
        schemas = {}
        for schema in summary.schemas.values():
            if schema.encoding != "ros2msg":
                fail(f"{path}: schema {schema.name} is {schema.encoding}, expected ros2msg")
            schemas[schema.name] = schema.data.decode()
            typestore.register(types_of_schema(schemas[schema.name], schema.name))
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            role, robot = role_of(channel.topic)
            msg = typestore.deserialize_cdr(message.data, schema.name)
            records.append(Record(channel.topic, role, robot, message.log_time, schema.name,
                                  bytes(message.data), msg))
    mission = next((m.get("mission") for n, m in metadata if n == "meshwatch" and "mission" in m), None)
    if mission is None:
        fail(f"{path}: no embedded mission (metadata meshwatch/mission)")
    expected = {"received": BROADCAST, "odometry": ODOMETRY, "status": STATUS, "ground_truth": POSE}
    for r in records:
        if r.msgtype != expected[r.role]:
            fail(f"{r.topic}: {r.msgtype}, expected {expected[r.role]}")
        if r.role == "received" and r.msg.receiver != r.robot:
            fail(f"{r.topic} at {r.log_time}: receiver {r.msg.receiver!r} is not the topic's robot")
    return Run(records, schemas, metadata, mission)


# --------------------------------------------------------------------------
# Canonical values, to compare what was written with what was read
# --------------------------------------------------------------------------

def ns(t) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def xyz(p) -> tuple[float, float, float]:
    return (float(p.x), float(p.y), float(p.z))


def quat(q) -> tuple[float, float, float, float]:
    return (float(q.x), float(q.y), float(q.z), float(q.w))


@dataclass(frozen=True)
class Heard:
    """One broadcast as one receiver got it: everything the log says of it."""
    receiver: str
    log_time: int
    sender: str
    stamp: int
    frame_id: str
    position: tuple
    velocity: tuple
    neighbors: tuple
    obstacles: tuple


def heard_of_broadcast(log_time: int, msg) -> Heard:
    return Heard(msg.receiver, log_time, msg.sender, ns(msg.header.stamp), msg.header.frame_id,
                 xyz(msg.position), xyz(msg.velocity), tuple(msg.neighbors),
                 tuple(xyz(o) for o in msg.obstacles))


def odometry_key(robot: str, log_time: int, msg) -> tuple:
    return (robot, log_time, ns(msg.header.stamp), msg.header.frame_id, msg.child_frame_id,
            xyz(msg.pose.pose.position), quat(msg.pose.pose.orientation),
            tuple(float(c) for c in msg.pose.covariance),
            xyz(msg.twist.twist.linear), xyz(msg.twist.twist.angular),
            tuple(float(c) for c in msg.twist.covariance))


def pose_key(robot: str, log_time: int, msg) -> tuple:
    return (robot, log_time, ns(msg.header.stamp), msg.header.frame_id,
            xyz(msg.pose.position), quat(msg.pose.orientation))


def status_key(robot: str, log_time: int, msg) -> tuple:
    return (robot, log_time, ns(msg.header.stamp), msg.header.frame_id, msg.robot, msg.mode,
            tuple(msg.compromised), xyz(msg.object_estimate))


@dataclass
class Content:
    """What a run holds, per topic role and robot, each list in its topic's order."""
    received: dict[str, list[Heard]] = dataclasses.field(default_factory=dict)
    odometry: dict[str, list[tuple]] = dataclasses.field(default_factory=dict)
    ground_truth: dict[str, list[tuple]] = dataclasses.field(default_factory=dict)
    status: dict[str, list[tuple]] = dataclasses.field(default_factory=dict)

    def add(self, role: str, robot: str, value) -> None:
        getattr(self, role).setdefault(robot, []).append(value)


def content_of(run: Run, with_status: bool) -> Content:
    c = Content()
    for r in run.records:
        if r.role == "received":
            c.add("received", r.robot, heard_of_broadcast(r.log_time, r.msg))
        elif r.role == "odometry":
            c.add("odometry", r.robot, odometry_key(r.robot, r.log_time, r.msg))
        elif r.role == "ground_truth":
            c.add("ground_truth", r.robot, pose_key(r.robot, r.log_time, r.msg))
        elif with_status:
            c.add("status", r.robot, status_key(r.robot, r.log_time, r.msg))
    return c


# --------------------------------------------------------------------------
# Packing: the team run's records
# --------------------------------------------------------------------------

@dataclass
class Packed:
    """One PeerStates: the broadcasts one receiver got at one log time."""
    receiver: str
    log_time: int
    records: list[Record]


def pack(run: Run) -> list[Record | Packed]:
    """The team run's records in order: every run of consecutive broadcasts
    of one receiver with one log time becomes one Packed, in the place of its
    first broadcast; status records are left out."""
    out: list[Record | Packed] = []
    open_group: dict[str, Packed] = {}
    for r in run.records:
        if r.role == "status":
            continue
        if r.role != "received":
            out.append(r)
            continue
        g = open_group.get(r.robot)
        if g is not None and g.log_time == r.log_time:
            g.records.append(r)
            continue
        g = Packed(r.robot, r.log_time, [r])
        open_group[r.robot] = g
        out.append(g)
    for item in out:
        if isinstance(item, Packed):
            frames = {r.msg.header.frame_id for r in item.records}
            if len(frames) != 1:
                fail(f"/{item.receiver}/received at {item.log_time}: broadcasts in frames {sorted(frames)}: "
                     "one PeerStates has one frame")
    return out


def grouping(packed: list[Record | Packed]) -> dict:
    groups = [p for p in packed if isinstance(p, Packed)]
    total = sum(len(g.records) for g in groups)
    grouped = sum(len(g.records) for g in groups if len(g.records) > 1)
    sizes: dict[int, int] = {}
    for g in groups:
        sizes[len(g.records)] = sizes.get(len(g.records), 0) + 1
    return {
        "broadcasts": total,
        "peer_messages": len(groups),
        "grouped_broadcasts": grouped,
        "grouped_fraction": grouped / total if total else 0.0,
        "states_per_message": {str(k): v for k, v in sorted(sizes.items())},
    }


# --------------------------------------------------------------------------
# Types
# --------------------------------------------------------------------------

class RobotIds:
    """Robot names <-> the integer ids of the team's messages (`robot{id}`)."""

    def __init__(self, pattern: str):
        if pattern.count("{id}") != 1:
            fail(f"--robot-ids {pattern!r}: holds {{id}} once")
        before, after = pattern.split("{id}")
        self.pattern = pattern
        self.regex = re.compile(re.escape(before) + r"(\d+)" + re.escape(after))

    def id(self, name: str) -> int:
        m = self.regex.fullmatch(name)
        if m is None or not 0 <= int(m.group(1)) <= 0xFFFF:
            fail(f"robot {name!r} has no uint16 id under --robot-ids {self.pattern!r}")
        return int(m.group(1))

    def name(self, id_: int) -> str:
        return self.pattern.replace("{id}", str(int(id_)))


def ros2_team_typestore():
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg(PEER_STATE_ROS2, PEER_STATE))
    ts.register(get_types_from_msg(PEER_STATES_TEXT, PEER_STATES))
    return ts


def ros1_typestore(run: Run):
    """ROS 1 (Noetic) types, with meshwatch's own and the team's registered
    from their .msg text: `std_msgs/Header` there is ROS 1's (seq, time)."""
    ts = get_typestore(Stores.ROS1_NOETIC)
    for name in (BROADCAST, STATUS):
        own = run.schemas[name].split(SEPARATOR + "\n")[0]
        ts.register(get_types_from_msg(own, name))
    ts.register(get_types_from_msg(PEER_STATE_ROS1, PEER_STATE))
    ts.register(get_types_from_msg(PEER_STATES_TEXT, PEER_STATES))
    return ts


def ros1_name(msgtype: str) -> str:
    return msgtype.replace("/msg/", "/", 1)


class Ros1Converter:
    """ROS 2 messages as ROS 1 ones, field by field; each Header gets its
    topic's next seq."""

    def __init__(self, ts1):
        self.ts1 = ts1
        self.seq: dict[str, int] = {}
        self.classes: dict[str, tuple] = {}

    def next_seq(self, topic: str) -> int:
        n = self.seq.get(topic, 0)
        self.seq[topic] = n + 1
        return n

    def header(self, topic: str, stamp_ns: int, frame_id: str):
        T = self.ts1.types
        return T["std_msgs/msg/Header"](seq=self.next_seq(topic), stamp=self.time(stamp_ns), frame_id=frame_id)

    def time(self, t_ns: int):
        return self.ts1.types["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)

    def convert(self, topic: str, value):
        msgtype = getattr(value, "__msgtype__", None)
        if msgtype is None:
            if isinstance(value, list):
                return [self.convert(topic, v) for v in value]
            return value
        if msgtype == "std_msgs/msg/Header":
            return self.header(topic, ns(value.stamp), value.frame_id)
        if msgtype == "builtin_interfaces/msg/Time":
            return self.time(ns(value))
        cls, names = self.classes.get(msgtype) or self.cache(msgtype)
        return cls(**{n: self.convert(topic, getattr(value, n)) for n in names})

    def cache(self, msgtype: str):
        cls = self.ts1.types[msgtype]
        self.classes[msgtype] = cls, [f.name for f in dataclasses.fields(cls) if not f.name.startswith("__")]
        return self.classes[msgtype]


def peer_states(ts, packed: Packed, ids: RobotIds, header, time_of):
    """One PeerStates of `packed` in typestore `ts` (ROS 1 or 2)."""
    T = ts.types
    point, vector = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Vector3"]
    states = []
    for r in packed.records:
        b = r.msg
        states.append(T[PEER_STATE](
            id=ids.id(b.sender),
            stamp=time_of(ns(b.header.stamp)),
            position=point(x=b.position.x, y=b.position.y, z=b.position.z),
            velocity=vector(x=b.velocity.x, y=b.velocity.y, z=b.velocity.z),
            neighbor_ids=np.array([ids.id(n) for n in b.neighbors], dtype=np.uint16),
            obstacles=[point(x=o.x, y=o.y, z=o.z) for o in b.obstacles],
        ))
    return T[PEER_STATES](header=header, states=states)


def ros2_time(ts, t_ns: int):
    return ts.types["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def team_topic(item: Record | Packed) -> str:
    if isinstance(item, Packed):
        return f"/{item.receiver}/swarm/peers"
    if item.role == "ground_truth":
        return f"/vrpn_client_node/{item.robot}/pose"
    return item.topic


# --------------------------------------------------------------------------
# Writers
# --------------------------------------------------------------------------

def write_team_ros2(packed, ids: RobotIds, path: Path) -> None:
    ts = ros2_team_typestore()
    if path.exists():
        shutil.rmtree(path)
    with Bag2Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for item in packed:
            topic = team_topic(item)
            if isinstance(item, Packed):
                header = ts.types["std_msgs/msg/Header"](
                    stamp=ros2_time(ts, item.log_time), frame_id=item.records[0].msg.header.frame_id)
                msg = peer_states(ts, item, ids, header, lambda t: ros2_time(ts, t))
                msgtype, data, log_time = PEER_STATES, bytes(ts.serialize_cdr(msg, PEER_STATES)), item.log_time
            else:
                msgtype, data, log_time = item.msgtype, item.data, item.log_time
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], log_time, data)


def ros1_records(items, ids: RobotIds, ts1, topic_of):
    """(topic, ROS 1 msgtype, log time, ROS 1 bytes) of each item."""
    conv = Ros1Converter(ts1)
    for item in items:
        topic = topic_of(item)
        if isinstance(item, Packed):
            header = conv.header(topic, item.log_time, item.records[0].msg.header.frame_id)
            msg = peer_states(ts1, item, ids, header, conv.time)
            msgtype = PEER_STATES
        else:
            msg, msgtype = conv.convert(topic, item.msg), item.msgtype
        yield topic, msgtype, item.log_time, bytes(ts1.serialize_ros1(msg, msgtype))


def write_bag(records, ts1, path: Path, compression: str) -> None:
    if path.exists():
        path.unlink()
    w = Bag1Writer(path)
    if compression != "none":
        w.set_compression({"bz2": Bag1Writer.CompressionFormat.BZ2,
                           "lz4": Bag1Writer.CompressionFormat.LZ4}[compression])
    with w:
        conns = {}
        for topic, msgtype, log_time, data in records:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts1, callerid=CALLERID)
            w.write(conns[topic], log_time, data)


def write_ros1_mcap(records, ts1, metadata, path: Path) -> None:
    with open(path, "wb") as f:
        w = McapWriter(f)
        w.start(profile="ros1", library="teamgen (mcap python)")
        schemas, channels = {}, {}
        for topic, msgtype, log_time, data in records:
            if msgtype not in schemas:
                text, _md5 = ts1.generate_msgdef(msgtype)
                schemas[msgtype] = w.register_schema(ros1_name(msgtype), "ros1msg", text.encode())
            if topic not in channels:
                channels[topic] = [w.register_channel(topic, "ros1", schemas[msgtype],
                                                      {"callerid": CALLERID}), 0]
            ch = channels[topic]
            w.add_message(ch[0], log_time, data, log_time, ch[1])
            ch[1] += 1
        for name, data in metadata:
            w.add_metadata(name, data)
        w.finish()


def write_control(packed, run: Run, path: Path) -> None:
    with open(path, "wb") as f:
        w = McapWriter(f)
        w.start(profile="ros2", library="teamgen (mcap python)")
        schemas, channels = {}, {}
        records = [r for item in packed for r in (item.records if isinstance(item, Packed) else [item])]
        for r in records:
            if r.msgtype not in schemas:
                schemas[r.msgtype] = w.register_schema(r.msgtype, "ros2msg", run.schemas[r.msgtype].encode())
            if r.topic not in channels:
                channels[r.topic] = [w.register_channel(r.topic, "cdr", schemas[r.msgtype]), 0]
            ch = channels[r.topic]
            w.add_message(ch[0], r.log_time, r.data, r.log_time, ch[1])
            ch[1] += 1
        w.finish()


# --------------------------------------------------------------------------
# Reading back
# --------------------------------------------------------------------------

TEAM_TOPIC = re.compile(r"/(?P<robot>[^/]+)/swarm/peers|/vrpn_client_node/(?P<mocap>[^/]+)/pose|/(?P<odom>[^/]+)/odom")


def content_of_messages(messages, ids: RobotIds, team: bool) -> Content:
    """The Content of (topic, msgtype, log time, decoded msg) in read order.
    A team message's types are checked by name (ROS 1 or ROS 2 spelling)."""
    c = Content()
    for topic, msgtype, log_time, msg in messages:
        short = ros1_name(msgtype)
        if team:
            m = TEAM_TOPIC.fullmatch(topic)
            if m is None:
                fail(f"unexpected topic {topic} in a team run")
            if m.group("robot"):
                robot = m.group("robot")
                check_type(topic, short, PEER_STATES)
                if ns(msg.header.stamp) != log_time:
                    fail(f"{topic} at {log_time}: header stamp {ns(msg.header.stamp)} is not the log time")
                for s in msg.states:
                    c.add("received", robot, Heard(robot, log_time, ids.name(s.id), ns(s.stamp), msg.header.frame_id,
                                                   xyz(s.position), xyz(s.velocity),
                                                   tuple(ids.name(n) for n in s.neighbor_ids),
                                                   tuple(xyz(o) for o in s.obstacles)))
            elif m.group("mocap"):
                check_type(topic, short, POSE)
                c.add("ground_truth", m.group("mocap"), pose_key(m.group("mocap"), log_time, msg))
            else:
                check_type(topic, short, ODOMETRY)
                c.add("odometry", m.group("odom"), odometry_key(m.group("odom"), log_time, msg))
            continue
        role, robot = role_of(topic)
        check_type(topic, short, {"received": BROADCAST, "odometry": ODOMETRY, "status": STATUS,
                                  "ground_truth": POSE}[role])
        key = {"received": lambda: heard_of_broadcast(log_time, msg),
               "odometry": lambda: odometry_key(robot, log_time, msg),
               "ground_truth": lambda: pose_key(robot, log_time, msg),
               "status": lambda: status_key(robot, log_time, msg)}[role]()
        c.add(role, robot, key)
    return c


def check_type(topic: str, got: str, expected: str) -> None:
    if got != ros1_name(expected):
        fail(f"{topic}: type {got}, expected {expected}")


def read_bag(path: Path):
    """Every message of a bag (ROS 1 or rosbag2), decoded with the types the
    bag itself defines."""
    with AnyReader([path], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        for conn, timestamp, raw in reader.messages():
            yield conn.topic, conn.msgtype, timestamp, reader.deserialize(raw, conn.msgtype)


def bag_chunk_compressions(path: Path) -> set[str]:
    """The `compression` field of every chunk record of a ROS 1 bag."""
    from rosbags.rosbag1 import Reader as Bag1Reader
    found = set()
    with Bag1Reader(path) as reader, open(path, "rb") as f:
        for chunk in reader.chunk_infos:
            f.seek(chunk.pos)
            header = f.read(int.from_bytes(f.read(4), "little"))
            while header:
                n = int.from_bytes(header[:4], "little")
                name, _, value = header[4:4 + n].partition(b"=")
                if name == b"compression":
                    found.add(value.decode())
                header = header[4 + n:]
    return found


def read_mcap(path: Path, encoding: str):
    """Every message of an MCAP, decoded with the types of its own schemas."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        ts = get_typestore(Stores.ROS1_NOETIC if encoding == "ros1" else Stores.EMPTY)
        for schema in summary.schemas.values():
            want = "ros1msg" if encoding == "ros1" else "ros2msg"
            if schema.encoding != want:
                fail(f"{path}: schema {schema.name} is {schema.encoding}, expected {want}")
            ts.register(types_of_schema(schema.data.decode(), full_name(schema.name)))
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.message_encoding != encoding:
                fail(f"{path}: {channel.topic} is {channel.message_encoding}, expected {encoding}")
            name = full_name(schema.name)
            msg = ts.deserialize_ros1(message.data, name) if encoding == "ros1" \
                else ts.deserialize_cdr(message.data, name)
            yield channel.topic, name, message.log_time, msg


def compare(label: str, expected: Content, got: Content) -> dict:
    """Fails with the first difference; returns what was compared."""
    counts = {}
    for role in ("received", "odometry", "ground_truth", "status"):
        want, have = getattr(expected, role), getattr(got, role)
        if sorted(want) != sorted(have):
            fail(f"{label}: {role} robots {sorted(have)}, expected {sorted(want)}")
        for robot in want:
            if len(want[robot]) != len(have[robot]):
                fail(f"{label}: {role} of {robot}: {len(have[robot])} records, expected {len(want[robot])}")
            for i, (w, h) in enumerate(zip(want[robot], have[robot])):
                if w != h:
                    fail(f"{label}: {role} of {robot}, record {i}:\n  read     {h}\n  expected {w}")
        counts[role] = sum(len(v) for v in want.values())
    return counts


def check_outputs(run: Run, written: dict[str, Path], ids: RobotIds) -> dict:
    team = content_of(run, with_status=False)
    schema = content_of(run, with_status=True)
    checked = {}
    for label, path in written.items():
        if label == "mission":
            if path.read_text() != run.mission:
                fail(f"{path}: not the embedded mission")
            continue
        if label.endswith("_bag"):
            compression = label.split("_")[1]
            found = bag_chunk_compressions(path)
            if found != {compression}:
                fail(f"{path}: chunks compressed {sorted(found)}, expected {compression}")
        if label.startswith("team"):
            got = content_of_messages(read_bag(path), ids, team=True)
            checked[label] = compare(label, team, got)
        elif label.startswith("schema_") and label.endswith("bag"):
            checked[label] = compare(label, schema, content_of_messages(read_bag(path), ids, team=False))
        elif label == "schema_ros1_mcap":
            checked[label] = compare(label, schema, content_of_messages(read_mcap(path, "ros1"), ids, team=False))
            check_ros1_mcap_metadata(run, path)
        elif label == "control":
            checked[label] = compare(label, team, content_of_messages(read_mcap(path, "cdr"), ids, team=False))
    return checked


def check_ros1_mcap_metadata(run: Run, path: Path) -> None:
    with open(path, "rb") as f:
        got = [(m.name, dict(m.metadata)) for m in make_reader(f).iter_metadata()]
    if got != run.metadata:
        fail(f"{path}: metadata differs from the input's")


# --------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("log", type=Path, help="a schema MCAP written by meshwatch simulate (received profile)")
    p.add_argument("--out-dir", type=Path, required=True)
    p.add_argument("--outputs", default=",".join(OUTPUTS),
                   help=f"comma-separated, of {', '.join(OUTPUTS)} (default: all)")
    p.add_argument("--compression", action="append", choices=COMPRESSIONS,
                   help="ROS 1 chunk compression, repeatable: one bag each (default: none)")
    p.add_argument("--robot-ids", default="robot{id}", help="robot names of the integer ids (default robot{id})")
    p.add_argument("--check", action="store_true", help="read every output back and compare it with the input")
    a = p.parse_args(argv)
    outputs = [o for o in a.outputs.split(",") if o]
    for o in outputs:
        if o not in OUTPUTS:
            fail(f"--outputs: {o!r} is not one of {', '.join(OUTPUTS)}")
    compressions = a.compression or ["none"]
    ids = RobotIds(a.robot_ids)

    run = read_schema_log(a.log)
    packed = pack(run)
    a.out_dir.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {"mission": a.out_dir / "mission.toml"}
    written["mission"].write_text(run.mission)

    if "team-ros2" in outputs:
        written["team_ros2"] = a.out_dir / "team_ros2"
        write_team_ros2(packed, ids, written["team_ros2"])
    ts1 = ros1_typestore(run) if {"team-bag", "schema-bag", "schema-ros1-mcap"} & set(outputs) else None
    if "team-bag" in outputs:
        team_ros1 = list(ros1_records(packed, ids, ts1, team_topic))
        for c in compressions:
            written[f"team_{c}_bag"] = path = a.out_dir / f"team_{c}.bag"
            write_bag(team_ros1, ts1, path, c)
    if {"schema-bag", "schema-ros1-mcap"} & set(outputs):
        schema_ros1 = list(ros1_records(run.records, ids, ts1, lambda r: r.topic))
    if "schema-bag" in outputs:
        for c in compressions:
            written[f"schema_{c}_bag"] = path = a.out_dir / f"schema_{c}.bag"
            write_bag(schema_ros1, ts1, path, c)
    if "schema-ros1-mcap" in outputs:
        written["schema_ros1_mcap"] = path = a.out_dir / "schema_ros1.mcap"
        write_ros1_mcap(schema_ros1, ts1, run.metadata, path)
    if "control" in outputs:
        written["control"] = a.out_dir / "control.mcap"
        write_control(packed, run, written["control"])

    summary = {
        "input": str(a.log),
        "outputs": {k: str(v) for k, v in written.items()},
        "robots": sorted({r.robot for r in run.records}, key=lambda n: (len(n), n)),
        "records": len(run.records),
        "status_records": sum(r.role == "status" for r in run.records),
        "grouping": grouping(packed),
    }
    if a.check:
        summary["checked"] = check_outputs(run, written, ids)
    json.dump(summary, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()
