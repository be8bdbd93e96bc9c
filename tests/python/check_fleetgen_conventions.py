#!/usr/bin/env python3
"""Checks fleetgen.py's later conventions and its hidden model by reading its
bags back with rosbags (rosbags.rosbag2.Reader and the ROS 2 typestore), not
with meshwatch.

  frames   --odom-frames [--tf-moving] [--tf-namespaced] [--per-robot]: the TF
           transform composed with each odometry pose gives the world pose of
           the same run without frames (1e-9 static; 1e-6 interpolating /tf);
           the twist is unchanged; frame names, topics, stamps, truth.json.
  noise    --noise-convention state: the per-step process noise's covariance
           is q^2 I on [p, v]; the filter's steady-state gain is the one of
           Q = q^2 I (the generator's Riccati, this script's own symplectic
           solution, its time-varying filter run long, and its innovations);
           the logged estimation error has the filter's covariance.
  loss     --record-loss 0.2: about 20 % of every topic's records are missing,
           /tf_static is there, what is left is the lossless run's records,
           truth.json counts both.
  default  every option off: truth.json, mission.toml and every bag record
           (topic, type, log time, bytes) equal the original fleetgen.py's
           (ORIG_REV, or --orig PATH) for the same seed.
  hidden   --hidden-robot robot5 --hidden-start 20 (eq:signature_spring_force)
           in every timing and noise convention, with and without the attack:
           the broadcast speed follows this script's own noise-free
           integration of the hidden model and the paper's one-step
           prediction h (eq:velocity_prediction); the distance to the object
           follows the velocity-to-distance map f (eq:vel_to_dist_mapping) and
           eq:object_estimate finds the object; within 1 m of it at the end;
           the broadcasts are honest (= the robot's own estimate); teammates'
           neighbour sets are the Gabriel rule's; the ground truth's
           accelerations are the hidden model's inside the task window and
           the primary model's outside it, to the tick; records before the
           task are those of the run without the robot; mission.toml [hidden]
           and truth.json; every run without --hidden-robot is byte-identical
           to the generator before the hidden model (--pre-hidden PATH).

Run with the project venv (scripts/pyenv.sh):
    .venv/bin/python tests/python/check_fleetgen_conventions.py [--keep DIR] [--orig PATH] [--pre-hidden PATH]
        [--only frames|noise|loss|default|hidden ...]
Prints what it measured; exits 1 if any check failed.
"""
from __future__ import annotations

import argparse
import dataclasses
import filecmp
import json
import math
import subprocess
import sys
import tempfile
import tomllib
from collections import Counter
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

HERE = Path(__file__).resolve().parent
FLEETGEN = HERE / "fleetgen.py"
ORIG_REV = "685ac18e5f6c45618793d7e0a194802afbd2eaa0"   # the last commit before the three conventions
BASE = ["--duration", "20", "--robots", "6"]
PROFILES = {"odometry": ["--profile", "odometry"], "received+odom": ["--profile", "received", "--with-odom"]}
FORMATS = ("sqlite3", "mcap")

sys.path.insert(0, str(HERE))
import fleetgen  # noqa: E402

FAILED: list[str] = []


def check(ok: bool, what: str) -> None:
    print(f"    {'ok  ' if ok else 'FAIL'}  {what}")
    if not ok:
        FAILED.append(what)


# --------------------------------------------------------------------------
# Running the generator, reading its bags
# --------------------------------------------------------------------------

def generate(script: Path, out: Path, args: list[str]) -> dict:
    subprocess.run([sys.executable, str(script), "--out", str(out), *args], check=True,
                   stdout=subprocess.DEVNULL)
    return json.loads((out / "truth.json").read_text())


class Rec:
    __slots__ = ("bag", "topic", "msgtype", "log_ns", "raw", "msg")

    def __init__(self, bag, topic, msgtype, log_ns, raw, msg):
        self.bag, self.topic, self.msgtype, self.log_ns, self.raw, self.msg = bag, topic, msgtype, log_ns, raw, msg


def read_bag(path: Path, bag: str) -> list[Rec]:
    """Every record of one bag in log order, decoded with the ROS 2 typestore
    (the bag's own definitions for types it does not bundle)."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    out = []
    with Reader(path) as r:
        own = {}
        for c in r.connections:
            if c.msgtype not in ts.types:
                own.update(get_types_from_msg(c.msgdef.data, c.msgtype))
        ts.register(own)
        for c, t, raw in r.messages():
            out.append(Rec(bag, c.topic, c.msgtype, t, bytes(raw), ts.deserialize_cdr(raw, c.msgtype)))
    return out


def read_run(out: Path, truth: dict) -> dict[str, list[Rec]]:
    return {b: read_bag(out / b, b) for b in truth["counts"]}


def yaw_of(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def stamp_ns(h) -> int:
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def robot_topic(bag: str, topic: str, leaf: str) -> str | None:
    """The robot of /<r>/<leaf>, or of /<leaf> in robot <r>'s own bag."""
    if topic == f"/{leaf}":
        return bag
    if topic.endswith(f"/{leaf}") and topic.startswith("/"):
        return topic[1:-len(leaf) - 1]
    return None


def odometry(run: dict[str, list[Rec]]) -> dict[str, dict[int, Rec]]:
    out: dict[str, dict[int, Rec]] = {}
    for b, recs in run.items():
        for rc in recs:
            r = robot_topic(b, rc.topic, "odom")
            if r is not None:
                out.setdefault(r, {})[stamp_ns(rc.msg.header)] = rc
    return out


def clocks(truth: dict) -> tuple[int, int]:
    """(stamp base, log base) in ns: relative time 0 on the header and the log clock."""
    c = truth["config"]
    wall = int(round(c["wall_start"] * 1e9))
    return (int(round(c["sim_time"] * 1e9)) if c["sim_time"] is not None else wall), wall


# --------------------------------------------------------------------------
# frames
# --------------------------------------------------------------------------

def check_frames(work: Path) -> None:
    print("frames: odometry in <r>/odom composed with TF vs the world-frame odometry of the same run")
    timings = {"sync": [], "async": ["--timing", "async"], "dt0.05+simtime": ["--dt", "0.05", "--sim-time", "100"]}
    variants = {
        "static": ["--odom-frames"],
        "moving": ["--odom-frames", "--tf-moving", "--world-frame", "map"],
        "static-ns": ["--odom-frames", "--tf-namespaced"],
        "moving-ns": ["--odom-frames", "--tf-moving", "--tf-namespaced", "--world-frame", "map"],
        "static-per-robot": ["--odom-frames", "--per-robot"],
        "moving-per-robot": ["--odom-frames", "--per-robot", "--tf-moving", "--world-frame", "map"],
    }
    for pname, pargs in PROFILES.items():
        for fmt in FORMATS:
            for tname, targs in timings.items():
                common = BASE + pargs + targs + ["--format", fmt, "--ground-truth"]
                ref_dir = work / f"frames-ref-{pname}-{fmt}-{tname}"
                ref = odometry(read_run(ref_dir, generate(FLEETGEN, ref_dir, common)))
                for vname, vargs in variants.items():
                    if tname != "sync" and vname not in ("static", "moving"):
                        continue
                    label = f"{pname} {fmt} {tname} {vname}"
                    d = work / f"frames-{pname}-{fmt}-{tname}-{vname}"
                    truth = generate(FLEETGEN, d, common + vargs)
                    frames_case(label, truth, read_run(d, truth), ref, vargs)


