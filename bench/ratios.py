"""Print issue 7's ratios from compare.sh's hyperfine exports.

Usage: python bench/ratios.py bench/out/results
Reads long.json, peers.json, fleet.json, peak_memory.tsv, fleet_messages.tsv.
"""
import json
import sys
from pathlib import Path


# The machine is shared: wall time includes waiting for a core, so the
# ratios are also given on CPU time (user + system), which waiting leaves out.
CPU = False


def means(path: Path) -> dict:
    if not path.exists():
        return {}
    rows = json.loads(path.read_text())["results"]
    if CPU:
        return {r["command"]: r["user"] + r["system"] for r in rows}
    return {r["command"]: r["mean"] for r in rows}


def main() -> None:
    res = Path(sys.argv[1])
    t = {**means(res / "long.json"), **means(res / "peers.json")}
    floor = t.get("floor")
    print("\n== times on the long log (mean s; CPU time in the second block) and ratios")
    for name, s in t.items():
        line = f"  {name:28s} {s:9.3f} s"
        if floor:
            line += f"   {s / floor:7.2f}x floor"
        print(line)
    print("\n== targets")
    rep, rrd = t.get("analyze --report"), t.get("analyze --rrd")
    rosbags, convert = t.get("rosbags read+deserialise"), t.get("rerun mcap convert")
    if floor and rep:
        print(f"  analyze --report / floor = {rep / floor:.2f} (target <= 2)")
    if floor and rrd:
        print(f"  analyze --rrd / floor    = {rrd / floor:.2f} (target <= 3)")
    if rrd and convert:
        print(f"  analyze --rrd / rerun mcap convert = {rrd / convert:.2f} (target < 1)")
    if rep and rosbags:
        print(f"  rosbags / analyze --report = {rosbags / rep:.1f} (target >= 50)")
    mem = res / "peak_memory.tsv"
    if mem.exists():
        rows = [l.split("\t") for l in mem.read_text().splitlines()[1:]]
        kb = {r[0]: r[1] for r in rows}
        print("\n== peak RSS (MB)")
        for k, v in kb.items():
            print(f"  {k:22s} {int(v) / 1024:8.1f}" if v.isdigit() else f"  {k:22s} {v}")
        for kind in ("report", "rrd"):
            a, b = kb.get(f"{kind}_long"), kb.get(f"{kind}_short")
            if a and b and a.isdigit() and b.isdigit():
                print(f"  {kind}: long {int(a)/1024:.0f} MB (target < 300), "
                      f"long/short = {int(a) / int(b):.2f} (target within 1.10)")
    fleet = means(res / "fleet.json")
    counts_file = res / "fleet_messages.tsv"
    if fleet and counts_file.exists():
        counts = dict(l.split("\t") for l in counts_file.read_text().splitlines())
        print("\n== scaling: time per message")
        per = {}
        for n in ("n10", "n30", "n100"):
            s, m = fleet.get(f"analyze {n}"), int(counts.get(n, 0))
            if s and m:
                per[n] = s / m
                print(f"  {n:5s} {m:9d} messages {s:8.3f} s {per[n] * 1e6:8.3f} us/message")
        if "n10" in per and "n100" in per:
            print(f"  n100 / n10 per message = {per['n100'] / per['n10']:.2f} (target <= 1.5)")


if __name__ == "__main__":
    print("#### wall time")
    main()
    CPU = True
    print("\n#### CPU time (user + system)")
    main()
