"""Campaigns on a real two-node Ray cluster (head + worker, 1 CPU each, on
loopback) against `meshwatch tune` on one machine: identical rows; resume;
unreadable logs; the merge itself."""

from __future__ import annotations

import json
import os

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import meshwatch
from meshwatch import _native, campaign
from conftest import GRID, run_campaign, run_cli, summary_of
from test_package import assert_rows_equal

GRID_ARGS = [a for g in GRID for a in ("--grid", g)]


def test_campaign_rows_are_tune_rows(ray_cluster, logs, cli_tune, tmp_path):
    out = tmp_path / "c"
    r = run_campaign([*logs, *GRID_ARGS, "--out", out, "--address", ray_cluster.address,
                      "--chunk", "2"], env=ray_cluster.env)
    assert r.returncode == 0, r.stderr
    s = summary_of(r)
    assert (s["logs"], s["settings"], s["tasks"], s["ran"], s["failed"]) == (12, 4, 24, 24, 0)
    assert s["nodes"] == 2, s  # both the head and the worker ran tasks
    # The same CSV bytes as `meshwatch tune --out x.csv`, and the same values, exactly.
    assert (out / "tune.csv").read_text() == cli_tune["csv"]
    assert_rows_equal(pq.read_table(out / "tune.parquet"), cli_tune["json"])
    # The dataset: one row per log and setting, no errors.
    rows = pq.read_table(out / "rows.parquet")
    assert rows.num_rows == 48 and rows.column("error").null_count == 48
    assert sorted(set(rows.column("log").to_pylist())) == sorted(os.path.abspath(l) for l in logs)
    res = campaign.load(out)
    assert res["tune"].equals(pq.read_table(out / "tune.parquet"))
    # Not a terminal: plain progress lines, not a bar.
    assert "campaign: 24/24 tasks, 0 failed" in r.stderr


def test_a_failed_task_is_reported_and_resume_runs_only_it(ray_cluster, logs, cli_tune, tmp_path):
    out = tmp_path / "c"
    victim = os.path.basename(logs[5])
    env = dict(ray_cluster.env, MESHWATCH_CAMPAIGN_FAULT=f"exit:{victim}")
    args = [*logs, *GRID_ARGS, "--out", out, "--address", ray_cluster.address, "--chunk", "2",
            "--retries", "0"]
    r = run_campaign(args, env=env)
    assert r.returncode == 1, r.stderr
    s = summary_of(r)
    assert (s["ran"], s["failed"]) == (24, 2)  # the victim's two chunks
    assert not (out / "tune.csv").exists()
    failures = [json.loads(p.read_text()) for p in (out / "failures").glob("*.json")]
    assert sorted(f["log"] for f in failures) == [logs[5], logs[5]]
    assert sorted(tuple(map(tuple, f["settings"][0])) for f in failures) == [
        (("detector.tau", "3"), ("detector.ell", "50")),
        (("detector.tau", "4"), ("detector.ell", "50")),
    ]
    assert all(f["type"] == "WorkerCrashedError" for f in failures), failures
    assert f"campaign: failed: {logs[5]} with" in r.stderr
    done = {p.name: p.stat().st_mtime_ns for p in (out / "tasks").glob("*.parquet")}
    assert len(done) == 22

    # Without --resume the directory is refused.
    r = run_campaign(args, env=ray_cluster.env)
    assert r.returncode == 1 and "--resume" in r.stderr

    r = run_campaign([*args, "--resume"], env=ray_cluster.env)
    assert r.returncode == 0, r.stderr
    s = summary_of(r)
    assert (s["skipped"], s["ran"], s["failed"]) == (22, 2, 0)
    assert not list((out / "failures").glob("*.json"))
    for name, mtime in done.items():  # finished tasks were not run again
        assert (out / "tasks" / name).stat().st_mtime_ns == mtime
    assert (out / "tune.csv").read_text() == cli_tune["csv"]

    # Everything done: nothing runs, and Ray is not even started.
    r = run_campaign([*args, "--resume"], env=ray_cluster.env)
    s = summary_of(r)
    assert (s["skipped"], s["ran"], s["ray_up_s"]) == (24, 0, 0)


def test_an_unreadable_log_is_a_row_with_its_error(ray_cluster, cli, logs, tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not a recording at all")
    missing = tmp_path / "missing.mcap"
    some = logs[:3]
    out = tmp_path / "c"
    r = run_campaign([some[0], bad, some[1], missing, some[2], *GRID_ARGS, "--out", out,
                      "--address", ray_cluster.address, "--chunk", "4"], env=ray_cluster.env)
    assert r.returncode == 2, r.stderr
    s = summary_of(r)
    assert (s["tasks"], s["failed"], s["error_rows"]) == (5, 0, 8)
    rows = pq.read_table(out / "rows.parquet").to_pylist()
    errors = {row["log"]: row["error"] for row in rows if row["error"]}
    assert set(errors) == {str(bad), str(missing)}
    for path, e in errors.items():
        cli_err = run_cli(cli, "tune", path, "--grid", "detector.tau=3", check=False)
        assert cli_err.returncode == 1
        assert e == cli_err.stderr.strip().removeprefix("meshwatch: error: ")
    # The other logs' rows are tune's over them.
    run_cli(cli, "tune", *some, *GRID_ARGS, "--out", str(tmp_path / "t.csv"), "-q")
    assert (out / "tune.csv").read_text() == (tmp_path / "t.csv").read_text()


def test_merge_is_tunes_aggregation_in_log_order(logs, cli_tune):
    """The merge in-process, from pieces written to Parquet and read back:
    float sums in the logs' order, as tune adds them."""
    settings = [list(map(tuple, s)) for s in _native.grid_settings(meshwatch.grid_specs(GRID))]
    keys = sorted({k for s in settings for k, _ in s})
    parts = [pa.table(_native.tune_pieces(l, settings)) for l in reversed(logs)]
    table = pa.concat_tables(parts)
    pq.write_table(table, "/tmp/.mw_pieces_test.parquet")
    back = pq.read_table("/tmp/.mw_pieces_test.parquet").cast(pa.schema(_native.pieces_schema(keys)))
    os.unlink("/tmp/.mw_pieces_test.parquet")
    rows, csv, missing, errors = _native.merge(settings, logs, back)
    assert (missing, errors) == ([], [])
    assert csv == cli_tune["csv"]
    assert_rows_equal(pa.table(rows), cli_tune["json"])
    # A piece missing is named, not silently dropped.
    _, _, missing, _ = _native.merge(settings, logs + ["/nowhere.mcap"], back)
    assert len(missing) == 4 and {m[0] for m in missing} == {"/nowhere.mcap"}


def test_a_bad_grid_fails_at_once_with_tunes_message(cli, logs, tmp_path):
    for grid in ("detector.nope=1,2", "detector.tau=x"):
        r = run_campaign([logs[0], "--grid", grid, "--out", tmp_path / grid])
        assert r.returncode == 1
        c = run_cli(cli, "tune", logs[0], "--grid", grid, check=False)
        assert c.returncode == 1
        assert r.stderr.strip().removeprefix("campaign: error: ") == \
            c.stderr.strip().removeprefix("meshwatch: error: ")
        assert not (tmp_path / grid / "tasks").exists()  # no Ray, no task
