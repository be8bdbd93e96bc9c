"""Type stubs of meshwatch._native, the Rust half of the package (use the
wrappers in ``meshwatch`` and ``meshwatch.campaign``)."""

from typing import Any, List, Optional, Sequence, Tuple

__version__: str

Setting = List[Tuple[str, str]]

class MeshwatchError(Exception):
    """A meshwatch failure; the message is the CLI's (after ``meshwatch: error:``)."""

class Table:
    """An Arrow table owned by Rust, read in place through the Arrow PyCapsule interface."""

    @property
    def num_rows(self) -> int: ...
    @property
    def column_names(self) -> List[str]: ...
    def __len__(self) -> int: ...
    def __arrow_c_stream__(self, requested_schema: Optional[Any] = None) -> Any: ...
    def __arrow_c_schema__(self) -> Any: ...
    def buffer_addresses(self, name: str) -> List[List[int]]: ...

class Analysis:
    json: str
    summary: str
    incomplete: bool
    doubts: bool
    nothing_judged: Optional[str]
    events: Table
    samples: Table
    verdicts: Table
    object_estimates: Table
    rrd: Optional[Tuple[str, Optional[int], int]]

def info(
    paths: Sequence[str],
    msg_paths: Sequence[str] = ...,
    scan: bool = False,
    mission: Optional[str] = None,
    sets: Sequence[str] = ...,
) -> str: ...
def simulate(
    scenario: str,
    out: str,
    format: str = "mcap",
    seed: Optional[int] = None,
    duration: Optional[float] = None,
    robots: Optional[int] = None,
    rate: Optional[float] = None,
    sets: Sequence[str] = ...,
    timing: Optional[str] = None,
    latency_steps: Optional[int] = None,
    phases: Optional[str] = None,
    jitter_ms: Optional[float] = None,
    packet_loss: Optional[float] = None,
) -> dict: ...
def analyze(
    paths: Sequence[str],
    mission: Optional[str] = None,
    sets: Sequence[str] = ...,
    profile: Optional[str] = None,
    msg_paths: Sequence[str] = ...,
    rrd: Optional[str] = None,
    observer: Optional[str] = None,
    residuals: bool = False,
    series: bool = True,
) -> Analysis: ...
def tune(
    logs: Sequence[str],
    grids: Sequence[str],
    mission: Optional[str] = None,
    sets: Sequence[str] = ...,
    profile: Optional[str] = None,
    jobs: Optional[int] = None,
    out: Optional[str] = None,
    rrd: Optional[str] = None,
    png: Optional[str] = None,
) -> Tuple[Table, str]: ...
def grid_settings(
    grids: Sequence[str], mission: Optional[Tuple[str, str]] = None, sets: Sequence[str] = ...
) -> List[Setting]: ...
def pieces_schema(keys: Sequence[str]) -> Table: ...
def tune_pieces(
    log: str,
    settings: Sequence[Setting],
    mission: Optional[Tuple[str, str]] = None,
    sets: Sequence[str] = ...,
    profile: Optional[str] = None,
) -> Table: ...
def merge(
    settings: Sequence[Setting], logs: Sequence[str], pieces: Any
) -> Tuple[Table, str, List[Tuple[str, Setting]], List[Tuple[str, Setting, str]]]: ...
def _panic() -> None: ...
def _spin(seconds: float) -> int: ...
