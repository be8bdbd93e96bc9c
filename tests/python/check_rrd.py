#!/usr/bin/env python3
"""Read an .rrd that `meshwatch analyze --rrd` wrote back with Rerun's own
reader and check it against the JSON report of the same run (and, when the
report's log is an MCAP file, against the log itself).

Usage: check_rrd.py OUT.rrd REPORT.json [--observer robot7] [--log LOG.mcap]
       check_rrd.py --digest OUT.rrd

With --digest, prints a hash of the recording's content without the ids the
SDK adds (row and chunk ids) and without the blueprint, for comparing two
drawings of one log.

Checks:
  - the file holds one recording and a blueprint;
  - every robot of the report has its broadcast positions on the map; with
    the log: exactly the broadcasts the replay used (each sender's first
    receipt of each stamp, in log order) and the true poses, at their stamps;
    each robot's last colour is its verdict in the report;
  - the timelines: log_time = the log's first message + t_s, mission_time =
    t_s, step = round(t_s / dt);
  - the observer's alarm-rate series (8 per pair) and their bounds rows
    (the report's Omega-, E[A], Omega+), every rate inside its bounds until
    the pair's first alarm-rate event, the event's rate the series' value at
    its time; the sign-switch rate at each signature decision;
  - an event for each transition of the report, at its time, with its
    level, and no other;
  - each tampered link of the report's forensic view drawn on the map
    (map/links/<s>_to_<r>), from its first tampered stamp on, and no other.

Prints a JSON summary on stdout; exits 1 with the reasons on stderr.
"""

import argparse
import json
import math
import os
import sys
from collections import defaultdict

import pyarrow as pa
from rerun.experimental import RrdReader

VERDICT_RGBA = {
    "trusted": 0x2EA043FF,
    "suspect": 0xFFB000FF,
    "hidden": 0x2878FFFF,
    "compromised": 0xDC2626FF,
}
LEVEL = {"compromised": "ERROR", "suspect": "WARN", "hidden": "INFO", "trusted": "DEBUG"}
ELEMENTS = ["px", "py", "vx", "vy"]

failures = []


def fail(why):
    failures.append(why)


def ns(t_s):
    return int(round(t_s * 1e9))


class Rrd:
    """Every temporal row of every entity, from the raw chunks."""

    def __init__(self, path):
        reader = RrdReader(path)
        self.recordings = reader.recordings()
        self.blueprints = reader.blueprints()
        self.store = reader.stream().collect()
        self.rows = defaultdict(list)  # entity -> [dict], in row-id order
        self.static = defaultdict(dict)
        for chunk in reader.stream():
            rb = chunk.to_record_batch()
            columns = {}
            for name, col in zip(rb.schema.names, rb.columns):
                # Python datetimes stop at microseconds: keep nanoseconds.
                if pa.types.is_timestamp(col.type) or pa.types.is_duration(col.type):
                    col = col.cast(pa.int64())
                columns[name] = col.to_pylist()
            for values in zip(*columns.values()):
                row = dict(zip(columns, values))
                if chunk.is_static:
                    self.static[chunk.entity_path].update(
                        {k: v for k, v in row.items()
                         if v is not None and k != "rerun.controls.RowId"}
                    )
                else:
                    self.rows[chunk.entity_path].append(row)
        for rows in self.rows.values():
            rows.sort(key=lambda r: r["rerun.controls.RowId"])

    def frame(self, entity, column):
        """(log_time ns, value) of one component, through the dataframe reader."""
        table = self.store.reader(index="log_time", contents=entity).to_arrow_table()
        name = f"{entity}:{column}"
        if name not in table.schema.names:
            return []
        times = table.column("log_time").cast(pa.int64()).to_pylist()
        values = table.column(name).to_pylist()
        # A row without the component, or a Clear (an empty batch), is no sample.
        return [(t, v) for t, v in zip(times, values) if v]


