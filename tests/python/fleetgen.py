#!/usr/bin/env python3
"""fleetgen: an independent generator of multi-robot fleet logs.

Written from Bonczek & Bezzo's paper (section II: eq:vehicle_dynamical_model,
eq:spring_force, eq:neighbor_set, eq:output_vector, eq:spoofed_information)
and meshwatch's published log schema (README.md, "The log schema") only, by
someone who did not read meshwatch's simulator: it shares no code and no
conventions with it. The tests in tests/it/independent.rs run it.

Model, per robot and axis (x, y independent, the same model):
    x(k+1) = A x(k) + B (u(k) + w(k)),  A = [[1, dt], [0, 1]],  B = [dt^2/2, dt]
    w ~ N(0, process_std^2)   (an acceleration disturbance held over the step)
    y(k)   = p(k) + N(0, measurement_std^2)
Each robot runs a standard (time-varying) Kalman filter on that model, started
from a prior covariance (or with the steady-state gain, --steady-state-kf),
and broadcasts its posterior estimate x_hat(k) together with the neighbour set
it used for its control at that tick.

Control (eq:spring_force) from the robot's OWN estimate and its teammates'
BROADCAST estimates:
    u_i = sum_{j in S_i} kappa_v (l_ij - l0_v) d_ij
        + sum_{o within delta_r} kappa_o max(0, l0_o - l_io) d_oi   (repel only)
        + kappa_g l_ig d_ig - gamma_v v_hat_i
S_i: Gabriel rule (eq:neighbor_set) over the teammates within delta_c whose
broadcasts i holds: j in S_i iff no third teammate h in range lies strictly
inside the circle of diameter ij, i.e. (p_i - p_h).(p_j - p_h) >= 0 for all h.
No robot runs a detector: R_i is empty for every i.

Attack (eq:spoofed_information): a man in the middle changes what every other
robot receives of the attacked robot from t0 on: position + rate (t - t0) d,
velocity + rate d (kinematically consistent), or a constant position offset
(--attack-offset). The attacked robot's own control uses its true estimate.

Timing conventions (--timing):
  sync     every robot stamps step k at t0 + k dt; all robots update their
           filters and broadcast, then every control at step k uses the
           teammates' broadcasts of step k (the paper).
  async    robot j (0-based) ticks at k dt + j dt/N; at its tick it uses each
           teammate's latest broadcast stamped before its tick.
  latency  stamps coincide; the control at step k uses the teammates'
           broadcasts of step k - L (--latency-steps, default 1).
  jitter   phases 0, every tick time jittered uniformly by +-jitter_ms (fresh
           per tick); the control uses each teammate's latest broadcast
           stamped before its own tick.
--drop P loses each (sender, receiver) broadcast with probability P; the
receiver's control then uses the latest eligible broadcast it did receive.

Use as a CLI (python fleetgen.py --help) or import: fleetgen.generate(cfg).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# --------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------

TIMINGS = ("sync", "async", "latency", "jitter")
PROFILES = ("odometry", "received")


@dataclass
class Config:
    # fleet and model
    robots: int = 6
    names: list[str] | None = None          # default robot1..robotN
    dt: float = 0.1
    duration: float = 60.0
    process_std: float = 0.02               # m/s^2, acceleration noise per axis
    measurement_std: float = 0.02           # m, position measurement noise per axis
    kappa_v: float = 0.6
    l0_v: float = 1.5
    kappa_g: float = 0.025
    gamma_v: float = 1.0
    delta_c: float = 4.0
    delta_r: float = 1.5
    kappa_o: float = 2.0
    l0_o: float = 1.0
    goal: tuple[float, float] = (20.0, 8.0)
    obstacles: list[tuple[float, float]] = field(default_factory=list)
    spacing: float = 1.4                    # m, start lattice spacing
    start_jitter: float = 0.1               # m, uniform +- per coordinate
    start: tuple[float, float] = (0.0, 0.0)
    # Kalman filter
    steady_state_kf: bool = False
    prior_pos_std: float | None = None      # default: measurement_std
    prior_vel_std: float = 0.1              # m/s
    # attack
    attack: bool = True
    attack_robot: str = "robot3"
    attack_start: float = 30.0              # s after the first tick
    attack_rate: float = 0.05               # m/s (drift) ; velocity offset too
    attack_offset: float | None = None      # m: constant position offset instead
    attack_dir_deg: float = 90.0            # direction d, degrees from +x
    # timing
    timing: str = "sync"
    latency_steps: int = 1
    latency_where: str = "control"          # control | network (receive time)
    jitter_ms: float = 5.0
    jitter_filter_dt: str = "measured"      # measured | nominal
    rx_rule: str = "stamp"                  # stamp | arrival (async/jitter)
    drop: float = 0.0
    rx_delay_ms: tuple[float, float] = (2.0, 6.0)   # received profile log delay
    odom_delay_ms: float = 2.0
    gt_delay_ms: float = 1.0
    # recording
    profile: str = "odometry"
    with_odom: bool = False
    ground_truth: bool = False
    fmt: str = "sqlite3"                    # sqlite3 | mcap
    bag_version: int = 9
    sim_time: float | None = None           # header stamps on a sim clock from T0
    wall_start: float = 1_780_000_000.0     # s, wall clock of the first tick
    clock: bool = False
    per_robot: bool = False
    seed: int = 1
    heading_min_speed: float = 0.005        # m/s: keep the last heading below it

    def robot_names(self) -> list[str]:
        if self.names:
            if len(self.names) != self.robots:
                raise ValueError("--names must give one name per robot")
            return list(self.names)
        return [f"robot{i + 1}" for i in range(self.robots)]

    def validate(self) -> None:
        if self.timing not in TIMINGS:
            raise ValueError(f"timing must be one of {TIMINGS}")
        if self.profile not in PROFILES:
            raise ValueError(f"profile must be one of {PROFILES}")
        if self.fmt not in ("sqlite3", "mcap"):
            raise ValueError("format must be sqlite3 or mcap")
        if not 0.0 <= self.drop < 1.0:
            raise ValueError("drop must lie in [0, 1)")
        if self.robots < 2:
            raise ValueError("need at least 2 robots")
        if self.attack and self.attack_robot not in self.robot_names():
            raise ValueError(f"attack robot {self.attack_robot} is not in the fleet")
        if self.timing == "jitter" and self.jitter_ms * 2e-3 >= self.dt:
            raise ValueError("jitter too large for dt")
        if self.latency_steps < 0:
            raise ValueError("latency steps must be >= 0")


# --------------------------------------------------------------------------
# Model pieces
# --------------------------------------------------------------------------

def ab(dt: float) -> tuple[np.ndarray, np.ndarray]:
    return np.array([[1.0, dt], [0.0, 1.0]]), np.array([dt * dt / 2.0, dt])


def steady_state_kf(dt: float, q_std: float, r_std: float) -> tuple[np.ndarray, np.ndarray]:
    """Posterior covariance and gain of the steady-state filter (iterated Riccati)."""
    A, B = ab(dt)
    Q = np.outer(B, B) * q_std ** 2
    R = r_std ** 2
    P = np.diag([r_std ** 2, 1.0])
    for _ in range(200000):
        Pm = A @ P @ A.T + Q
        K = Pm[:, 0] / (Pm[0, 0] + R)
        Pn = Pm - np.outer(K, Pm[0, :])
        if np.max(np.abs(Pn - P)) < 1e-18:
            P = Pn
            break
        P = Pn
    Pm = A @ P @ A.T + Q
    K = Pm[:, 0] / (Pm[0, 0] + R)
    return P, K


class Kalman:
    """Standard Kalman filter for [px, py, vx, vy] with position measurements;
    the two axes share the model, hence the covariance."""

    def __init__(self, cfg: Config, y0: np.ndarray):
        self.q = cfg.process_std
        self.r = cfg.measurement_std
        self.steady = cfg.steady_state_kf
        self.x = np.array([y0[0], y0[1], 0.0, 0.0])
        if self.steady:
            self.P, self.Kss = steady_state_kf(cfg.dt, self.q, self.r)
        else:
            ps = cfg.prior_pos_std if cfg.prior_pos_std is not None else self.r
            # The first measurement is folded into a prior centred on it.
            self.P = np.diag([ps ** 2, cfg.prior_vel_std ** 2])
        self.gain_history: list[float] = []

    def step(self, u: np.ndarray, y: np.ndarray, dt: float) -> None:
        A, B = ab(dt)
        Q = np.outer(B, B) * self.q ** 2
        for ax in (0, 1):
            s = np.array([self.x[ax], self.x[2 + ax]])
            sm = A @ s + B * u[ax]
            if self.steady:
                K = self.Kss
            else:
                K = None
            if K is None:
                Pm = A @ self.P @ A.T + Q
                K = Pm[:, 0] / (Pm[0, 0] + self.r ** 2)
            sp = sm + K * (y[ax] - sm[0])
            self.x[ax], self.x[2 + ax] = sp
        if not self.steady:
            Pm = A @ self.P @ A.T + Q
            K = Pm[:, 0] / (Pm[0, 0] + self.r ** 2)
            self.P = Pm - np.outer(K, Pm[0, :])
            self.gain_history.append(float(K[0]))


def gabriel(i_pos: np.ndarray, cand: dict[int, np.ndarray], delta_c: float) -> list[int]:
    """eq:neighbor_set: teammates in range with no third in-range teammate
    strictly inside the circle of diameter ij."""
    inr = {j: p for j, p in cand.items() if np.linalg.norm(p - i_pos) <= delta_c}
    out = []
    for j, pj in inr.items():
        ok = True
        for h, ph in inr.items():
            if h == j:
                continue
            if float(np.dot(i_pos - ph, pj - ph)) < 0.0:   # angle ihj > pi/2
                ok = False
                break
        if ok:
            out.append(j)
    return sorted(out)


def control(cfg: Config, p: np.ndarray, v: np.ndarray, nbr_pos: dict[int, np.ndarray],
            obstacles: list[np.ndarray]) -> np.ndarray:
    u = np.zeros(2)
    for pj in nbr_pos.values():
        d = pj - p
        l = float(np.linalg.norm(d))
        if l > 1e-9:
            u += cfg.kappa_v * (l - cfg.l0_v) * d / l
    for po in obstacles:
        d = p - po
        l = float(np.linalg.norm(d))
        if l <= cfg.delta_r and l > 1e-9:
            u += cfg.kappa_o * max(0.0, cfg.l0_o - l) * d / l
    g = np.asarray(cfg.goal, dtype=float)
    u += cfg.kappa_g * (g - p)          # kappa_g * l_ig * d_ig
    u -= cfg.gamma_v * v
    return u


def start_positions(cfg: Config, rng: np.random.Generator) -> np.ndarray:
    """A connected cluster on a triangular lattice, jittered."""
    pts = []
    rows = int(math.ceil(math.sqrt(cfg.robots))) + 2
    for r in range(-rows, rows + 1):
        for c in range(-rows, rows + 1):
            x = cfg.spacing * (c + 0.5 * (r % 2))
            y = cfg.spacing * r * math.sqrt(3) / 2
            pts.append((x * x + y * y, x, y))
    pts.sort()
    base = np.array([[x, y] for _, x, y in pts[: cfg.robots]])
    base -= base.mean(axis=0)
    base += np.asarray(cfg.start)
    return base + rng.uniform(-cfg.start_jitter, cfg.start_jitter, base.shape)


# --------------------------------------------------------------------------
# Simulation
# --------------------------------------------------------------------------

@dataclass
class Tick:
    robot: int
    n: int
    t: float                 # s, relative to the first nominal tick
    x_true: np.ndarray       # true state at the tick [px, py, vx, vy]
    x_hat: np.ndarray        # the robot's own estimate (posterior)
    x_bc: np.ndarray         # what the others received (falsified if attacked)
    neighbors: list[int]     # S_i used for u at this tick
    used: dict[int, int]     # teammate -> n of the broadcast used
    u: np.ndarray
    obstacles: list[np.ndarray]
    rx: dict[int, float | None] = field(default_factory=dict)  # receiver -> arrival (s) or None (dropped)


def falsify(cfg: Config, names: list[str], i: int, t: float, x: np.ndarray) -> np.ndarray:
    if not cfg.attack or names[i] != cfg.attack_robot or t < cfg.attack_start - 1e-9:
        return x.copy()
    d = np.array([math.cos(math.radians(cfg.attack_dir_deg)), math.sin(math.radians(cfg.attack_dir_deg))])
    y = x.copy()
    if cfg.attack_offset is not None:
        y[0:2] += cfg.attack_offset * d
    else:
        y[0:2] += cfg.attack_rate * (t - cfg.attack_start) * d
        y[2:4] += cfg.attack_rate * d
    return y


def simulate(cfg: Config) -> dict:
    cfg.validate()
    names = cfg.robot_names()
    N = cfg.robots
    ss = np.random.SeedSequence(cfg.seed)
    kids = ss.spawn(8)
    rng_start = np.random.default_rng(kids[0])
    rng_w = [np.random.default_rng(s) for s in kids[1].spawn(N)]
    rng_y = [np.random.default_rng(s) for s in kids[2].spawn(N)]
    rng_drop = np.random.default_rng(kids[3])
    rng_jit = np.random.default_rng(kids[4])
    rng_lat = np.random.default_rng(kids[5])

    steps = int(round(cfg.duration / cfg.dt))
    obstacles = [np.asarray(o, dtype=float) for o in cfg.obstacles]

    # tick times (relative seconds)
    times = np.zeros((N, steps))
    for i in range(N):
        for n in range(steps):
            t = n * cfg.dt
            if cfg.timing == "async":
                t += i * cfg.dt / N
            elif cfg.timing == "jitter":
                t += rng_jit.uniform(-cfg.jitter_ms, cfg.jitter_ms) * 1e-3
            times[i, n] = t
    if cfg.timing == "jitter":
        times -= times.min()          # the first tick of the log at 0

    p0 = start_positions(cfg, rng_start)
    x_true = np.zeros((N, 4))
    x_true[:, 0:2] = p0
    kfs: list[Kalman | None] = [None] * N
    last_u = np.zeros((N, 2))
    ticks: list[list[Tick]] = [[] for _ in range(N)]

    def receive(tk: Tick) -> None:
        """Decide, for every receiver, whether and when the broadcast arrives."""
        for r in range(N):
            if r == tk.robot:
                continue
            if cfg.drop > 0 and rng_drop.random() < cfg.drop:
                tk.rx[r] = None
                continue
            lo, hi = cfg.rx_delay_ms
            d = rng_lat.uniform(lo, hi) * 1e-3
            if cfg.timing == "latency" and cfg.latency_where == "network" and cfg.latency_steps > 0:
                d += cfg.latency_steps * cfg.dt - hi * 1e-3 - 1e-3
            tk.rx[r] = tk.t + d

    def physics_and_filter(i: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Advance robot i's true state to tick n and run its filter."""
        if n > 0:
            dt_true = times[i, n] - times[i, n - 1]
            A, B = ab(dt_true)
            w = rng_w[i].normal(0.0, cfg.process_std, 2)
            for ax in (0, 1):
                s = np.array([x_true[i, ax], x_true[i, 2 + ax]])
                s = A @ s + B * (last_u[i, ax] + w[ax])
                x_true[i, ax], x_true[i, 2 + ax] = s
        y = x_true[i, 0:2] + rng_y[i].normal(0.0, cfg.measurement_std, 2)
        if n == 0:
            kfs[i] = Kalman(cfg, y)
        else:
            dt_f = cfg.dt
            if cfg.timing == "jitter" and cfg.jitter_filter_dt == "measured":
                dt_f = times[i, n] - times[i, n - 1]
            kfs[i].step(last_u[i], y, dt_f)
        xh = kfs[i].x.copy()
        return x_true[i].copy(), xh

    def eligible(i: int, n: int, j: int) -> Tick | None:
        """Latest broadcast of j that i may use at its tick n."""
        hist = ticks[j]
        t_i = times[i, n]
        for tk in reversed(hist):
            if tk.rx.get(i) is None:
                continue
            if cfg.timing == "sync":
                if tk.n <= n:
                    return tk
            elif cfg.timing == "latency":
                if tk.n <= n - cfg.latency_steps:
                    return tk
            else:   # async, jitter
                if cfg.rx_rule == "arrival":
                    if tk.rx[i] <= t_i + 1e-12:
                        return tk
                elif tk.t < t_i - 1e-12:
                    return tk
        return None

    def decide(i: int, n: int, xh: np.ndarray) -> tuple[np.ndarray, list[int], dict[int, int], list[np.ndarray]]:
        cand_pos: dict[int, np.ndarray] = {}
        used: dict[int, int] = {}
        for j in range(N):
            if j == i:
                continue
            tk = eligible(i, n, j)
            if tk is not None:
                cand_pos[j] = tk.x_bc[0:2]
                used[j] = tk.n
        S = gabriel(xh[0:2], cand_pos, cfg.delta_c)
        obs = [o for o in obstacles if np.linalg.norm(o - xh[0:2]) <= cfg.delta_r]
        u = control(cfg, xh[0:2], xh[2:4], {j: cand_pos[j] for j in S}, obs)
        return u, S, {j: used[j] for j in S}, obs

    if cfg.timing in ("sync", "latency"):
        for n in range(steps):
            new = []
            for i in range(N):
                xt, xh = physics_and_filter(i, n)
                tk = Tick(i, n, times[i, n], xt, xh, falsify(cfg, names, i, times[i, n], xh),
                          [], {}, np.zeros(2), [])
                receive(tk)
                ticks[i].append(tk)
                new.append(tk)
            for i, tk in enumerate(new):
                u, S, used, obs = decide(i, n, tk.x_hat)
                tk.u, tk.neighbors, tk.used, tk.obstacles = u, S, used, obs
                last_u[i] = u
    else:
        order = sorted(((times[i, n], i, n) for i in range(N) for n in range(steps)))
        for t, i, n in order:
            xt, xh = physics_and_filter(i, n)
            tk = Tick(i, n, t, xt, xh, falsify(cfg, names, i, t, xh), [], {}, np.zeros(2), [])
            u, S, used, obs = decide(i, n, xh)
            tk.u, tk.neighbors, tk.used, tk.obstacles = u, S, used, obs
            last_u[i] = u
            receive(tk)
            ticks[i].append(tk)

    return {"names": names, "ticks": ticks, "times": times, "steps": steps,
            "kf_gain_history": kfs[0].gain_history if kfs[0] else [],
            "start_positions": p0.tolist()}


