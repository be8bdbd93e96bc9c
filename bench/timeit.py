#!/usr/bin/env python3
"""A stand-in for hyperfine where it is not installed (it is not on a fresh
machine): the same arguments compare.sh gives it, the same JSON export.

Usage: timeit.py [--warmup W] [--runs R] [--alternate] [--export-json FILE] [-n NAME CMD]...

Each command runs through the shell, W times unmeasured, then R times (with
--alternate: R rounds, each running every command once, in turn).
Wall time by the clock; user and system time of the children by
getrusage. The export has hyperfine's fields that bench/ratios.py reads
(`results[].command`, `mean`, `median`, `min`, `max`, `user`, `system`,
`times`), `command` being the name given with -n.
"""
import argparse
import json
import resource
import statistics
import subprocess
import sys
import time


def children_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime, r.ru_stime


def run_once(cmd):
    u0, s0 = children_cpu()
    t0 = time.perf_counter()
    done = subprocess.run(cmd, shell=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    u1, s1 = children_cpu()
    if done.returncode != 0:
        sys.exit(f"timeit: {cmd!r} exited {done.returncode}")
    return wall, u1 - u0, s1 - s0


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--warmup", type=int, default=0)
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--export-json")
    p.add_argument("--alternate", action="store_true",
                   help="run the commands in turn, --runs rounds, instead of each --runs times")
    p.add_argument("-n", "--command-name", action="append", default=[])
    p.add_argument("commands", nargs="+")
    a = p.parse_intermixed_args()
    names = a.command_name + a.commands[len(a.command_name):]
    pairs = list(zip(names, a.commands))
    for _ in range(a.warmup):
        for _, cmd in pairs:
            run_once(cmd)
    runs = {name: [] for name, _ in pairs}
    if a.alternate:
        # One run of each command in turn, so that the machine's drift
        # falls on every command alike.
        for _ in range(a.runs):
            for name, cmd in pairs:
                runs[name].append(run_once(cmd))
    else:
        for name, cmd in pairs:
            runs[name] = [run_once(cmd) for _ in range(a.runs)]
    results = []
    for name, _ in pairs:
        times = [w for w, _, _ in runs[name]]
        row = {
            "command": name,
            "mean": statistics.mean(times),
            "median": statistics.median(times),
            "min": min(times),
            "max": max(times),
            "user": statistics.mean(u for _, u, _ in runs[name]),
            "user_median": statistics.median(u for _, u, _ in runs[name]),
            "system": statistics.mean(s for _, _, s in runs[name]),
            "times": times,
        }
        results.append(row)
        print(f"{name}: median {row['median']:.3f} s over {a.runs} runs "
              f"(min {row['min']:.3f}, max {row['max']:.3f}; user {row['user']:.3f} s, "
              f"median {row['user_median']:.3f} s)")
    if a.export_json:
        with open(a.export_json, "w") as f:
            json.dump({"results": results}, f, indent=1)


if __name__ == "__main__":
    main()
