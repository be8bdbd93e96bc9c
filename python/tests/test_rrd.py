"""Report.samples against the .rrd the same run writes, read back with
Rerun's own reader; the .rrd against the CLI's."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import meshwatch
from conftest import REPO, run_cli

RATES = [f"a_plus_{q}" for q in ("px", "py", "vx", "vy")] + [
    f"a_minus_{q}" for q in ("px", "py", "vx", "vy")]


@pytest.fixture(scope="module")
def drawn(logs, tmp_path_factory):
    d = tmp_path_factory.mktemp("rrd")
    log = logs[0]  # paper_sim_n10, seed 1: attacks, a discovery
    old = os.environ.get("MESHWATCH_DRAW_PIECE")
    # Small pieces: the series are drawn, and kept for Report.samples, in many parts.
    os.environ["MESHWATCH_DRAW_PIECE"] = "3000"
    try:
        report = meshwatch.analyze(log, rrd=d / "py.rrd")
    finally:
        if old is None:
            os.environ.pop("MESHWATCH_DRAW_PIECE")
        else:
            os.environ["MESHWATCH_DRAW_PIECE"] = old
    return log, report, d


def test_samples_drawn_in_pieces_are_the_whole_series(drawn):
    log, report, _ = drawn
    assert report.rrd is not None and os.path.getsize(report.rrd) > 0
    whole = meshwatch.analyze(log)
    assert report.samples.equals(whole.samples)
    assert report.json == whole.json


def test_alarm_rates_in_the_rrd_are_the_samples(drawn):
    from rerun.experimental import RrdReader

    log, report, _ = drawn
    df = RrdReader(report.rrd).stream().collect().reader(index="log_time").to_pandas()
    start_ns = meshwatch.info(log)["start_ns"]
    samples = report.samples.to_pandas(types_mapper=pd.ArrowDtype)
    log_time = df["log_time"].astype("int64").to_numpy()
    pairs = samples.groupby(["observer", "subject"], sort=False)
    assert len(pairs) > 50
    checked = 0
    for (o, s), pair in pairs:
        column = f"/detectors/{o}/{s}/alarm_rate:Scalars:scalars"
        assert column in df.columns, column
        values = df[column].to_numpy()
        # Rows with this entity's 8 rates (a Clear, where the series breaks, has none).
        keep = [i for i, v in enumerate(values) if v is not None and len(v) == 8]
        rrd_t = log_time[keep]
        rrd_rates = np.array([values[i] for i in keep], dtype=float)
        expected_t = start_ns + np.round(pair["t_s"].to_numpy(dtype=float) * 1e9).astype("int64")
        order = np.argsort(rrd_t, kind="stable")
        assert np.array_equal(rrd_t[order], expected_t), (o, s)
        expected = pair[RATES].to_numpy(dtype=float)
        assert np.array_equal(rrd_rates[order], expected), (o, s)
        checked += len(pair)
    assert checked == report.samples.num_rows


def test_the_rrd_is_the_one_the_cli_writes(cli, drawn):
    log, report, d = drawn
    run_cli(cli, "analyze", log, "--rrd", str(d / "cli.rrd"), "-q")
    digest = lambda p: subprocess.run(  # noqa: E731
        [sys.executable, str(REPO / "tests/python/check_rrd.py"), "--digest", str(p)],
        capture_output=True, text=True, check=True).stdout.strip()
    assert digest(report.rrd) == digest(d / "cli.rrd")
