"""meshwatch.info / analyze / tune / simulate against the `meshwatch` CLI;
the tables (zero copy into pandas and polars); errors; the GIL."""

from __future__ import annotations

import json
import math
import threading
import time

import pandas as pd
import polars as pl
import pyarrow as pa
import pytest

import meshwatch
from meshwatch import _native
from conftest import GRID, run_cli


def test_info_is_the_cli_json(cli, logs):
    r = run_cli(cli, "info", "--json", logs[0])
    assert meshwatch.info(logs[0]) == json.loads(r.stdout)


def test_simulate_writes_what_the_cli_writes(cli, tmp_path):
    d = meshwatch.simulate("turtlebot_exp_n5", tmp_path / "py.mcap", seed=7, duration=10.0,
                           overrides={"detector.tau": 4})
    run_cli(cli, "simulate", "turtlebot_exp_n5", "--out", str(tmp_path / "cli.mcap"),
            "--seed", "7", "--duration", "10", "--set", "detector.tau=4", "-q")
    assert (tmp_path / "py.mcap").read_bytes() == (tmp_path / "cli.mcap").read_bytes()
    assert d["seed"] == 7 and d["robots"] == [f"robot{i}" for i in range(1, 6)]
    assert d["simulated_s"] == pytest.approx(10.0, abs=0.2)


def test_report_json_is_the_cli_report(cli, logs, tmp_path):
    for log in (logs[0], logs[4]):
        r = meshwatch.analyze(log, overrides={"detector.tau": 4})
        run_cli(cli, "analyze", log, "--set", "detector.tau=4", "--report", str(tmp_path / "r.json"), "-q")
        assert r.json == json.loads((tmp_path / "r.json").read_text())
        assert r.incomplete is False


def test_tables_match_the_report(logs):
    r = meshwatch.analyze(logs[0])
    rep = r.json
    # events: one row per event of the JSON report, in its order, with
    # every field of its evidence (nested ones flattened) and nulls elsewhere
    ev = r.events.to_pylist()
    assert len(ev) == len(rep["events"]) > 0
    evidence_columns = set(r.events.column_names) - {"t_s", "observer", "subject", "kind", "from"}
    reasons = set()
    for row, e in zip(ev, rep["events"]):
        assert (row["t_s"], row["observer"], row["subject"], row["kind"], row["from"]) == (
            e["t_s"], e["observer"], e["subject"], e["kind"], e["from"])
        flat = flatten(e["evidence"])
        assert set(flat) <= evidence_columns, (set(flat) - evidence_columns, e)
        for k in evidence_columns:
            assert row[k] == flat.get(k), (k, row, e)
        reasons.add(flat["reason"])
    # the run has alarm rates, and signatures with their motion
    assert {"alarm_rate", "signature", "no_signature"} <= reasons, reasons
    assert r.events.column("motion_mean_speed").null_count < r.events.num_rows
    # object estimates
    ob = r.object_estimates.to_pylist()
    assert [(o["t_s"], o["observer"], o["source"], o["x"], o["y"], o["error_m"]) for o in ob] == [
        (o["t_s"], o["observer"], o["source"], o["x"], o["y"], o.get("error_m"))
        for o in rep["object_estimates"]]
    # samples: the columns the issue names
    names = r.samples.column_names
    assert names[:3] == ["t_s", "observer", "subject"]
    for q in ("px", "py", "vx", "vy"):
        for p in ("residual", "a_plus", "a_minus", "s_plus", "s_minus"):
            assert f"{p}_{q}" in names
    assert names[-2:] == ["switch_rate", "verdict"]
    # verdicts: intervals that tile each pair's samples, with the samples' verdict
    s = r.samples.to_pandas(types_mapper=pd.ArrowDtype)
    v = r.verdicts.to_pandas()
    assert set(v["verdict"]) >= {"trusted", "suspect"}
    for (o, sub), iv in v.groupby(["observer", "subject"]):
        iv = iv.sort_values("from_s")
        assert (iv["from_s"].iloc[1:].values == iv["to_s"].iloc[:-1].values).all()
        assert iv["to_s"].iloc[-1] == rep["duration_s"]
        pair = s[(s.observer == o) & (s.subject == sub)]
        for _, x in iv.iterrows():
            inside = pair[(pair.t_s > x.from_s) & (pair.t_s < x.to_s)]
            assert (inside.verdict == x.verdict).all(), (o, sub, x.verdict)
    # every final verdict of the report is the last interval's
    last = v.groupby(["observer", "subject"]).last()
    for robot, rr in rep["robots"].items():
        for observer, verdict in rr["observers"].items():
            assert last.loc[(observer, robot), "verdict"] == verdict


def flatten(evidence: dict) -> dict:
    """An evidence as Report.events has it: ``motion: {mean_speed: ..}`` as
    ``motion_mean_speed``, ``object: [x, y]`` as ``object_x``, ``object_y``."""
    flat = {}
    for k, v in evidence.items():
        if isinstance(v, dict):
            flat.update({f"{k}_{i}": w for i, w in v.items()})
        elif isinstance(v, list) and len(v) == 2:
            flat[f"{k}_x"], flat[f"{k}_y"] = v
        else:
            flat[k] = v
    return flat


