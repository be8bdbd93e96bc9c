#!/usr/bin/env python3
"""Read a rosbag2 bag with rosbags and decode every message.

Usage: check_rosbag2.py [--all | --raw] BAG_DIR

Types come only from the definitions the bag embeds (an empty typestore), so
this also checks those; with --raw the messages are counted, not decoded (a
bag that embeds no definitions: Galactic's and older). Prints one JSON object
on stdout:
  storage       the rosbags storage plugin that read it (Sqlite3Reader, McapReader)
  ros_distro, message_count
  topics        {topic: {type, count}}
  custom_data   metadata.yaml's custom_data
  first         {topic: first decoded message as nested JSON} (empty with --raw)
  messages      with --all: {topic: [every decoded message]}
Exits 1 (with the reason on stderr) when the bag cannot be read or a message
cannot be decoded.
"""

import dataclasses
import json
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore


def to_json(value):
    """A rosbags message (dataclasses, numpy arrays) as plain JSON."""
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


def fail(why):
    print(f"check_rosbag2: {why}", file=sys.stderr)
    sys.exit(1)


def main(path, dump_all, raw_only):
    bag = Path(path)
    try:
        with Reader(bag) as plain:
            storage = type(plain.storage.storages[0]).__name__
            custom = plain.storage.metadata.custom
            distro = plain.ros_distro
            declared = {c.topic: (c.msgtype, c.msgcount) for c in plain.connections}
            topics = {t: {"type": ty, "count": 0} for t, (ty, _n) in declared.items()}
            first, messages, total = {}, {}, 0
            if raw_only:
                for conn, _timestamp, _raw in plain.messages():
                    topics[conn.topic]["count"] += 1
                    total += 1
        if not raw_only:
            with AnyReader([bag], default_typestore=get_typestore(Stores.EMPTY)) as reader:
                for conn, _timestamp, raw in reader.messages():
                    msg = reader.deserialize(raw, conn.msgtype)
                    topics[conn.topic]["count"] += 1
                    total += 1
                    decoded = to_json(msg)
                    first.setdefault(conn.topic, decoded)
                    if dump_all:
                        messages.setdefault(conn.topic, []).append(decoded)
    except Exception as e:  # noqa: BLE001 - any failure is the finding
        fail(f"{type(e).__name__}: {e}")
    for topic, (_ty, count) in declared.items():
        if topics[topic]["count"] != count:
            fail(f"{topic}: bag says {count} messages, decoded {topics[topic]['count']}")
    out = {
        "storage": storage,
        "ros_distro": distro,
        "message_count": total,
        "topics": topics,
        "custom_data": custom,
        "first": first,
    }
    if dump_all:
        out["messages"] = messages
    json.dump(out, sys.stdout, indent=1, sort_keys=True)
    print()


if __name__ == "__main__":
    args = sys.argv[1:]
    dump_all = "--all" in args
    raw_only = "--raw" in args
    args = [a for a in args if a not in ("--all", "--raw")]
    if len(args) != 1 or (dump_all and raw_only):
        fail("usage: check_rosbag2.py [--all | --raw] BAG_DIR")
    main(args[0], dump_all, raw_only)