def frames_case(label: str, truth: dict, run: dict[str, list[Rec]], ref: dict, vargs: list[str]) -> None:
    moving, ns, per_robot = "--tf-moving" in vargs, "--tf-namespaced" in vargs, "--per-robot" in vargs
    world = "map" if "--world-frame" in vargs else "world"
    robots = truth["robots"]
    stamp0, wall0 = clocks(truth)
    conv = truth["convention"]["odom_frames"]
    leaf = "tf" if moving else "tf_static"
    want_topic = {r: (f"/{r}/{leaf}" if ns else f"/{leaf}") for r in robots}
    bag_of = {r: (r if per_robot else "bag") for r in robots}

    # every transform: robot -> [(stamp relative ns, log ns, parent, x, y, yaw, topic, bag, per message)]
    tfs: dict[str, list] = {r: [] for r in robots}
    topics_seen = set()
    tf_records = 0
    for b, recs in run.items():
        for rc in recs:
            if rc.msgtype != "tf2_msgs/msg/TFMessage":
                continue
            tf_records += 1
            topics_seen.add((b, rc.topic))
            for tr in rc.msg.transforms:
                r = tr.child_frame_id.removesuffix("/odom")
                t = tr.transform
                tfs.setdefault(r, []).append((stamp_ns(tr.header) - stamp0, rc.log_ns, tr.header.frame_id,
                                              t.translation.x, t.translation.y, yaw_of(t.rotation),
                                              rc.topic, b, len(rc.msg.transforms)))
    ok_names = all(e[2] == world for r in robots for e in tfs[r]) and set(tfs) == set(robots)
    ok_topics = all(e[6] == want_topic[r] and e[7] == bag_of[r] for r in robots for e in tfs[r])
    per_msg = 1 if (ns or per_robot) else len(robots)
    ok_group = all(e[8] == per_msg for r in robots for e in tfs[r])
    if moving:
        ok_count = True
        t_last = max(s for r in robots for s in ref[r]) - stamp0
        for r in robots:
            st = [e[0] for e in tfs[r]]
            ok_count &= all(abs(s - m * 100_000_000) <= 1 for m, s in enumerate(st))      # 10 Hz from 0
            ok_count &= all(e[1] - wall0 == e[0] + 1_000_000 for e in tfs[r])             # log 1 ms later
            ok_count &= st[-1] >= t_last
        ok_static = not any(tp.endswith("tf_static") for _, tp in topics_seen)
    else:
        ok_count = all(len(tfs[r]) == 1 for r in robots)
        ok_static = True
        for r in robots:        # at the bag's first record, stamped at the same time
            recs = run[bag_of[r]]
            e = tfs[r][0]
            ok_static &= e[1] == recs[0].log_ns and recs[0].msgtype == "tf2_msgs/msg/TFMessage"
            ok_static &= e[0] == e[1] - wall0

    # compose and compare
    pos_err = yaw_err = 0.0
    twist_same = frames_ok = True
    n = 0
    odo = odometry(run)
    for r in robots:
        samples = tfs[r]
        st = np.array([e[0] for e in samples], dtype=np.int64)
        for s, rc in odo[r].items():
            m = rc.msg
            frames_ok &= m.header.frame_id == f"{r}/odom" and m.child_frame_id == f"{r}/base_link"
            t_rel = s - stamp0
            if moving:
                k = int(np.searchsorted(st, t_rel, side="right")) - 1
                k = min(k, len(samples) - 2)
                a = (t_rel - st[k]) / (st[k + 1] - st[k])
                e0, e1 = samples[k], samples[k + 1]
                ox = e0[3] + a * (e1[3] - e0[3])
                oy = e0[4] + a * (e1[4] - e0[4])
                oyaw = e0[5] + a * wrap(e1[5] - e0[5])
            else:
                ox, oy, oyaw = samples[0][3:6]
            p = m.pose.pose.position
            c, sn = math.cos(oyaw), math.sin(oyaw)
            wx, wy = ox + c * p.x - sn * p.y, oy + sn * p.x + c * p.y
            wyaw = oyaw + yaw_of(m.pose.pose.orientation)
            rm = ref[r][s].msg
            pos_err = max(pos_err, math.hypot(wx - rm.pose.pose.position.x, wy - rm.pose.pose.position.y))
            yaw_err = max(yaw_err, abs(wrap(wyaw - yaw_of(rm.pose.pose.orientation))))
            tw, rtw = m.twist.twist, rm.twist.twist
            twist_same &= (tw.linear.x, tw.linear.y, tw.angular.z) == (rtw.linear.x, rtw.linear.y, rtw.angular.z)
            n += 1
    same_stamps = all(set(odo[r]) == set(ref[r]) for r in robots)

    # truth.json, ground truth, broadcasts
    gt_first: dict[str, tuple] = {}
    gt_frames, bc_frames = set(), set()
    for b, recs in run.items():
        for rc in recs:
            if rc.topic.startswith("/ground_truth/"):
                r = rc.topic.split("/")[2]
                gt_frames.add(rc.msg.header.frame_id)
                if r not in gt_first or stamp_ns(rc.msg.header) < gt_first[r][0]:
                    gt_first[r] = (stamp_ns(rc.msg.header), rc.msg.pose.position.x, rc.msg.pose.position.y)
            elif rc.msgtype == "meshwatch_msgs/msg/Broadcast":
                bc_frames.add(rc.msg.header.frame_id)
    origin_err = 0.0
    ok_truth = conv["world_frame"] == world and set(conv["robots"]) == set(robots)
    for r in robots:
        cr = conv["robots"][r]
        ok_truth &= cr["moving"] == moving and cr["frame"] == f"{r}/odom"
        x0, y0, yaw0 = cr["origin_t0"]
        e = tfs[r][0]
        ok_truth &= -math.pi <= yaw0 < math.pi
        origin_err = max(origin_err, abs(x0 - e[3]), abs(y0 - e[4]), abs(wrap(yaw0 - e[5])),
                         abs(x0 - gt_first[r][1]), abs(y0 - gt_first[r][2]))
    tol = 1e-6 if moving else 1e-9
    print(f"  {label}: {n} odometry poses, {tf_records} TF records; max |world - composed| "
          f"{pos_err:.2e} m, yaw {yaw_err:.2e} rad; origin vs truth/TF/first true pose {origin_err:.1e}")
    check(same_stamps and n == sum(len(v) for v in ref.values()), f"{label}: the same odometry stamps as the run without frames")
    check(pos_err <= tol and yaw_err <= tol, f"{label}: TF o odometry = world pose to {tol:g}")
    check(twist_same, f"{label}: twist (body frame) unchanged")
    check(frames_ok, f"{label}: odometry frame_id <r>/odom, child <r>/base_link")
    check(ok_names and ok_topics and ok_group, f"{label}: transforms {world} -> <r>/odom on {sorted(set(want_topic.values()))[:2]}..., {per_msg} per message")
    check(ok_count and ok_static, f"{label}: " + ("/tf at 10 Hz from 0, log 1 ms after stamp, no /tf_static" if moving
                                                  else "one /tf_static per topic, the bag's first record, stamp = log time"))
    check(ok_truth and origin_err <= 1e-12, f"{label}: truth.json origin [x, y, yaw] at t=0 = TF at 0 = first true position")
    check(gt_frames == {world} and bc_frames <= {world}, f"{label}: ground truth and broadcasts in {world}")


# --------------------------------------------------------------------------
# noise
# --------------------------------------------------------------------------

def dare_symplectic(A: np.ndarray, Q: np.ndarray, R: float) -> np.ndarray:
    """The filter's prior covariance P = A P A' + Q - A P H'(H P H' + R)^-1 H P A',
    H = [1, 0], from the stable eigenvectors of the symplectic matrix (the
    control DARE of (A', H'))."""
    H = np.array([[1.0, 0.0]])
    Ai = np.linalg.inv(A)           # (A')^-T
    G = H.T @ H / R
    Z = np.block([[A.T + G @ Ai @ Q, -G @ Ai], [-Ai @ Q, Ai]])
    lam, V = np.linalg.eig(Z)
    U = V[:, np.abs(lam) < 1.0]
    return np.real(U[2:, :] @ np.linalg.inv(U[:2, :]))


def gain_of(Pm: np.ndarray, R: float) -> tuple[np.ndarray, float]:
    S = Pm[0, 0] + R
    return Pm[:, 0] / S, S