# --------------------------------------------------------------------------
# Messages and recording
# --------------------------------------------------------------------------

BROADCAST_MSG = """\
# meshwatch_msgs/msg/Broadcast: one vehicle's broadcast as one vehicle received it (eq:spoofed_information)
std_msgs/Header header
string sender
string receiver
geometry_msgs/Point position
geometry_msgs/Vector3 velocity
geometry_msgs/Point[] obstacles
string[] neighbors
"""

STATUS_MSG = """\
# meshwatch_msgs/msg/Status: what one robot decided on board
std_msgs/Header header
string robot
string mode
string[] compromised
geometry_msgs/Point object_estimate
"""


def make_typestore():
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg
    ts = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    types.update(get_types_from_msg(BROADCAST_MSG, "meshwatch_msgs/msg/Broadcast"))
    types.update(get_types_from_msg(STATUS_MSG, "meshwatch_msgs/msg/Status"))
    ts.register(types)
    return ts


class Msgs:
    def __init__(self, ts):
        self.ts = ts
        T = ts.types
        self.Time = T["builtin_interfaces/msg/Time"]
        self.Header = T["std_msgs/msg/Header"]
        self.Point = T["geometry_msgs/msg/Point"]
        self.Vector3 = T["geometry_msgs/msg/Vector3"]
        self.Quaternion = T["geometry_msgs/msg/Quaternion"]
        self.Pose = T["geometry_msgs/msg/Pose"]
        self.PoseWC = T["geometry_msgs/msg/PoseWithCovariance"]
        self.Twist = T["geometry_msgs/msg/Twist"]
        self.TwistWC = T["geometry_msgs/msg/TwistWithCovariance"]
        self.Odometry = T["nav_msgs/msg/Odometry"]
        self.PoseStamped = T["geometry_msgs/msg/PoseStamped"]
        self.Clock = T["rosgraph_msgs/msg/Clock"]
        self.Broadcast = T["meshwatch_msgs/msg/Broadcast"]

    def time(self, ns: int):
        return self.Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def header(self, ns: int, frame: str):
        return self.Header(stamp=self.time(ns), frame_id=frame)

    def quat_yaw(self, yaw: float):
        return self.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def odom(self, ns: int, x: np.ndarray, yaw: float, yaw_rate: float):
        c, s = math.cos(yaw), math.sin(yaw)
        vbx = c * x[2] + s * x[3]          # world -> body (REP 105: twist in child frame)
        vby = -s * x[2] + c * x[3]
        z36 = np.zeros(36, dtype=np.float64)
        return self.Odometry(
            header=self.header(ns, "map"),
            child_frame_id="base_footprint",
            pose=self.PoseWC(pose=self.Pose(position=self.Point(x=float(x[0]), y=float(x[1]), z=0.0),
                                            orientation=self.quat_yaw(yaw)), covariance=z36),
            twist=self.TwistWC(twist=self.Twist(linear=self.Vector3(x=vbx, y=vby, z=0.0),
                                                angular=self.Vector3(x=0.0, y=0.0, z=yaw_rate)),
                               covariance=z36.copy()),
        )

    def broadcast(self, ns: int, sender: str, receiver: str, x: np.ndarray, obstacles, neighbors):
        return self.Broadcast(
            header=self.header(ns, "map"), sender=sender, receiver=receiver,
            position=self.Point(x=float(x[0]), y=float(x[1]), z=0.0),
            velocity=self.Vector3(x=float(x[2]), y=float(x[3]), z=0.0),
            obstacles=[self.Point(x=float(o[0]), y=float(o[1]), z=0.0) for o in obstacles],
            neighbors=list(neighbors),
        )

    def pose(self, ns: int, x: np.ndarray, yaw: float):
        return self.PoseStamped(header=self.header(ns, "map"),
                                pose=self.Pose(position=self.Point(x=float(x[0]), y=float(x[1]), z=0.0),
                                               orientation=self.quat_yaw(yaw)))