def log_broadcasts(path, robots):
    """Per sender, (stamp ns, x, y) of the broadcasts the replay used, and per
    robot its true poses; plus the log's first message time."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    used = defaultdict(list)
    truth = defaultdict(list)
    last = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        start = summary.statistics.message_start_time
        topics = [
            c.topic
            for c in summary.channels.values()
            if c.topic.endswith("/received") or c.topic.startswith("/ground_truth/")
        ]
        for _s, channel, _m, msg in reader.iter_decoded_messages(topics=topics):
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if channel.topic.startswith("/ground_truth/"):
                robot = channel.topic.split("/")[2]
                p = msg.pose.position
                truth[robot].append((stamp, p.x, p.y))
                continue
            receiver = channel.topic.split("/")[1]
            sender = msg.sender
            if not sender or sender == receiver or (msg.receiver and msg.receiver != receiver):
                continue
            if stamp > last.get(sender, -1):
                last[sender] = stamp
                used[sender].append((stamp, msg.position.x, msg.position.y))
    return start, used, truth


def check_positions(rrd, entity, expected, start, what):
    got = rrd.frame(entity, "Points2D:positions")
    if len(got) != len(expected):
        fail(f"{entity}: {len(got)} {what} positions, the log has {len(expected)}")
        return
    for (t, v), (stamp, x, y) in zip(got, expected):
        if t != stamp:
            fail(f"{entity}: a position at log_time {t}, the log's stamp is {stamp}")
            return
        (px, py), = v
        if abs(px - x) > 1e-4 * max(1.0, abs(x)) or abs(py - y) > 1e-4 * max(1.0, abs(y)):
            fail(f"{entity}: at {(t - start) / 1e9:.3f} s ({px}, {py}), the log has ({x}, {y})")
            return


def check_timelines(rrd, start, dt):
    for entity, rows in rrd.rows.items():
        for r in rows:
            if "mission_time" not in r or "log_time" not in r or "step" not in r:
                fail(f"{entity}: a row without the three timelines: {sorted(r)}")
                return
            lt, mt = r["log_time"], r["mission_time"]
            if start is not None and lt - mt != start:
                fail(f"{entity}: log_time - mission_time = {lt - mt}, the log starts at {start}")
                return
            if abs(r["step"] - mt / 1e9 / dt) > 0.5 + 1e-6:
                fail(f"{entity}: step {r['step']} at mission_time {mt / 1e9} s (dt {dt})")
                return


def check_observer(rrd, report, observer, origin):
    computed = report["parameters"]["computed"]
    bp, bm, sb = computed["bounds_plus"], computed["bounds_minus"], computed["switch_bounds"]
    levels = [bp["lower"], bp["expected"], bp["upper"]]
    if bp != bm:
        levels += [bm["lower"], bm["expected"], bm["upper"]]
    events = [e for e in report["events"] if e["observer"] == observer]
    subjects = sorted(
        {e.removeprefix(f"/detectors/{observer}/").split("/")[0]
         for e in rrd.rows if e.startswith(f"/detectors/{observer}/")}
    )
    if not subjects:
        fail(f"no detector series for observer {observer}")
    for e in events:
        if e["subject"] not in subjects:
            fail(f"{observer} has an event on {e['subject']} but no series for it")
    checked = 0
    for subject in subjects:
        base = f"/detectors/{observer}/{subject}"
        series = rrd.frame(f"{base}/alarm_rate", "Scalars:scalars")
        if not series or any(len(v) != 8 for _, v in series):
            fail(f"{base}/alarm_rate: expected rows of 8 alarm rates, got {len(series)} rows")
            continue
        bounds = rrd.frame(f"{base}/alarm_rate/bounds", "Scalars:scalars")
        if not bounds:
            fail(f"{base}/alarm_rate/bounds: no rows")
        for _, v in bounds:
            if any(abs(a - b) > 1e-12 for a, b in zip(v, levels)) or len(v) != len(levels):
                fail(f"{base}/alarm_rate/bounds: {v}, the report's bounds are {levels}")
                break
        if bounds and not (bounds[0][0] <= series[0][0] and bounds[-1][0] >= series[-1][0]):
            fail(f"{base}/alarm_rate/bounds do not span the series")
        at = {t: v for t, v in series}
        mine = [e for e in events if e["subject"] == subject]
        first = next(
            (ns(e["t_s"]) for e in mine
             if e["kind"] == "suspect" and e["evidence"]["reason"] == "alarm_rate"),
            None,
        )
        warmup = report["parameters"]["mission"]["detector"]["warmup"]
        for k, (t, v) in enumerate(series):
            if first is not None and t - origin >= first:
                break
            if k < warmup:
                continue
            inside = all(bp["lower"] <= a <= bp["upper"] for a in v[:4]) and all(
                bm["lower"] <= a <= bm["upper"] for a in v[4:]
            )
            if not inside:
                fail(f"{base}: an alarm rate outside its bounds at {(t - origin) / 1e9:.2f} s "
                     f"with no event: {v}")
                break
        for e in mine:
            ev = e["evidence"]
            t = origin + ns(e["t_s"])
            if ev["reason"] == "alarm_rate":
                v = at.get(t)
                if v is None:
                    fail(f"{base}: no alarm rates at the event at {e['t_s']} s")
                    continue
                q = ELEMENTS.index(ev["element"]) + (0 if ev["sign"] == "+" else 4)
                if v[q] != ev["rate"]:
                    fail(f"{base}: A{ev['sign']} {ev['element']} = {v[q]} at {e['t_s']} s, "
                         f"the event says {ev['rate']}")
                if ev["lower"] <= v[q] <= ev["upper"]:
                    fail(f"{base}: the event at {e['t_s']} s has a rate inside its bounds")
                checked += 1
            elif ev["reason"] in ("signature", "no_signature"):
                h = dict(rrd.frame(f"{base}/switch_rate", "Scalars:scalars")).get(t)
                if h is None or h[0] != ev["rate"]:
                    fail(f"{base}/switch_rate: {h} at {e['t_s']} s, the event says {ev['rate']}")
                if (ev["lower"], ev["upper"]) != (sb["lower"], sb["upper"]):
                    fail(f"{base}: the event's Psi bounds differ from the report's")
                checked += 1
    return {"subjects": subjects, "events_checked_against_series": checked}


def check_events(rrd, report, origin):
    by_pair = defaultdict(list)
    for e in report["events"]:
        by_pair[(e["observer"], e["subject"])].append(e)
    entities = {e for e in rrd.rows if e.startswith("/events/") and e != "/events/ground_truth"}
    expected = {f"/events/{o}/{s}" for o, s in by_pair}
    for extra in sorted(entities - expected):
        fail(f"{extra}: events the report does not have")
    for (o, s), events in by_pair.items():
        rows = rrd.rows.get(f"/events/{o}/{s}", [])
        if len(rows) != len(events):
            fail(f"/events/{o}/{s}: {len(rows)} entries, the report has {len(events)} events")
            continue
        rows = sorted(rows, key=lambda r: (r["mission_time"], r["rerun.controls.RowId"]))
        for r, e in zip(rows, sorted(events, key=lambda e: e["t_s"])):
            mt = r["mission_time"]
            if mt != ns(e["t_s"]):
                fail(f"/events/{o}/{s}: an entry at {mt / 1e9} s, the event is at {e['t_s']} s")
            text, = r["TextLog:text"]
            level, = r["TextLog:level"]
            if level != LEVEL[e["kind"]]:
                fail(f"/events/{o}/{s} at {e['t_s']} s: level {level} for {e['kind']}")
            if not (text.startswith(f"{o} → {s}: ") and f"→ {e['kind']} (" in text):
                fail(f"/events/{o}/{s} at {e['t_s']} s: {text!r} does not say {e['kind']}")
    return sum(len(v) for v in by_pair.values())


def digest(path):
    import hashlib

    rrd = Rrd(path)
    h = hashlib.sha256()
    for entity in sorted(set(rrd.rows) | set(rrd.static)):
        h.update(entity.encode())
        h.update(json.dumps(rrd.static.get(entity, {}), sort_keys=True, default=str).encode())
        # As a set of rows: how they were cut into chunks, and so the order
        # the reader returns them in, is not content.
        rows = sorted(
            json.dumps({k: v for k, v in row.items() if k != "rerun.controls.RowId"},
                       sort_keys=True, default=str)
            for row in rrd.rows.get(entity, [])
        )
        for row in rows:
            h.update(row.encode())
    return h.hexdigest()


def check_links(rrd, report):
    """The report's tampered links on the map, each from its first stamp."""
    links = (report.get("forensic") or {}).get("tampered_links", [])
    want = {f"/map/links/{l['sender']}_to_{l['receiver']}": l for l in links}
    drawn = {e for e in rrd.rows if e.startswith("/map/links/") and e.count("/") == 3}
    for extra in sorted(drawn - set(want)):
        fail(f"{extra}: a link drawn that the report does not name")
    for entity, link in want.items():
        rows = rrd.rows.get(entity)
        if not rows:
            fail(f"{entity}: a tampered link of the report not drawn")
            continue
        first = min(r["mission_time"] for r in rows) / 1e9
        if abs(first - link["first_s"]) > 1e-6:
            fail(f"{entity}: drawn from {first} s, first tampered at {link['first_s']} s")
        if not rrd.rows.get(f"{entity}/told"):
            fail(f"{entity}/told: where the receiver was told the sender was, not drawn")
    return len(want)