def process_residuals(sim: dict, dt: float) -> np.ndarray:
    """w(k) = x(k+1) - A x(k) - B u(k) per robot and axis, as [p, v] rows."""
    A, B = fleetgen.ab(dt)
    out = []
    for tl in sim["ticks"]:
        for a, b in zip(tl[:-1], tl[1:]):
            for ax in (0, 1):
                s0 = np.array([a.x_true[ax], a.x_true[2 + ax]])
                s1 = np.array([b.x_true[ax], b.x_true[2 + ax]])
                out.append(s1 - A @ s0 - B * a.u[ax])
    return np.array(out)


def steady(dt: float, q: float, r: float, convention: str) -> tuple[np.ndarray, float, np.ndarray]:
    """(K, S, posterior P) of the steady-state filter, this script's own way."""
    A, B = fleetgen.ab(dt)
    Q = np.eye(2) * q * q if convention == "state" else np.outer(B, B) * q * q
    Pm = dare_symplectic(A, Q, r * r)
    K, S = gain_of(Pm, r * r)
    return K, S, Pm - np.outer(K, Pm[0, :])


def check_noise(work: Path) -> None:
    dt, q, r = 0.1, 0.01, 0.02
    print(f"noise: --noise-convention state, dt={dt}, q={q}, measurement_std={r}")
    cfg = fleetgen.Config(duration=120.0, noise_convention="state", process_std=q, measurement_std=r, attack=False)
    W = process_residuals(fleetgen.simulate(cfg), dt)
    C = W.T @ W / len(W)
    rho = C[0, 1] / math.sqrt(C[0, 0] * C[1, 1])
    print(f"  process noise, {len(W)} samples: cov [[{C[0, 0]:.4e}, {C[0, 1]:.2e}], [., {C[1, 1]:.4e}]] "
          f"vs q^2 I = {q * q:.4e}; std p {math.sqrt(C[0, 0]):.5f}, v {math.sqrt(C[1, 1]):.5f}, corr {rho:+.4f}")
    check(abs(C[0, 0] / q ** 2 - 1) < 0.05 and abs(C[1, 1] / q ** 2 - 1) < 0.05 and abs(rho) < 0.05,
          "state: per-step process noise covariance = q^2 I on [p, v] (5 %, |corr| < 0.05)")
    qa = 0.02
    cfg_a = fleetgen.Config(duration=120.0, process_std=qa, attack=False)
    Wa = process_residuals(fleetgen.simulate(cfg_a), dt)
    Ca = Wa.T @ Wa / len(Wa)
    _, B = fleetgen.ab(dt)
    Ea = np.outer(B, B) * qa ** 2
    print(f"  accel (q={qa}): cov [[{Ca[0, 0]:.4e}, {Ca[0, 1]:.4e}], [., {Ca[1, 1]:.4e}]] vs q^2 B B' "
          f"[[{Ea[0, 0]:.4e}, {Ea[0, 1]:.4e}], [., {Ea[1, 1]:.4e}]]")
    check(np.all(np.abs(Ca / Ea - 1) < 0.05), "accel: per-step process noise covariance = q^2 B B' (5 %)")

    # the filter's gain, four ways
    K_own, S_own, P_own = steady(dt, q, r, "state")
    P_gen, K_gen = fleetgen.steady_state_kf(dt, q, r, "state")
    kf = fleetgen.Kalman(cfg, np.zeros(2))
    for _ in range(5000):
        kf.step(np.zeros(2), np.zeros(2), dt)
    print(f"  steady-state gain: generator's Riccati K = [{K_gen[0]:.9f}, {K_gen[1]:.9f}], "
          f"symplectic (Q = q^2 I) K = [{K_own[0]:.9f}, {K_own[1]:.9f}]")
    print(f"  posterior P: generator [{P_gen[0, 0]:.6e}, {P_gen[0, 1]:.6e}, {P_gen[1, 1]:.6e}], "
          f"time-varying filter after 5000 steps [{kf.P[0, 0]:.6e}, {kf.P[0, 1]:.6e}, {kf.P[1, 1]:.6e}], "
          f"symplectic [{P_own[0, 0]:.6e}, {P_own[0, 1]:.6e}, {P_own[1, 1]:.6e}]")
    check(np.allclose(K_gen, K_own, rtol=1e-9, atol=0) and np.allclose(P_gen, P_own, rtol=1e-8)
          and np.allclose(kf.P, P_own, rtol=1e-8), "filter: gain and covariance are those of Q = q^2 I (1e-8)")
    K_acc, _, _ = steady(dt, q, r, "accel")
    print(f"  (the accel convention's gain at the same q would be [{K_acc[0]:.6f}, {K_acc[1]:.6f}])")

    # the steady-state filter's innovations in the run: white, of variance S
    cfg_s = dataclasses.replace(cfg, steady_state_kf=True)
    sim = fleetgen.simulate(cfg_s)
    A, B = fleetgen.ab(dt)
    innov, vel_misfit = [], 0.0
    for tl in sim["ticks"]:
        seq = {0: [], 1: []}
        for a, b in zip(tl[:-1], tl[1:]):
            for ax in (0, 1):
                pred = A @ np.array([a.x_hat[ax], a.x_hat[2 + ax]]) + B * a.u[ax]
                e = (b.x_hat[ax] - pred[0]) / K_own[0]
                vel_misfit = max(vel_misfit, abs(b.x_hat[2 + ax] - pred[1] - K_own[1] * e))
                seq[ax].append(e)
        innov += [np.array(s[50:]) for s in seq.values()]
    allv = np.concatenate(innov)
    lag1 = sum(float(np.dot(s[1:], s[:-1])) for s in innov) / sum(float(np.dot(s, s)) for s in innov)
    print(f"  steady-state filter run: {allv.size} innovations, std {allv.std():.6f} vs sqrt(S) {math.sqrt(S_own):.6f}, "
          f"lag-1 autocorrelation {lag1:+.4f}; velocity correction - k_v * innovation <= {vel_misfit:.1e}")
    check(abs(allv.var() / S_own - 1) < 0.05 and abs(lag1) < 0.05 and vel_misfit < 1e-9,
          "filter: innovations white with variance S of Q = q^2 I (5 %), the velocity gain k_v")

    # from the bag: the logged estimate's error has the filter's covariance
    d = work / "noise-state"
    truth = generate(FLEETGEN, d, ["--duration", "120", "--profile", "received", "--with-odom", "--ground-truth",
                                   "--no-attack", "--noise-convention", "state", "--process-std", str(q),
                                   "--measurement-std", str(r)])
    run = read_run(d, truth)
    gt = {}
    for rc in run["bag"]:
        if rc.topic.startswith("/ground_truth/"):
            gt[(rc.topic.split("/")[2], stamp_ns(rc.msg.header))] = rc.msg.pose.position
    stamp0, _ = clocks(truth)
    errs = []
    for rob, recs in odometry(run).items():
        for s, rc in recs.items():
            if s - stamp0 >= 5_000_000_000:
                p, g = rc.msg.pose.pose.position, gt[(rob, s)]
                errs += [p.x - g.x, p.y - g.y]
    errs = np.array(errs)
    print(f"  bag (received --with-odom vs ground truth, after 5 s): {errs.size} position errors, "
          f"std {errs.std():.6f} m vs filter sqrt(P_pp) {math.sqrt(P_own[0, 0]):.6f} m")
    check(abs(errs.var() / P_own[0, 0] - 1) < 0.15, "bag: estimation error variance = the filter's P_pp (15 %)")
    toml = (d / "mission.toml").read_text()
    check(f"process_std = {q!r}      # per state component, Q = q^2 I per step" in toml,
          "mission.toml: process_std = q, 'per state component, Q = q^2 I per step'")
    check("state" in truth["convention"].get("process_noise", "") and truth["config"]["noise_convention"] == "state",
          "truth.json: convention records the state process noise")

    print("  steady-state Kalman gain and residual standard deviations [k_p sqrt(S), k_v sqrt(S)]:")
    for conv, qq in (("state", 0.01), ("accel", 0.02)):
        K, S, _ = steady(dt, qq, r, conv)
        _, Kg = fleetgen.steady_state_kf(dt, qq, r, conv)
        print(f"    {conv:5s} dt={dt} q={qq} r={r}: k_p={K[0]:.6f} k_v={K[1]:.6f} (generator {Kg[0]:.6f}, "
              f"{Kg[1]:.6f}) sqrt(S)={math.sqrt(S):.6f} m -> [{K[0] * math.sqrt(S):.6f} m, {K[1] * math.sqrt(S):.6f} m/s]")


