"""meshwatch from Python: replay multi-robot logs (MCAP, rosbag2) through the
CUSIGN and hidden-signature detectors, get the report as a dict and its
tables as Arrow, tune detector settings, simulate logs, and run campaigns of
many logs on Ray (``python -m meshwatch.campaign``).

The work runs in Rust with the GIL released. Tables are ``pyarrow.Table``
objects that hold Rust's memory without a copy; read them into pandas with
``table.to_pandas(types_mapper=pd.ArrowDtype)`` and into polars with
``pl.from_arrow(table)``, both without copying.

Every failure is a :class:`MeshwatchError` whose message is the one the
``meshwatch`` CLI prints (it names the file, and the topic, log time and
field where they apply).
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

import pyarrow as pa

from meshwatch import _native
from meshwatch._native import MeshwatchError, __version__

__all__ = [
    "MeshwatchError",
    "Report",
    "analyze",
    "info",
    "simulate",
    "tune",
    "grid_specs",
    "__version__",
]

PathLike = Union[str, "os.PathLike[str]"]
Paths = Union[PathLike, Sequence[PathLike]]
Scalar = Union[str, int, float, bool]


def _paths(paths: Paths) -> List[str]:
    if isinstance(paths, (str, os.PathLike)):
        return [os.fspath(paths)]
    return [os.fspath(p) for p in paths]


def _value(v: Scalar) -> str:
    """A value as ``Mission.set`` reads it (a TOML value, or else a string)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    return str(v)


def _overrides(overrides: Union[Mapping[str, Scalar], Iterable[str], None]) -> List[str]:
    """``{"detector.tau": 4}`` or ``["detector.tau=4"]`` as ``--set`` strings."""
    if not overrides:
        return []
    if isinstance(overrides, Mapping):
        return [f"{k}={_value(v)}" for k, v in overrides.items()]
    return [str(s) for s in overrides]


def grid_specs(grid: Union[Mapping[str, Any], Iterable[str]]) -> List[str]:
    """A grid as ``--grid`` specs, in order.

    ``{"detector.tau": [3, 4], "detector.ell": "50..100:25"}`` gives
    ``["detector.tau=3,4", "detector.ell=50..100:25"]``; a list of specs is
    kept as it is. Values are passed as text: ``4`` is ``"4"`` but ``4.0`` is
    ``"4.0"``, which an integer key refuses; pass strings to be exact.
    """
    if isinstance(grid, Mapping):
        specs = []
        for k, v in grid.items():
            if isinstance(v, str):
                specs.append(f"{k}={v}")
            else:
                specs.append(f"{k}=" + ",".join(_value(x) for x in v))
        return specs
    return [str(s) for s in grid]


def info(
    paths: Paths,
    msg_paths: Sequence[PathLike] = (),
    *,
    scan: bool = False,
    mission: Optional[PathLike] = None,
    sets: Sequence[str] = (),
) -> Dict[str, Any]:
    """What recordings hold, as ``meshwatch info --json [--scan]`` prints it.

    ``paths``: one recording or several (merged by log time): ``.mcap``
    files, rosbag2 directories or ``.db3`` files; ``NAME=PATH`` reads a
    robot's own recording (its un-namespaced ``/odom``, ``/received``,
    ``/status``) as robot NAME's, as the CLI's LOG arguments do.
    ``msg_paths``: directories of ``.msg`` files for types a recording
    carries no definition of. ``scan``: read every message rather than the
    summaries. ``mission``: a mission file whose ``[[topics]]`` map a team's
    own message types onto the log schema (each topic's ``read_by`` says
    what reads it); ``sets``: mission overrides, ``KEY=VALUE``.
    """
    return json.loads(
        _native.info(
            _paths(paths),
            _paths(msg_paths) if msg_paths else [],
            scan,
            None if mission is None else os.fspath(mission),
            [str(s) for s in sets],
        )
    )


