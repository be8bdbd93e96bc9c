#!/usr/bin/env python3
"""Checks fleetgen.py's per-link attacks (--attack-receivers, --link-attack;
issue 23) by running it into a temporary directory and reading its bags back
with rosbags (rosbags.rosbag2.Reader and the ROS 2 typestore), its truth.json
and mission.toml as files: nothing of fleetgen's own code is imported.

  per-link    6 robots, 60 s, received profile, --with-odom (and
              --ground-truth, which changes no record of the others), robot3
              -> robot1,robot2 from 30 s: every broadcast (sender, header
              stamp) of robot3 reaches every teammate; from 30 s robot1's and
              robot2's copies differ from robot4..6's (by the drift truth.json
              gives), before it they are identical; robot4..6's copies equal
              /robot3/odom (robot3's own estimate) at that stamp; every other
              sender's copies are identical across receivers.
  two         the same with a second attacker, --link-attack
              robot5:robot1,robot6@20: exactly the named links carry copies
              other than the sender's /<s>/odom, from their own starts.
  three       async timing, --drop 0.05, offset kind, mcap, --per-robot and a
              third attacker on every link of robot6 from 40 s: the same.
  In the sync runs each robot's applied control (from the ground truth's
  second differences) is the spring model over the copies IT received (not
  the other receivers' copies), and its broadcast neighbour set is the
  Gabriel rule over them.
  every       --attack-receivers naming every teammate writes the bags of the
              run without the option, byte for byte; a run without the new
              options has no "attacks" in truth.json.
  refused     overlapping links, a subset in the odometry profile, a receiver
              outside the fleet or the sender itself, --link-attack with
              --no-attack, a bad spec, the hidden robot attacked: exit non-zero
              with a message.

Run with the project venv from anywhere:
    .venv/bin/python tests/python/check_fleetgen_links.py [--keep DIR]
Prints a short summary; exits 1 with the failures if any check failed.
"""
from __future__ import annotations

import argparse
import filecmp
import json
import math
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

HERE = Path(__file__).resolve().parent
FLEETGEN = HERE / "fleetgen.py"
BASE = ["--robots", "6", "--duration", "60", "--profile", "received", "--with-odom"]
PER_LINK = ["--attack-robot", "robot3", "--attack-start", "30", "--attack-receivers", "robot1,robot2"]
TOL = 1e-9          # m, m/s: a copy equal to the sender's odometry (which rotates the twist)

FAILED: list[str] = []
VERBOSE = False


def check(ok: bool, what: str) -> None:
    if VERBOSE or not ok:
        print(f"    {'ok  ' if ok else 'FAIL'}  {what}")
    if not ok:
        FAILED.append(what)


# --------------------------------------------------------------------------
# Running the generator, reading what it wrote
# --------------------------------------------------------------------------