# --------------------------------------------------------------------------
# loss
# --------------------------------------------------------------------------

def check_loss(work: Path) -> None:
    P = 0.2
    print(f"loss: --record-loss {P} against the lossless run of the same seed")
    cases = [(f"{pn} {fmt}", pa + ["--format", fmt, "--odom-frames"]) for pn, pa in PROFILES.items() for fmt in FORMATS]
    cases += [("odometry sqlite3 tf-moving", PROFILES["odometry"] + ["--odom-frames", "--tf-moving"]),
              ("received+odom mcap per-robot", PROFILES["received+odom"] + ["--format", "mcap", "--per-robot",
                                                                            "--odom-frames"])]
    for label, args in cases:
        common = BASE + args + ["--ground-truth", "--clock"]
        d0, d1 = work / f"loss0-{label.replace(' ', '-')}", work / f"loss-{label.replace(' ', '-')}"
        t0 = generate(FLEETGEN, d0, common)
        t1 = generate(FLEETGEN, d1, common + ["--record-loss", str(P)])
        full, lossy = read_run(d0, t0), read_run(d1, t1)
        fracs, worst, subset, counts_ok, static_ok = [], 0.0, True, True, True
        total_full = total_lost = 0
        for b in full:
            n0 = Counter(rc.topic for rc in full[b])
            n1 = Counter(rc.topic for rc in lossy[b])
            counts_ok &= dict(n1) == t1["counts"][b]
            counts_ok &= all(t1["counts"][b].get(tp, 0) + t1["recorder_dropped"][b].get(tp, 0) == n0[tp] for tp in n0)
            for tp in n0:
                if tp.endswith("tf_static"):
                    static_ok &= n1[tp] == 1 and tp not in t1["recorder_dropped"][b] and \
                        [rc.raw for rc in lossy[b] if rc.topic == tp] == [rc.raw for rc in full[b] if rc.topic == tp]
                    continue
                f = 1 - n1[tp] / n0[tp]
                fracs.append(f)
                worst = max(worst, abs(f - P) / math.sqrt(P * (1 - P) / n0[tp]))
                total_full += n0[tp]
                total_lost += n0[tp] - n1[tp]
            subset &= not (Counter((rc.topic, rc.log_ns, rc.raw) for rc in lossy[b])
                           - Counter((rc.topic, rc.log_ns, rc.raw) for rc in full[b]))
        has_static = any(tp.endswith("tf_static") for b in lossy for tp in t1["counts"][b])
        first = min(rc.log_ns for b in lossy for rc in lossy[b]) - clocks(t1)[1]
        same_sim = all(t0[k] == t1[k] for k in ("centroid_end", "goal_distance_end", "dropped_broadcasts"))
        print(f"  {label}: {len(fracs)} topics, lost {total_lost}/{total_full} = {total_lost / total_full:.3f}; "
              f"per topic {min(fracs):.3f} .. {max(fracs):.3f} (worst {worst:.1f} sigma); "
              f"/tf_static {'present' if has_static else 'absent'}")
        check(abs(total_lost / total_full - P) < 0.03 and worst < 4.0, f"{label}: about {P:.0%} of every topic lost (4 sigma)")
        check(static_ok and (has_static or "--tf-moving" in args), f"{label}: /tf_static written once, never lost")
        check(subset, f"{label}: what is left is the lossless run's records, byte for byte")
        check(counts_ok, f"{label}: truth counts = written, counts + recorder_dropped = lossless counts")
        check(abs(t1["first_message_s_after_first_tick"] - first * 1e-9) < 1e-9,
              f"{label}: truth's first message time is the first record written")
        check(same_sim, f"{label}: the robots lost nothing (same run)")


# --------------------------------------------------------------------------
# default
# --------------------------------------------------------------------------

def check_default(work: Path, orig: Path) -> None:
    print(f"default: every option off vs the original generator ({orig})")
    # (arguments of both, the new options at their defaults for the new generator only)
    cases = [
        (BASE, []),
        (BASE + ["--ground-truth", "--clock"], ["--noise-convention", "accel", "--record-loss", "0",
                                                 "--world-frame", "world"]),
        (BASE + ["--profile", "received", "--with-odom", "--format", "mcap", "--per-robot", "--timing", "jitter",
                 "--steady-state-kf", "--ground-truth"], []),
        (BASE + ["--timing", "async", "--clock", "--ground-truth", "--sim-time", "0", "--drop", "0.1",
                 "--seed", "5"], []),
        (BASE + ["--profile", "received", "--timing", "latency", "--latency-steps", "2", "--attack-offset", "0.5",
                 "--attack-start", "10", "--bag-version", "8", "--names", "a,b,c,d,e,f", "--format", "mcap"], []),
    ]
    for k, (args, new_only) in enumerate(cases):
        d0, d1 = work / f"default-orig-{k}", work / f"default-new-{k}"
        t0 = generate(orig, d0, args)
        generate(FLEETGEN, d1, args + new_only)
        same_truth = (d0 / "truth.json").read_bytes() == (d1 / "truth.json").read_bytes()
        same_mission = (d0 / "mission.toml").read_bytes() == (d1 / "mission.toml").read_bytes()
        same_recs, n = True, 0
        for b in t0["counts"]:
            r0, r1 = read_bag(d0 / b, b), read_bag(d1 / b, b)
            same_recs &= [(rc.topic, rc.msgtype, rc.log_ns, rc.raw) for rc in r0] == \
                         [(rc.topic, rc.msgtype, rc.log_ns, rc.raw) for rc in r1]
            n += len(r0)
        files = filecmp.dircmp(d0, d1)
        print(f"  {' '.join(args[len(BASE):] + new_only) or '(defaults)'}: {n} records; "
              f"files byte-identical: {identical(files)}")
        check(same_truth and same_mission and same_recs, f"case {k}: truth.json, mission.toml and every record identical")


# --------------------------------------------------------------------------
# hidden
# --------------------------------------------------------------------------

HIDDEN_ROBOT = "robot5"
HIDDEN_ARGS = ["--hidden-robot", HIDDEN_ROBOT, "--hidden-start", "20"]
HIDDEN_COMMON = ["--robots", "6", "--dt", "0.1", "--duration", "60", "--ground-truth"]
RECEIVED = ["--profile", "received", "--with-odom"]
SETTLE = 2.0            # s into the task: the fast mode (-3/s sampled) is down to e^-6, the slow one rules
SPEED_FLOOR = 0.05      # m/s: h and f are judged while the predicted speed is above it (~10x the noise at rest)
REST_SPEED = 0.01       # m/s: below it the broadcast velocity is noise: the run's own noise level sigma
# Thresholds in units of that sigma, about twice the largest of 60 seeds (sync and async, accel q=0.02 and
# state q=0.01; the judged stretch is ~2 slow-mode correlation times long, so a mean is nearly one draw):
# worst of 60: speed rms 1.48, max 3.87; h |mean| 0.15, max 1.78; f |mean| 1.71, max 4.11 (sigma/c); estimate 2.86
TOL = {"speed_rms": 2.5, "speed_max": 6.0, "h_mean": 0.5, "h_max": 4.0, "f_mean": 3.0, "f_max": 7.0, "estimate": 5.0}
END_RANGE = 1.0         # m: the robot is this close to the object at the end of its task


def ab_own(dt: float) -> tuple[np.ndarray, np.ndarray]:
    return np.array([[1.0, dt], [0.0, 1.0]]), np.array([dt * dt / 2.0, dt])