def simulate(
    scenario: str,
    out: PathLike,
    format: str = "mcap",
    seed: Optional[int] = None,
    duration: Optional[float] = None,
    robots: Optional[int] = None,
    rate: Optional[float] = None,
    overrides: Union[Mapping[str, Scalar], Iterable[str], None] = None,
    *,
    timing: Optional[str] = None,
    latency_steps: Optional[int] = None,
    phases: Optional[str] = None,
    jitter_ms: Optional[float] = None,
    packet_loss: Optional[float] = None,
) -> Dict[str, Any]:
    """Simulates a scenario and records it, as ``meshwatch simulate``.

    ``scenario``: a bundled one (``paper_sim_n10``, ``turtlebot_exp_n5``,
    ``nominal_n10``, ``settled_attack_n6``, ``link_attack_n6``) or a scenario file. ``format``:
    ``mcap``, ``rosbag2-sqlite3`` or ``rosbag2-mcap``. ``seed``,
    ``duration`` (s), ``robots``, ``rate`` (Hz) default to the scenario's.
    ``overrides``: mission keys, e.g. ``{"detector.tau": 4}``. The robots'
    timing convention as ``meshwatch simulate``'s flags: ``timing``
    (``sync``, ``async`` or ``latency``), ``latency_steps`` (1 to 3),
    ``phases`` (``spread`` or ``random``), ``jitter_ms``, ``packet_loss``
    (a probability).

    Returns what was written: path, format, robots, simulated_s, messages,
    topics, seed and discoveries (robot, object, t_s).
    """
    return _native.simulate(
        scenario,
        os.fspath(out),
        format,
        seed,
        duration,
        robots,
        rate,
        _overrides(overrides),
        timing,
        latency_steps,
        phases,
        jitter_ms,
        packet_loss,
    )


class Report:
    """The result of :func:`analyze`.

    Attributes:
        json: the JSON report (as ``meshwatch analyze --report`` writes it)
            as a dict.
        events: every verdict transition: t_s, observer, subject, kind (the
            verdict entered), from, reason, and the evidence's fields as
            the JSON report has them, flattened: element, sign, samples,
            rate, lower, upper, object_x, object_y, silent_s, hidden_s and
            motion_* (mean_speed, speed_floor, decay_excess, decay_margin,
            travel_excess, travel_margin), null where the reason has none.
        samples: one row per pair and residual sample, pair by pair in time
            order: t_s, observer, subject, residual_{px,py,vx,vy},
            a_plus_*/a_minus_* (the eight windowed alarm rates A±),
            s_plus_*/s_minus_* (the CUSIGN test variables S±), switch_rate
            (H, null while the sign-switch detector does not run), verdict.
        verdicts: one row per pair and interval of constant verdict:
            observer, subject, verdict, from_s (the pair's first sample),
            to_s (the log's end for the last one).
        object_estimates: t_s, observer, source, x, y, error_m.
        summary: the text ``meshwatch analyze`` prints.
        incomplete: some input could not be used (the CLI exits 2).
        doubts: the model did not fit some robot (the CLI exits 3; see
            ``json["model_fit"]``).
        nothing_judged: why no pair was judged (one robot, no robot, no
            residual), or None when some was (the CLI exits 4 with it).
        rrd: the ``.rrd`` written, or None.

    The tables are ``pyarrow.Table`` objects over Rust's memory.
    """

    __slots__ = (
        "json",
        "events",
        "samples",
        "verdicts",
        "object_estimates",
        "summary",
        "incomplete",
        "doubts",
        "nothing_judged",
        "rrd",
        "_native",
    )

    def __init__(self, native: "_native.Analysis") -> None:
        self._native = native
        self.json: Dict[str, Any] = json.loads(native.json)
        self.events: pa.Table = pa.table(native.events)
        self.samples: pa.Table = pa.table(native.samples)
        self.verdicts: pa.Table = pa.table(native.verdicts)
        self.object_estimates: pa.Table = pa.table(native.object_estimates)
        self.summary: str = native.summary
        self.incomplete: bool = native.incomplete
        self.doubts: bool = native.doubts
        self.nothing_judged: Optional[str] = native.nothing_judged
        self.rrd: Optional[str] = os.fspath(native.rrd[0]) if native.rrd else None

    def bounds(self) -> Dict[str, Tuple[float, float, float]]:
        """The alarm-rate bounds in force, ``{"+": (lower, E[A+], upper),
        "-": (...)}``, from the report's parameters (``bounds_source`` there
        says which bounds they are: the budget's quantiles by default,
        Corollary 2's Omega with ``detector.bounds = "paper"``)."""
        c = self.json["parameters"]["computed"]
        return {
            s: (c[k]["lower"], c[k]["expected"], c[k]["upper"])
            for s, k in (("+", "bounds_plus"), ("-", "bounds_minus"))
        }

    def __repr__(self) -> str:
        return (
            f"meshwatch.Report({len(self.json['robots'])} robots, "
            f"{self.json['duration_s']:.1f} s, {self.events.num_rows} events, "
            f"{self.samples.num_rows} samples)"
        )


