"""Print issue 21's tables (Markdown) from compare.sh's timer exports.

Usage: python bench/ratios.py bench/out/results

Reads short.json and long.json (the 15- and 60-minute logs), bag.json and
peers.json (the rosbag2 bag, rosbags, rerun), received_*.json and
odometry_*.json (the fleets), peak_memory.tsv and messages.tsv. Times are
medians of the runs; every ratio is taken within this one run.
"""
import json
import sys
from pathlib import Path


def rows(path: Path) -> dict:
    if not path.exists():
        return {}
    return {r["command"]: r for r in json.loads(path.read_text())["results"]}


def med(r) -> float:
    return r["median"]


def cpu(r) -> float:
    return r["user"] + r["system"]


def logs_table(res: Path) -> None:
    blocks = {"15 min": rows(res / "short.json"), "60 min": rows(res / "long.json")}
    print("| | 15-minute log: median (min) | x floor: medians (mins) | 60-minute log: median (min) "
          "| x floor: medians (mins) | CPU, 60 min |")
    print("|---|---|---|---|---|---|")
    names = ["floor", "meshwatch info", "analyze --report", "analyze --report --jobs 1",
             "analyze --report --jobs 3", "analyze --report, timing given", "analyze --rrd",
             "analyze --rrd --jobs 1"]
    for name in names:
        cells = []
        for b in blocks.values():
            r, f = b.get(name), b.get("floor")
            if r and f:
                cells += [f"{med(r):.3f} s ({r['min']:.3f})",
                          f"{med(r) / med(f):.2f}x ({r['min'] / f['min']:.2f}x)"]
            else:
                cells += ["-", "-"]
        r = blocks["60 min"].get(name)
        cells.append(f"{cpu(r):.2f} s" if r else "-")
        print(f"| `{name}` | " + " | ".join(cells) + " |")


def peers_table(res: Path) -> None:
    bag, peers, short = rows(res / "bag.json"), rows(res / "peers.json"), rows(res / "short.json")
    ours = bag.get("analyze --report (bag)")
    print("| on the 15-minute run | median | against meshwatch |")
    print("|---|---|---|")
    if ours:
        print(f"| `analyze --report` of the rosbag2 MCAP bag | {med(ours):.3f} s | 1 |")
    rb = peers.get("rosbags read+deserialise")
    if rb and ours:
        print(f"| rosbags 0.11.9 reading and deserialising that bag | {med(rb):.1f} s "
              f"| meshwatch {med(rb) / med(ours):.1f}x faster |")
    rc, rrd = peers.get("rerun mcap convert"), short.get("analyze --rrd")
    if rc and rrd:
        print(f"| `rerun mcap convert` of the `.mcap` (against `analyze --rrd`, {med(rrd):.2f} s) "
              f"| {med(rc):.1f} s | meshwatch {med(rc) / med(rrd):.1f}x faster |")


def per_message(res: Path) -> None:
    counts = {}
    mfile = res / "messages.tsv"
    if mfile.exists():
        counts = {k: int(v) for k, v in (l.split("\t") for l in mfile.read_text().splitlines())}
    pairs = {10: ("n10_15min", "n10_60min"), 30: ("fleet_n30_60s", "fleet_n30_600s"),
             100: ("fleet_n100_60s", "fleet_n100_600s")}
    print("Per message = (time of the long log - time of the short one) / (their "
          "difference in messages): the fixed costs (set-up, the opening) cancel.\n")
    print("| profile | robots | short log | long log | messages (short, long) | per message | x 10 robots |")
    print("|---|---|---|---|---|---|---|")
    for profile in ("received", "odometry"):
        short, long = rows(res / f"{profile}_short.json"), rows(res / f"{profile}_long.json")
        base = None
        for n, (a, b) in pairs.items():
            ra, rb = short.get(a), long.get(b)
            ma, mb = counts.get(a), counts.get(b)
            if not (ra and rb and ma and mb):
                continue
            per = (med(rb) - med(ra)) / (mb - ma)
            base = per if n == 10 else base
            rel = f"{per / base:.2f}" if base else "-"
            print(f"| {profile} | {n} | {med(ra):.2f} s | {med(rb):.2f} s | {ma:,}, {mb:,} "
                  f"| {per * 1e6:.3f} us | {rel} |")


def memory(res: Path) -> None:
    mem = res / "peak_memory.tsv"
    if not mem.exists():
        return
    kb = {}
    for line in mem.read_text().splitlines():
        label, k, _ = line.split("\t")
        if k.isdigit():
            kb[label] = int(k) / 1024
    print("| peak RSS | `--report` | `--rrd` |")
    print("|---|---|---|")
    for f in ("n10_15min", "n10_60min", "fleet_n100_60s", "fleet_n100_600s"):
        r, d = kb.get(f"report_{f}"), kb.get(f"rrd_{f}")
        cell = lambda x: f"{x:.0f} MB" if x is not None else "-"
        print(f"| `{f}.mcap` | {cell(r)} | {cell(d)} |")
    if "floor_n10_60min" in kb:
        print(f"| the floor, 60 min | {kb['floor_n10_60min']:.1f} MB | |")


def main() -> None:
    res = Path(sys.argv[1])
    print("### The 15- and 60-minute logs (medians)\n")
    logs_table(res)
    print("\n### Peers\n")
    peers_table(res)
    print("\n### Per message, by team size and profile\n")
    per_message(res)
    print("\n### Peak memory\n")
    memory(res)


if __name__ == "__main__":
    main()