def hidden_u(p: np.ndarray, v: np.ndarray, obj: np.ndarray, kappa: float, l0: float, gamma: float) -> np.ndarray:
    """eq:signature_spring_force: kappa_h (l_ip - l0_h) d_ip - gamma_h v."""
    d = obj - p
    l = float(np.linalg.norm(d))
    return (kappa * (l - l0) * d / l if l > 0 else np.zeros(2)) - gamma * v


def primary_u(cfg: dict, p: np.ndarray, v: np.ndarray, nbrs: list[np.ndarray], obstacles: list[np.ndarray]) -> np.ndarray:
    """eq:spring_force (obstacles repel only, inside l0_o), from the paper."""
    u = np.zeros(2)
    for q in nbrs:
        d = q - p
        l = float(np.linalg.norm(d))
        u += cfg["kappa_v"] * (l - cfg["l0_v"]) * d / l
    for o in obstacles:
        d = p - o
        l = float(np.linalg.norm(d))
        if 0 < l <= cfg["delta_r"]:
            u += cfg["kappa_o"] * max(0.0, cfg["l0_o"] - l) * d / l
    return u + cfg["kappa_g"] * (np.asarray(cfg["goal"], dtype=float) - p) - cfg["gamma_v"] * v


def gabriel_own(p: np.ndarray, cand: dict[str, np.ndarray], delta_c: float) -> set[str]:
    """eq:neighbor_set: j in range with angle(i h j) <= pi/2 for every other h in range."""
    inr = {j: q for j, q in cand.items() if np.linalg.norm(q - p) <= delta_c}
    return {j for j, q in inr.items()
            if all(float(np.dot(p - r, q - r)) >= 0.0 for h, r in inr.items() if h != j)}


def hidden_modes(kappa: float, gamma: float, dt: float) -> tuple[float, float, float]:
    """The hidden model along the line to the object, sampled as a robot runs
    it (control held over dt): s = l - l0_h, [s, s'](k+1) = (A - B [kappa, gamma]) [s, s'](k).
    Returns (mu, c, mu_fast): past the fast mode, one step multiplies the speed
    by mu (the paper's h, eq:velocity_prediction) and speed = c (l - l0_h), so
    f(|v|) = l0_h + |v| / c (eq:vel_to_dist_mapping)."""
    A, B = ab_own(dt)
    lam, V = np.linalg.eig(A - np.outer(B, [kappa, gamma]))
    if np.any(np.abs(np.imag(lam)) > 0):
        raise ValueError("the hidden model is underdamped: no speed-to-distance map")
    k = int(np.argmax(np.abs(lam)))
    return float(np.real(lam[k])), float(abs(np.real(V[1, k] / V[0, k]))), float(np.real(lam[1 - k]))


def f_training(kappa: float, l0: float, gamma: float, dt: float, d0: float, v0: float) -> tuple[np.ndarray, np.ndarray]:
    """The paper's training-set map: the noise-free hidden model from distance
    d0, moving at v0 toward the object; (speed, distance) on the decaying branch."""
    A, B = ab_own(dt)
    z = np.array([d0 - l0, -v0])
    sp, ds = [], []
    for _ in range(int(60 / dt)):
        z = A @ z + B * (-kappa * z[0] - gamma * z[1])
        sp.append(abs(z[1]))
        ds.append(z[0] + l0)
    k = int(np.argmax(sp))
    sp, ds = np.array(sp[k:]), np.array(ds[k:])
    return sp[::-1], ds[::-1]       # increasing speed for np.interp


class Run:
    """One run read back: broadcasts, odometry and ground truth by robot and relative stamp (ns)."""

    def __init__(self, out: Path, truth: dict):
        self.truth = truth
        self.records = read_run(out, truth)
        stamp0, _ = clocks(truth)
        self.bc: dict[str, dict[int, list]] = {}        # sender -> stamp -> [(receiver, msg)]
        self.odom: dict[str, dict[int, tuple]] = {}     # robot -> stamp -> (p, v world)
        self.gt: dict[str, dict[int, np.ndarray]] = {}
        for b, recs in self.records.items():
            for rc in recs:
                m = rc.msg
                if rc.msgtype == "meshwatch_msgs/msg/Broadcast":
                    self.bc.setdefault(m.sender, {}).setdefault(stamp_ns(m.header) - stamp0, []).append((m.receiver, m))
                elif rc.topic.startswith("/ground_truth/"):
                    self.gt.setdefault(rc.topic.split("/")[2], {})[stamp_ns(m.header) - stamp0] = \
                        np.array([m.pose.position.x, m.pose.position.y])
                else:
                    r = robot_topic(b, rc.topic, "odom")
                    if r is not None:
                        yaw = yaw_of(m.pose.pose.orientation)
                        c, sn = math.cos(yaw), math.sin(yaw)
                        tw = m.twist.twist.linear
                        self.odom.setdefault(r, {})[stamp_ns(m.header) - stamp0] = (
                            np.array([m.pose.pose.position.x, m.pose.pose.position.y]),
                            np.array([c * tw.x - sn * tw.y, sn * tw.x + c * tw.y]))

    def states(self, robot: str) -> tuple[dict[int, tuple], bool]:
        """robot's broadcast state by stamp, (p, v): its broadcasts as its teammates
        received them (with whether every copy of a broadcast is the same), or,
        in the odometry profile, its odometry (what the others heard)."""
        if robot not in self.bc:
            return self.odom[robot], True
        out, same = {}, True
        for s, copies in self.bc[robot].items():
            vals = {(m.position.x, m.position.y, m.velocity.x, m.velocity.y, tuple(m.neighbors)) for _, m in copies}
            same &= len(vals) == 1
            m = copies[0][1]
            out[s] = (np.array([m.position.x, m.position.y]), np.array([m.velocity.x, m.velocity.y]))
        return out, same


def stats(x) -> str:
    x = np.asarray(x, dtype=float)
    return f"mean {x.mean():+.4f}, rms {math.sqrt(float(np.mean(x * x))):.4f}, max |.| {np.max(np.abs(x)):.4f}"


def check_hidden(work: Path, pre: Path | None) -> None:
    print(f"hidden: {HIDDEN_ROBOT} on the hidden model (eq:signature_spring_force) from 20 s, read back with rosbags")
    cases = [
        ("sync, robot3 attacked from 30 s", RECEIVED, HIDDEN_ARGS),
        ("async, drop 0.1, mcap, no attack", RECEIVED + ["--timing", "async", "--drop", "0.1", "--format", "mcap",
                                                         "--no-attack"], HIDDEN_ARGS),
        ("latency 2 steps", RECEIVED + ["--timing", "latency", "--latency-steps", "2"], HIDDEN_ARGS),
        ("jitter 5 ms", RECEIVED + ["--timing", "jitter"], HIDDEN_ARGS),
        ("state noise q=0.01, steady-state KF", RECEIVED + ["--noise-convention", "state", "--process-std", "0.01",
                                                            "--steady-state-kf"], HIDDEN_ARGS),
        ("odometry profile, per-robot, sim time, --object 2.5 m at -90 deg, kappa_h 0.8 gamma_h 2.5 l0_h 0.3, "
         "12 s + 15 s", ["--profile", "odometry", "--per-robot", "--sim-time", "100"],
         ["--hidden-robot", HIDDEN_ROBOT, "--hidden-start", "12", "--task-duration", "15", "--kappa-h", "0.8",
          "--gamma-h", "2.5", "--l0-h", "0.3", "--follow-range", "2.8", "--object", "OBJECT"]),
    ]
    for k, (label, args, hargs) in enumerate(cases):
        common = HIDDEN_COMMON + args + ["--seed", str(k + 1)]      # each case its own noise
        d0, d1 = work / f"hidden-ref-{k}", work / f"hidden-{k}"
        t0 = generate(FLEETGEN, d0, common)
        ref = Run(d0, t0)
        if "OBJECT" in hargs:       # 2.5 m at -90 deg from where the robot is when its task starts
            t_start = float(hargs[hargs.index("--hidden-start") + 1])
            s = min(ref.gt[HIDDEN_ROBOT], key=lambda s: abs(s - t_start * 1e9))
            obj = ref.gt[HIDDEN_ROBOT][s] + np.array([0.0, -2.5])
            i = hargs.index("OBJECT")
            hargs = hargs[:i] + [repr(float(obj[0])), repr(float(obj[1]))] + hargs[i + 1:]
        t1 = generate(FLEETGEN, d1, common + hargs)
        hidden_case(f"[{k}] {label}", d1, t1, Run(d1, t1), ref, common + hargs)
    hidden_errors(work)
    hidden_identity(work, pre)