def main():
    if len(sys.argv) == 3 and sys.argv[1] == "--digest":
        print(digest(sys.argv[2]))
        return
    p = argparse.ArgumentParser()
    p.add_argument("rrd")
    p.add_argument("report")
    p.add_argument("--observer", default="robot7")
    p.add_argument("--log", help="the log (default: the report's, when it is an .mcap)")
    args = p.parse_args()
    with open(args.report) as f:
        report = json.load(f)
    rrd = Rrd(args.rrd)
    if len(rrd.recordings) != 1:
        fail(f"{len(rrd.recordings)} recordings in the file, expected 1")
    if not rrd.blueprints:
        fail("the file has no blueprint")

    log = args.log or next((l for l in report["logs"] if l.endswith(".mcap")), None)
    start = None
    dt = report["parameters"]["mission"]["model"]["dt"]
    robots = sorted(report["robots"])
    if log and os.path.exists(log):
        start, used, truth = log_broadcasts(log, robots)
    for r in robots:
        entity = f"/map/robots/{r}"
        if not rrd.rows.get(entity):
            fail(f"{entity}: no positions for a robot of the report")
            continue
        if start is not None:
            check_positions(rrd, entity, used.get(r, []), start, "broadcast")
            if truth.get(r):
                check_positions(rrd, f"{entity}/truth", truth[r], start, "true")
        colors = rrd.frame(entity, "Points2D:colors")
        verdict = report["robots"][r]["verdict"]
        if not colors or colors[-1][1][0] != VERDICT_RGBA[verdict]:
            fail(f"{entity}: last colour {colors[-1][1] if colors else None}, "
                 f"its verdict in the report is {verdict}")

    check_timelines(rrd, start, dt)
    # mission_time 0 on the log_time timeline.
    first = next(iter(rrd.rows.get(f"/map/robots/{robots[0]}", [])), None) if robots else None
    if first is None:
        fail("no rows to find the log's start from")
        origin = start or 0
    else:
        origin = first["log_time"] - first["mission_time"]
    observer = check_observer(rrd, report, args.observer, origin)
    events = check_events(rrd, report, origin)
    links = check_links(rrd, report)

    print(json.dumps({
        "robots": len(robots),
        "entities": len(rrd.rows),
        "events": events,
        "links": links,
        "observer": args.observer,
        **observer,
        "log_checked": start is not None,
        "failures": failures,
    }, indent=1))
    if failures:
        for f_ in failures:
            print(f"check_rrd: {f_}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