def headings(states: list[np.ndarray], min_speed: float) -> list[float]:
    out, last = [], 0.0
    for x in states:
        if math.hypot(x[2], x[3]) > min_speed:
            last = math.atan2(x[3], x[2])
        out.append(last)
    return out


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def write_bags(cfg: Config, sim: dict, out: Path) -> dict:
    """Write the rosbag2 bag(s). Returns {bag_dir: {topic: count}}."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = make_typestore()
    M = Msgs(ts)
    names = sim["names"]
    ticks = sim["ticks"]
    N = len(names)
    stamp_base_ns = int(round((cfg.sim_time if cfg.sim_time is not None else cfg.wall_start) * 1e9))
    wall_base_ns = int(round(cfg.wall_start * 1e9))

    def s_ns(t: float) -> int:       # header stamp of relative time t
        return stamp_base_ns + int(round(t * 1e9))

    def w_ns(t: float) -> int:       # log (receive) time of relative time t
        return wall_base_ns + int(round(t * 1e9))

    # records: bag key -> list of (log_ns, topic, msgtype, msg)
    recs: dict[str, list] = {}

    def bag_of(robot: str | None) -> str:
        if not cfg.per_robot:
            return "bag"
        return robot if robot is not None else "ground_truth"

    def topic(robot: str, leaf: str) -> str:
        return f"/{leaf}" if cfg.per_robot else f"/{robot}/{leaf}"

    def add(bag: str, log_ns: int, tp: str, mt: str, msg) -> None:
        recs.setdefault(bag, []).append((log_ns, tp, mt, msg))

    for i, name in enumerate(names):
        tl = ticks[i]
        # odometry of what the others heard (odometry profile) or own estimate (--with-odom)
        if cfg.profile == "odometry" or cfg.with_odom:
            src = [tk.x_bc if cfg.profile == "odometry" else tk.x_hat for tk in tl]
            yaws = headings(src, cfg.heading_min_speed)
            for k, tk in enumerate(tl):
                rate = wrap(yaws[k] - yaws[k - 1]) / cfg.dt if k > 0 else 0.0
                add(bag_of(name), w_ns(tk.t + cfg.odom_delay_ms * 1e-3), topic(name, "odom"),
                    "nav_msgs/msg/Odometry", M.odom(s_ns(tk.t), src[k], yaws[k], rate))
        if cfg.ground_truth:
            yaws = headings([tk.x_true for tk in tl], cfg.heading_min_speed)
            for k, tk in enumerate(tl):
                add(bag_of(None), w_ns(tk.t + cfg.gt_delay_ms * 1e-3), f"/ground_truth/{name}/pose",
                    "geometry_msgs/msg/PoseStamped", M.pose(s_ns(tk.t), tk.x_true, yaws[k]))
    if cfg.profile == "received":
        for j, sender in enumerate(names):
            for tk in ticks[j]:
                for r, arr in tk.rx.items():
                    if arr is None:
                        continue
                    add(bag_of(names[r]), w_ns(arr), topic(names[r], "received"),
                        "meshwatch_msgs/msg/Broadcast",
                        M.broadcast(s_ns(tk.t), sender, names[r], tk.x_bc, tk.obstacles,
                                    [names[h] for h in tk.neighbors]))
    if cfg.clock:
        bags = list(recs.keys()) if cfg.per_robot else ["bag"]
        for k in range(sim["steps"]):
            t = k * cfg.dt
            for b in bags:
                add(b, w_ns(t), "/clock", "rosgraph_msgs/msg/Clock", M.Clock(clock=M.time(s_ns(t))))

    plugin = StoragePlugin.MCAP if cfg.fmt == "mcap" else StoragePlugin.SQLITE3
    counts: dict[str, dict[str, int]] = {}
    for b, rows in recs.items():
        path = out / b
        if path.exists():
            shutil.rmtree(path)
        rows.sort(key=lambda r: r[0])       # a recorder writes in arrival order
        counts[b] = {}
        with Writer(path, version=cfg.bag_version, storage_plugin=plugin) as w:
            conns = {}
            for _, tp, mt, _ in rows:
                if tp not in conns:
                    conns[tp] = w.add_connection(tp, mt, typestore=ts)
            for log_ns, tp, mt, msg in rows:
                w.write(conns[tp], log_ns, bytes(ts.serialize_cdr(msg, mt)))
                counts[b][tp] = counts[b].get(tp, 0) + 1
    return counts


def mission_toml(cfg: Config) -> str:
    """meshwatch's mission keys (analyze/src/mission.rs), units as documented there."""
    def f(v: float) -> str:
        return repr(float(v))
    obs = ", ".join(f"[{f(o[0])}, {f(o[1])}]" for o in cfg.obstacles)
    return f"""\
# Written by fleetgen.py (independent generator) for the run next to it.
[model]
dt = {f(cfg.dt)}            # s, control and broadcast period
kappa_v = {f(cfg.kappa_v)}       # 1/s^2
l0_v = {f(cfg.l0_v)}          # m
kappa_o = {f(cfg.kappa_o)}       # 1/s^2 (repel only, inside l0_o)
l0_o = {f(cfg.l0_o)}          # m
kappa_g = {f(cfg.kappa_g)}     # 1/s^2, force kappa_g * l_ig
gamma_v = {f(cfg.gamma_v)}       # 1/s
delta_c = {f(cfg.delta_c)}       # m
delta_r = {f(cfg.delta_r)}       # m
goal = [{f(cfg.goal[0])}, {f(cfg.goal[1])}]

[noise]
process_std = {f(cfg.process_std)}      # m/s^2
measurement_std = {f(cfg.measurement_std)}  # m

[detector]
tau = 3
ell = 100

[map]
obstacles = [{obs}]
"""