def hidden_case(label: str, out: Path, truth: dict, run: Run, ref: Run, args: list[str]) -> None:
    print(f"  {label}")
    h = truth["hidden"]
    cfg = truth["config"]
    robot = h["robot"]
    kappa, l0, gamma, dt = h["kappa_h"], h["l0_h"], h["gamma_h"], cfg["dt"]
    obj = np.array(h["object"])
    start, end = h["start_s_after_first_tick"], h["end_s_after_first_tick"]
    start_ns, end_ns = round(start * 1e9), round(end * 1e9)
    sync = cfg["timing"] == "sync"
    accel = "--noise-convention" not in args

    # truth.json and mission.toml
    stamp0, wall0 = clocks(truth)
    first = truth["first_message_s_after_first_tick"]
    mission = tomllib.loads((out / "mission.toml").read_text())
    ok = (h["robot"] == HIDDEN_ROBOT and abs(h["start_s_after_first_message"] - (start - first)) < 1e-9
          and abs(h["end_s_after_first_message"] - (end - first)) < 1e-9
          and abs(h["start_stamp_s"] * 1e9 - (stamp0 + start_ns)) < 1e3 and abs(h["end_stamp_s"] * 1e9 - (stamp0 + end_ns)) < 1e3
          and abs(h["start_log_time_s"] * 1e9 - (wall0 + start_ns)) < 1e3 and abs(end - start - h["task_duration"]) < 1e-9
          and truth["attacked"] != robot and (truth["attacked"] is None) == ("--no-attack" in args))
    ok_mission = mission.get("hidden") == {k: h[k] for k in ("kappa_h", "l0_h", "gamma_h", "task_duration", "follow_range")}
    if "--object" in args:
        i = args.index("--object")
        ok &= h["object"] == [float(args[i + 1]), float(args[i + 2])] and h["object_from"] == "--object"
    print(f"    truth: object ({obj[0]:.3f}, {obj[1]:.3f}) [{h['object_from']}], task {start} .. {end} s after the first "
          f"tick = {h['start_s_after_first_message']:.3f} .. {h['end_s_after_first_message']:.3f} s after the first "
          f"message, stamps {h['start_stamp_s']:.1f} .. {h['end_stamp_s']:.1f}; {h['hidden_ticks']} ticks on the hidden model"
          f"; attacked {truth['attacked']}")
    check(ok, f"{label}: truth.json: hidden robot, object, window in the attack's conventions (tick, message, stamp, log)")
    check(ok_mission, f"{label}: mission.toml [hidden] = {mission.get('hidden')}")

    # the hidden robot's broadcasts during its task
    states, same_copies = run.states(robot)
    stamps = sorted(states)
    task = [s for s in stamps if start_ns - 1 <= s < end_ns - 1]
    gt = run.gt[robot]
    check(len(task) == h["hidden_ticks"] and abs(task[0] * 1e-9 - h["first_hidden_tick_s_after_first_tick"]) < 1e-6,
          f"{label}: {len(task)} broadcasts in the window = truth's hidden ticks, the first at "
          f"{h['first_hidden_tick_s_after_first_tick']:.4f} s")
    d_start = float(np.linalg.norm(gt[task[0]] - obj))
    d_end = float(np.linalg.norm(gt[task[-1]] - obj))

    # (1) this script's noise-free integration of the hidden model from the broadcast state at the task's first tick
    p, v = (x.copy() for x in states[task[0]])
    pred = {}
    for a, b in zip(task, task[1:] + [None]):
        pred[a] = (p.copy(), v.copy())
        if b is None:
            break
        tau = (b - a) * 1e-9
        u = hidden_u(p, v, obj, kappa, l0, gamma)
        p, v = p + v * tau + u * tau * tau / 2, v + u * tau
    rest = [s for s in task if np.linalg.norm(pred[s][1]) < REST_SPEED]
    sigma = math.sqrt(float(np.mean([np.sum(np.square(states[s][1] - pred[s][1])) for s in rest])))
    moving = [s for s in task if np.linalg.norm(pred[s][1]) >= SPEED_FLOOR]
    dspeed = [np.linalg.norm(states[s][1]) - np.linalg.norm(pred[s][1]) for s in moving]
    dpos = [np.linalg.norm(states[s][0] - pred[s][0]) for s in task]
    row = []
    for off in (0, 0.5, 1, 2, 3, 4, 6, 8, 10, 15, h["task_duration"] - dt):
        s = min(task, key=lambda s: abs(s - start_ns - off * 1e9))
        row.append(f"{(s - start_ns) * 1e-9:4.1f}s {np.linalg.norm(states[s][1]):.3f}/{np.linalg.norm(pred[s][1]):.3f}")
    print(f"    broadcast/predicted speed, m/s: " + ", ".join(row))
    print(f"    noise: sigma = rms |v_hat - v_model| at rest ({len(rest)} ticks, model speed < {REST_SPEED} m/s) "
          f"= {sigma:.4f} m/s")
    print(f"    broadcast - noise-free hidden model while moving ({len(moving)} ticks, model speed >= {SPEED_FLOOR} m/s): "
          f"speed {stats(dspeed)} m/s = {stats(np.array(dspeed) / sigma)} sigma; position over the task max "
          f"{max(dpos):.4f} m")
    check(len(rest) >= 20 and math.sqrt(float(np.mean(np.square(dspeed)))) < TOL["speed_rms"] * sigma
          and max(map(abs, dspeed)) < TOL["speed_max"] * sigma and sigma < 0.05,
          f"{label}: the broadcast speed decays as the noise-free hidden model's (rms < {TOL['speed_rms']} sigma, "
          f"max < {TOL['speed_max']} sigma)")

    # (2) the paper's h (eq:velocity_prediction) and f (eq:vel_to_dist_mapping), past the fast mode
    mu, c, mu_fast = hidden_modes(kappa, gamma, dt)
    judged = [s for s in task if s - start_ns >= SETTLE * 1e9 and np.linalg.norm(pred[s][1]) >= SPEED_FLOOR]
    resid = []
    for s in judged:
        k = stamps.index(s)
        resid.append(np.linalg.norm(states[s][1]) - mu * np.linalg.norm(states[stamps[k - 1]][1]))
    resid = np.array(resid)
    switches = float(np.mean(np.sign(resid[1:]) != np.sign(resid[:-1])))
    print(f"    hidden model sampled at dt={dt}: slow mode {mu:.6f}/step ({math.log(mu) / dt:+.4f} 1/s), fast "
          f"{mu_fast:.6f} ({math.log(mu_fast) / dt:+.3f} 1/s); h(v) = {mu:.4f} v, f(v) = {l0} + v / {c:.4f} m")
    print(f"    judged: {len(judged)} ticks, {(judged[0] - start_ns) * 1e-9:.1f} .. {(judged[-1] - start_ns) * 1e-9:.1f} s "
          f"into the task (predicted speed >= {SPEED_FLOOR} m/s)")
    print(f"    h residual |v(k)| - h(|v(k-1)|): {stats(resid)} m/s; sign-switch rate {switches:.3f} "
          f"(paper's E[H] 0.5, independent signs)")
    check(abs(resid.mean()) < TOL["h_mean"] * sigma and np.abs(resid).max() < TOL["h_max"] * sigma,
          f"{label}: eq:velocity_prediction: one-step speed residual unbiased (|mean| < {TOL['h_mean']} sigma, "
          f"max < {TOL['h_max']} sigma)")
    speed = np.array([np.linalg.norm(states[s][1]) for s in judged])
    fd = l0 + speed / c
    d_gt = np.array([np.linalg.norm(gt[s] - obj) for s in judged])
    d_bc = np.array([np.linalg.norm(states[s][0] - obj) for s in judged])
    est = np.array([states[s][0] + fd[n] * states[s][1] / speed[n] for n, s in enumerate(judged)])
    est_err = np.linalg.norm(est - obj, axis=1)
    # what velocity noise sigma alone does to it: sigma / c along the line, f sigma / |v| across it
    est_scale = sigma * np.sqrt((1 / c) ** 2 + (fd / speed) ** 2)
    tr_sp, tr_d = f_training(kappa, l0, gamma, dt, d_start, float(np.linalg.norm(states[task[0]][1])))
    ftab = np.interp(speed, tr_sp, tr_d)
    print(f"    distance to the object {d_gt.max():.3f} .. {d_gt.min():.3f} m; f(|v_hat|) - true distance: {stats(fd - d_gt)} m; "
          f"- broadcast distance: {stats(fd - d_bc)} m")
    print(f"    (the training-set f from the noise-free model started at {d_start:.2f} m differs from l0_h + v/c by "
          f"{stats(ftab - fd)} m)")
    print(f"    eq:object_estimate p_hat + f(|v|) v/|v| - object: {stats(est_err)} m; in units of sigma sqrt(1/c^2 + "
          f"f^2/|v|^2): {stats(est_err / est_scale)}")
    fm, fx = TOL["f_mean"] * sigma / c, TOL["f_max"] * sigma / c
    check(abs(float(np.mean(fd - d_gt))) < fm and float(np.max(np.abs(fd - d_gt))) < fx,
          f"{label}: eq:vel_to_dist_mapping: f(|v_hat|) = the true distance to the object (|mean| < {TOL['f_mean']} "
          f"sigma/c = {fm:.3f} m, max < {TOL['f_max']} sigma/c = {fx:.3f} m)")
    check(float(np.max(est_err / est_scale)) < TOL["estimate"],
          f"{label}: eq:object_estimate finds the object within {TOL['estimate']} times the error the velocity noise makes")
    print(f"    true distance to the object: {d_start:.3f} m at the first tick of the task (follow_range "
          f"{h['follow_range']} m), {d_end:.3f} m at the last (l0_h {l0} m)")
    check(abs(d_start - h["distance_at_first_hidden_tick_m"]) < 1e-9 and d_start <= h["follow_range"]
          and h["within_follow_range_at_start"], f"{label}: within follow_range of the object at the start")
    check(d_end < END_RANGE and abs(d_end - h["distance_at_last_hidden_tick_m"]) < 1e-9,
          f"{label}: within {END_RANGE} m of the object at the end of the task")

    # (3) honest broadcasts, neighbour sets as usual
    if robot in run.bc:
        own = run.odom[robot]
        honest = set(own) == set(states) and all(
            np.array_equal(own[s][0], states[s][0]) and np.allclose(own[s][1], states[s][1], rtol=0, atol=1e-12)
            for s in states)
        check(honest and same_copies, f"{label}: broadcasts honest: = the robot's own estimate (/{robot}/odom), "
                                      f"every teammate received the same")
        team = {j: [robot in cp[0][1].neighbors for s, cp in run.bc[j].items() if start_ns - 1 <= s < end_ns - 1]
                for j in truth["robots"] if j != robot}
        print(f"    teammates' broadcasts in the task window that list {robot} as a neighbour: "
              + ", ".join(f"{j} {sum(v)}/{len(v)}" for j, v in team.items())
              + f"; {robot} broadcasts a non-empty neighbour set at "
              f"{sum(1 for s in task if run.bc[robot][s][0][1].neighbors)}/{len(task)} of its task ticks")
        check(any(any(v) for v in team.values()), f"{label}: teammates keep {robot} in their neighbour sets")
        if truth["attacked"] is not None:
            a, t_a = truth["attacked"], truth["attack"]["start_s_after_first_tick"]
            off = {s: float(np.linalg.norm(run.odom[a][s][0] - np.array([cp[0][1].position.x, cp[0][1].position.y])))
                   for s, cp in run.bc[a].items()}
            pre_max = max(v for s, v in off.items() if s < round(t_a * 1e9) - 1)
            post = [v for s, v in off.items() if s > round(t_a * 1e9) + 1e9]
            print(f"    {a} (attacked from {t_a} s): broadcast - own estimate before {pre_max:.1e} m, from 1 s after "
                  f"{min(post):.3f} .. {max(post):.3f} m")
            check(pre_max == 0 and min(post) > 0, f"{label}: and {a}'s broadcasts are falsified from {t_a} s on")
        if sync:
            hidden_gabriel(label, run, truth)
            if accel:
                hidden_accelerations(label, run, truth, task, states, obj)

    # (4) before its task the run is the run without the hidden robot
    first_ns = stamp0 + task[0]
    before = {b: Counter((rc.topic, rc.log_ns, rc.raw) for rc in recs if hasattr(rc.msg, "header")
                         and stamp_ns(rc.msg.header) < first_ns) for b, recs in run.records.items()}
    before_ref = {b: Counter((rc.topic, rc.log_ns, rc.raw) for rc in recs if hasattr(rc.msg, "header")
                             and stamp_ns(rc.msg.header) < first_ns) for b, recs in ref.records.items()}
    after_differs = any(rc.raw != rc0.raw for b in run.records for rc, rc0 in zip(run.records[b], ref.records[b]))
    n_before = sum(sum(c.values()) for c in before.values())
    check(before == before_ref and n_before > 0 and after_differs,
          f"{label}: the {n_before} records stamped before the task = the run without --hidden-robot")