def run_fleetgen(out: Path, args: list[str]) -> dict:
    r = subprocess.run([sys.executable, str(FLEETGEN), "--out", str(out), *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"fleetgen failed ({' '.join(args)}):\n{r.stderr}")
    return json.loads((out / "truth.json").read_text())


def stamp_ns(h) -> int:
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def robot_of(bag: str, topic: str, leaf: str) -> str | None:
    """The robot of /<r>/<leaf>, or of /<leaf> in robot <r>'s own bag."""
    if topic == f"/{leaf}":
        return bag
    if topic.startswith("/") and topic.endswith(f"/{leaf}") and topic.count("/") == 2:
        return topic[1:-len(leaf) - 1]
    return None


def yaw_of(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


class Run:
    """What one run wrote: per link (sender, receiver) the copies by header
    stamp, per robot its odometry (world position and velocity) and ground truth."""

    def __init__(self, out: Path, truth: dict):
        self.out, self.truth = out, truth
        self.robots: list[str] = truth["robots"]
        self.mission = tomllib.loads((out / "mission.toml").read_text())
        # (sender, receiver) -> stamp -> (px, py, vx, vy), obstacles, neighbours
        self.rx: dict[tuple[str, str], dict[int, tuple]] = {}
        self.odom: dict[str, dict[int, np.ndarray]] = {}
        self.gt: dict[str, dict[int, np.ndarray]] = {}
        self.misfiled = 0
        for b in truth["counts"]:
            ts = get_typestore(Stores.ROS2_HUMBLE)
            with Reader(out / b) as r:
                own = {}
                for c in r.connections:
                    if c.msgtype not in ts.types:
                        own.update(get_types_from_msg(c.msgdef.data, c.msgtype))
                ts.register(own)
                for c, _, raw in r.messages():
                    m = ts.deserialize_cdr(raw, c.msgtype)
                    if c.msgtype == "meshwatch_msgs/msg/Broadcast":
                        if robot_of(b, c.topic, "received") != m.receiver:
                            self.misfiled += 1
                        x = (m.position.x, m.position.y, m.velocity.x, m.velocity.y)
                        rest = (tuple((o.x, o.y) for o in m.obstacles), tuple(m.neighbors))
                        self.rx.setdefault((m.sender, m.receiver), {})[stamp_ns(m.header)] = (x, *rest)
                    elif c.msgtype == "nav_msgs/msg/Odometry":
                        rob = robot_of(b, c.topic, "odom")
                        p, tw = m.pose.pose, m.twist.twist.linear
                        yaw = yaw_of(p.orientation)
                        cy, sy = math.cos(yaw), math.sin(yaw)
                        self.odom.setdefault(rob, {})[stamp_ns(m.header)] = np.array(
                            [p.position.x, p.position.y, cy * tw.x - sy * tw.y, sy * tw.x + cy * tw.y])
                    elif c.topic.startswith("/ground_truth/"):
                        rob = c.topic.split("/")[2]
                        self.gt.setdefault(rob, {})[stamp_ns(m.header)] = np.array(
                            [m.pose.position.x, m.pose.position.y])

    def stamps(self, sender: str) -> list[int]:
        return sorted(set().union(*(self.rx.get((sender, r), {}).keys() for r in self.robots if r != sender)))


def expected_copy(honest: np.ndarray, attack: dict, t_rel: float) -> np.ndarray:
    """eq:spoofed_information as truth.json describes the attack."""
    d = np.array([math.cos(math.radians(attack["direction_deg"])), math.sin(math.radians(attack["direction_deg"]))])
    y = honest.copy()
    if attack["kind"] == "offset":
        y[0:2] += attack["offset_m"] * d
    else:
        y[0:2] += attack["rate_m_per_s"] * t_rel * d
        y[2:4] += attack["rate_m_per_s"] * d
    return y


def links_of(truth: dict) -> dict[tuple[str, str], dict]:
    out = {}
    for a in truth["attacks"]:
        for s, r in a["links"]:
            out[(s, r)] = a
    return out


# --------------------------------------------------------------------------
# The checks
# --------------------------------------------------------------------------

def check_truth(run: Run, expected: list[tuple[str, list[str], float]]) -> None:
    """truth.json: "attacks" lists each attack (robot, receivers, links, start)."""
    t = run.truth
    got = [(a["robot"], a["receivers"], a["start_s_after_first_tick"]) for a in t.get("attacks", [])]
    check(got == [(r, rs, s) for r, rs, s in expected], f"truth.json attacks {got} == {expected}")
    for a in t.get("attacks", []):
        want = [[a["robot"], r] for r in (a["receivers"] or [x for x in run.robots if x != a["robot"]])]
        check(sorted(a["links"]) == sorted(want), f"truth.json links of {a['robot']}: {a['links']}")
        stamp0 = (t["config"]["sim_time"] if t["config"]["sim_time"] is not None else t["config"]["wall_start"])
        ok = (math.isclose(a["start_stamp_s"], stamp0 + a["start_s_after_first_tick"], abs_tol=1e-6)
              and math.isclose(a["start_log_time_s"], t["config"]["wall_start"] + a["start_s_after_first_tick"],
                               abs_tol=1e-6)
              and math.isclose(a["start_s_after_first_message"],
                               a["start_s_after_first_tick"] - t["first_message_s_after_first_tick"], abs_tol=1e-9))
        check(ok, f"truth.json start of {a['robot']}'s attack in the four time bases")
    main = t["attack"]
    first = t["attacks"][0]
    check(t["attacked"] == main["robot"] == first["robot"]
          and all(main[k] == first[k] for k in main if k != "receivers") and main["receivers"] == first["receivers"],
          "truth.json: \"attacked\" and \"attack\" are the first attack's")


def check_links(run: Run, label: str, complete: bool) -> dict:
    """Every link's copies against the sender's own estimate (/<s>/odom): a
    copy differs from it iff truth.json names the link and the stamp is at or
    after that attack's start, and then it is the attack's falsification;
    copies of one broadcast are identical across the receivers of the same
    treatment; obstacles and neighbours identical for every receiver."""
    t = run.truth
    c = t["config"]
    stamp0_ns = int(round((c["sim_time"] if c["sim_time"] is not None else c["wall_start"]) * 1e9))
    tampered = links_of(t)
    stats = {"copies": 0, "compared": 0, "falsified": 0, "honest": 0, "bad": [], "differing_links": set()}
    check(run.misfiled == 0, f"{label}: every Broadcast on its receiver's /<r>/received ({run.misfiled} not)")
    for s in run.robots:
        stamps = run.stamps(s)
        others = [r for r in run.robots if r != s]
        if complete:
            missing = sum(1 for r in others for st in stamps if st not in run.rx.get((s, r), {}))
            check(missing == 0 and len(stamps) > 0,
                  f"{label}: every broadcast of {s} ({len(stamps)}) reaches every teammate ({missing} missing)")
        odom = run.odom.get(s, {})
        for st in stamps:
            copies = {r: run.rx[(s, r)][st] for r in others if st in run.rx.get((s, r), {})}
            stats["copies"] += len(copies)
            rests = {cp[1:] for cp in copies.values()}
            if len(rests) != 1:
                stats["bad"].append(f"{s}@{st}: obstacles/neighbours differ across receivers")
            # the same treatment (honest, or the same attack active) -> the same bytes
            groups: dict[object, set] = {}
            for r, cp in copies.items():
                a = tampered.get((s, r))
                active = a is not None and st >= stamp0_ns + int(round(a["start_s_after_first_tick"] * 1e9))
                groups.setdefault(id(a) if active else None, set()).add(cp[0])
            if any(len(v) != 1 for v in groups.values()):
                stats["bad"].append(f"{s}@{st}: copies of one treatment differ")
            if len(groups) > 1 and len(set().union(*groups.values())) != len(groups):
                stats["bad"].append(f"{s}@{st}: different treatments give the same copy")
            if st not in odom:
                continue
            honest = odom[st]
            for r, cp in copies.items():
                stats["compared"] += 1
                x = np.array(cp[0])
                a = tampered.get((s, r))
                t_rel = (st - stamp0_ns) * 1e-9
                active = a is not None and st >= stamp0_ns + int(round(a["start_s_after_first_tick"] * 1e9))
                differs = bool(np.max(np.abs(x - honest)) > TOL)
                if differs:
                    stats["differing_links"].add((s, r))
                if active:
                    want = expected_copy(honest, a, t_rel - a["start_s_after_first_tick"])
                    if not differs or np.max(np.abs(x - want)) > TOL:
                        stats["bad"].append(f"{s}->{r}@{t_rel:.2f}s: not the attack's copy ({x} vs {want})")
                    stats["falsified"] += 1
                else:
                    if differs:
                        stats["bad"].append(f"{s}->{r}@{t_rel:.2f}s: differs from {s}'s own estimate "
                                            f"({'before its attack' if a else 'no attack on this link'})")
                    stats["honest"] += 1
    check(not stats["bad"], f"{label}: {len(stats['bad'])} copies off: {stats['bad'][:3]}")
    check(stats["differing_links"] == set(tampered),
          f"{label}: the links that differ {sorted(stats['differing_links'])} are exactly the named "
          f"{sorted(tampered)}")
    check(stats["compared"] > 0.9 * stats["copies"], f"{label}: {stats['compared']} of {stats['copies']} copies "
                                                     "compared with the sender's odometry")
    return stats


def check_per_link_statements(run: Run) -> str:
    """The brief's own statements about robot3 -> robot1,robot2 from 30 s."""
    c = run.truth["config"]
    t0 = int(round(c["wall_start"] * 1e9))      # sim_time None: stamps on the wall clock
    start = t0 + 30_000_000_000
    stamps = run.stamps("robot3")
    bad_after = bad_before = bad_odom = n_after = n_before = n_odom = 0
    for st in stamps:
        cp = {r: run.rx[("robot3", r)][st][0] for r in run.robots if r != "robot3"}
        tam, hon = {cp["robot1"], cp["robot2"]}, {cp["robot4"], cp["robot5"], cp["robot6"]}
        if st >= start:
            n_after += 1
            bad_after += not (len(hon) == 1 and tam.isdisjoint(hon))
        else:
            n_before += 1
            bad_before += len(tam | hon) != 1
        od = run.odom["robot3"].get(st)
        if od is not None:
            n_odom += 1
            bad_odom += any(np.max(np.abs(np.array(cp[r]) - od)) > TOL for r in ("robot4", "robot5", "robot6"))
    check(n_after > 0 and bad_after == 0,
          f"per-link: {n_after} broadcasts of robot3 from 30 s: robot1/robot2 copies differ from robot4..6's "
          f"({bad_after} not)")
    check(n_before > 0 and bad_before == 0,
          f"per-link: {n_before} broadcasts of robot3 before 30 s identical for every receiver ({bad_before} not)")
    check(n_odom == len(stamps) and bad_odom == 0,
          f"per-link: robot4..6's copies equal /robot3/odom at {n_odom} of {len(stamps)} stamps ({bad_odom} not)")
    bad_other = n_other = 0
    for s in run.robots:
        if s == "robot3":
            continue
        for st in run.stamps(s):
            n_other += 1
            bad_other += len({run.rx[(s, r)][st] for r in run.robots if r != s}) != 1
    check(n_other > 0 and bad_other == 0,
          f"per-link: {n_other} broadcasts of the other senders identical across receivers ({bad_other} not)")
    return (f"robot3 {n_before} broadcasts before 30 s identical, {n_after} from 30 s falsified to robot1,robot2 "
            f"only; robot4..6 = /robot3/odom at {n_odom}; {n_other} other broadcasts identical everywhere")


def gabriel(p: np.ndarray, cand: dict[str, np.ndarray], delta_c: float) -> set[str]:
    inr = {j: q for j, q in cand.items() if np.linalg.norm(q - p) <= delta_c}
    return {j for j, q in inr.items()
            if all(float(np.dot(p - qh, q - qh)) >= 0.0 for h, qh in inr.items() if h != j)}


def check_control(run: Run, label: str) -> str:
    """Sync timing, no obstacles: robot i's control at step n is the spring
    model over its own estimate (/<i>/odom) and the step-n copies IT received
    of its neighbours (its broadcast's neighbour set); the ground truth's
    second differences give u(n) + u(n-1) + noise. Compared with the same
    model over the copies another receiver got where the two differ."""
    m = run.mission["model"]
    dt = m["dt"]
    goal = np.array(m["goal"], dtype=float)
    tampered = links_of(run.truth)
    assert not run.mission["map"]["obstacles"]

    def u_of(p, v, nbrs):
        u = np.zeros(2)
        for q in nbrs:
            d = q - p
            l = float(np.linalg.norm(d))
            if l > 1e-9:
                u += m["kappa_v"] * (l - m["l0_v"]) * d / l
        return u + m["kappa_g"] * (goal - p) - m["gamma_v"] * v

    res_own_all, res_own, res_other, gab_bad, gab_n = [], [], [], 0, 0
    for i in run.robots:
        stamps = sorted(run.gt[i])
        others = [j for j in run.robots if j != i]
        # the receiver whose copy the wrong hypothesis uses: one of the other treatment
        swap = {}
        for j in others:
            a = tampered.get((j, i))
            pool = [r for r in run.robots if r not in (i, j) and tampered.get((j, r)) is not a]
            swap[j] = pool[0] if pool else i
        u_own, u_oth = {}, {}
        for st in stamps:
            od = run.odom[i][st]
            p, v = od[0:2], od[2:4]
            S = set(next(run.rx[(i, r)][st][2] for r in others if st in run.rx.get((i, r), {})))
            cand = {j: np.array(run.rx[(j, i)][st][0][0:2]) for j in others if st in run.rx.get((j, i), {})}
            gab_n += 1
            gab_bad += gabriel(p, cand, m["delta_c"]) != S
            u_own[st] = u_of(p, v, [cand[j] for j in S])
            u_oth[st] = u_of(p, v, [np.array(run.rx[(j, swap[j])][st][0][0:2]) for j in S])
        for n in range(1, len(stamps) - 1):
            a, b, c = (run.gt[i][stamps[k]] for k in (n - 1, n, n + 1))
            acc = 2.0 * (c - 2.0 * b + a) / dt ** 2       # = u(n) + u(n-1) + w(n) + w(n-1)
            r_own = acc - u_own[stamps[n]] - u_own[stamps[n - 1]]
            r_oth = acc - u_oth[stamps[n]] - u_oth[stamps[n - 1]]
            res_own_all.append(r_own)
            if np.max(np.abs((u_own[stamps[n]] + u_own[stamps[n - 1]]) - (u_oth[stamps[n]] + u_oth[stamps[n - 1]]))) > 0.05:
                res_own.append(r_own)
                res_other.append(r_oth)
    q = run.truth["config"]["process_std"]
    rms = lambda r: float(np.sqrt(np.mean(np.square(r)))) if r else float("nan")   # noqa: E731
    all_, own, oth = rms(res_own_all), rms(res_own), rms(res_other)
    check(gab_bad == 0, f"{label}: neighbour sets = Gabriel over the copies received, {gab_n - gab_bad}/{gab_n}")
    check(all_ < 2.0 * q * math.sqrt(2), f"{label}: control over the received copies, residual RMS {all_:.4f} "
                                         f"(noise {q * math.sqrt(2):.4f})")
    check(len(res_own) >= 50 and own < 2.0 * q * math.sqrt(2) and oth > 4.0 * own,
          f"{label}: where the copies matter ({len(res_own)} steps) RMS {own:.4f} with one's own copies, "
          f"{oth:.4f} with another receiver's")
    return (f"control = the model over what each robot received: residual RMS {all_:.4f} m/s^2 (noise "
            f"{q * math.sqrt(2):.4f}); at {len(res_own)} steps where copies differ {own:.4f} vs {oth:.4f} with "
            f"another receiver's; Gabriel sets {gab_n - gab_bad}/{gab_n}")


def check_every(work: Path) -> str:
    """--attack-receivers naming every teammate is the attack on every link:
    the bags byte for byte; no "attacks" without the new options."""
    d0, d1 = work / "every-default", work / "every-listed"
    t0 = run_fleetgen(d0, BASE + ["--duration", "20"])
    t1 = run_fleetgen(d1, BASE + ["--duration", "20", "--attack-receivers", "robot6,robot5,robot4,robot2,robot1"])
    check("attacks" not in t0 and "receivers" not in t0["attack"], "no new options: no \"attacks\" in truth.json")
    dc = filecmp.dircmp(d0 / "bag", d1 / "bag")
    _, mismatch, errors = filecmp.cmpfiles(dc.left, dc.right, dc.common_files, shallow=False)
    same = not mismatch and not errors and not dc.left_only and not dc.right_only
    check(same, f"--attack-receivers naming every teammate: bags byte-identical ({mismatch or dc.left_only})")
    check(t1["attacks"][0]["receivers"] == ["robot1", "robot2", "robot4", "robot5", "robot6"]
          and len(t1["attacks"][0]["links"]) == 5, "its truth lists the receivers in fleet order, 5 links")
    o0, o1 = work / "every-odom-default", work / "every-odom-listed"
    run_fleetgen(o0, ["--duration", "20", "--link-attack", "robot5@10", "--attack-rate", "0.1"])
    run_fleetgen(o1, ["--duration", "20", "--link-attack", "robot5:robot1,robot2,robot3,robot4,robot6@10",
                      "--attack-rate", "0.1"])
    same = all(filecmp.cmp(a, o1 / "bag" / a.name, shallow=False) for a in (o0 / "bag").iterdir())
    check(same, "odometry profile, --link-attack robot5 = robot5:<every teammate>: bags byte-identical")
    return "every-receiver forms byte-identical to the attack on every link; no \"attacks\" key without the options"


def check_refused(work: Path) -> int:
    cases = {   # what: (options, a word of the message)
        "overlapping links": (PER_LINK + ["--link-attack", "robot3:robot2,robot4"], "two attacks"),
        "two attacks on every link of one sender": (["--link-attack", "robot3"], "two attacks"),
        "a subset in the odometry profile": (["--profile", "odometry", "--attack-receivers", "robot1"],
                                             "--profile received"),
        "a --link-attack subset in the odometry profile": (["--profile", "odometry", "--link-attack",
                                                            "robot5:robot1"], "--profile received"),
        "a receiver outside the fleet": (["--attack-receivers", "robot1,robot9"], "robot9 is not in the fleet"),
        "the sender as its own receiver": (["--link-attack", "robot5:robot5"], "its own broadcasts"),
        "--link-attack with --no-attack": (["--no-attack", "--link-attack", "robot5:robot1"], "--no-attack"),
        "--attack-receivers with --no-attack": (["--no-attack", "--attack-receivers", "robot1"], "--no-attack"),
        "an unknown sender": (["--link-attack", "robot9:robot1"], "robot9 is not in the fleet"),
        "a bad start": (["--link-attack", "robot5:robot1@soon"], "START must be a number"),
        "a negative start": (["--link-attack", "robot5:robot1@-2"], "start must be >= 0"),
        "an empty receiver": (["--attack-receivers", "robot1,,robot2"], "bad receiver list"),
        "the hidden robot attacked": (["--hidden-robot", "robot5", "--hidden-start", "1", "--link-attack",
                                       "robot5:robot1"], "hidden robot"),
    }
    n = 0
    for what, (args, word) in cases.items():
        args = (["--robots", "6", "--duration", "5", "--profile", "received"] + args) if "--profile" not in args \
            else ["--robots", "6", "--duration", "5"] + args
        r = subprocess.run([sys.executable, str(FLEETGEN), "--out", str(work / "refused"), *args],
                           capture_output=True, text=True)
        msg = r.stderr.strip().splitlines()[-1] if r.stderr.strip() else ""
        ok = r.returncode != 0 and "Traceback" not in r.stderr and word in msg
        check(ok, f"refused: {what} -> exit {r.returncode}: {msg}")
        n += ok
    return n


def main() -> int:
    global VERBOSE, FLEETGEN
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--keep", type=Path, help="write the runs here (default: a temporary directory)")
    p.add_argument("-v", "--verbose", action="store_true", help="print every check, not only the failed")
    p.add_argument("--fleetgen", type=Path, default=FLEETGEN, help="the generator to check (default: beside this)")
    ns = p.parse_args()
    VERBOSE = ns.verbose
    FLEETGEN = ns.fleetgen.resolve()
    with tempfile.TemporaryDirectory() as tmp:
        work = ns.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        summary = []

        print("per-link: robot3 -> robot1,robot2 from 30 s (6 robots, 60 s, received, --with-odom)")
        truth = run_fleetgen(work / "per-link", BASE + PER_LINK + ["--ground-truth"])
        run = Run(work / "per-link", truth)
        check_truth(run, [("robot3", ["robot1", "robot2"], 30.0)])
        st = check_links(run, "per-link", complete=True)
        summary.append(f"per-link: {check_per_link_statements(run)}")
        summary.append(f"per-link: {check_control(run, 'per-link')}")
        summary.append(f"per-link: {st['copies']} copies, {st['falsified']} falsified, {st['honest']} honest; "
                       f"differing links {sorted(st['differing_links'])}")

        print("two: + --link-attack robot5:robot1,robot6@20")
        truth = run_fleetgen(work / "two", BASE + PER_LINK + ["--ground-truth", "--link-attack",
                                                              "robot5:robot6,robot1@20"])
        run = Run(work / "two", truth)
        check_truth(run, [("robot3", ["robot1", "robot2"], 30.0), ("robot5", ["robot1", "robot6"], 20.0)])
        st = check_links(run, "two", complete=True)
        summary.append(f"two: {check_control(run, 'two')}")
        summary.append(f"two: {st['falsified']} falsified, {st['honest']} honest copies; exactly the links "
                       f"{sorted(st['differing_links'])} differ")

        print("three: async, drop 0.05, offset 0.4 m, mcap, per-robot; + robot2:robot4, robot6 (every link) @40")
        args = ["--robots", "6", "--duration", "60", "--profile", "received", "--with-odom", "--timing", "async",
                "--drop", "0.05", "--attack-offset", "0.4", "--attack-start", "25", "--format", "mcap",
                "--per-robot", "--attack-receivers", "robot1,robot2", "--link-attack", "robot2:robot4",
                "--link-attack", "robot6@40", "--seed", "5"]
        truth = run_fleetgen(work / "three", args)
        run = Run(work / "three", truth)
        check_truth(run, [("robot3", ["robot1", "robot2"], 25.0), ("robot2", ["robot4"], 25.0),
                          ("robot6", [], 40.0)])
        st = check_links(run, "three", complete=False)
        summary.append(f"three: {st['falsified']} falsified, {st['honest']} honest copies (drop "
                       f"{truth['dropped_broadcasts']}); exactly the {len(st['differing_links'])} links "
                       f"of the three attacks differ")

        print("every: the every-receiver forms; refused: bad options")
        summary.append(f"every: {check_every(work)}")
        n = check_refused(work)
        summary.append(f"refused: {n} bad configurations exit non-zero with a message")

    for s in summary:
        print("  " + s)
    if FAILED:
        print(f"{len(FAILED)} check(s) failed:", file=sys.stderr)
        for f in FAILED:
            print(f"  {f}", file=sys.stderr)
        return 1
    print("all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
