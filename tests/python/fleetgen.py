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

Per-link attacks (tests/python/fleetgen_links.py): --attack-receivers R1,R2
puts the man in the middle on the links attacked robot -> R1, R2 only: those
receivers get the falsified copy, every other receiver the honest broadcast;
each robot's control uses the copy IT received, and /<r>/received records r's
own copy (without the option: every receiver, as above). --link-attack
SENDER[:R1,R2][@START] (repeatable) adds an independent attacker on the links
SENDER -> R1, R2 (default: every teammate) from START (default --attack-start),
with the main attack's kind, rate and direction. One attack per link; an attack
on some receivers only needs --profile received; the hidden robot is none of the
attacked. truth.json's "attacks" (only with these options) lists every attack:
robot, receivers ([] = every teammate), links, start, kind; "attacked" and
"attack" stay the main attack's.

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

Process noise conventions (--noise-convention; q = process_std):
  accel    the model above: an acceleration disturbance per axis held over
           the step, Q = q^2 B B^T (q in m/s^2).
  state    noise on each of the four state components per step:
           x(k+1) = A x(k) + B u(k) + w(k), w ~ N(0, q^2 I) on [p, v] of
           each axis; every filter (time-varying or steady-state) uses that
           Q = q^2 I. mission.toml still writes process_std = q.

Frames (--odom-frames, REP 105): robot <r>'s odometry is in its own frame
<r>/odom (child <r>/base_link), whose origin is the robot's first true
position, turned by a yaw drawn uniformly in [-pi, pi) per robot: the pose is
the world pose expressed in that frame, the twist stays in the body frame.
The transforms <world> -> <r>/odom (--world-frame, default world; the frame of
the ground truth and the broadcasts too) are one tf2_msgs/msg/TFMessage on
/tf_static at the log time of the bag's first record.
  --tf-moving      each frame drifts like AMCL's map -> odom correction,
                   linearly: 1 cm/s in a direction drawn per robot and
                   0.002 rad/s; /tf carries every transform at 10 Hz (log time
                   1 ms after the stamp) and there is no /tf_static.
  --tf-namespaced  /<r>/tf_static (or /<r>/tf), each with its robot's
                   transform only, instead of the global topics.
With --per-robot each robot's bag has its own /tf_static (or /tf).

Hidden model (section III-B, eq:signature_spring_force), --hidden-robot R:
from --hidden-start (s after the first tick) for --task-duration seconds,
robot R's control is the hidden spring-damper toward the object p_p
    u_R = kappa_h (l_Rp - l0_h) d_Rp - gamma_h v_hat_R