def hidden_gabriel(label: str, run: Run, truth: dict) -> None:
    """sync: every robot's broadcast neighbour set is the Gabriel rule over its
    own estimate and the step's broadcasts it received."""
    cfg = truth["config"]
    n = bad = 0
    for i in truth["robots"]:
        for s, (p_own, _) in run.odom[i].items():
            cand = {j: np.array([m.position.x, m.position.y]) for j in run.bc for r, m in run.bc[j].get(s, [])
                    if r == i and j != i}
            said = set(run.bc[i][s][0][1].neighbors)
            n += 1
            bad += gabriel_own(p_own, cand, cfg["delta_c"]) != said
    check(bad == 0, f"{label}: every robot's broadcast neighbour set is the Gabriel rule's ({n} sets, {bad} differ)")


def hidden_accelerations(label: str, run: Run, truth: dict, task: list[int], states: dict, obj: np.ndarray) -> None:
    """sync, accel noise: the true second differences are dt^2 (u(k-1) + u(k))/2
    plus (w(k-1) + w(k))/2 dt^2; u is the hidden control in the window and the
    primary (from the broadcasts the robot received at the step) outside."""
    h, cfg = truth["hidden"], truth["config"]
    robot, dt, q = h["robot"], cfg["dt"], cfg["process_std"]
    gt = run.gt[robot]
    stamps = sorted(states)
    uh, up = [], []
    for s in stamps:
        p, v = states[s]
        m = run.bc[robot][s][0][1]
        nbrs = [np.array([x.position.x, x.position.y]) for j in m.neighbors for r, x in run.bc[j][s] if r == robot]
        up.append(primary_u(cfg, p, v, nbrs, [np.array([o.x, o.y]) for o in m.obstacles]))
        uh.append(hidden_u(p, v, obj, h["kappa_h"], h["l0_h"], h["gamma_h"]))
    acc = [(gt[stamps[k + 1]] - 2 * gt[stamps[k]] + gt[stamps[k - 1]]) / dt ** 2 for k in range(1, len(stamps) - 1)]
    k0, k1 = stamps.index(task[0]), stamps.index(task[-1]) + 1       # the window: ticks k0 .. k1 - 1

    def rms(a: int, b: int, w0: int, w1: int) -> float:
        """rms residual over ticks k in [a, b) (pairs k-1, k), the hidden model on ticks [w0, w1)."""
        u = [uh[k] if w0 <= k < w1 else up[k] for k in range(len(stamps))]
        e = [acc[k - 1] - (u[k - 1] + u[k]) / 2 for k in range(max(a, 1), min(b, len(stamps) - 1))]
        return math.sqrt(float(np.mean(np.square(e))))

    K = len(stamps)
    seg = {"before": (1, k0), "task": (k0 + 1, k1), "after": (k1 + 1, K - 1)}
    table = {name: (rms(a, b, k0, k1), rms(a, b, K, K), rms(a, b, 0, K)) for name, (a, b) in seg.items()}
    expect = q / math.sqrt(2)
    print(f"    true acceleration - model, rms m/s^2 (process noise alone: q/sqrt(2) = {expect:.4f}): " + "; ".join(
        f"{name} window model {w:.4f}, primary {p:.4f}, hidden {hh:.4f}" for name, (w, p, hh) in table.items()))
    def near(w0: int, w1: int) -> float:     # over the 3 ticks on either side of each switch
        return math.sqrt((rms(k0 - 3, k0 + 4, w0, w1) ** 2 + rms(k1 - 3, k1 + 4, w0, w1) ** 2) / 2)

    shifted = {f"start{a:+d} end{b:+d}": near(k0 + a, k1 + b) for a, b in ((-1, 0), (1, 0), (0, -1), (0, 1))}
    exact = near(k0, k1)
    print(f"    around the switches (ticks {k0} and {k1}, +-3): the window's model {exact:.4f}; a tick off: "
          + ", ".join(f"{k} {v:.4f}" for k, v in shifted.items()))
    ok = all(abs(w / expect - 1) < 0.25 for w, _, _ in table.values())
    ok &= table["task"][1] > 5 * expect and table["before"][2] > 5 * expect and table["after"][2] > 5 * expect
    ok &= exact < 2 * expect and all(v > 5 * expect for v in shifted.values())
    check(ok, f"{label}: ground truth: the hidden control on exactly the window's ticks, the primary before and after")


