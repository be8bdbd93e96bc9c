"""Benchmark of a campaign against `meshwatch tune` alone, on this machine.

    python python/bench/campaign_bench.py [--logs 54] [--out /tmp/mwbench]
        [--cli target/debug/meshwatch] [--workers 1,2] [--chunks 4,1]

Simulates the logs (the three bundled scenarios, seeds 1.., their own
durations) once, then times:
  * `meshwatch tune LOGS --grid detector.tau=3,4 --grid detector.ell=50,100`
    with --jobs 1 and --jobs 2 (the whole sweep on one machine);
  * `python -m meshwatch.campaign` over the same logs and grid on a local
    Ray of W CPUs (W = each of --workers), with C settings per task
    (C = each of --chunks: 4 is one task per log, 1 is one per setting),
    and checks that its tune.csv is the CLI's, byte for byte.
Prints one JSON object per run and a summary; the per-task overhead is
(W x the campaign's run phase - the sum of the tasks' own time) / tasks.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
GRID = ["--grid", "detector.tau=3,4", "--grid", "detector.ell=50,100"]
SCENARIOS = ["paper_sim_n10", "turtlebot_exp_n5", "nominal_n10"]


def load() -> str:
    return open("/proc/loadavg").read().split()[0]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--logs", type=int, default=54)
    p.add_argument("--out", default="/tmp/mwbench")
    p.add_argument("--cli", default=str(Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target")) / "debug/meshwatch"))
    p.add_argument("--workers", default="1,2")
    p.add_argument("--chunks", default="4,1")
    a = p.parse_args()
    import meshwatch

    out = Path(a.out)
    logdir = out / "logs"
    logdir.mkdir(parents=True, exist_ok=True)
    logs = []
    t0 = time.perf_counter()
    for i in range(a.logs):
        scenario = SCENARIOS[i % 3]
        path = logdir / f"{scenario}_s{i // 3 + 1}.mcap"
        if not path.exists():
            meshwatch.simulate(scenario, path, seed=i // 3 + 1)
        logs.append(str(path))
    sim_s = time.perf_counter() - t0
    size = sum(os.path.getsize(l) for l in logs)
    results = {"logs": len(logs), "bytes": size, "simulate_s": round(sim_s, 2), "runs": []}

    def record(r):
        r["load_before"] = load_before
        results["runs"].append(r)
        print(json.dumps(r), flush=True)

    csv = None
    for jobs in (1, 2):
        load_before = load()
        t = time.perf_counter()
        subprocess.run([a.cli, "tune", *logs, *GRID, "--jobs", str(jobs), "--out",
                        str(out / f"tune_j{jobs}.csv"), "-q"], check=True)
        wall = time.perf_counter() - t
        csv = (out / f"tune_j{jobs}.csv").read_text()
        record({"what": "meshwatch tune", "jobs": jobs, "wall_s": round(wall, 2)})

    for workers in map(int, a.workers.split(",")):
        for chunk in map(int, a.chunks.split(",")):
            d = out / f"campaign_w{workers}_c{chunk}"
            shutil.rmtree(d, ignore_errors=True)
            load_before = load()
            t = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "meshwatch.campaign", *logs, *GRID, "--out", str(d),
                                "--num-cpus", str(workers), "--chunk", str(chunk), "--no-dashboard", "-q"],
                               capture_output=True, text=True)
            wall = time.perf_counter() - t
            assert r.returncode == 0, r.stderr
            s = json.loads(r.stdout.strip().splitlines()[-1])
            same = (d / "tune.csv").read_text() == csv
            record({
                "what": "campaign", "workers": workers, "chunk": chunk, "tasks": s["tasks"],
                "wall_s": round(wall, 2), "ray_up_s": s["ray_up_s"], "run_s": s["run_s"],
                "task_s": s["task_s"], "driver_s": s["driver_s"], "gather_s": s["gather_s"], "merge_s": s.get("merge_s"),
                "per_task_s": round(s["task_s"] / s["tasks"], 4),
                "overhead_per_task_s": round((workers * s["run_s"] - s["task_s"]) / s["tasks"], 4),
                "driver_per_task_s": round(s["driver_s"] / s["tasks"], 4),
                "rows_identical_to_tune": same,
            })
    print(json.dumps(results, indent=1))
    (out / "bench.json").write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
