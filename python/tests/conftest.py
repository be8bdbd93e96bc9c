"""Fixtures of the Python package's tests: simulated logs, the `meshwatch`
CLI they are compared with, and a real two-node Ray cluster on loopback.

Run them with `bash python/tests/run.sh` (or `scripts/python.sh test`):
that enters a network namespace with only a loopback interface, so that
the cluster's head and worker (and the campaign's driver) are on
127.0.0.1 and nothing they do leaves the namespace.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
# Every bundled scenario, cut short (settled_attack_n6's attack starts at
# 90 s), three seeds each: 12 logs.
SCENARIOS = {"paper_sim_n10": 60.0, "turtlebot_exp_n5": 50.0, "nominal_n10": 60.0,
             "settled_attack_n6": 100.0}
SEEDS = [1, 2, 3]
# Four settings: tau x ell.
GRID = ["detector.tau=3,4", "detector.ell=50,100"]


def cli_path() -> Path:
    """The `meshwatch` binary the tests compare with: $MESHWATCH_BIN, or
    the debug build of `cargo test --workspace` / `cargo build`."""
    if os.environ.get("MESHWATCH_BIN"):
        return Path(os.environ["MESHWATCH_BIN"])
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    return target / "debug" / "meshwatch"


@pytest.fixture(scope="session")
def cli() -> Path:
    p = cli_path()
    if not p.exists():
        pytest.fail(f"no meshwatch binary at {p}: build it with `cargo build` (or set MESHWATCH_BIN)")
    return p


def run_cli(cli: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run([str(cli), *args], capture_output=True, text=True)
    if check and r.returncode not in (0, 2):
        raise AssertionError(f"meshwatch {' '.join(args)} exited {r.returncode}: {r.stderr}")
    return r


@pytest.fixture(scope="session")
def logs(tmp_path_factory) -> list:
    """12 simulated logs: three seeds of each bundled scenario, short."""
    import meshwatch

    d = tmp_path_factory.mktemp("logs")
    out = []
    for scenario, duration in SCENARIOS.items():
        for seed in SEEDS:
            p = d / f"{scenario}_s{seed}.mcap"
            meshwatch.simulate(scenario, p, seed=seed, duration=duration)
            out.append(str(p))
    return out


@pytest.fixture(scope="session")
def cli_tune(cli, logs, tmp_path_factory) -> dict:
    """`meshwatch tune` over the logs on one machine: CSV bytes and JSON rows."""
    d = tmp_path_factory.mktemp("cli_tune")
    grid = [a for g in GRID for a in ("--grid", g)]
    run_cli(cli, "tune", *logs, *grid, "--out", str(d / "t.csv"), "-q")
    run_cli(cli, "tune", *logs, *grid, "--out", str(d / "t.json"), "-q")
    return {"csv": (d / "t.csv").read_text(), "json": json.loads((d / "t.json").read_text())}


# ---------------------------------------------------------------------------
# Network namespace and Ray


def isolated_netns() -> bool:
    """Whether this process is in a network namespace whose only interface
    is loopback."""
    # /proc/net/dev follows the namespace (/sys/class/net may be the host's).
    lines = Path("/proc/net/dev").read_text().splitlines()[2:]
    return sorted(l.split(":")[0].strip() for l in lines) == ["lo"]


def need_netns() -> None:
    if isolated_netns():
        return
    msg = ("not in a loopback-only network namespace: run `bash python/tests/run.sh` "
           "(unshare -n, as root)")
    if os.environ.get("MESHWATCH_TEST_NETNS") == "1":
        pytest.fail(msg)
    pytest.skip(msg)


def ray_bin() -> str:
    return str(Path(sys.executable).with_name("ray"))


def marked_pids(marker: str) -> list:
    """Processes whose environment carries MESHWATCH_TEST_RAY=marker."""
    needle = f"MESHWATCH_TEST_RAY={marker}".encode()
    pids = []
    for p in os.listdir("/proc"):
        if not p.isdigit() or int(p) == os.getpid():
            continue
        try:
            env = Path(f"/proc/{p}/environ").read_bytes()
        except OSError:
            continue
        if needle in env.split(b"\0"):
            pids.append(int(p))
    return pids


def netns_pids() -> list:
    """In the tests' own network namespace: every other process in it (all
    started by this test run; Ray's agents among them, which do not keep
    the marker's environment)."""
    if not isolated_netns():
        return []
    mine = os.readlink("/proc/self/ns/net")
    pids = []
    for p in os.listdir("/proc"):
        if not p.isdigit() or int(p) == os.getpid():
            continue
        try:
            if os.readlink(f"/proc/{p}/ns/net") == mine:
                pids.append(int(p))
        except OSError:
            continue
    return pids


