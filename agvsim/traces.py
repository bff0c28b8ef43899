"""Saved episode traces: one ``.npz`` file that ``agvsim render --trace`` draws without simulating.

An engineer who saw a deadlock in ``agvsim evaluate`` wants to watch that very episode, not a new
simulation that may differ (another machine, another build, a policy file that has moved on). So
:func:`save_trace` writes everything a replay needs into one file: the
:class:`~agvsim.episode.EpisodeTrace` arrays, and a JSON header with the warehouse itself (its
data and sha256, as a checkpoint embeds it: :func:`agvsim.layout.layout_record`), the
:class:`~agvsim.grid.GridConfig`, the world (its registered name, :mod:`agvsim.worlds`; for a
physical world how it executed moves and its :class:`~agvsim.physics.config.PhysicsConfig`), the
actor's name, the seed and episode index, the
step time and the episode's metrics. :func:`load_trace` checks all of it, and with
:func:`check_states` that every state in it is one a world can reach (no AGV on a shelf or two in
one cell, no leg 99, no NaN pose, no time going back), and returns a :class:`SavedTrace`; whatever
is wrong is one :class:`TraceError` line naming the file (and the array, step and AGV at fault).

The file is a zip of ``.npy`` arrays that ``numpy.load`` reads, written here rather than by
``numpy.savez`` because that stamps each member with the wall-clock time: here every member has a
fixed date, so the same trace always gives the same bytes. It is written atomically.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .atomic import read_bytes, write_atomic
from .episode import EpisodeTrace
from .grid import GridConfig
from .layout import Layout, layout_from_record, layout_record
from .typed import read
from .worlds import EVENTS, EXECUTIONS, world_entry, world_names

if TYPE_CHECKING:
    from .physics.config import PhysicsConfig

FORMAT = "agvsim-trace"
VERSION = 1
HEADER = "header"
"""The member holding the JSON header (UTF-8 bytes as a ``uint8`` array)."""

_DATE = (1980, 1, 1, 0, 0, 0)  # the earliest date a zip can hold: no wall clock in the file
_STATE = ("targets", "phases", "kinds", "failed", "done", "io_open")
_ARRAYS = ("cells", "moves", "events", *_STATE, "poses", "contacts", "times")
_REQUIRED = ("cells", "moves", "events", *_STATE)
_PHYSICS_REQUIRED = ("poses", "times")


class TraceError(ValueError):
    """A trace file that cannot be used: missing, foreign, from another version, or inconsistent."""


@dataclass(frozen=True)
class SavedTrace:
    """A trace as :func:`load_trace` returns it: the episode and everything needed to draw it."""

    trace: EpisodeTrace
    layout: Layout
    config: GridConfig
    world: str
    """The registered name of the world it ran in (:func:`agvsim.worlds.world_names`)."""
    execution: str | None
    """How a physical world executed moves (:data:`agvsim.worlds.EXECUTIONS`); None otherwise."""
    physics: PhysicsConfig | None
    """The :class:`~agvsim.physics.config.PhysicsConfig` of a physical world; None otherwise."""
    actor: str
    seed: int
    episode: int
    step_time: float
    """Seconds one grid step stands for (cell size over speed)."""
    metrics: dict[str, float]
    path: Path | None = None

    @property
    def steps(self) -> int:
        """Steps the episode took (``T``)."""
        return len(self.trace.moves)


# ---------------------------------------------------------------------- save
def save_trace(
    path: str | Path,
    trace: EpisodeTrace,
    *,
    layout: Layout,
    config: GridConfig,
    world: str,
    actor: str,
    seed: int,
    episode: int = 0,
    step_time: float | None = None,
    execution: str | None = None,
    physics=None,
    metrics: dict[str, float] | None = None,
) -> Path:
    """Write ``trace`` and what it came from to ``path`` (one ``.npz`` file), atomically.

    Args:
        path: the file to write (its folder is created).
        trace: an episode recorded with ``run_episodes(..., trace=True)``.
        layout, config: the warehouse and grid world it ran in.
        world: a registered world name; a physical world's trace needs ``poses`` and ``times``.
        actor: the name of what chose the moves (shown by ``agvsim render``).
        seed, episode: which episode of which seed it was (the seed rule).
        step_time: seconds per grid step (default ``config.cell_size / config.speed``).
        execution: physical worlds only: ``lockstep`` (the default), ``async`` or ``async-reserve``.
        physics: physical worlds only: its ``PhysicsConfig`` (default ``PhysicsConfig()``).
        metrics: the episode's metrics, as the runner reported them.

    Raises:
        ValueError: the trace lacks arrays the file needs or they disagree (one line).
    """
    if world not in world_names():
        raise ValueError(f"trace world must be one of {', '.join(world_names())}, got {world!r}")
    if world_entry(world).physical:
        from .physics.config import PhysicsConfig

        execution = execution or EXECUTIONS[0]
        physics = physics or PhysicsConfig()
    elif execution is not None or physics is not None:
        raise ValueError(f"a {world} trace has no physics execution or physics config")
    header = {
        "format": FORMAT,
        "version": VERSION,
        "world": world,
        "execution": execution,
        "physics": None if physics is None else asdict(physics),
        "actor": str(actor),
        "seed": int(seed),
        "episode": int(episode),
        "step_time": float(config.cell_size / config.speed if step_time is None else step_time),
        "metrics": {k: _json_number(v) for k, v in (metrics or {}).items()},
        "config": asdict(config),
        "layout": layout_record(layout),
    }
    arrays = _arrays(trace)
    _check(arrays, header, layout, config, f"trace of {actor!r}", ValueError)
    check_states(
        arrays, layout, world=world, execution=execution, physics=physics, where=f"trace of {actor!r}"
    )
    text = json.dumps(header, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    members = {HEADER: np.frombuffer(text.encode(), dtype=np.uint8), **arrays}
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in members.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(array), allow_pickle=False)
            archive.writestr(info, member.getvalue())
    return write_atomic(path, lambda f: f.write(buffer.getvalue()))


def _json_number(value) -> float | None:
    """A metric as JSON can hold it: NaN (no delivery time, lifelong success) becomes null."""
    value = float(value)
    return value if math.isfinite(value) else None


def _arrays(trace: EpisodeTrace) -> dict[str, np.ndarray]:
    """The trace's arrays by member name (events as ``[E, 3]`` step, AGV, index into EVENTS)."""
    events = np.array(
        [(step, agv, EVENTS.index(kind)) for step, agv, kind in trace.events], dtype=np.int64
    ).reshape(-1, 3)
    out = {"events": events}
    for name in _ARRAYS:
        value = events if name == "events" else getattr(trace, name)
        if value is not None:
            out[name] = np.asarray(value)
    return out


