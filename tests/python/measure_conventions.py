#!/usr/bin/env python3
"""Measures meshwatch on fleetgen's logs in each fleet convention (issue 19).

For each convention (and each seed), fleetgen writes a six-robot, 10 Hz,
60 s run with robot3's broadcasts drifting from 30 s; meshwatch analyses it
with default settings and the mission file the fleet wrote. Prints one line
per run: when robot3 was first isolated (s after its attack), the honest
robots ever accused, the model misfits, the noise levels' source, the exit
code; and, over the seeds of the recorder-loss conventions, how many runs
accused an honest robot.

    .venv/bin/python tests/python/measure_conventions.py target/debug/meshwatch [--seeds 10]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
STATE = ["--noise-convention", "state", "--process-std", "0.01"]
CONVENTIONS = {
    "sync odometry": ["--timing", "sync"],
    "noise Q = q^2 I, sync odometry": STATE + ["--timing", "sync"],
    "noise Q = q^2 I, async received": STATE + ["--timing", "async", "--profile", "received"],
    "noise Q = q^2 I, latency odometry": STATE + ["--timing", "latency"],
    "noise Q = q^2 I, jitter odometry": STATE + ["--timing", "jitter"],
    "noise Q = q^2 I, radio loss 5 %": STATE + ["--profile", "received", "--drop", "0.05"],
    "noise Q = q^2 I, sim time": STATE + ["--sim-time", "1000", "--clock"],
    "noise Q = q^2 I, one bag per robot": STATE + ["--per-robot", "--timing", "async", "--profile", "received"],
    "odom frames, /tf_static": ["--odom-frames"],
    "odom frames, /tf_static per robot bag": ["--odom-frames", "--per-robot", "--timing", "async"],
    "odom frames, namespaced /tf_static": ["--odom-frames", "--tf-namespaced"],
    "odom frames, moving map -> odom on /tf": ["--odom-frames", "--tf-moving", "--world-frame", "map"],
    "odom frames, received with odom": ["--odom-frames", "--profile", "received", "--with-odom"],
    "all at once": STATE + ["--odom-frames", "--record-loss", "0.1", "--timing", "async", "--sim-time", "500"],
}
LOSSES = {
    "recorder loss 5 %, odometry": ["--record-loss", "0.05"],
    "recorder loss 5 %, received": ["--record-loss", "0.05", "--profile", "received"],
    "recorder loss 20 %, odometry": ["--record-loss", "0.2"],
    "recorder loss 20 %, received": ["--record-loss", "0.2", "--profile", "received"],
}


def run(meshwatch: str, args: list[str], out: Path) -> dict:
    subprocess.run([sys.executable, str(HERE / "fleetgen.py"), *args, "--out", str(out)],
                   check=True, capture_output=True)
    truth = json.loads((out / "truth.json").read_text())
    logs = ([f"{r}={out / r}" for r in truth["robots"]] if "--per-robot" in args
            else [str(out / "bag")])
    report = out / "report.json"
    p = subprocess.run([meshwatch, "analyze", *logs, "--mission", str(out / "mission.toml"),
                        "--report", str(report)], capture_output=True, text=True)
    r = json.loads(report.read_text())
    attacked = truth["attacked"]
    onset = truth["attack"]["start_s_after_first_message"]
    first = r["robots"][attacked].get("first_isolation_s")
    accused = sorted({e["subject"] for e in r["events"] if e["subject"] != attacked})
    return {
        "delay": None if first is None else first - onset,
        "attacked": r["robots"][attacked]["verdict"],
        "accused": accused,
        "misfits": r["model_fit"]["misfit_robots"],
        "noise": (r.get("noise") or {}).get("source"),
        "exit": p.returncode,
    }


def line(name: str, m: dict) -> str:
    delay = "never" if m["delay"] is None else f"{m['delay']:5.1f} s"
    return (f"{name:<44} robot3 {m['attacked']:<12} {delay:>8}  honest accused: "
            f"{','.join(m['accused']) or '-':<20} misfit: {','.join(m['misfits']) or '-':<12} "
            f"noise {m['noise']}, exit {m['exit']}")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("meshwatch")
    ap.add_argument("--seeds", type=int, default=10)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        for i, (name, args) in enumerate(CONVENTIONS.items()):
            print(line(name, run(a.meshwatch, args, Path(d) / f"c{i}")), flush=True)
        for i, (name, args) in enumerate(LOSSES.items()):
            bad, delays = 0, []
            for seed in range(1, a.seeds + 1):
                m = run(a.meshwatch, args + ["--seed", str(seed)], Path(d) / f"l{i}_{seed}")
                bad += bool(m["accused"]) or m["attacked"] != "compromised" or bool(m["misfits"])
                if m["delay"] is not None:
                    delays.append(m["delay"])
            span = f"{min(delays):.1f} to {max(delays):.1f} s" if delays else "-"
            print(f"{name:<44} wrong on {bad} of {a.seeds} seeds; robot3 isolated {span} after its attack",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
