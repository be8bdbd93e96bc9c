"""fleetgen_links: fleetgen.py's per-link attacks (issue 23).

A man in the middle sits on links, not on robots: attack k falsifies sender
s_k's broadcasts on the way to its receivers R_k only (R_k empty: to every
teammate), from its start t_k (s after the first tick) on, with the drift or
offset of eq:spoofed_information (the main attack's kind, rate and direction:
--attack-rate, --attack-offset, --attack-dir-deg). Every other receiver gets
the honest broadcast. A receiver's control uses the copy IT received, and in
the received profile /<r>/received records r's own copy. The sender's own
control uses its true estimate.

Attacks, in order (the order of truth.json's "attacks"):
  0       the main attack: --attack-robot, --attack-start, to the receivers
          --attack-receivers R1,R2 (default: every teammate, as before);
  1, 2..  each --link-attack SENDER[:R1,R2][@START] (repeatable), a further
          independent attacker: SENDER's broadcasts to R1, R2 (default: every
          teammate) from START (default --attack-start).
A link (sender, receiver) is tampered by at most one attack; the hidden robot
is none of the senders; --link-attack needs the main attack (not --no-attack).
An attack on some receivers only needs --profile received (the odometry
profile records one copy of each broadcast).

fleetgen imports this module only when --attack-receivers or --link-attack is
given: a run without them never touches it (and stays byte-identical).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def parse_receivers(text: str) -> list[str]:
    """--attack-receivers R1,R2: the names, none empty."""
    names = [s.strip() for s in text.split(",")]
    if not names or any(not s for s in names):
        raise ValueError(f"bad receiver list {text!r}: expected NAME[,NAME...]")
    return names


def parse_link_attack(text: str) -> dict:
    """--link-attack SENDER[:R1,R2][@START] -> {"robot", "receivers", "start"}
    (receivers [] = every teammate; start None = --attack-start)."""
    spec, start = text, None
    if "@" in spec:
        spec, at = spec.rsplit("@", 1)
        try:
            start = float(at)
        except ValueError:
            raise ValueError(f"bad --link-attack {text!r}: START must be a number of seconds") from None
    sender, _, recv = spec.partition(":")
    sender = sender.strip()
    if not sender:
        raise ValueError(f"bad --link-attack {text!r}: expected SENDER[:RECV1,RECV2][@START]")
    return {"robot": sender, "receivers": parse_receivers(recv) if recv.strip() else [], "start": start}


@dataclass
class Attack:
    """One man in the middle: sender's broadcasts to receivers (None: every
    teammate) from start on."""
    source: str                     # the option that made it
    sender: int
    robot: str
    receivers: frozenset[int] | None
    receiver_names: list[str]       # as given, in fleet order; [] = every teammate
    start: float
    rate: float
    offset: float | None
    dir_deg: float

    def apply(self, t: float, x: np.ndarray) -> np.ndarray:
        """The copy this attack delivers at relative time t of the estimate x
        (the same arithmetic as fleetgen.falsify)."""
        if t < self.start - 1e-9:
            return x.copy()
        d = np.array([math.cos(math.radians(self.dir_deg)), math.sin(math.radians(self.dir_deg))])
        y = x.copy()
        if self.offset is not None:
            y[0:2] += self.offset * d
        else:
            y[0:2] += self.rate * (t - self.start) * d
            y[2:4] += self.rate * d
        return y

    def links(self, n: int) -> list[int]:
        """The receivers it tampers (indices), in a fleet of n."""
        return sorted(self.receivers) if self.receivers is not None else [r for r in range(n) if r != self.sender]


class Plan:
    """Every attack of a run, checked against the fleet."""

    def __init__(self, cfg, names: list[str]):
        self.n = len(names)
        idx = {nm: k for k, nm in enumerate(names)}
        if cfg.link_attacks and not cfg.attack:
            raise ValueError("--link-attack adds an attacker beside the main one: drop --no-attack "
                             "(the main attack is --attack-robot's)")
        if cfg.attack_receivers is not None and not cfg.attack:
            raise ValueError("--attack-receivers needs the attack (not --no-attack)")
        specs = []
        if cfg.attack:
            specs.append(("--attack-robot", cfg.attack_robot,
                          cfg.attack_receivers if cfg.attack_receivers is not None else [], cfg.attack_start))
        for la in cfg.link_attacks:
            specs.append(("--link-attack", la["robot"], list(la["receivers"]),
                          la["start"] if la["start"] is not None else cfg.attack_start))
        self.attacks: list[Attack] = []
        owner: dict[tuple[int, int], int] = {}
        for k, (src, robot, recv, start) in enumerate(specs):
            if robot not in idx:
                raise ValueError(f"{src}: attacked robot {robot} is not in the fleet")
            s = idx[robot]
            for r in recv:
                if r not in idx:
                    raise ValueError(f"{src} {robot}: receiver {r} is not in the fleet")
                if r == robot:
                    raise ValueError(f"{src} {robot}: a robot does not receive its own broadcasts")
            if len(set(recv)) != len(recv):
                raise ValueError(f"{src} {robot}: a receiver named twice")
            if not math.isfinite(start) or start < 0:
                raise ValueError(f"{src} {robot}: the start must be >= 0 s")
            rs = sorted(idx[r] for r in recv)
            # receivers naming every teammate: the attack on every link (one copy, x_bc)
            a = Attack(src, s, robot, frozenset(rs) if recv and len(rs) < self.n - 1 else None,
                       [names[r] for r in rs], float(start), cfg.attack_rate, cfg.attack_offset, cfg.attack_dir_deg)
            for r in a.links(self.n):
                if (s, r) in owner:
                    raise ValueError(f"the link {robot} -> {names[r]} is tampered by two attacks "
                                     f"({specs[owner[(s, r)]][0]} and {src}); one attack per link")
                owner[(s, r)] = k
            if a.receivers is not None and cfg.profile != "received":
                raise ValueError(f"{src} {robot}: an attack on some receivers only needs --profile received "
                                 "(the odometry profile records one copy of each broadcast)")
            if cfg.hidden_robot is not None and robot == cfg.hidden_robot:
                raise ValueError("the hidden robot and every attacked robot must differ")
            self.attacks.append(a)
        # per sender: the attack on every link (x_bc) and those on some links
        self.everyone: dict[int, Attack] = {}
        self.some: dict[int, list[Attack]] = {}
        for a in self.attacks:
            if a.receivers is None:
                self.everyone[a.sender] = a
            else:
                self.some.setdefault(a.sender, []).append(a)

    def copies(self, i: int, t: float, x: np.ndarray) -> tuple[np.ndarray, dict[int, np.ndarray]]:
        """Robot i's broadcast of its estimate x at t: the copy every receiver
        on no tampered link gets (x_bc; falsified only by an attack on every
        link), and {receiver: its copy} on the links attacked per link."""
        a = self.everyone.get(i)
        x_bc = a.apply(t, x) if a is not None else x.copy()
        x_rx = {r: a.apply(t, x) for a in self.some.get(i, []) for r in sorted(a.receivers)}
        return x_bc, x_rx

    def truth(self, names: list[str], stamp0: float, wall_start: float, t_first: float) -> list[dict]:
        """truth.json's "attacks": every attack, its receivers (empty: every
        teammate) and the links it tampers, its start in the main attack's time
        bases."""
        out = []
        for a in self.attacks:
            out.append({
                "robot": a.robot,
                "receivers": list(a.receiver_names),
                "links": [[a.robot, names[r]] for r in a.links(self.n)],
                "source": a.source,
                "kind": "offset" if a.offset is not None else "drift",
                "start_s_after_first_tick": a.start,
                "start_s_after_first_message": a.start - t_first,
                "start_stamp_s": stamp0 + a.start,
                "start_log_time_s": wall_start + a.start,
                "rate_m_per_s": a.rate,
                "offset_m": a.offset,
                "direction_deg": a.dir_deg,
            })
        return out
