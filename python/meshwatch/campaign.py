"""Campaigns: ``meshwatch tune`` over many logs on a Ray cluster.

    python -m meshwatch.campaign LOGS... --grid KEY=V1,V2 [--grid ...] --out DIR
        [--address ADDRESS] [--chunk N] [--resume] [--set KEY=VALUE ...]
        [--mission FILE] [--profile received|odometry]

One Ray task per log and chunk of settings: it decodes its log once, where
the log lies (the path must be readable on the node the task runs on: a
local disk on one machine, shared storage on a cluster), replays it under
each setting of its chunk, and returns what ``tune`` aggregates of each
report. The driver writes each task's rows to ``DIR/tasks/<key>.parquet`` as
they come in (the key hashes the log's path, size and mtime, the chunk of
settings, the fixed options and the meshwatch version), gathers them into
``DIR/rows.parquet`` (one row per log and setting), and merges them with
tune's own aggregation (``tune::measure`` per setting over the logs in the
order given, then the Pareto front across the whole campaign) into
``DIR/tune.parquet`` and ``DIR/tune.csv``: the same rows, and the same CSV
bytes, as ``meshwatch tune LOGS... --grid ... --out tune.csv``.

* A log that cannot be read is a row with its error (column ``error``),
  left out of the merged rows (``tune`` would have stopped); the campaign
  goes on and exits 2.
* A task that fails (an exception, a crashed worker) is written to
  ``DIR/failures/<key>.json`` with its log and settings; the merged rows
  are then not written, and the exit code is 1. ``--resume`` runs only the
  tasks that have no file yet.
* Without ``--address`` a local Ray is started for the campaign, listening
  on 127.0.0.1 only (dashboard included), with token authentication and a
  private temporary directory, and stopped at the end. With ``--address``
  the campaign joins that cluster as a driver (see the README for what that
  exposes).

Exit codes: 0 every log was read; 1 a failure (tasks failed, bad
arguments); 2 done, but some log or setting could not be used.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import secrets
import shutil
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import meshwatch
from meshwatch import _native

#: Set in the environment of a task (``raise:TEXT`` or ``exit:TEXT``) to make
#: every task whose log path contains TEXT fail by an exception, or by its
#: worker process exiting: for the tests of resuming.
FAULT_ENV = "MESHWATCH_CAMPAIGN_FAULT"

Setting = List[Tuple[str, str]]


@dataclass
class Task:
    key: str
    log: str  # as given
    path: str  # absolute: what the worker reads
    chunk: int
    settings: List[Setting]


# ---------------------------------------------------------------------------
# Task identity


def log_identity(path: str, content_hash: bool = False) -> Dict[str, Any]:
    """What identifies a log for resuming: its absolute path with its size
    and mtime, or with the sha256 of its content (``--content-hash``, which
    survives a copy to other storage). A log that cannot be stat'ed is
    identified by its path and the error."""
    ap = os.path.abspath(path)
    try:
        if content_hash:
            h = hashlib.sha256()
            files = [ap] if os.path.isfile(ap) else sorted(
                str(p) for p in Path(ap).rglob("*") if p.is_file()
            )
            for f in files:
                h.update(os.path.relpath(f, ap).encode())
                with open(f, "rb") as fh:
                    for block in iter(lambda: fh.read(1 << 20), b""):
                        h.update(block)
            return {"path": ap, "sha256": h.hexdigest()}
        st = os.stat(ap)
        ident: Dict[str, Any] = {"path": ap, "size": st.st_size, "mtime_ns": st.st_mtime_ns}
        if os.path.isdir(ap):  # a rosbag2 directory: its files too
            ident["files"] = sorted(
                (os.path.relpath(str(p), ap), p.stat().st_size, p.stat().st_mtime_ns)
                for p in Path(ap).rglob("*")
                if p.is_file()
            )
        return ident
    except OSError as e:
        return {"path": ap, "error": e.strerror or str(e)}


def task_key(identity: Dict[str, Any], settings: Sequence[Setting], fixed: Dict[str, Any]) -> str:
    """The first 32 hex digits of the sha256 of the task's inputs."""
    blob = json.dumps(
        {
            "log": identity,
            "settings": [[list(kv) for kv in s] for s in settings],
            "fixed": fixed,
            "meshwatch": meshwatch.__version__,
        },
        sort_keys=True,
    ).encode()
    return hashlib.sha256(blob).hexdigest()[:32]