def test_tune_is_the_cli_tune(logs, cli_tune):
    t = meshwatch.tune(logs, GRID, jobs=2)
    assert t.schema.metadata[b"meshwatch.csv"].decode() == cli_tune["csv"]
    assert t.column_names == cli_tune["csv"].splitlines()[0].split(",")
    assert_rows_equal(t, cli_tune["json"])


def assert_rows_equal(table: pa.Table, rows: list) -> None:
    """A tune table against `tune --out x.json` rows, exactly (JSON has
    null for an infinite delay)."""
    got = table.to_pylist()
    assert len(got) == len(rows)
    for g, r in zip(got, rows):
        for k, v in r["setting"].items():
            assert g[k] == v
        for k, v in r.items():
            if k == "setting":
                continue
            gv = g[k]
            if v is None and isinstance(gv, float) and math.isinf(gv):
                continue
            assert gv == v, (k, gv, v)


def test_tables_are_read_without_a_copy(logs):
    native = _native.analyze([logs[0]])
    t = pa.table(native.samples)
    rust = native.samples.buffer_addresses("a_plus_px")[0]
    col = t.column("a_plus_px")
    assert col.num_chunks == 1
    assert col.chunks[0].buffers()[1].address == rust[-1]
    # strings: offsets and data in place too
    obs = t.column("observer").chunks[0].buffers()
    assert [b.address for b in obs[1:]] == native.samples.buffer_addresses("observer")[0][-2:]
    # pandas with Arrow dtypes: the same memory
    df = t.to_pandas(types_mapper=pd.ArrowDtype)
    back = pa.array(df["a_plus_px"].array)
    assert back.buffers()[1].address == rust[-1]
    # numpy views through zero_copy_only (numeric, one chunk, no nulls)
    arr = col.chunks[0].to_numpy(zero_copy_only=True)
    assert arr.__array_interface__["data"][0] == rust[-1]
    # polars: numeric columns stay in place
    df_pl = pl.from_arrow(t)
    assert df_pl.to_arrow().column("a_plus_px").chunks[0].buffers()[1].address == rust[-1]
    # the Report's tables are these tables
    r = meshwatch.Report(native)
    assert r.samples.column("a_plus_px").chunks[0].buffers()[1].address == rust[-1]


def test_errors_are_the_cli_messages(cli, logs, tmp_path):
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"these bytes are no recording")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(open(logs[0], "rb").read()[:5000])
    cases = [
        (["analyze", str(tmp_path / "missing.mcap")], lambda: meshwatch.analyze(tmp_path / "missing.mcap")),
        (["analyze", str(garbage)], lambda: meshwatch.analyze(garbage)),
        (["analyze", logs[0], "--set", "detector.nope=1"],
         lambda: meshwatch.analyze(logs[0], overrides={"detector.nope": 1})),
        (["analyze", logs[0], "--profile", "sideways"], lambda: meshwatch.analyze(logs[0], profile="sideways")),
        (["tune", logs[0], "--grid", "detector.tau=x"], lambda: meshwatch.tune(logs[0], ["detector.tau=x"])),
        (["info", str(tmp_path / "missing.mcap")], lambda: meshwatch.info(tmp_path / "missing.mcap")),
        (["simulate", "no_such_scenario", "--out", str(tmp_path / "x.mcap")],
         lambda: meshwatch.simulate("no_such_scenario", tmp_path / "x.mcap")),
    ]
    for args, call in cases:
        r = run_cli(cli, *args, check=False)
        assert r.returncode == 1, (args, r.stdout, r.stderr)
        expected = r.stderr.strip().splitlines()[-1].removeprefix("meshwatch: error: ")
        with pytest.raises(meshwatch.MeshwatchError) as e:
            call()
        assert str(e.value) == expected, args
    # a cut log is read as far as it goes, as the CLI does: not an error, but
    # incomplete, and too short for any pair to be judged (the CLI exits 4)
    r = meshwatch.analyze(cut)
    c = run_cli(cli, "analyze", str(cut), "--report", str(tmp_path / "cut.json"), "-q", check=False)
    assert c.returncode == 4 and r.incomplete and r.nothing_judged
    whole = meshwatch.analyze(logs[0])
    assert (whole.incomplete, whole.doubts, whole.nothing_judged) == (False, False, None)
    assert r.json == json.loads((tmp_path / "cut.json").read_text())


def test_a_panic_is_a_meshwatch_error():
    with pytest.raises(meshwatch.MeshwatchError, match="panicked: a deliberate panic"):
        _native._panic()
    assert issubclass(meshwatch.MeshwatchError, Exception)


def test_the_gil_is_released():
    _native._spin(0.01)
    t0 = time.perf_counter()
    threads = [threading.Thread(target=_native._spin, args=(0.5,)) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    # Two threads of 0.5 s: about 0.5 s together when the GIL is released
    # (1.0 s if it were held), on 2 cores.
    assert time.perf_counter() - t0 < 0.85