def truth(cfg: Config, sim: dict, counts: dict) -> dict:
    names = sim["names"]
    ticks = sim["ticks"]
    first_log = None
    # earliest log time across everything written, relative seconds
    cand = [cfg.odom_delay_ms * 1e-3 if (cfg.profile == "odometry" or cfg.with_odom) else None,
            cfg.gt_delay_ms * 1e-3 if cfg.ground_truth else None, 0.0 if cfg.clock else None]
    if cfg.profile == "received":
        arr = [a for tl in ticks for tk in tl for a in tk.rx.values() if a is not None]
        cand.append(min(arr) if arr else None)
    t_first = min(c for c in cand if c is not None)   # the first tick is at 0 in every timing
    # connectivity of the true control graph (the union of the S_i as undirected edges)
    steps = sim["steps"]
    disconnected = 0
    for n in range(steps):
        adj = {i: set() for i in range(len(names))}
        for i, tl in enumerate(ticks):
            if n < len(tl):
                for j in tl[n].neighbors:
                    adj[i].add(j)
                    adj[j].add(i)
        seen, stack = {0}, [0]
        while stack:
            a = stack.pop()
            for b in adj[a]:
                if b not in seen:
                    seen.add(b)
                    stack.append(b)
        if len(seen) != len(names):
            disconnected += 1
    cen0 = np.mean([tl[0].x_true[0:2] for tl in ticks], axis=0)
    cen1 = np.mean([tl[-1].x_true[0:2] for tl in ticks], axis=0)
    g = np.asarray(cfg.goal)
    drops = sum(1 for tl in ticks for tk in tl for a in tk.rx.values() if a is None)
    cfgd = dataclasses.asdict(cfg)
    return {
        "generator": "fleetgen.py (independent of meshwatch's simulator)",
        "robots": names,
        "attacked": cfg.attack_robot if cfg.attack else None,
        "attack": None if not cfg.attack else {
            "robot": cfg.attack_robot,
            "kind": "offset" if cfg.attack_offset is not None else "drift",
            "start_s_after_first_tick": cfg.attack_start,
            "start_s_after_first_message": cfg.attack_start - t_first,
            "start_stamp_s": (cfg.sim_time if cfg.sim_time is not None else cfg.wall_start) + cfg.attack_start,
            "start_log_time_s": cfg.wall_start + cfg.attack_start,
            "rate_m_per_s": cfg.attack_rate,
            "offset_m": cfg.attack_offset,
            "direction_deg": cfg.attack_dir_deg,
        },
        "convention": {
            "timing": cfg.timing, "profile": cfg.profile, "drop": cfg.drop,
            "latency_steps": cfg.latency_steps if cfg.timing == "latency" else None,
            "jitter_ms": cfg.jitter_ms if cfg.timing == "jitter" else None,
            "rx_rule": cfg.rx_rule if cfg.timing in ("async", "jitter") else None,
            "sim_time": cfg.sim_time, "per_robot": cfg.per_robot,
            "detectors_on_board": False, "compromised_sets": "empty for every robot",
        },
        "seed": cfg.seed,
        "first_message_s_after_first_tick": t_first,
        "counts": counts,
        "dropped_broadcasts": drops,
        "steps_with_disconnected_control_graph": disconnected,
        "centroid_start": cen0.tolist(), "centroid_end": cen1.tolist(),
        "goal_distance_start": float(np.linalg.norm(cen0 - g)),
        "goal_distance_end": float(np.linalg.norm(cen1 - g)),
        "config": cfgd,
    }