# ---------------------------------------------------------------------------
# The task (runs in a Ray worker)


def run_task(
    path: str,
    settings: List[Setting],
    mission: Optional[Tuple[str, str]],
    sets: List[str],
    profile: Optional[str],
    fault: Optional[str],
) -> Dict[str, Any]:
    """Decodes one log and replays it under each setting: the pieces table
    and where and how long it ran."""
    import pyarrow as pa

    if fault:
        how, _, text = fault.partition(":")
        if text and text in path:
            if how == "exit":
                os._exit(3)
            raise RuntimeError(f"injected fault ({FAULT_ENV}={fault})")
    started = time.perf_counter()
    table = pa.table(
        _native.tune_pieces(path, [list(map(tuple, s)) for s in settings], mission, sets, profile)
    )
    try:
        import ray

        node = ray.get_runtime_context().get_node_id()
    except Exception:  # not in Ray (called directly)
        node = None
    return {
        "table": table,
        "seconds": time.perf_counter() - started,
        "node": node,
        "pid": os.getpid(),
        "package": os.path.dirname(os.path.abspath(_native.__file__)),
    }


# ---------------------------------------------------------------------------
# Ray


def loopback_env(temp_dir: str) -> Dict[str, str]:
    """The environment of the campaign's local Ray: nodes on 127.0.0.1
    only (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, which makes Ray take
    loopback as the node address and refuse other nodes; read when ``ray``
    is imported), token authentication with a token of its own, no usage
    statistics (and their report URL on a closed loopback port)."""
    token = os.path.join(temp_dir, "auth_token")
    if not os.path.exists(token):
        fd = os.open(token, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(secrets.token_hex(32))
    return {
        "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
        "RAY_AUTH_MODE": "token",
        "RAY_AUTH_TOKEN_PATH": token,
        "RAY_USAGE_STATS_ENABLED": "0",
        "RAY_USAGE_STATS_REPORT_URL": "http://127.0.0.1:9/",
    }


def start_local_ray(num_cpus: Optional[int], dashboard: bool, temp_dir: str) -> Any:
    """Starts a one-node Ray on loopback (see :func:`loopback_env`);
    returns ``ray.init``'s context."""
    if "ray" not in sys.modules:
        os.environ.update(loopback_env(temp_dir))
    import ray
    import ray._private.ray_constants as rc

    if rc.ENABLE_RAY_CLUSTER:
        raise RuntimeError(
            "ray was imported before the campaign could keep it on loopback "
            "(RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 is read when ray is imported): run the "
            "campaign in a fresh process, or start a cluster yourself and pass --address"
        )
    os.environ.update(loopback_env(temp_dir))

    return ray.init(
        address="local",
        num_cpus=num_cpus,
        include_dashboard=dashboard,
        dashboard_host="127.0.0.1",
        _temp_dir=temp_dir,
        object_store_memory=512 << 20,
        log_to_driver=False,
        configure_logging=False,
    )


# ---------------------------------------------------------------------------
# Progress


class Progress:
    """A tqdm bar on a terminal; plain lines (every 10 % or 10 s) otherwise."""

    def __init__(self, total: int, initial: int, quiet: bool) -> None:
        self.total, self.n, self.failed = total, initial, 0
        self.quiet = quiet
        self.started = time.perf_counter()
        self.last = 0.0
        self.bar = None
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="task", desc="campaign", file=sys.stderr)

    def update(self, failed: bool) -> None:
        self.n += 1
        self.failed += failed
        if self.bar is not None:
            self.bar.update(1)
            if failed:
                self.bar.set_postfix(failed=self.failed)
            return
        now = time.perf_counter() - self.started
        step = max(1, self.total // 10)
        if not self.quiet and (self.n % step == 0 or self.n == self.total or now - self.last >= 10):
            self.last = now
            print(
                f"campaign: {self.n}/{self.total} tasks, {self.failed} failed, {now:.1f} s",
                file=sys.stderr,
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# ---------------------------------------------------------------------------
# Files


def _write_atomically(path: Path, write: Callable[[Path], None]) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _write_parquet(table: Any, path: Path) -> None:
    import pyarrow.parquet as pq

    _write_atomically(path, lambda p: pq.write_table(table, p))


def _task_meta(task: Task) -> Dict[bytes, bytes]:
    return {
        b"meshwatch.task": json.dumps(
            {
                "key": task.key,
                "log": task.log,
                "path": task.path,
                "chunk": task.chunk,
                "settings": task.settings,
                "meshwatch": meshwatch.__version__,
            }
        ).encode()
    }


def read_rows(out: Path, tasks: Sequence[Task], schema: Any, received: Optional[Dict[str, Any]] = None) -> Any:
    """The finished tasks' rows, in task order (logs as given, then chunks):
    those received in this run from memory, the others from their files."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    received = received or {}
    tables = []
    for t in tasks:
        f = out / "tasks" / f"{t.key}.parquet"
        if t.key in received:
            tables.append(received[t.key].cast(schema))
        elif f.exists():
            tables.append(pq.read_table(f).cast(schema))
    if not tables:
        return schema.empty_table()
    return pa.concat_tables(tables).replace_schema_metadata(None)


def load(out: os.PathLike) -> Dict[str, Any]:
    """A finished campaign's results: ``rows`` (per log and setting) and
    ``tune`` (merged, Pareto front marked) as pyarrow Tables, and the
    summary."""
    import pyarrow.parquet as pq

    out = Path(out)
    return {
        "rows": pq.read_table(out / "rows.parquet"),
        "tune": pq.read_table(out / "tune.parquet"),
        "summary": json.loads((out / "summary.json").read_text()),
    }


# ---------------------------------------------------------------------------
# The campaign


def parse_args(argv: Optional[Sequence[str]]) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="python -m meshwatch.campaign",
        description="meshwatch tune over many logs on a Ray cluster: one task per log and "
        "chunk of settings, rows into a Parquet dataset, the Pareto front across the campaign.",
    )
    p.add_argument("logs", nargs="+", help="recordings (.mcap, rosbag2 directories, .db3)")
    p.add_argument("--grid", action="append", required=True, metavar="KEY=VALUES",
                   help="KEY=V1,V2,... or KEY=A..B:STEP (repeatable: the Cartesian product)")
    p.add_argument("--out", required=True, help="the campaign's directory")
    p.add_argument("--address", help="join this Ray cluster (default: start a local one on loopback)")
    p.add_argument("--chunk", type=int, default=8, help="settings per task (default 8)")
    p.add_argument("--resume", action="store_true", help="go on with the campaign in --out")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="a fixed mission override for every setting (repeatable)")
    p.add_argument("--mission", help="a mission file over the ones the logs embed")
    p.add_argument("--profile", choices=["received", "odometry"])
    p.add_argument("--num-cpus", type=int, help="CPUs of the local Ray (default: all)")
    p.add_argument("--no-dashboard", action="store_true", help="start the local Ray without its dashboard")
    p.add_argument("--retries", type=int, default=1, help="retries of a task whose worker died (default 1)")
    p.add_argument("--content-hash", action="store_true",
                   help="identify logs by content (sha256) rather than size and mtime")
    p.add_argument("--ship-package", action="store_true",
                   help="send this meshwatch package to the cluster's workers (runtime_env py_modules)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress, no table")
    a = p.parse_args(argv)
    if a.chunk < 1:
        p.error("--chunk must be at least 1")
    return a


def main(argv: Optional[Sequence[str]] = None, on_ray_up: Optional[Callable[[Any], None]] = None) -> int:
    """Runs a campaign; returns the exit code. ``on_ray_up(context)`` is
    called once Ray is up (the tests look at its sockets there)."""
    a = parse_args(argv)
    started = time.perf_counter()
    out = Path(a.out)

    def fail(msg: str) -> int:
        print(f"campaign: error: {msg}", file=sys.stderr)
        return 1

    if (out / "campaign.json").exists() and not a.resume:
        return fail(f"{out} holds a campaign: pass --resume to go on with it, or choose another --out")
    mission = None
    if a.mission:
        try:
            mission = (a.mission, Path(a.mission).read_text())
        except OSError as e:
            return fail(f"reading {a.mission}: {e.strerror or e}")
    specs = meshwatch.grid_specs(a.grid)
    try:
        settings = [list(map(tuple, s)) for s in _native.grid_settings(specs, mission, a.sets)]
    except meshwatch.MeshwatchError as e:
        return fail(str(e))
    chunks = [settings[i : i + a.chunk] for i in range(0, len(settings), a.chunk)]
    fixed = {
        "mission": hashlib.sha256(mission[1].encode()).hexdigest() if mission else None,
        "sets": a.sets,
        "profile": a.profile,
    }
    tasks: List[Task] = []
    for log in a.logs:
        ident = log_identity(log, a.content_hash)
        for i, c in enumerate(chunks):
            tasks.append(Task(task_key(ident, c, fixed), log, os.path.abspath(log), i, c))
    for d in ("tasks", "failures"):
        (out / d).mkdir(parents=True, exist_ok=True)
    _write_atomically(
        out / "campaign.json",
        lambda p: p.write_text(
            json.dumps(
                {"logs": a.logs, "grid": specs, "sets": a.sets, "mission": a.mission,
                 "profile": a.profile, "chunk": a.chunk, "meshwatch": meshwatch.__version__,
                 "tasks": [t.key for t in tasks]},
                indent=1,
            )
        ),
    )
    todo = [t for t in tasks if not (out / "tasks" / f"{t.key}.parquet").exists()]
    fault = os.environ.get(FAULT_ENV)
    failed: List[Dict[str, Any]] = []
    nodes: Dict[str, int] = {}
    packages: set = set()
    task_seconds = 0.0
    received: Dict[str, Any] = {}
    ray_up_s = run_s = driver_s = 0.0
    saved_env = dict(os.environ)
    if todo:
        temp = tempfile.mkdtemp(prefix="mwc-", dir="/tmp") if not a.address else None
        try:
            t0 = time.perf_counter()
            if a.address:
                os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
                import ray

                runtime_env = None
                if a.ship_package:
                    runtime_env = {"py_modules": [os.path.dirname(meshwatch.__file__)]}
                ctx = ray.init(address=a.address, log_to_driver=False, configure_logging=False,
                               runtime_env=runtime_env)
            else:
                ctx = start_local_ray(a.num_cpus, not a.no_dashboard, temp)
                import ray
            ray_up_s = time.perf_counter() - t0
            if not a.quiet:
                url = getattr(ctx, "dashboard_url", None)
                cpus = ray.cluster_resources().get("CPU", 0)
                print(f"campaign: Ray up in {ray_up_s:.1f} s, {cpus:g} CPUs"
                      + (f", dashboard http://{url}" if url else ""), file=sys.stderr)
            if on_ray_up is not None:
                on_ray_up(ctx)
            remote = ray.remote(num_cpus=1, max_retries=a.retries, retry_exceptions=False)(run_task)
            t1 = time.perf_counter()
            pending = {
                remote.remote(t.path, t.settings, mission, a.sets, a.profile, fault): t for t in todo
            }
            progress = Progress(len(tasks), len(tasks) - len(todo), a.quiet)
            while pending:
                done, _ = ray.wait(list(pending), num_returns=len(pending), timeout=0.5)
                handled = time.perf_counter()
                for ref in done:
                    t = pending.pop(ref)
                    fail_file = out / "failures" / f"{t.key}.json"
                    try:
                        r = ray.get(ref)
                        table = r["table"].replace_schema_metadata(_task_meta(t))
                        _write_parquet(table, out / "tasks" / f"{t.key}.parquet")
                        received[t.key] = table
                        fail_file.unlink(missing_ok=True)
                        task_seconds += r["seconds"]
                        if r["node"]:
                            nodes[r["node"]] = nodes.get(r["node"], 0) + 1
                        packages.add(r["package"])
                        progress.update(False)
                    except Exception as e:  # RayTaskError, WorkerCrashedError, ...
                        cause = getattr(e, "cause", None) or e
                        lines = str(cause).strip().splitlines() or [type(cause).__name__]
                        record = {"key": t.key, "log": t.log, "settings": t.settings,
                                  "error": lines[-1], "type": type(e).__name__}
                        failed.append(record)
                        _write_atomically(fail_file, lambda p: p.write_text(json.dumps(record, indent=1)))
                        progress.update(True)
                driver_s += time.perf_counter() - handled
            progress.close()
            run_s = time.perf_counter() - t1
        finally:
            if "ray" in sys.modules:
                import ray

                if ray.is_initialized():
                    ray.shutdown()
            if temp:
                shutil.rmtree(temp, ignore_errors=True)
            os.environ.clear()
            os.environ.update(saved_env)

    import pyarrow as pa

    schema = pa.schema(_native.pieces_schema(sorted({k for s in settings for k, _ in s})))
    t2 = time.perf_counter()
    rows = read_rows(out, tasks, schema, received)
    _write_parquet(rows, out / "rows.parquet")
    gather_s = time.perf_counter() - t2
    summary: Dict[str, Any] = {
        "logs": len(a.logs),
        "settings": len(settings),
        "tasks": len(tasks),
        "skipped": len(tasks) - len(todo),
        "ran": len(todo),
        "failed": len(failed),
        "rows": rows.num_rows,
        "error_rows": rows.num_rows - rows.column("error").null_count,
        "nodes": len(nodes),
        "tasks_per_node": sorted(nodes.values()),
        "packages": sorted(packages),
        "ray_up_s": round(ray_up_s, 3),
        "run_s": round(run_s, 3),
        "task_s": round(task_seconds, 3),
        "driver_s": round(driver_s, 3),
        "gather_s": round(gather_s, 3),
    }
    code = 0
    if failed:
        for f in failed:
            print(f"campaign: failed: {f['log']} with {f['settings']}: {f['type']}: {f['error']}",
                  file=sys.stderr)
        print(f"campaign: {len(failed)} of {len(todo)} tasks failed; rerun with --resume to run "
              f"only those (failures in {out / 'failures'})", file=sys.stderr)
        code = 1
    else:
        t3 = time.perf_counter()
        table, csv, missing, errors = _native.merge(
            settings, [t.path for t in tasks if t.chunk == 0], rows
        )
        summary["merge_s"] = round(time.perf_counter() - t3, 3)
        table = pa.table(table)
        summary["missing"] = len(missing)
        summary["pareto"] = table.column("pareto").to_pylist().count(True)
        _write_parquet(table, out / "tune.parquet")
        _write_atomically(out / "tune.csv", lambda p: p.write_text(csv))
        if errors:
            seen = set()
            for log, _s, e in errors:
                if (log, e) not in seen:
                    seen.add((log, e))
                    print(f"campaign: left out: {e}", file=sys.stderr)
            code = 2
        if not a.quiet:
            print(csv.replace(",", "\t"), end="")
    summary["wall_s"] = round(time.perf_counter() - started, 3)
    summary["exit"] = code
    _write_atomically(out / "summary.json", lambda p: p.write_text(json.dumps(summary, indent=1)))
    print(json.dumps(summary))
    return code


if __name__ == "__main__":
    sys.exit(main())