# ---------------------------------------------------------------------- load
def load_trace(path: str | Path) -> SavedTrace:
    """Read and check a trace written by :func:`save_trace`; one-line :class:`TraceError` otherwise."""
    path = Path(path)
    members = _read(path)
    header = _header(members, path)
    layout = _layout(header, path)
    config = _config(header, path)
    physics = None
    if world_entry(header["world"]).physical:
        from .physics.config import PhysicsConfig

        physics = _typed(PhysicsConfig, header["physics"], path, "physics")
    arrays = {name: members[name] for name in _ARRAYS if name in members}
    _check(arrays, header, layout, config, str(path), TraceError)
    check_states(
        arrays, layout, world=header["world"], execution=header["execution"], physics=physics, where=str(path)
    )
    events = [(int(s), int(a), EVENTS[int(k)]) for s, a, k in arrays.pop("events").tolist()]
    trace = EpisodeTrace(events=events, **arrays)
    metrics = {k: math.nan if v is None else float(v) for k, v in header["metrics"].items()}
    return SavedTrace(
        trace=trace,
        layout=layout,
        config=config,
        world=header["world"],
        execution=header["execution"],
        physics=physics,
        actor=header["actor"],
        seed=header["seed"],
        episode=header["episode"],
        step_time=header["step_time"],
        metrics=metrics,
        path=path,
    )


def _read(path: Path) -> dict[str, np.ndarray]:
    raw = read_bytes(path, "trace file", TraceError)
    if not zipfile.is_zipfile(io.BytesIO(raw)):
        raise TraceError(f"{path}: not an agvsim trace (not an .npz file)")
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
            return {name: npz[name] for name in npz.files}
    except Exception as err:  # zipfile, zlib and numpy raise many kinds for damaged bytes
        raise TraceError(f"{path}: damaged trace file ({type(err).__name__}: {err})") from None


_HEADER_FIELDS = {
    "world": str,
    "actor": str,
    "seed": int,
    "episode": int,
    "step_time": (int, float),
    "metrics": dict,
    "config": dict,
    "layout": dict,
}


def _header(members: dict, path: Path) -> dict:
    raw = members.get(HEADER)
    try:
        header = json.loads(raw.tobytes().decode()) if raw is not None and raw.dtype == np.uint8 else None
    except (UnicodeDecodeError, ValueError):
        header = None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise TraceError(f"{path}: not an agvsim trace (no '{FORMAT}' header)")
    if header.get("version") != VERSION:
        raise TraceError(f"{path}: trace version {header.get('version')!r} is not {VERSION}")
    for key, kind in _HEADER_FIELDS.items():
        value = header.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise TraceError(f"{path}: trace header field '{key}' is missing or of the wrong type")
    if header["world"] not in world_names():
        raise TraceError(f"{path}: trace world {header['world']!r} is not one of {', '.join(world_names())}")
    if world_entry(header["world"]).physical and header.get("execution") not in EXECUTIONS:
        raise TraceError(
            f"{path}: trace execution {header.get('execution')!r} is not one of {', '.join(EXECUTIONS)}"
        )
    return header