def generate(cfg: Config, out: str | Path) -> dict:
    """Simulate and write <out>/bag (or <out>/<robot>/ with --per-robot),
    <out>/mission.toml and <out>/truth.json. Returns the truth dict."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sim = simulate(cfg)
    counts = write_bags(cfg, sim, out)
    (out / "mission.toml").write_text(mission_toml(cfg))
    tr = truth(cfg, sim, counts)
    (out / "truth.json").write_text(json.dumps(tr, indent=2) + "\n")
    return tr


# --------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------

def parse_args(argv: list[str] | None = None) -> tuple[Config, Path]:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Writes OUT/bag (or OUT/<robot>/ with --per-robot), OUT/mission.toml, OUT/truth.json.")
    d = Config()
    p.add_argument("--out", required=True, type=Path, help="output directory")
    g = p.add_argument_group("fleet and model")
    g.add_argument("--robots", type=int, default=d.robots)
    g.add_argument("--names", type=lambda s: s.split(","), default=None, help="comma-separated robot names")
    g.add_argument("--dt", type=float, default=d.dt)
    g.add_argument("--duration", type=float, default=d.duration)
    g.add_argument("--process-std", type=float, default=d.process_std)
    g.add_argument("--measurement-std", type=float, default=d.measurement_std)
    for k in ("kappa_v", "l0_v", "kappa_g", "gamma_v", "delta_c", "delta_r", "kappa_o", "l0_o", "spacing",
              "start_jitter"):
        g.add_argument("--" + k.replace("_", "-"), type=float, default=getattr(d, k))
    g.add_argument("--goal", type=float, nargs=2, default=list(d.goal))
    g.add_argument("--start", type=float, nargs=2, default=list(d.start))
    g.add_argument("--obstacle", type=float, nargs=2, action="append", default=[],
                   help="an obstacle X Y (repeatable); none by default")
    g.add_argument("--steady-state-kf", action="store_true", help="steady-state Kalman gain from the start")
    g.add_argument("--prior-vel-std", type=float, default=d.prior_vel_std)
    g.add_argument("--prior-pos-std", type=float, default=None)
    a = p.add_argument_group("attack")
    a.add_argument("--no-attack", action="store_true")
    a.add_argument("--attack-robot", default=d.attack_robot)
    a.add_argument("--attack-start", type=float, default=d.attack_start)
    a.add_argument("--attack-rate", type=float, default=d.attack_rate)
    a.add_argument("--attack-offset", type=float, default=None, help="constant position offset, m (inconsistent)")
    a.add_argument("--attack-dir-deg", type=float, default=d.attack_dir_deg)
    t = p.add_argument_group("timing")
    t.add_argument("--timing", choices=TIMINGS, default=d.timing)
    t.add_argument("--latency-steps", type=int, default=d.latency_steps)
    t.add_argument("--latency-where", choices=("control", "network"), default=d.latency_where,
                   help="latency: received log time a few ms after the stamp (control) or just before use (network)")
    t.add_argument("--jitter-ms", type=float, default=d.jitter_ms)
    t.add_argument("--jitter-filter-dt", choices=("measured", "nominal"), default=d.jitter_filter_dt)
    t.add_argument("--rx-rule", choices=("stamp", "arrival"), default=d.rx_rule,
                   help="async/jitter: use broadcasts stamped before the tick, or arrived before it")
    t.add_argument("--drop", type=float, default=d.drop)
    t.add_argument("--rx-delay-ms", type=float, nargs=2, default=list(d.rx_delay_ms))
    r = p.add_argument_group("recording")
    r.add_argument("--profile", choices=PROFILES, default=d.profile)
    r.add_argument("--with-odom", action="store_true", help="received profile: also /<r>/odom (own true estimate)")
    r.add_argument("--ground-truth", action="store_true")
    r.add_argument("--format", dest="fmt", choices=("sqlite3", "mcap"), default=d.fmt)
    r.add_argument("--bag-version", type=int, choices=(8, 9), default=d.bag_version)
    r.add_argument("--sim-time", type=float, default=None, metavar="T0")
    r.add_argument("--wall-start", type=float, default=d.wall_start)
    r.add_argument("--clock", action="store_true")
    r.add_argument("--per-robot", action="store_true")
    r.add_argument("--seed", type=int, default=d.seed)
    ns = p.parse_args(argv)
    cfg = Config(
        robots=ns.robots, names=ns.names, dt=ns.dt, duration=ns.duration, process_std=ns.process_std,
        measurement_std=ns.measurement_std, kappa_v=ns.kappa_v, l0_v=ns.l0_v, kappa_g=ns.kappa_g,
        gamma_v=ns.gamma_v, delta_c=ns.delta_c, delta_r=ns.delta_r, kappa_o=ns.kappa_o, l0_o=ns.l0_o,
        goal=tuple(ns.goal), obstacles=[tuple(o) for o in ns.obstacle], spacing=ns.spacing,
        start_jitter=ns.start_jitter, start=tuple(ns.start), steady_state_kf=ns.steady_state_kf,
        prior_vel_std=ns.prior_vel_std, prior_pos_std=ns.prior_pos_std,
        attack=not ns.no_attack, attack_robot=ns.attack_robot, attack_start=ns.attack_start,
        attack_rate=ns.attack_rate, attack_offset=ns.attack_offset, attack_dir_deg=ns.attack_dir_deg,
        timing=ns.timing, latency_steps=ns.latency_steps, latency_where=ns.latency_where,
        jitter_ms=ns.jitter_ms, jitter_filter_dt=ns.jitter_filter_dt, rx_rule=ns.rx_rule, drop=ns.drop,
        rx_delay_ms=tuple(ns.rx_delay_ms), profile=ns.profile, with_odom=ns.with_odom,
        ground_truth=ns.ground_truth, fmt=ns.fmt, bag_version=ns.bag_version, sim_time=ns.sim_time,
        wall_start=ns.wall_start, clock=ns.clock, per_robot=ns.per_robot, seed=ns.seed,
    )
    if cfg.names and cfg.attack and cfg.attack_robot not in cfg.names and ns.attack_robot == d.attack_robot:
        cfg.attack_robot = cfg.names[min(2, len(cfg.names) - 1)]
    return cfg, ns.out


def main(argv: list[str] | None = None) -> int:
    cfg, out = parse_args(argv)
    try:
        tr = generate(cfg, out)
    except ValueError as e:
        print(f"fleetgen: {e}", file=sys.stderr)
        return 1
    total = sum(sum(c.values()) for c in tr["counts"].values())
    print(f"wrote {out}: {len(tr['counts'])} bag(s), {total} messages; "
          f"goal distance {tr['goal_distance_start']:.2f} -> {tr['goal_distance_end']:.2f} m; "
          f"disconnected steps {tr['steps_with_disconnected_control_graph']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