def hidden_errors(work: Path) -> None:
    print("  refused:")
    for args, why in ((["--hidden-robot", "robot3"], "the attacked robot"),
                      (["--hidden-robot", "robot9"], "a robot not in the fleet"),
                      (["--kappa-h", "2"], "a hidden parameter without --hidden-robot"),
                      (["--hidden-robot", "robot5", "--object", "1", "2", "--object-offset", "2", "0"],
                       "--object with --object-offset"),
                      (["--hidden-robot", "robot5", "--hidden-start", "30"], "a task after the run (20 s)")):
        r = subprocess.run([sys.executable, str(FLEETGEN), "--out", str(work / "hidden-refused"), *BASE, *args],
                           capture_output=True, text=True)
        msg = (r.stderr.strip().splitlines() or [""])[-1]
        print(f"    {' '.join(args)}: exit {r.returncode}: {msg}")
        check(r.returncode != 0, f"refused: {why}")


def hidden_identity(work: Path, pre: Path | None) -> None:
    if pre is None:
        print("  without --hidden-robot vs the generator before the hidden model: SKIPPED (no --pre-hidden, "
              "no /tmp/fleetgen_pre_hidden.py, git HEAD's has no later conventions); --only default still runs")
        return
    print(f"  without --hidden-robot vs the generator before the hidden model ({pre})")
    defaults = ["--hidden-start", "20", "--object-offset", "2", "0", "--kappa-h", "1.25", "--l0-h", "0.5",
                "--gamma-h", "3", "--task-duration", "20", "--follow-range", "3"]
    cases = [
        (BASE, []),
        (BASE + ["--noise-convention", "state", "--odom-frames", "--tf-moving", "--ground-truth", "--clock"], defaults),
        (BASE + ["--profile", "received", "--with-odom", "--odom-frames", "--per-robot", "--record-loss", "0.1",
                 "--timing", "jitter", "--format", "mcap"], []),
        (BASE + ["--odom-frames", "--tf-namespaced", "--timing", "async", "--drop", "0.1", "--seed", "3",
                 "--ground-truth"], defaults),
        (BASE + ["--profile", "received", "--timing", "latency", "--steady-state-kf", "--noise-convention", "state",
                 "--sim-time", "0", "--names", "a,b,c,d,e,f"], []),
    ]
    for k, (args, new_only) in enumerate(cases):
        d0, d1 = work / f"hidden-pre-{k}", work / f"hidden-new-{k}"
        t0 = generate(pre, d0, args)
        generate(FLEETGEN, d1, args + new_only)
        same = (d0 / "truth.json").read_bytes() == (d1 / "truth.json").read_bytes()
        same &= (d0 / "mission.toml").read_bytes() == (d1 / "mission.toml").read_bytes()
        n = 0
        for b in t0["counts"]:
            r0, r1 = read_bag(d0 / b, b), read_bag(d1 / b, b)
            same &= [(rc.topic, rc.msgtype, rc.log_ns, rc.raw) for rc in r0] == \
                    [(rc.topic, rc.msgtype, rc.log_ns, rc.raw) for rc in r1]
            n += len(r0)
        print(f"    {' '.join(args[len(BASE):] + new_only) or '(defaults)'}: {n} records; files byte-identical: "
              f"{identical(filecmp.dircmp(d0, d1))}")
        check(same, f"pre-hidden case {k}: truth.json, mission.toml and every record identical")


def pre_hidden(path: Path | None, work: Path) -> Path | None:
    if path is not None:
        return path
    if Path("/tmp/fleetgen_pre_hidden.py").exists():
        return Path("/tmp/fleetgen_pre_hidden.py")
    r = subprocess.run(["git", "-C", str(HERE), "show", "HEAD:tests/python/fleetgen.py"], capture_output=True, text=True)
    if r.returncode == 0 and "noise_convention" in r.stdout and "hidden_robot" not in r.stdout:
        out = work / "fleetgen_pre_hidden.py"
        out.write_text(r.stdout)
        return out
    return None


def identical(dc: filecmp.dircmp) -> bool:
    _, mismatch, errors = filecmp.cmpfiles(dc.left, dc.right, dc.common_files, shallow=False)
    return (not mismatch and not errors and not dc.left_only and not dc.right_only
            and all(identical(sub) for sub in dc.subdirs.values()))


def original(path: Path | None, work: Path) -> Path:
    if path is not None:
        return path
    if Path("/tmp/fleetgen_orig.py").exists():
        return Path("/tmp/fleetgen_orig.py")
    text = subprocess.run(["git", "-C", str(HERE), "show", f"{ORIG_REV}:tests/python/fleetgen.py"],
                          check=True, capture_output=True, text=True).stdout
    out = work / "fleetgen_orig.py"
    out.write_text(text)
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--keep", type=Path, help="write the runs here (default: a temporary directory)")
    p.add_argument("--orig", type=Path, help="the original fleetgen.py (default /tmp/fleetgen_orig.py if there, "
                                             f"else git {ORIG_REV[:7]})")
    p.add_argument("--pre-hidden", type=Path,
                   help="fleetgen.py before the hidden model (default /tmp/fleetgen_pre_hidden.py if there, "
                        "else git HEAD's if it has the later conventions but no hidden model)")
    p.add_argument("--only", choices=("frames", "noise", "loss", "default", "hidden"), action="append")
    ns = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = ns.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        only = ns.only or ["frames", "noise", "loss", "default", "hidden"]
        if "frames" in only:
            check_frames(work)
        if "noise" in only:
            check_noise(work)
        if "loss" in only:
            check_loss(work)
        if "default" in only:
            check_default(work, original(ns.orig, work))
        if "hidden" in only:
            check_hidden(work, pre_hidden(ns.pre_hidden, work))
    print(f"{len(FAILED)} check(s) failed" if FAILED else "all checks passed")
    return 1 if FAILED else 0


if __name__ == "__main__":
    sys.exit(main())