def _layout(header: dict, path: Path) -> Layout:
    try:
        return layout_from_record(header["layout"], source=f"{path} layout")
    except (ValueError, TypeError) as err:
        raise TraceError(str(err).splitlines()[0]) from None


def _config(header: dict, path: Path) -> GridConfig:
    return _typed(GridConfig, header["config"], path, "config")


def _typed(cls, data, path: Path, field: str):
    if not isinstance(data, dict):
        raise TraceError(f"{path}: trace header field '{field}' is missing or not a table")
    try:
        return read(cls, data, f"{path} {field}")
    except (ValueError, TypeError) as err:
        raise TraceError(str(err).splitlines()[0]) from None


# ---------------------------------------------------------------------- consistency
def _check(arrays: dict, header: dict, layout: Layout, config: GridConfig, where: str, error) -> None:
    """Every array the file needs, with shapes and types that agree with each other (their values:
    :func:`check_states`)."""
    physics = world_entry(header["world"]).physical
    for name in (*_REQUIRED, *(_PHYSICS_REQUIRED if physics else ())):
        if name not in arrays:
            raise error(f"{where}: trace has no '{name}' array")
    n, n_io = config.n_agvs, len(layout.io_points)
    cells = arrays["cells"]
    if cells.ndim != 2 or cells.shape[1] != n or len(cells) < 1:
        raise error(f"{where}: trace 'cells' has shape {cells.shape}, expected [T + 1, {n}] ({n} AGVs)")
    steps = len(cells) - 1
    expected = {
        "moves": ((steps, n), "i"),
        "events": ((None, 3), "i"),
        "targets": ((steps + 1, n), "i"),
        "phases": ((steps + 1, n), "i"),
        "kinds": ((steps + 1, n), "i"),
        "failed": ((steps + 1, n), "b"),
        "done": ((steps + 1, n), "b"),
        "io_open": ((steps + 1, n_io), "b"),
        "poses": ((steps + 1, n, 3), "f"),
        "contacts": ((steps, n, None), "i"),
        "times": ((steps + 1,), "f"),
    }
    if cells.dtype.kind not in "iu":
        raise error(f"{where}: trace 'cells' holds {cells.dtype}, expected integers")
    for name, (shape, kind) in expected.items():
        if name not in arrays:
            continue
        a = arrays[name]
        fits = a.ndim == len(shape) and all(s is None or s == d for s, d in zip(shape, a.shape, strict=False))
        if not fits:
            want = "[" + ", ".join("*" if s is None else str(s) for s in shape) + "]"
            raise error(f"{where}: trace '{name}' has shape {a.shape}, expected {want} ({steps} steps)")
        if a.dtype.kind not in {"i": "iu", "b": "b", "f": "fiu"}[kind]:
            raise error(f"{where}: trace '{name}' holds {a.dtype}, expected {_KINDS[kind]}")


_KINDS = {"i": "integers", "b": "booleans", "f": "numbers"}


# ---------------------------------------------------------------------- possible states
YAW_LIMIT = 2 * math.pi
"""The largest yaw (rad) a pose may hold: the physics reports yaw wrapped to [-pi, pi]."""


