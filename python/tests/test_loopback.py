"""The local Ray a campaign starts without --address listens on loopback
only, dashboard included: checked with `ss -ltnp` in a network namespace
where Ray would otherwise take 192.0.2.1 as the node address (and does:
the control)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

PROBE = Path(__file__).with_name("loopback_probe.py")
# A namespace of its own: loopback, plus 192.0.2.1 on lo with the route a
# UDP "connect" to 8.8.8.8 (Ray's node-address probe) takes; packets routed
# there stay on lo, in the namespace.
NETNS = ("ip link set lo up && ip addr add 192.0.2.1/32 dev lo && "
         "ip route add 8.8.8.8/32 dev lo src 192.0.2.1")


def in_netns(*args: str) -> dict:
    if os.geteuid() != 0 or not shutil.which("unshare"):
        pytest.skip("needs root and unshare(1) for a network namespace")
    cmd = NETNS + " && exec " + " ".join([sys.executable, str(PROBE), *args])
    r = subprocess.run(["unshare", "-n", "--", "sh", "-c", cmd], capture_output=True, text=True,
                       timeout=180)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def loopback(local: str) -> bool:
    host = local.rsplit(":", 1)[0]
    return host in ("127.0.0.1", "[::ffff:127.0.0.1]", "[::1]")


def test_the_campaigns_local_ray_listens_on_loopback_only(logs, tmp_path):
    seen = in_netns("campaign", logs[4], str(tmp_path / "c"))
    assert seen["exit"] == 0
    assert seen["node_ip"] == "127.0.0.1"
    listening = seen["listeners"]
    assert len(listening) >= 7, listening
    assert [l for l in listening if not loopback(l["local"])] == []
    # The dashboard is up, on loopback.
    assert seen["dashboard_url"] and seen["dashboard_url"].startswith("127.0.0.1:")
    assert any(l["local"] == seen["dashboard_url"] for l in listening), listening
    assert any("gcs_server" in l["process"] for l in listening)
    assert any("raylet" in l["process"] for l in listening)


def test_control_ray_by_default_listens_beyond_loopback():
    """Without the campaign's setting, the same Ray listens on 192.0.2.1 and
    all interfaces: the check above would catch it."""
    temp = tempfile.mkdtemp(prefix="mwl-", dir="/tmp")
    try:
        seen = in_netns("control", temp)
    finally:
        shutil.rmtree(temp, ignore_errors=True)
    assert seen["node_ip"] == "192.0.2.1"
    assert [l for l in seen["listeners"] if not loopback(l["local"])] != []
