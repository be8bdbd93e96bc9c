#!/usr/bin/env python3
"""Write the seed corpora of the fuzz targets into fuzz/corpus/<target>/.

Usage: make_seeds.py MESHWATCH_BINARY [OUT_DIR]   (default OUT_DIR: fuzz/corpus)

Run with the project's venv (scripts/pyenv.sh: mcap, rosbags, zstandard).
Sources: small logs `meshwatch simulate` writes in each format, pieces of
sample_logs/turtlebot_exp_n5.mcap, a bag rosbags writes
(tests/python/write_rosbag2.py), MCAP variants the Python `mcap` writer makes
(lz4, uncompressed, unchunked), ROS 1 bags rosbags writes
(ingest/tests/it/rosbag1_peer.py) and their payloads with their definitions,
and the hand-written texts in fuzz/seeds/.
Binary seeds stay small (a few KiB to 64 KiB) so that each execution is fast.
"""

import json
import shutil
import sqlite3
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

FUZZ = Path(__file__).resolve().parent
ROOT = FUZZ.parent
TARGETS = ["ros2msg", "ros2idl", "cdr_typed", "cdr_dynamic", "mcap_ingest", "rosbag2_ingest", "ros1_decode", "ros1bag_ingest", "mission_toml", "analyze_replay"]
TYPE_BYTE = {
    "meshwatch_msgs/msg/Broadcast": 0,
    "nav_msgs/msg/Odometry": 1,
    "geometry_msgs/msg/PoseStamped": 2,
    "meshwatch_msgs/msg/Status": 3,
}


def split2(first: bytes, rest: bytes) -> bytes:
    """The two-part form of fuzz_targets/common.rs."""
    assert len(first) < 1 << 16
    return struct.pack("<H", len(first)) + first + rest


def put(out: Path, target: str, name: str, data: bytes):
    d = out / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data)


def simulate(meshwatch: str, tmp: Path, fmt: str, name: str, robots=2, duration=1.0) -> Path:
    path = tmp / name
    subprocess.run(
        [meshwatch, "simulate", "turtlebot_exp_n5", "--duration", str(duration), "--robots", str(robots),
         "--seed", "1", "--out", str(path), "--format", fmt, "--quiet"],
        check=True,
    )
    return path


def shrink_db3(src: Path, dst: Path):
    """A copy with 512-byte pages: the same bag in fewer bytes."""
    shutil.copy(src, dst)
    con = sqlite3.connect(dst)
    con.execute("PRAGMA page_size=512")
    con.execute("VACUUM")
    con.close()