def check_states(
    arrays: dict[str, np.ndarray],
    layout: Layout,
    *,
    world: str,
    execution: str | None = None,
    physics: PhysicsConfig | None = None,
    where: str = "trace",
) -> None:
    """Refuse a trace whose arrays (shapes already checked) hold a state no world can reach.

    A replay draws what the file says without simulating, so an edited or damaged file would
    otherwise show an AGV inside a shelf, two AGVs in one cell or a pose far off the floor as if
    the episode had done it. Checked here: cells and targets on the layout's passable cells,
    one AGV per cell (except where physics executes moves asynchronously: there an AGV's cell is
    the one its centre is in, and two small AGVs may share one), moves among the five, legs
    and task kinds that exist, poses finite and on the floor with a wrapped yaw, contact ticks
    not negative, times finite, from 0 and never going back, and events naming steps and AGVs of
    the episode. Step 0 is the state after reset; the move of step ``t`` is row ``t - 1``.

    Raises:
        TraceError: the first impossible value, in one line naming the array, the step and the AGV.
    """
    from .grid.lifecycle import IDLE, PARK
    from .moves import N_MOVES
    from .tasks import INBOUND, OUTBOUND

    def refuse(name: str, index: tuple, what: str, after: int = 0) -> None:
        step = f"step {int(index[0]) + after}"
        agv = f", AGV {int(index[1])}" if len(index) > 1 and name != "io_open" else ""
        raise TraceError(f"{where}: trace '{name}' at {step}{agv} {what}")

    def first(bad: np.ndarray):
        hits = np.argwhere(bad)
        return tuple(hits[0]) if len(hits) else None

    for name in ("cells", "targets"):
        cells = arrays[name]
        at = first((cells < 0) | (cells >= layout.n_cells))
        if at is not None:
            refuse(name, at, f"holds cell {int(cells[at])}, outside the layout's 0..{layout.n_cells - 1}")
        at = first(~layout.passable[cells])
        if at is not None:
            row, col = (int(v) for v in layout.rc(int(cells[at])))
            refuse(name, at, f"holds cell {int(cells[at])} (row {row}, col {col}), a shelf or obstacle")
    if not (world_entry(world).physical and execution != EXECUTIONS[0]):
        cells = arrays["cells"]
        order = np.argsort(cells, axis=1, kind="stable")
        ranked = np.take_along_axis(cells, order, axis=1)
        at = first(ranked[:, 1:] == ranked[:, :-1])
        if at is not None:
            step, k = at
            a, b = sorted((int(order[step, k]), int(order[step, k + 1])))
            refuse("cells", (step, a), f"shares cell {int(ranked[step, k])} with AGV {b}")
    ranges = {
        "moves": (0, N_MOVES - 1, 1),
        "phases": (IDLE, PARK, 0),
        "kinds": (min(OUTBOUND, INBOUND), max(OUTBOUND, INBOUND), 0),
    }
    for name, (low, high, after) in ranges.items():
        values = arrays[name]
        at = first((values < low) | (values > high))
        if at is not None:
            refuse(name, at, f"holds {int(values[at])}, outside {low}..{high}", after)
    if "poses" in arrays:
        cell_size = physics.cell_size if physics is not None else 1.0
        poses = arrays["poses"].astype(np.float64)
        at = first(~np.isfinite(poses).all(axis=2))
        if at is not None:
            refuse("poses", at, f"holds {tuple(float(v) for v in poses[at])}, not finite")
        for axis, (extent, label) in enumerate(((layout.width, "x"), (layout.height, "y"))):
            value = poses[..., axis]  # a cell of slack around the floor: bodies pushed at its edge
            at = first((value < -cell_size) | (value > (extent + 1) * cell_size))
            if at is not None:
                refuse(
                    "poses",
                    at,
                    f"holds {label} = {float(value[at]):g} m, off the {extent * cell_size:g} m floor",
                )
        at = first(np.abs(poses[..., 2]) > YAW_LIMIT)
        if at is not None:
            refuse("poses", at, f"holds yaw {float(poses[at][2]):g} rad, beyond +-2 pi")
    if "contacts" in arrays:
        at = first((arrays["contacts"] < 0).any(axis=2))
        if at is not None:
            refuse("contacts", at, "holds negative contact ticks", 1)
    if "times" in arrays:
        times = arrays["times"].astype(np.float64)
        at = first(~np.isfinite(times) | (times < 0))
        if at is not None:
            refuse("times", at, f"holds {float(times[at]):g} s, not a time since the episode began")
        at = first(np.diff(times) < 0)
        if at is not None:
            refuse(
                "times",
                (at[0] + 1,),
                f"goes back from {float(times[at[0]]):g} s to {float(times[at[0] + 1]):g} s",
            )
    events = arrays["events"]
    steps, n = arrays["moves"].shape
    at = first((events[:, 0] < 1) | (events[:, 0] > steps))
    if at is not None:
        raise TraceError(
            f"{where}: trace 'events' row {int(at[0])} names step {int(events[at[0], 0])}, outside 1..{steps}"
        )
    at = first((events[:, 1] < 0) | (events[:, 1] >= n))
    if at is not None:
        raise TraceError(
            f"{where}: trace 'events' at step {int(events[at[0], 0])} names AGV {int(events[at[0], 1])}, outside 0..{n - 1}"
        )
    at = first((events[:, 2] < 0) | (events[:, 2] >= len(EVENTS)))
    if at is not None:
        raise TraceError(
            f"{where}: trace 'events' at step {int(events[at[0], 0])}, AGV {int(events[at[0], 1])} names kind "
            f"{int(events[at[0], 2])}, outside 0..{len(EVENTS) - 1}"
        )


__all__ = ["FORMAT", "VERSION", "SavedTrace", "TraceError", "check_states", "load_trace", "save_trace"]
