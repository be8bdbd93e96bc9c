#!/usr/bin/env python3
"""Open an MCAP with Foxglove's reader and decode every message with mcap_ros2.

Usage: check_mcap.py [--all] LOG.mcap

Prints one JSON object on stdout:
  profile, library        the MCAP header
  topics                  {topic: {schema, schema_encoding, message_encoding, count}}
  message_count           messages decoded
  metadata                {name: {key: value}}
  first                   {topic: first decoded message as nested JSON}
  messages                with --all: {topic: [every decoded message]}
Exits 1 (with the reason on stderr) when a message fails to decode, a channel
is not CDR with a ros2msg schema, or the counts disagree with the summary.
"""

import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def to_json(value):
    """A decoded ROS message (slots objects, lists, bytes) as plain JSON."""
    if hasattr(value, "__slots__"):
        return {name: to_json(getattr(value, name)) for name in value.__slots__}
    if isinstance(value, (list, tuple)):
        return [to_json(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    return value


def fail(why):
    print(f"check_mcap: {why}", file=sys.stderr)
    sys.exit(1)


def main(path, dump_all):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        if summary is None:
            fail("file has no summary section")
        topics = {}
        for channel in summary.channels.values():
            schema = summary.schemas.get(channel.schema_id)
            if schema is None:
                fail(f"channel {channel.topic} has no schema")
            if channel.message_encoding != "cdr" or schema.encoding != "ros2msg":
                fail(
                    f"channel {channel.topic}: encoding {channel.message_encoding}"
                    f" / schema {schema.encoding}, expected cdr / ros2msg"
                )
            topics[channel.topic] = {
                "schema": schema.name,
                "schema_encoding": schema.encoding,
                "message_encoding": channel.message_encoding,
                "count": 0,
            }
        first = {}
        messages = {}
        total = 0
        try:
            for _schema, channel, _message, decoded in reader.iter_decoded_messages():
                topics[channel.topic]["count"] += 1
                total += 1
                if channel.topic not in first:
                    first[channel.topic] = to_json(decoded)
                if dump_all:
                    messages.setdefault(channel.topic, []).append(to_json(decoded))
        except Exception as e:  # noqa: BLE001 - any failure is the finding
            fail(f"decoding failed after {total} messages: {type(e).__name__}: {e}")
        stats = summary.statistics
        if stats is not None:
            if stats.message_count != total:
                fail(f"summary says {stats.message_count} messages, decoded {total}")
            for cid, count in stats.channel_message_counts.items():
                topic = summary.channels[cid].topic
                if topics[topic]["count"] != count:
                    fail(f"{topic}: summary says {count}, decoded {topics[topic]['count']}")
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    out = {
        "profile": header.profile,
        "library": header.library,
        "topics": topics,
        "message_count": total,
        "metadata": metadata,
        "first": first,
    }
    if dump_all:
        out["messages"] = messages
    json.dump(
        out,
        sys.stdout,
        indent=1,
        sort_keys=True,
    )
    print()


if __name__ == "__main__":
    args = sys.argv[1:]
    dump_all = "--all" in args
    args = [a for a in args if a != "--all"]
    if len(args) != 1:
        fail("usage: check_mcap.py [--all] LOG.mcap")
    main(args[0], dump_all)