def kill_marked(marker: str, timeout: float = 5.0) -> None:
    """Ends the cluster's own processes, by pid (not `ray stop`, which ends
    every Ray process on the machine): those with the marker, and in the
    tests' namespace every other process (see `netns_pids`)."""
    left = lambda: sorted(set(marked_pids(marker)) | set(netns_pids()))  # noqa: E731
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for p in left():
            try:
                os.kill(p, sig)
            except ProcessLookupError:
                pass
        deadline = time.time() + timeout
        while left() and time.time() < deadline:
            time.sleep(0.2)
        if not left():
            return


class Cluster:
    def __init__(self, address: str, env: dict, temp: str, marker: str):
        self.address, self.env, self.temp, self.marker = address, env, temp, marker


@pytest.fixture(scope="session")
def ray_cluster():
    """A real Ray cluster: a head and a worker node, 1 CPU each, started
    with `ray start` on 127.0.0.1 in this loopback-only namespace, with
    token authentication (a token of its own) and no usage statistics."""
    need_netns()
    marker = uuid.uuid4().hex
    temp = tempfile.mkdtemp(prefix="mwt-", dir="/tmp")  # Ray's socket paths must stay short
    token = os.path.join(temp, "auth_token")
    fd = os.open(token, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(secrets.token_hex(32))
    env = dict(os.environ)
    env.update({
        "MESHWATCH_TEST_RAY": marker,
        "RAY_AUTH_MODE": "token",
        "RAY_AUTH_TOKEN_PATH": token,
        "RAY_USAGE_STATS_ENABLED": "0",
        "RAY_USAGE_STATS_REPORT_URL": "http://127.0.0.1:9/",
    })
    common = ["--num-cpus=1", "--object-store-memory=268435456", "--disable-usage-stats"]
    head = subprocess.run(
        [ray_bin(), "start", "--head", "--node-ip-address=127.0.0.1", "--port=0",
         "--include-dashboard=false", f"--temp-dir={temp}", *common],
        env=env, capture_output=True, text=True,
    )
    try:
        assert head.returncode == 0, head.stdout + head.stderr
        address = Path(temp, "ray_current_cluster").read_text().strip()
        worker = subprocess.run(
            [ray_bin(), "start", f"--address={address}", "--node-ip-address=127.0.0.1", *common],
            env=env, capture_output=True, text=True,
        )
        assert worker.returncode == 0, worker.stdout + worker.stderr
        # Wait until both nodes are registered.
        probe = (
            "import ray, time\n"
            f"ray.init(address={address!r}, log_to_driver=False)\n"
            "t = time.time()\n"
            "while len([n for n in ray.nodes() if n['Alive']]) < 2 and time.time() - t < 60:\n"
            "    time.sleep(0.2)\n"
            "print(len([n for n in ray.nodes() if n['Alive']]), ray.cluster_resources().get('CPU'))\n"
        )
        up = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True)
        assert up.stdout.split() == ["2", "2.0"], up.stdout + up.stderr
        yield Cluster(address, env, temp, marker)
    finally:
        kill_marked(marker)
        shutil.rmtree(temp, ignore_errors=True)


def run_campaign(args, env=None, timeout=300) -> subprocess.CompletedProcess:
    """`python -m meshwatch.campaign ARGS`; its summary is the last line."""
    r = subprocess.run(
        [sys.executable, "-m", "meshwatch.campaign", *map(str, args)],
        env=env, capture_output=True, text=True, timeout=timeout,
    )
    return r


def summary_of(r: subprocess.CompletedProcess) -> dict:
    lines = r.stdout.strip().splitlines()
    assert lines, f"no output; stderr: {r.stderr}"
    return json.loads(lines[-1])