def mcap_variants(src: Path, out: Path):
    """Re-write a small MCAP with other chunkings and compressions."""
    with open(src, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = list(reader.iter_messages())
        metadata = list(reader.iter_metadata())
    for label, compression, chunked in [
        ("lz4", CompressionType.LZ4, True),
        ("none", CompressionType.NONE, True),
        ("unchunked", CompressionType.NONE, False),
    ]:
        path = out / f"variant-{label}.mcap"
        with open(path, "wb") as f:
            w = Writer(f, compression=compression, use_chunking=chunked, chunk_size=4096)
            w.start(profile="ros2", library="make_seeds")
            schema_ids = {}
            channel_ids = {}
            for sid, s in summary.schemas.items():
                schema_ids[sid] = w.register_schema(s.name, s.encoding, s.data)
            for cid, c in summary.channels.items():
                channel_ids[cid] = w.register_channel(c.topic, c.message_encoding, schema_ids[c.schema_id], c.metadata)
            for m in metadata:
                w.add_metadata(m.name, m.metadata)
            for _schema, channel, message in messages[:40]:
                w.add_message(channel_ids[channel.id], message.log_time, message.data, message.publish_time)
            w.finish()
        yield path


def rewritten(src: Path, dst: Path, stamp=None, log_time=None, topic=None, order=None) -> Path:
    """A copy of an MCAP with its header stamps (bytes 4..12 of each CDR
    payload: every type of the log schema starts with a std_msgs/Header),
    log times or topics changed: `stamp(i, n, (sec, nanosec))`,
    `log_time(i, n, t)` and `topic(name)` return the new value or None to
    keep it; `order(records)` reorders the records."""
    with open(src, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = list(reader.iter_messages())
        metadata = list(reader.iter_metadata())
    with open(dst, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE, chunk_size=4096)
        w.start(profile="ros2", library="make_seeds")
        schema_ids = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        channel_ids = {}
        for cid, c in summary.channels.items():
            name = (topic and topic(c.topic)) or c.topic
            channel_ids[cid] = w.register_channel(name, c.message_encoding, schema_ids[c.schema_id], c.metadata)
        for m in metadata:
            w.add_metadata(m.name, m.metadata)
        n = len(messages)
        records = []
        for i, (_schema, channel, message) in enumerate(messages):
            data = bytearray(message.data)
            new = stamp and stamp(i, n, struct.unpack_from("<iI", data, 4))
            if new:
                struct.pack_into("<iI", data, 4, *new)
            t = (log_time and log_time(i, n, message.log_time)) or message.log_time
            records.append((channel_ids[channel.id], t, bytes(data), message.publish_time))
        if order:
            records = order(records)
        for channel, t, data, publish in records:
            w.add_message(channel, t, data, publish)
        w.finish()
    return dst


def replay_seeds(small: Path, tmp: Path, out: Path):
    """analyze_replay: the small log, and the hostile stamps and log times
    of tests/it/stamps.rs on it (a header stamp is int32 s + uint32 ns)."""
    put(out, "analyze_replay", "sim-small.mcap", small.read_bytes())
    half = lambda i, n: i >= n // 2
    variants = {
        "stamps-back-to-zero": dict(stamp=lambda i, n, s: (0, 0) if half(i, n) else None),
        "stamps-negative": dict(stamp=lambda i, n, s: (-s[0], s[1]) if half(i, n) else None),
        "stamp-int32-max": dict(stamp=lambda i, n, s: (2**31 - 1, 2**32 - 1) if i == n // 2 else None),
        "stamps-sim-time": dict(stamp=lambda i, n, s: (s[0] - 1_767_224_000, s[1])),
        "stamps-fast-clock": dict(stamp=lambda i, n, s: (s[0] + 19 * i // 8, s[1])),
        "log-time-2-pow-62": dict(log_time=lambda i, n, t: 2**62 if i == n // 2 else None),
        "log-times-reversed": dict(order=lambda r: r[::-1]),
        # A robot that recorded itself (/odom, /received, /status with no
        # namespace): no robot of the log schema, as the Nav2 run.
        "no-robot-namespace": dict(topic=lambda t: "/" + t.split("/")[-1] if t.startswith("/robot") else None),
    }
    for name, change in variants.items():
        path = rewritten(small, tmp / f"{name}.mcap", **change)
        put(out, "analyze_replay", f"{name}.mcap", path.read_bytes())


def ros1_seeds(tmp: Path, out: Path):
    """ros1bag_ingest: small ROS 1 bags rosbags writes (uncompressed, bz2,
    lz4; one cut inside a chunk); ros1_decode: each connection's
    definition with its first payloads."""
    peer = ROOT / "ingest/tests/it/rosbag1_peer.py"
    for compression in ("none", "bz2", "lz4"):
        bag = tmp / f"ros1-{compression}.bag"
        subprocess.run(
            [sys.executable, str(peer), "write", str(bag), compression, "1024", "3"],
            check=True, stdout=subprocess.DEVNULL,
        )
        data = bag.read_bytes()
        put(out, "ros1bag_ingest", bag.name, data)
        if compression == "none":
            put(out, "ros1bag_ingest", "ros1-cut.bag", data[: len(data) * 2 // 3])
            read = subprocess.run(
                [sys.executable, str(peer), "read", str(bag)], check=True, capture_output=True
            )
            peer_read = json.loads(read.stdout)
            for c in peer_read["connections"]:
                head = f"{c['type']}\n{c['definition']}".encode()
                msgs = [m for m in peer_read["messages"][c["topic"]] if m["type"] == c["type"]]
                for n, m in enumerate(msgs[:2]):
                    name = f"{c['type'].replace('/', '_')}-{n}"
                    put(out, "ros1_decode", name, split2(head, bytes.fromhex(m["raw"])))


def main(meshwatch: str, out: Path):
    out.mkdir(parents=True, exist_ok=True)
    for target in TARGETS:
        (out / target).mkdir(exist_ok=True)
        seeds = FUZZ / "seeds" / target
        if seeds.is_dir():
            for f in sorted(seeds.iterdir()):
                shutil.copy(f, out / target / f.name)
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        small = simulate(meshwatch, tmp, "mcap", "small.mcap")
        put(out, "mcap_ingest", "sim-small.mcap", small.read_bytes())
        whole = small.read_bytes()
        for cut in (len(whole) // 3, len(whole) // 2, len(whole) - 100):
            put(out, "mcap_ingest", f"sim-cut-{cut}.mcap", whole[:cut])
        sample = (ROOT / "sample_logs/turtlebot_exp_n5.mcap").read_bytes()
        put(out, "mcap_ingest", "turtlebot-head.mcap", sample[:16384])
        put(out, "mcap_ingest", "turtlebot-tail.mcap", sample[:8] + sample[-8192:])
        for path in mcap_variants(small, tmp):
            put(out, "mcap_ingest", path.name, path.read_bytes())
        replay_seeds(small, tmp, out)

        # Schemas and payloads of each type, from the small log.
        with open(small, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            done = {}
            for schema, channel, message in reader.iter_messages():
                n = done.get(schema.name, 0)
                if n >= 3:
                    continue
                done[schema.name] = n + 1
                ty = schema.name
                short = ty.replace("/msg/", "/")
                put(out, "cdr_typed", f"{short.replace('/', '_')}-{n}", bytes([TYPE_BYTE[ty]]) + message.data)
                definition = f"{schema.encoding} {ty}\n".encode() + schema.data
                put(out, "cdr_dynamic", f"{short.replace('/', '_')}-{n}", split2(definition, message.data))
                if n == 0:
                    put(out, "ros2msg", short.replace("/", "_"), f"{ty}\n".encode() + schema.data)
            for m in reader.iter_metadata():
                for key, value in m.metadata.items():
                    if key.endswith("mission") or key.endswith(".toml"):
                        put(out, "mission_toml", f"embedded-{m.name}", value.encode())

        bag = simulate(meshwatch, tmp, "rosbag2-sqlite3", "bag")
        shrink_db3(bag / "bag_0.db3", tmp / "small.db3")
        yaml = (bag / "metadata.yaml").read_bytes()
        put(out, "rosbag2_ingest", "sim-bag", split2(yaml, (tmp / "small.db3").read_bytes()))
        put(out, "rosbag2_ingest", "sim-db3-alone", split2(b"", (tmp / "small.db3").read_bytes()))
        put(out, "rosbag2_ingest", "sim-yaml-alone", split2(yaml, b""))
        rb = tmp / "rosbags"
        subprocess.run(
            [sys.executable, str(ROOT / "tests/python/write_rosbag2.py"), str(rb), "sqlite3"],
            check=True, stdout=subprocess.DEVNULL,
        )
        db3 = next(rb.glob("*.db3"))
        shrink_db3(db3, tmp / "rosbags.db3")
        put(out, "rosbag2_ingest", "rosbags-bag", split2((rb / "metadata.yaml").read_bytes(), (tmp / "rosbags.db3").read_bytes()))
        rbm = tmp / "rosbags-mcap"
        subprocess.run(
            [sys.executable, str(ROOT / "tests/python/write_rosbag2.py"), str(rbm), "mcap"],
            check=True, stdout=subprocess.DEVNULL,
        )
        put(out, "mcap_ingest", "rosbags-storage.mcap", next(rbm.glob("*.mcap")).read_bytes())
        ros1_seeds(tmp, out)

    for target in TARGETS:
        n = len(list((out / target).iterdir()))
        print(f"{target}: {n} seeds")


if __name__ == "__main__":
    if len(sys.argv) not in (2, 3):
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    main(sys.argv[1], Path(sys.argv[2]) if len(sys.argv) == 3 else FUZZ / "corpus")