def analyze(
    paths: Paths,
    mission: Optional[PathLike] = None,
    overrides: Union[Mapping[str, Scalar], Iterable[str], None] = None,
    profile: Optional[str] = None,
    rrd: Optional[PathLike] = None,
    *,
    observer: Optional[str] = None,
    residuals: bool = False,
    samples: bool = True,
    msg_paths: Sequence[PathLike] = (),
) -> Report:
    """Replays recordings through the detectors, as ``meshwatch analyze``.

    ``paths``: one recording or several merged by log time. ``mission``: a
    mission file (TOML) over the one the log embeds; ``overrides``: mission
    keys over both (``{"detector.tau": 4}`` or ``["detector.tau=4"]``).
    ``profile``: ``received`` or ``odometry`` (default: received when the
    log has ``/<r>/received`` topics). ``rrd``: also write the drawing to
    this ``.rrd`` file, the one ``meshwatch analyze --rrd`` writes
    (``observer`` and ``residuals`` as ``--observer`` and ``--residuals``).
    ``samples=False`` keeps no detector series (``Report.samples`` is then
    empty), for long logs.
    """
    native = _native.analyze(
        _paths(paths),
        os.fspath(mission) if mission is not None else None,
        _overrides(overrides),
        profile,
        _paths(msg_paths) if msg_paths else [],
        os.fspath(rrd) if rrd is not None else None,
        observer,
        residuals,
        samples,
    )
    return Report(native)


def tune(
    paths: Paths,
    grid: Union[Mapping[str, Any], Iterable[str]],
    mission: Optional[PathLike] = None,
    overrides: Union[Mapping[str, Scalar], Iterable[str], None] = None,
    profile: Optional[str] = None,
    *,
    jobs: Optional[int] = None,
    out: Optional[PathLike] = None,
    rrd: Optional[PathLike] = None,
    png: Optional[PathLike] = None,
) -> pa.Table:
    """Replays every log under every setting of a grid, as ``meshwatch tune``.

    ``grid``: ``{"detector.tau": [3, 4], "detector.ell": "50..100:25"}`` or
    ``["detector.tau=3,4", ...]`` (the settings are the Cartesian product).
    ``overrides``: fixed mission keys for every setting. ``jobs``: threads
    (default: one per core). ``out`` (``.csv`` or ``.json``), ``rrd`` and
    ``png`` write what ``tune --out/--rrd/--png`` write.

    Returns one row per setting with the columns of ``tune --out x.csv`` in
    its order and row order: the grid keys (as text), logs, scored_logs (the
    logs with ground truth, the only ones scored), isolated (robots
    isolated, over every log), attacked, detected, missed,
    false_isolations, honest_pair_hours, false_isolations_per_pair_hour,
    promised_per_pair_hour,
    median_detection_delay_s, worst_detection_delay_s (``inf`` for a missed
    attack), time_outside_bounds, signature_delay_s, object_error_m, pareto.
    The floats are exact; the CSV rounds them. The CSV text itself is in the
    table's schema metadata under ``b"meshwatch.csv"``.
    """
    table, csv = _native.tune(
        _paths(paths),
        grid_specs(grid),
        os.fspath(mission) if mission is not None else None,
        _overrides(overrides),
        profile,
        jobs,
        os.fspath(out) if out is not None else None,
        os.fspath(rrd) if rrd is not None else None,
        os.fspath(png) if png is not None else None,
    )
    t = pa.table(table)
    return t.replace_schema_metadata({b"meshwatch.csv": csv.encode()})