computed, like the primary control, from R's own estimate (p_hat_R, v_hat_R),
with no neighbour, obstacle or goal spring; at its first tick at or after
hidden-start + task-duration it is back on the primary control. The window is
per tick: a tick at relative time t is on the hidden model iff
hidden_start <= t < hidden_start + task_duration (each robot's own tick times,
in every timing). Nothing else changes: R's filter predicts with the control it
applied, its noise and broadcasts (estimate, observed obstacles, its Gabriel
neighbour set, computed as usual and broadcast though its control ignores it)
are as for every robot, and its teammates keep it in their neighbour sets. The
object is --object X Y (world frame, m) or, by default, --object-offset DIST
BEARING_DEG (default 2.0 m at 0 deg, bearing from the world's +x axis) from R's
TRUE position at its first tick of the task. --hidden-robot and the attacked
robot must differ. No robot runs detectors, so no teammate follows R.

--record-loss P: after the run, the recorder loses each record (any topic but
/tf_static) with probability P, as rosbag2 does under load; the robots lost
nothing. truth.json counts what it lost per bag and topic.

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
NOISE_CONVENTIONS = ("accel", "state")

TF_PERIOD = 0.1                 # s, /tf with --tf-moving
TF_LOG_DELAY = 1e-3             # s, a /tf record's log time after its stamp
TF_DRIFT_SPEED = 0.01           # m/s, a moving odometry frame's translation
TF_DRIFT_YAW_RATE = 0.002       # rad/s, a moving odometry frame's rotation

# Options added after the first logs: in truth.json only when used, so a run
# that uses none of them keeps its truth byte for byte.
LATER_OPTIONS = ("noise_convention", "odom_frames", "world_frame", "tf_moving", "tf_namespaced",
                 "record_loss", "tf_omit", "hidden_robot", "object_xy", "object_offset", "hidden_start", "kappa_h", "l0_h",
                 "gamma_h", "task_duration", "follow_range", "attack_receivers", "link_attacks")
# The hidden model's options (all but hidden_robot): they need --hidden-robot.
HIDDEN_OPTIONS = ("object_xy", "object_offset", "hidden_start", "kappa_h", "l0_h", "gamma_h", "task_duration",
                  "follow_range")


@dataclass
class Config:
    # fleet and model
    robots: int = 6
    names: list[str] | None = None          # default robot1..robotN
    dt: float = 0.1
    duration: float = 60.0
    process_std: float = 0.02               # m/s^2, acceleration noise per axis (accel)
    noise_convention: str = "accel"         # accel | state (per state component, per step)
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
    attack_receivers: list[str] | None = None   # the main attack's receivers only; None: every teammate
    link_attacks: list[dict] = field(default_factory=list)  # further attackers (fleetgen_links):
                                            # {"robot", "receivers" ([]: every teammate), "start" (None: attack_start)}
    # hidden model (eq:signature_spring_force); defaults as meshwatch's [hidden] (HiddenParams)
    hidden_robot: str | None = None         # the robot that finds the object; none by default
    object_xy: tuple[float, float] | None = None    # m, world frame (--object); default: object_offset
    object_offset: tuple[float, float] = (2.0, 0.0)  # (m, deg from +x) from the robot's true position
                                                     # at its first tick of the task
    hidden_start: float = 20.0              # s after the first tick
    kappa_h: float = 1.25                   # 1/s^2, object spring stiffness
    l0_h: float = 0.5                       # m, object spring rest length
    gamma_h: float = 3.0                    # 1/s, damping
    task_duration: float = 20.0             # s on the hidden model before the primary again
    follow_range: float = 3.0               # m (meshwatch's key; here only recorded and compared)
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
    odom_frames: bool = False               # odometry in <r>/odom, tied to the world by TF
    world_frame: str = "world"              # with odom_frames: the TF parent, ground truth's frame
    tf_moving: bool = False                 # drifting frames on /tf instead of /tf_static
    tf_namespaced: bool = False             # /<r>/tf(_static) instead of /tf(_static)
    record_loss: float = 0.0                # the recorder's loss probability per record
    tf_omit: list[str] = field(default_factory=list)  # robots whose transform TF leaves out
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
        if self.noise_convention not in NOISE_CONVENTIONS:
            raise ValueError(f"noise convention must be one of {NOISE_CONVENTIONS}")
        if not self.odom_frames and (self.tf_moving or self.tf_namespaced
                                     or self.world_frame != Config.world_frame):
            raise ValueError("--world-frame, --tf-moving and --tf-namespaced need --odom-frames")
        if self.odom_frames and not (self.profile == "odometry" or self.with_odom):
            raise ValueError("--odom-frames needs odometry: the odometry profile or --with-odom")
        if self.tf_namespaced and self.per_robot:
            raise ValueError("--tf-namespaced is for the single bag: with --per-robot each bag's /tf is its robot's")
        if not 0.0 <= self.record_loss < 1.0:
            raise ValueError("record loss must lie in [0, 1)")
        if self.hidden_robot is None:
            if not all(is_default(self, k) for k in HIDDEN_OPTIONS):
                raise ValueError("--object, --object-offset, --hidden-start, --kappa-h, --l0-h, --gamma-h, "
                                 "--task-duration and --follow-range need --hidden-robot")
        else:
            if self.hidden_robot not in self.robot_names():
                raise ValueError(f"hidden robot {self.hidden_robot} is not in the fleet")
            if self.attack and self.attack_robot == self.hidden_robot:
                raise ValueError("the hidden robot and the attacked robot must differ")
            if not 0 <= self.hidden_start < self.duration or self.task_duration <= 0:
                raise ValueError("need 0 <= --hidden-start < --duration and --task-duration > 0")
            if self.kappa_h <= 0 or self.gamma_h <= 0 or self.l0_h < 0 or self.follow_range < 0:
                raise ValueError("need --kappa-h > 0, --gamma-h > 0, --l0-h >= 0, --follow-range >= 0")
            if self.object_offset[0] < 0:
                raise ValueError("the object offset's distance must be >= 0")
        if uses_links(self):
            links().Plan(self, self.robot_names())


def uses_links(cfg: Config) -> bool:
    """Whether the run has per-link attacks (--attack-receivers, --link-attack)."""
    return cfg.attack_receivers is not None or bool(cfg.link_attacks)


def links():
    """fleetgen_links, the per-link attacks, from beside this file whatever the
    cwd; imported only by runs that use them."""
    here = str(Path(__file__).resolve().parent)
    if here not in sys.path:
        sys.path.insert(0, here)
    import fleetgen_links
    return fleetgen_links


def is_default(cfg: Config, k: str) -> bool:
    v = getattr(cfg, k)
    default = {f.name: f for f in dataclasses.fields(Config)}[k]
    if default.default_factory is not dataclasses.MISSING:
        return v == default.default_factory()
    return (tuple(v) if isinstance(v, list) else v) == default.default


# --------------------------------------------------------------------------
# Model pieces
# --------------------------------------------------------------------------

def ab(dt: float) -> tuple[np.ndarray, np.ndarray]:
    return np.array([[1.0, dt], [0.0, 1.0]]), np.array([dt * dt / 2.0, dt])


def process_cov(dt: float, q_std: float, convention: str) -> np.ndarray:
    """Q of one step, per axis: q^2 B B^T for an acceleration held over the
    step (accel), q^2 I for noise on each state component (state)."""
    if convention == "state":
        return np.eye(2) * q_std ** 2
    _, B = ab(dt)
    return np.outer(B, B) * q_std ** 2


def steady_state_kf(dt: float, q_std: float, r_std: float, convention: str) -> tuple[np.ndarray, np.ndarray]:
    """Posterior covariance and gain of the steady-state filter (iterated Riccati)."""
    A, _ = ab(dt)
    Q = process_cov(dt, q_std, convention)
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
        self.convention = cfg.noise_convention
        self.r = cfg.measurement_std
        self.steady = cfg.steady_state_kf
        self.x = np.array([y0[0], y0[1], 0.0, 0.0])
        if self.steady:
            self.P, self.Kss = steady_state_kf(cfg.dt, self.q, self.r, self.convention)
        else:
            ps = cfg.prior_pos_std if cfg.prior_pos_std is not None else self.r
            # The first measurement is folded into a prior centred on it.
            self.P = np.diag([ps ** 2, cfg.prior_vel_std ** 2])
        self.gain_history: list[float] = []

    def step(self, u: np.ndarray, y: np.ndarray, dt: float) -> None:
        A, B = ab(dt)
        Q = process_cov(dt, self.q, self.convention)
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


def hidden_control(cfg: Config, p: np.ndarray, v: np.ndarray, obj: np.ndarray) -> np.ndarray:
    """eq:signature_spring_force: one spring to the object, rest length l0_h,
    and damping; no neighbour, obstacle or goal spring."""
    d = obj - p
    l = float(np.linalg.norm(d))
    u = cfg.kappa_h * (l - cfg.l0_h) * d / l if l > 1e-9 else np.zeros(2)
    return u - cfg.gamma_h * v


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
    x_rx: dict[int, np.ndarray] = field(default_factory=dict)   # receiver -> its copy on a link attacked per link

    def copy_for(self, r: int) -> np.ndarray:
        """What receiver r received of this broadcast."""
        return self.x_rx.get(r, self.x_bc)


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


@dataclass
class OdomFrame:
    """Robot <robot>'s odometry frame <robot>/odom in the world frame: its
    origin [x, y, yaw] at t = 0, moving linearly in time (--tf-moving)."""
    robot: str
    x: float
    y: float
    yaw: float
    vx: float = 0.0          # m/s
    vy: float = 0.0
    yaw_rate: float = 0.0    # rad/s

    @property
    def name(self) -> str:
        return f"{self.robot}/odom"

    def at(self, t: float) -> tuple[float, float, float]:
        """The frame's origin [x, y, yaw] in the world frame at relative time t."""
        return self.x + self.vx * t, self.y + self.vy * t, self.yaw + self.yaw_rate * t

    def express(self, t: float, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """A world pose in this frame as it is at t."""
        ox, oy, oyaw = self.at(t)
        c, s = math.cos(oyaw), math.sin(oyaw)
        dx, dy = x - ox, y - oy
        return c * dx + s * dy, -s * dx + c * dy, wrap(yaw - oyaw)


def odom_frames(cfg: Config, names: list[str], p0: np.ndarray) -> list[OdomFrame]:
    """Each robot's odometry frame: at its start position p0, turned by a yaw
    drawn per robot, drifting in a drawn direction with --tf-moving."""
    rng = np.random.default_rng([cfg.seed, 7])
    yaws = rng.uniform(-math.pi, math.pi, len(names))
    dirs = rng.uniform(-math.pi, math.pi, len(names))
    frames = [OdomFrame(name, float(p0[i, 0]), float(p0[i, 1]), float(yaws[i])) for i, name in enumerate(names)]
    if cfg.tf_moving:
        for f, d in zip(frames, dirs):
            f.vx, f.vy, f.yaw_rate = TF_DRIFT_SPEED * math.cos(d), TF_DRIFT_SPEED * math.sin(d), TF_DRIFT_YAW_RATE
    return frames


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
    plan = links().Plan(cfg, names) if uses_links(cfg) else None

    def broadcast(i: int, t: float, xh: np.ndarray) -> tuple[np.ndarray, dict[int, np.ndarray]]:
        """x_bc and the per-link copies of robot i's broadcast of xh at t."""
        return (falsify(cfg, names, i, t, xh), {}) if plan is None else plan.copies(i, t, xh)

    steps = int(round(cfg.duration / cfg.dt))
    obstacles = [np.asarray(o, dtype=float) for o in cfg.obstacles]
    state_noise = cfg.noise_convention == "state"
    # the hidden robot: its index, the object (set at its first tick of the task
    # unless given) and the ticks it spent on the hidden model
    hi = names.index(cfg.hidden_robot) if cfg.hidden_robot is not None else None
    hidden = None if hi is None else {
        "robot": hi, "ticks": [],
        "object": None if cfg.object_xy is None else np.asarray(cfg.object_xy, dtype=float)}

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
            # w[ax]: [p, v] noise (state) or the acceleration held over the step (accel)
            w = rng_w[i].normal(0.0, cfg.process_std, (2, 2) if state_noise else 2)
            for ax in (0, 1):
                s = np.array([x_true[i, ax], x_true[i, 2 + ax]])
                if state_noise:
                    s = A @ s + B * last_u[i, ax] + w[ax]
                else:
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
                cand_pos[j] = tk.copy_for(i)[0:2]
                used[j] = tk.n
        S = gabriel(xh[0:2], cand_pos, cfg.delta_c)
        obs = [o for o in obstacles if np.linalg.norm(o - xh[0:2]) <= cfg.delta_r]
        t = times[i, n]
        if i == hi and cfg.hidden_start - 1e-9 <= t < cfg.hidden_start + cfg.task_duration - 1e-9:
            # eq:signature_spring_force; S and obs are still what it broadcasts
            if hidden["object"] is None:
                dist, bearing = cfg.object_offset
                b = math.radians(bearing)
                hidden["object"] = x_true[i, 0:2] + dist * np.array([math.cos(b), math.sin(b)])
            hidden["ticks"].append((n, float(t), x_true[i, 0:2].copy()))
            u = hidden_control(cfg, xh[0:2], xh[2:4], hidden["object"])
        else:
            u = control(cfg, xh[0:2], xh[2:4], {j: cand_pos[j] for j in S}, obs)
        return u, S, {j: used[j] for j in S}, obs

    if cfg.timing in ("sync", "latency"):
        for n in range(steps):
            new = []
            for i in range(N):
                xt, xh = physics_and_filter(i, n)
                x_bc, x_rx = broadcast(i, times[i, n], xh)
                tk = Tick(i, n, times[i, n], xt, xh, x_bc, [], {}, np.zeros(2), [], x_rx=x_rx)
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
            x_bc, x_rx = broadcast(i, t, xh)
            tk = Tick(i, n, t, xt, xh, x_bc, [], {}, np.zeros(2), [], x_rx=x_rx)
            u, S, used, obs = decide(i, n, xh)
            tk.u, tk.neighbors, tk.used, tk.obstacles = u, S, used, obs
            last_u[i] = u
            receive(tk)
            ticks[i].append(tk)

    return {"names": names, "ticks": ticks, "times": times, "steps": steps,
            "kf_gain_history": kfs[0].gain_history if kfs[0] else [],
            "start_positions": p0.tolist(),
            "odom_frames": odom_frames(cfg, names, p0) if cfg.odom_frames else None,
            "hidden": hidden, "plan": plan}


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


TF_TYPE = "tf2_msgs/msg/TFMessage"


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
        self.Transform = T["geometry_msgs/msg/Transform"]
        self.TransformStamped = T["geometry_msgs/msg/TransformStamped"]
        self.TFMessage = T[TF_TYPE]

    def time(self, ns: int):
        return self.Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def header(self, ns: int, frame: str):
        return self.Header(stamp=self.time(ns), frame_id=frame)

    def quat_yaw(self, yaw: float):
        return self.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def odom(self, ns: int, frame: str, child: str, pose: tuple[float, float, float],
             v_body: tuple[float, float], yaw_rate: float):
        """pose [x, y, yaw] in frame; the twist in child (REP 105)."""
        x, y, yaw = pose
        z36 = np.zeros(36, dtype=np.float64)
        return self.Odometry(
            header=self.header(ns, frame),
            child_frame_id=child,
            pose=self.PoseWC(pose=self.Pose(position=self.Point(x=float(x), y=float(y), z=0.0),
                                            orientation=self.quat_yaw(yaw)), covariance=z36),
            twist=self.TwistWC(twist=self.Twist(linear=self.Vector3(x=v_body[0], y=v_body[1], z=0.0),
                                                angular=self.Vector3(x=0.0, y=0.0, z=yaw_rate)),
                               covariance=z36.copy()),
        )

    def broadcast(self, ns: int, frame: str, sender: str, receiver: str, x: np.ndarray, obstacles, neighbors):
        return self.Broadcast(
            header=self.header(ns, frame), sender=sender, receiver=receiver,
            position=self.Point(x=float(x[0]), y=float(x[1]), z=0.0),
            velocity=self.Vector3(x=float(x[2]), y=float(x[3]), z=0.0),
            obstacles=[self.Point(x=float(o[0]), y=float(o[1]), z=0.0) for o in obstacles],
            neighbors=list(neighbors),
        )

    def pose(self, ns: int, frame: str, x: np.ndarray, yaw: float):
        return self.PoseStamped(header=self.header(ns, frame),
                                pose=self.Pose(position=self.Point(x=float(x[0]), y=float(x[1]), z=0.0),
                                               orientation=self.quat_yaw(yaw)))

    def transforms(self, ns: int, parent: str, frames: list[OdomFrame], t: float):
        """parent -> each of the frames, as they are at relative time t."""
        out = []
        for f in frames:
            x, y, yaw = f.at(t)
            out.append(self.TransformStamped(
                header=self.header(ns, parent), child_frame_id=f.name,
                transform=self.Transform(translation=self.Vector3(x=x, y=y, z=0.0), rotation=self.quat_yaw(yaw))))
        return self.TFMessage(transforms=out)


def body_velocity(x: np.ndarray, yaw: float) -> tuple[float, float]:
    """The world velocity x[2:4] in the body frame of heading yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x[2] + s * x[3], -s * x[2] + c * x[3]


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
    """Write the rosbag2 bag(s). Returns {"counts": {bag_dir: {topic: written}},
    "recorder_dropped": {bag_dir: {topic: lost}} (with --record-loss),
    "first_log_ns": the earliest log time written}."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = make_typestore()
    M = Msgs(ts)
    names = sim["names"]
    ticks = sim["ticks"]
    frames = sim["odom_frames"]
    world = cfg.world_frame if frames else "map"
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
                x, yaw = src[k], yaws[k]
                if frames:      # the pose in the robot's odometry frame as it is at the stamp
                    frame, child = frames[i].name, f"{name}/base_link"
                    pose = frames[i].express(tk.t, x[0], x[1], yaw)
                else:
                    frame, child, pose = "map", "base_footprint", (x[0], x[1], yaw)
                add(bag_of(name), w_ns(tk.t + cfg.odom_delay_ms * 1e-3), topic(name, "odom"),
                    "nav_msgs/msg/Odometry", M.odom(s_ns(tk.t), frame, child, pose, body_velocity(x, yaw), rate))
        if cfg.ground_truth:
            yaws = headings([tk.x_true for tk in tl], cfg.heading_min_speed)
            for k, tk in enumerate(tl):
                add(bag_of(None), w_ns(tk.t + cfg.gt_delay_ms * 1e-3), f"/ground_truth/{name}/pose",
                    "geometry_msgs/msg/PoseStamped", M.pose(s_ns(tk.t), world, tk.x_true, yaws[k]))
    if cfg.profile == "received":
        for j, sender in enumerate(names):
            for tk in ticks[j]:
                for r, arr in tk.rx.items():
                    if arr is None:
                        continue
                    add(bag_of(names[r]), w_ns(arr), topic(names[r], "received"),
                        "meshwatch_msgs/msg/Broadcast",
                        M.broadcast(s_ns(tk.t), world, sender, names[r], tk.copy_for(r), tk.obstacles,
                                    [names[h] for h in tk.neighbors]))
    if frames:
        # (bag, topic, frames): who publishes which transforms; "_static" appended unless moving
        kept = [i for i, name in enumerate(names) if name not in cfg.tf_omit]
        if cfg.per_robot or cfg.tf_namespaced:
            tf_pubs = [(bag_of(names[i]), topic(names[i], "tf"), [frames[i]]) for i in kept]
        else:
            tf_pubs = [("bag", "/tf", [frames[i] for i in kept])]
    if frames and cfg.tf_moving:
        last = int(math.ceil(float(np.max(sim["times"])) / TF_PERIOD - 1e-9))
        for m in range(last + 1):
            t = m * TF_PERIOD
            for b, tp, fs in tf_pubs:
                add(b, w_ns(t + TF_LOG_DELAY), tp, TF_TYPE, M.transforms(s_ns(t), world, fs, t))
    if cfg.clock:
        bags = list(recs.keys()) if cfg.per_robot else ["bag"]
        for k in range(sim["steps"]):
            t = k * cfg.dt
            for b in bags:
                add(b, w_ns(t), "/clock", "rosgraph_msgs/msg/Clock", M.Clock(clock=M.time(s_ns(t))))

    plugin = StoragePlugin.MCAP if cfg.fmt == "mcap" else StoragePlugin.SQLITE3
    rng_loss = np.random.default_rng([cfg.seed, 8])
    counts: dict[str, dict[str, int]] = {}
    lost: dict[str, dict[str, int]] = {}
    first_ns = None
    for b, rows in recs.items():
        path = out / b
        if path.exists():
            shutil.rmtree(path)
        rows.sort(key=lambda r: r[0])       # a recorder writes in arrival order
        start_ns = rows[0][0]               # when the recorder got its first record
        if cfg.record_loss > 0:
            keep = rng_loss.random(len(rows)) >= cfg.record_loss
            lost[b] = {}
            for (_, tp, _, _), k in zip(rows, keep):
                lost[b][tp] = lost[b].get(tp, 0) + int(not k)
            rows = [r for r, k in zip(rows, keep) if k]
        if frames and not cfg.tf_moving:    # the transforms, once, as the recording starts
            stamp_ns = stamp_base_ns + start_ns - wall_base_ns
            rows = [(start_ns, tp + "_static", TF_TYPE, M.transforms(stamp_ns, world, fs, 0.0))
                    for pb, tp, fs in tf_pubs if pb == b] + rows
        if rows:
            first_ns = rows[0][0] if first_ns is None else min(first_ns, rows[0][0])
        counts[b] = {}
        with Writer(path, version=cfg.bag_version, storage_plugin=plugin) as w:
            conns = {}
            for _, tp, mt, _ in rows:
                if tp not in conns:
                    conns[tp] = w.add_connection(tp, mt, typestore=ts)
            for log_ns, tp, mt, msg in rows:
                w.write(conns[tp], log_ns, bytes(ts.serialize_cdr(msg, mt)))
                counts[b][tp] = counts[b].get(tp, 0) + 1
    return {"counts": counts, "recorder_dropped": lost, "first_log_ns": first_ns}


def mission_toml(cfg: Config) -> str:
    """meshwatch's mission keys (analyze/src/mission.rs), units as documented there."""
    def f(v: float) -> str:
        return repr(float(v))
    obs = ", ".join(f"[{f(o[0])}, {f(o[1])}]" for o in cfg.obstacles)
    q_unit = "per state component, Q = q^2 I per step" if cfg.noise_convention == "state" else "m/s^2"
    hidden = "" if cfg.hidden_robot is None else f"""
[hidden]
kappa_h = {f(cfg.kappa_h)}       # 1/s^2, object spring stiffness (eq:signature_spring_force)
l0_h = {f(cfg.l0_h)}          # m, object spring rest length
gamma_h = {f(cfg.gamma_h)}       # 1/s, damping
task_duration = {f(cfg.task_duration)}  # s on the hidden task before the primary model again
follow_range = {f(cfg.follow_range)}   # m
"""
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
{hidden}
[noise]
process_std = {f(cfg.process_std)}      # {q_unit}
measurement_std = {f(cfg.measurement_std)}  # m

[detector]
tau = 3
ell = 100

[map]
obstacles = [{obs}]
"""


def truth(cfg: Config, sim: dict, written: dict) -> dict:
    names = sim["names"]
    ticks = sim["ticks"]
    first_log = None
    # earliest log time across everything written, relative seconds
    cand = [cfg.odom_delay_ms * 1e-3 if (cfg.profile == "odometry" or cfg.with_odom) else None,
            cfg.gt_delay_ms * 1e-3 if cfg.ground_truth else None, 0.0 if cfg.clock else None,
            TF_LOG_DELAY if cfg.tf_moving else None]
    if cfg.profile == "received":
        arr = [a for tl in ticks for tk in tl for a in tk.rx.values() if a is not None]
        cand.append(min(arr) if arr else None)
    t_first = min(c for c in cand if c is not None)   # the first tick is at 0 in every timing
    if cfg.record_loss > 0:     # the recorder may have lost that one: the first it wrote
        t_first = (written["first_log_ns"] - int(round(cfg.wall_start * 1e9))) * 1e-9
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
    cfgd = {k: v for k, v in dataclasses.asdict(cfg).items()
            if k not in LATER_OPTIONS or not is_default(cfg, k)}
    convention = {
        "timing": cfg.timing, "profile": cfg.profile, "drop": cfg.drop,
        "latency_steps": cfg.latency_steps if cfg.timing == "latency" else None,
        "jitter_ms": cfg.jitter_ms if cfg.timing == "jitter" else None,
        "rx_rule": cfg.rx_rule if cfg.timing in ("async", "jitter") else None,
        "sim_time": cfg.sim_time, "per_robot": cfg.per_robot,
        "detectors_on_board": False, "compromised_sets": "empty for every robot",
    }
    if cfg.noise_convention == "state":
        convention["process_noise"] = "state: w ~ N(0, process_std^2 I) on [p, v] per axis and step, the filters' Q"
    if sim["odom_frames"]:
        convention["odom_frames"] = {
            "world_frame": cfg.world_frame,
            "tf": "/tf at 10 Hz" if cfg.tf_moving else "/tf_static",
            "tf_namespaced": cfg.tf_namespaced,
            "robots": {f.robot: {"frame": f.name, "child_frame": f"{f.robot}/base_link",
                                 "origin_t0": [f.x, f.y, f.yaw], "moving": cfg.tf_moving,
                                 "velocity_m_per_s": [f.vx, f.vy], "yaw_rate_rad_per_s": f.yaw_rate}
                       for f in sim["odom_frames"]},
        }
    if cfg.record_loss > 0:
        convention["record_loss"] = cfg.record_loss
    hidden = hidden_truth(cfg, sim, t_first)
    stamp0 = cfg.sim_time if cfg.sim_time is not None else cfg.wall_start
    attacks = None if sim["plan"] is None else sim["plan"].truth(names, stamp0, cfg.wall_start, t_first)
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
            **({"receivers": attacks[0]["receivers"]} if attacks is not None else {}),
        },
        **({"attacks": attacks} if attacks is not None else {}),
        **({"hidden": hidden} if hidden is not None else {}),
        "convention": convention,
        "seed": cfg.seed,
        "first_message_s_after_first_tick": t_first,
        "counts": written["counts"],
        **({"recorder_dropped": written["recorder_dropped"]} if cfg.record_loss > 0 else {}),
        "dropped_broadcasts": drops,
        "steps_with_disconnected_control_graph": disconnected,
        "centroid_start": cen0.tolist(), "centroid_end": cen1.tolist(),
        "goal_distance_start": float(np.linalg.norm(cen0 - g)),
        "goal_distance_end": float(np.linalg.norm(cen1 - g)),
        "config": cfgd,
    }


def hidden_truth(cfg: Config, sim: dict, t_first: float) -> dict | None:
    """The hidden robot, its object and its task window, the window's times in
    the attack's conventions; the ticks it actually spent on the hidden model
    (relative s) and its true distance to the object at the first and last."""
    h = sim["hidden"]
    if h is None:
        return None
    start, end = cfg.hidden_start, cfg.hidden_start + cfg.task_duration
    stamp0 = cfg.sim_time if cfg.sim_time is not None else cfg.wall_start
    ticks = h["ticks"]
    obj = h["object"]
    dist = [float(np.linalg.norm(p - obj)) for _, _, p in (ticks[0], ticks[-1])] if ticks else [None, None]
    return {
        "robot": cfg.hidden_robot,
        "object": [float(obj[0]), float(obj[1])] if obj is not None else None,
        "object_from": ("--object" if cfg.object_xy is not None else
                        f"{cfg.object_offset[0]!r} m at {cfg.object_offset[1]!r} deg from +x from the robot's "
                        "true position at its first tick of the task"),
        "model": "eq:signature_spring_force from the robot's own estimate; broadcasts honest",
        "kappa_h": cfg.kappa_h, "l0_h": cfg.l0_h, "gamma_h": cfg.gamma_h,
        "task_duration": cfg.task_duration, "follow_range": cfg.follow_range,
        "start_s_after_first_tick": start,
        "end_s_after_first_tick": end,
        "start_s_after_first_message": start - t_first,
        "end_s_after_first_message": end - t_first,
        "start_stamp_s": stamp0 + start,
        "end_stamp_s": stamp0 + end,
        "start_log_time_s": cfg.wall_start + start,
        "end_log_time_s": cfg.wall_start + end,
        "ends_after_the_run": end > float(np.max(sim["times"])) + 1e-9,
        "hidden_ticks": len(ticks),
        "first_hidden_tick_s_after_first_tick": ticks[0][1] if ticks else None,
        "last_hidden_tick_s_after_first_tick": ticks[-1][1] if ticks else None,
        "distance_at_first_hidden_tick_m": dist[0],
        "distance_at_last_hidden_tick_m": dist[1],
        "within_follow_range_at_start": dist[0] is not None and dist[0] <= cfg.follow_range,
    }


def generate(cfg: Config, out: str | Path) -> dict:
    """Simulate and write <out>/bag (or <out>/<robot>/ with --per-robot),
    <out>/mission.toml and <out>/truth.json. Returns the truth dict."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sim = simulate(cfg)
    written = write_bags(cfg, sim, out)
    (out / "mission.toml").write_text(mission_toml(cfg))
    tr = truth(cfg, sim, written)
    (out / "truth.json").write_text(json.dumps(tr, indent=2) + "\n")
    return tr


# --------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------

def arg_of(parser: str):
    """An argparse type from fleetgen_links' parser of that name (imported only
    when the option is given)."""
    def parse(text: str):
        try:
            return getattr(links(), parser)(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    parse.__name__ = parser
    return parse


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
    g.add_argument("--noise-convention", choices=NOISE_CONVENTIONS, default=d.noise_convention,
                   help="process noise: an acceleration held over the step, Q = q^2 B B^T (accel), "
                        "or on each state component, Q = q^2 I per step (state)")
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
    a.add_argument("--attack-receivers", type=arg_of("parse_receivers"), default=None, metavar="R1,R2",
                   help="falsify the attacked robot's broadcasts only on the way to these receivers; the others "
                        "get the honest broadcast (default: every receiver)")
    a.add_argument("--link-attack", type=arg_of("parse_link_attack"), action="append", default=[],
                   metavar="SENDER[:R1,R2][@START]",
                   help="a further, independent attacker (repeatable): SENDER's broadcasts to R1,R2 (default: "
                        "every teammate) from START s after the first tick (default --attack-start), with the "
                        "main attack's kind, rate and direction; one attack per link")
    h = p.add_argument_group("hidden model (eq:signature_spring_force; defaults: meshwatch's [hidden])")
    h.add_argument("--hidden-robot", default=None, metavar="NAME",
                   help="this robot finds an object and runs the hidden model for the task; none by default")
    ho = h.add_mutually_exclusive_group()
    ho.add_argument("--object", type=float, nargs=2, default=None, metavar=("X", "Y"),
                    help="the object's position, m, world frame (default: --object-offset)")
    ho.add_argument("--object-offset", type=float, nargs=2, default=list(d.object_offset),
                    metavar=("DIST", "BEARING_DEG"),
                    help="the object at DIST m, bearing BEARING_DEG from +x, from the robot's true position at its "
                         "first tick of the task (default 2.0 0.0)")
    h.add_argument("--hidden-start", type=float, default=d.hidden_start, metavar="T",
                   help="s after the first tick (default 20)")
    h.add_argument("--kappa-h", type=float, default=d.kappa_h, help="1/s^2 (default 1.25)")
    h.add_argument("--l0-h", type=float, default=d.l0_h, help="m (default 0.5)")
    h.add_argument("--gamma-h", type=float, default=d.gamma_h, help="1/s (default 3.0)")
    h.add_argument("--task-duration", type=float, default=d.task_duration, help="s (default 20)")
    h.add_argument("--follow-range", type=float, default=d.follow_range,
                   help="m (default 3.0): written to mission.toml, compared with the object's distance at the start")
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
    r.add_argument("--odom-frames", action="store_true",
                   help="odometry in <r>/odom (child <r>/base_link), tied to the world frame by /tf_static")
    r.add_argument("--world-frame", default=d.world_frame,
                   help="with --odom-frames: the TF parent and the frame of ground truth and broadcasts")
    r.add_argument("--tf-moving", action="store_true",
                   help="the odometry frames drift (like AMCL's map -> odom); /tf at 10 Hz, no /tf_static")
    r.add_argument("--tf-namespaced", action="store_true", help="/<r>/tf(_static) instead of /tf(_static)")
    r.add_argument("--tf-omit", action="append", default=[], metavar="ROBOT",
                   help="with --odom-frames: leave ROBOT's transform out of TF (repeatable): a missing link")
    r.add_argument("--record-loss", type=float, default=d.record_loss, metavar="P",
                   help="the recorder loses each record but /tf_static with probability P")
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
        noise_convention=ns.noise_convention, odom_frames=ns.odom_frames, world_frame=ns.world_frame,
        tf_moving=ns.tf_moving, tf_namespaced=ns.tf_namespaced, record_loss=ns.record_loss,
        tf_omit=ns.tf_omit,
        hidden_robot=ns.hidden_robot, object_xy=tuple(ns.object) if ns.object is not None else None,
        object_offset=tuple(ns.object_offset), hidden_start=ns.hidden_start, kappa_h=ns.kappa_h, l0_h=ns.l0_h,
        gamma_h=ns.gamma_h, task_duration=ns.task_duration, follow_range=ns.follow_range,
        attack_receivers=ns.attack_receivers, link_attacks=ns.link_attack,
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
    for a in tr.get("attacks", []):
        to = ",".join(r for _, r in a["links"]) if a["receivers"] else "every teammate"
        print(f"attack ({a['source']}): {a['robot']} -> {to} from {a['start_s_after_first_tick']:g} s, {a['kind']}")
    h = tr.get("hidden")
    if h is not None and h["object"] is None:
        print(f"hidden {h['robot']}: no tick of it in the task window", file=sys.stderr)
    elif h is not None:
        far = "" if h["within_follow_range_at_start"] else f" (farther than follow_range {h['follow_range']} m)"
        print(f"hidden {h['robot']} from {h['start_s_after_first_tick']} s for {h['task_duration']} s: object "
              f"({h['object'][0]:.3f}, {h['object'][1]:.3f}), distance {h['distance_at_first_hidden_tick_m']:.2f}"
              f"{far} -> {h['distance_at_last_hidden_tick_m']:.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
