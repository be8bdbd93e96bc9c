"""The Python package never writes beside its evidence either (issue 20):
a read-only rosbag2 bag in WAL journal mode, with messages left in its
`-wal` only, is read through `meshwatch.info`, `meshwatch.analyze` and
`meshwatch.tune` by a user who cannot write there, with every message
counted, and the bag is byte for byte as it was afterwards.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from conftest import REPO, run_cli

IN_WAL_ONLY = 300
NOBODY = 65534


def _as_nobody() -> list:
    """The command prefix that runs a child as `nobody`, when this runs as
    root (read-only permissions do not hold for root)."""
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root without setpriv: cannot drop to a user without write permission")
    return [setpriv, f"--reuid={NOBODY}", f"--regid={NOBODY}", "--clear-groups"]


def _listing(bag: Path) -> dict:
    return {
        p.name: (oct(p.stat().st_mode), hashlib.sha256(p.read_bytes()).hexdigest())
        for p in sorted(bag.iterdir())
    }


def test_the_package_reads_a_read_only_wal_bag_without_writing_beside_it(cli):
    root = Path(tempfile.mkdtemp(prefix="meshwatch-py-evidence-", dir="/tmp"))
    try:
        # rosbag2 names the storage file after the directory: bag_0.db3.
        source = root / "simulated" / "bag"
        run_cli(cli, "simulate", "nominal_n10", "--seed", "2", "--robots", "3",
                "--duration", "30", "--format", "rosbag2-sqlite3", "--quiet", "--out", str(source))
        bag = root / "bag"
        bag.mkdir()
        shutil.copy(source / "metadata.yaml", bag / "metadata.yaml")
        pending = json.loads(subprocess.run(
            [sys.executable, str(REPO / "tests/python/pending_wal.py"),
             str(source / "bag_0.db3"), str(bag / "bag_0.db3"), str(IN_WAL_ONLY)],
            check=True, capture_output=True, text=True).stdout)
        assert pending["moved"] == IN_WAL_ONLY and pending["wal_bytes"] > 0, pending
        total = pending["rows"]
        for p in bag.iterdir():
            p.chmod(0o444)
        bag.chmod(0o555)
        out = root / "out"
        out.mkdir()
        if os.geteuid() == 0:
            os.chown(out, NOBODY, NOBODY)
        root.chmod(0o755)
        before = _listing(bag)

        script = f"""
import json, meshwatch
info = meshwatch.info([{str(bag)!r}])
report = meshwatch.analyze([{str(bag)!r}], samples=False)
rows = meshwatch.tune([{str(bag)!r}], ["detector.tau=3,4"])
print(json.dumps({{"info": info, "read": report.json["messages"]["read"],
                  "rows": rows.num_rows}}))
"""
        env = dict(os.environ, TMPDIR=str(out), HOME=str(out))
        done = subprocess.run(_as_nobody() + [sys.executable, "-c", script],
                              capture_output=True, text=True, env=env, cwd=str(out))
        assert done.returncode == 0, done.stderr
        assert "readonly" not in done.stderr and "ermission" not in done.stderr, done.stderr
        seen = json.loads(done.stdout.strip().splitlines()[-1])
        assert seen["info"]["message_count"] == total
        assert seen["read"] == total, "the messages in the -wal are read too"
        assert seen["rows"] == 2
        assert any("private copy" in n for n in seen["info"]["notes"]), seen["info"]["notes"]
        assert _listing(bag) == before, "the bag changed"
        assert not any(out.rglob("*.db3*")), "the private copy was not removed"
    finally:
        for p in [root, *root.rglob("*")]:
            if p.is_dir():
                p.chmod(0o755)
        shutil.rmtree(root, ignore_errors=True)
