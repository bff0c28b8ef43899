"""League of Robot Runners (LoRR) problems: the lifelong benchmark's problem JSON read into agvsim.

A LoRR problem (the start kit's ``Input_Output_Format.md``, 2026 format; the 2023/2024 files are
read too, since their extra fields are optional) is a JSON file whose paths are relative to it:

- ``mapFile``: a MovingAI-style map; ``@`` and ``T`` are obstacles, ``.`` free, ``E`` (emitter)
  and ``S`` (service) cells free cells that become agvsim output and input points;
- ``agentFile``: a count line, then one start cell per line (``row * width + col``);
- ``taskFile``: a count line, then one task per line: comma-separated cells, the errands in the
  order they must be visited (one cell in the 2023 format, several since 2024);
- ``teamSize`` (robots, the first ``teamSize`` starts), ``numTasksReveal`` (``int(numTasksReveal
  x teamSize)`` tasks are kept revealed), ``agentCounter`` (ticks per forward or rotate action,
  default 10) and ``delayConfig`` (seeded delays: ``eventModel`` ``bernoulli`` or ``poisson``,
  ``pDelay``, ``minDelay``/``maxDelay`` ticks, ``durationModel`` ``uniform`` or ``gaussian``
  with ``gaussMeanRatio``/``gaussStdRatio``, ``seed``). Lines starting with ``#`` are comments.

Every error is one :class:`LorrError` line that starts with the problem file and names the field
(and for the agents and tasks files the line), so a hand-edited problem can be fixed.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

from .atomic import read_text
from .layout import Layout, LayoutError, load_layout
from .layout.cells import where

EVENT_MODELS = ("bernoulli", "poisson")
DURATION_MODELS = ("uniform", "gaussian")


class LorrError(LayoutError):
    """A LoRR problem that cannot be used; the message starts with the file and names the field."""


@dataclass(frozen=True)
class DelayConfig:
    """LoRR's ``delayConfig``: which robots are held up at each tick and for how long."""

    seed: int = 0
    """Seeds the delay draws (the same problem gives the same delays whatever ``--seed``)."""
    min_delay: int = 1
    """Fewest ticks a delay lasts (``minDelay``, >= 1)."""
    max_delay: int = 1
    """Most ticks a delay lasts (``maxDelay``, >= ``minDelay``)."""
    event_model: str = "bernoulli"
    """``bernoulli``: each robot not delayed is with probability ``p_delay`` per tick; ``poisson``:
    a Poisson(``teamSize x p_delay``) number of them, chosen at random."""
    p_delay: float = 0.0
    """Per-robot, per-tick delay probability (``pDelay``, 0 to 1); 0 turns delays off."""
    duration_model: str = "uniform"
    """``uniform`` on ``[min_delay, max_delay]`` or ``gaussian`` (rounded, clipped to it)."""
    gauss_mean_ratio: float = 0.5
    """Mean of the ``gaussian`` durations, as a fraction of the way from min to max."""
    gauss_std_ratio: float = 0.0
    """Standard deviation of the ``gaussian`` durations, as a fraction of ``max - min``."""


@dataclass(frozen=True)
class LorrProblem:
    """A loaded LoRR problem: the agvsim layout of its map, start cells, tasks and timing."""

    path: Path
    layout: Layout
    starts: tuple[int, ...]
    """Flat start cell of each of the ``teamSize`` robots."""
    tasks: tuple[tuple[int, ...], ...]
    """Errand cells of each task of the task file, in visiting order (revealed cyclically)."""
    num_tasks_reveal: float
    agent_counter: int
    delay: DelayConfig

    @property
    def team_size(self) -> int:
        return len(self.starts)

    @property
    def reveal(self) -> int:
        """Tasks kept revealed (open or in progress): ``int(numTasksReveal x teamSize)``, at least 1."""
        return max(1, int(self.num_tasks_reveal * self.team_size))


def is_lorr_problem(data) -> bool:
    """Whether parsed JSON is a LoRR problem rather than an agvsim layout (it names a map file)."""
    return isinstance(data, dict) and "mapFile" in data


def load_lorr(path: str | os.PathLike) -> LorrProblem:
    """Read a LoRR problem JSON and the map, agents and tasks files it names (module docstring)."""
    path = Path(path)
    data = _read_json(path)
    if not is_lorr_problem(data):
        raise LorrError(
            f"{path}: field 'mapFile': missing (a LoRR problem names its map, agents and tasks files)"
        )
    fields = _Fields(path, data)
    team = fields.integer("teamSize", low=1)
    reveal = fields.number("numTasksReveal", default=1.0, low=0.0, strict=True)
    counter = fields.integer("agentCounter", default=10, low=1)
    if "agentSize" in data:
        fields.number("agentSize", low=0.0, strict=True)
    delay = _delay_config(path, data.get("delayConfig", {}))
    fields.file("mapFile")
    layout = _map(path)
    starts = _agents(path, fields.file("agentFile"), layout, team)
    tasks = _tasks(path, fields.file("taskFile"), layout)
    return LorrProblem(path, layout, starts, tasks, reveal, counter, delay)


# ---------------------------------------------------------------------- parts of the problem
def _map(problem: Path) -> Layout:
    """The map as agvsim reads ``--layout problem.json`` (:func:`agvsim.layout.load_layout`)."""
    try:
        return load_layout(problem)
    except LayoutError as err:
        raise LorrError(str(err)) from None


def _agents(problem: Path, file: Path, layout: Layout, team: int) -> tuple[int, ...]:
    lines = _lines(problem, "agentFile", file)
    count = _count(problem, "agentFile", file, lines)
    if count < team:
        raise LorrError(f"{problem}: field 'teamSize' is {team} but agentFile {file} has {count} starts")
    if len(lines) - 1 < team:
        raise LorrError(
            f"{problem}: field 'agentFile': {file} says {count} starts but has {len(lines) - 1} start lines"
        )
    starts = []
    for number, text in lines[1 : team + 1]:
        cell = _cells(problem, "agentFile", file, number, text, layout)[0]
        starts.append(cell)
    seen: dict[int, int] = {}
    for k, cell in enumerate(starts):
        if cell in seen:
            r, c = layout.rc(cell)
            raise LorrError(
                f"{problem}: field 'agentFile': {file}: robots {seen[cell]} and {k} both start at {where(r, c)}"
            )
        seen[cell] = k
    return tuple(starts)


def _tasks(problem: Path, file: Path, layout: Layout) -> tuple[tuple[int, ...], ...]:
    lines = _lines(problem, "taskFile", file)
    count = _count(problem, "taskFile", file, lines)
    if count < 1 or len(lines) - 1 < count:
        raise LorrError(
            f"{problem}: field 'taskFile': {file} says {count} tasks but has {len(lines) - 1} task lines"
        )
    return tuple(tuple(_cells(problem, "taskFile", file, n, t, layout)) for n, t in lines[1 : count + 1])


def _cells(problem: Path, field: str, file: Path, number: int, text: str, layout: Layout) -> list[int]:
    """The comma-separated cells of one line, each a passable cell of the map."""
    what = "start" if field == "agentFile" else "errand"
    words = [w.strip() for w in text.split(",")]
    if field == "agentFile":
        words = words[:1]
    out = []
    for word in words:
        at = f"{problem}: field '{field}': {file} line {number}"
        if not word.lstrip("-").isdecimal():
            raise LorrError(f"{at}: expected a cell number (row * width + col), got {word!r}")
        cell = int(word)
        if not 0 <= cell < layout.n_cells:
            raise LorrError(
                f"{at}: {what} {cell} is outside the {layout.height}x{layout.width} map (0..{layout.n_cells - 1})"
            )
        if not layout.passable[cell]:
            r, c = layout.rc(cell)
            raise LorrError(f"{at}: {what} {cell} = {where(r, c)} is an obstacle")
        out.append(cell)
    return out


def _delay_config(path: Path, raw) -> DelayConfig:
    if not isinstance(raw, dict):
        raise LorrError(f"{path}: field 'delayConfig': expected an object, got {type(raw).__name__}")
    fields = _Fields(path, raw, prefix="delayConfig.")
    event = fields.choice("eventModel", EVENT_MODELS)
    duration = fields.choice("durationModel", DURATION_MODELS)
    low = fields.integer("minDelay", default=1, low=1)
    high = fields.integer("maxDelay", default=low, low=low)
    return DelayConfig(
        seed=fields.integer("seed", default=0, low=0),
        min_delay=low,
        max_delay=high,
        event_model=event,
        p_delay=fields.number("pDelay", default=0.0, low=0.0, high=1.0),
        duration_model=duration,
        gauss_mean_ratio=fields.number("gaussMeanRatio", default=0.5, low=0.0, high=1.0),
        gauss_std_ratio=fields.number("gaussStdRatio", default=0.0, low=0.0),
    )


# ---------------------------------------------------------------------- reading
class _Fields:
    """Typed reads of a JSON object's fields, each error naming the file and the field."""

    def __init__(self, path: Path, data: dict, prefix: str = ""):
        self.path, self.data, self.prefix = path, data, prefix

    def fail(self, key: str, message: str) -> LorrError:
        return LorrError(f"{self.path}: field '{self.prefix}{key}': {message}")

    def get(self, key: str, default):
        if key not in self.data:
            if default is None:
                raise self.fail(key, "missing")
            return default
        return self.data[key]

    def integer(self, key: str, default: int | None = None, low: int | None = None) -> int:
        value = self.get(key, default)
        if not isinstance(value, int) or isinstance(value, bool):
            raise self.fail(key, f"expected an integer, got {json.dumps(value)}")
        if low is not None and value < low:
            raise self.fail(key, f"must be >= {low}, got {value}")
        return value

    def number(
        self, key: str, default: float | None = None, low: float = 0.0, high: float | None = None,
        strict: bool = False,
    ) -> float:  # fmt: skip
        value = self.get(key, default)
        ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
        if not ok:
            raise self.fail(key, f"expected a number, got {json.dumps(value)}")
        if value < low or (strict and value == low) or (high is not None and value > high):
            bounds = f"{'>' if strict else '>='} {low}" + (f" and <= {high}" if high is not None else "")
            raise self.fail(key, f"must be {bounds}, got {value}")
        return float(value)

    def choice(self, key: str, options: tuple[str, ...]) -> str:
        value = self.get(key, options[0])
        if value not in options:
            raise self.fail(key, f"unknown model {json.dumps(value)} (use {' or '.join(options)})")
        return value

    def file(self, key: str) -> Path:
        value = self.get(key, None)
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"expected a file name, got {json.dumps(value)}")
        file = self.path.parent / value
        if not file.is_file():
            raise self.fail(key, f"{file} not found")
        return file


def _read_json(path: Path):
    text = read_text(path, "problem file", LorrError)
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise LorrError(f"{path}:{err.lineno}:{err.colno}: invalid JSON: {err.msg}") from None
    except (ValueError, RecursionError) as err:
        raise LorrError(f"{path}: invalid JSON: {err}") from None


def _lines(problem: Path, field: str, file: Path) -> list[tuple[int, str]]:
    """``(line number, text)`` of the non-blank, non-comment lines of an agents or tasks file."""
    try:
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise LorrError(f"{problem}: field '{field}': cannot read {file}: {err}") from None
    return [(n, t) for n, t in enumerate(text.splitlines(), start=1) if t.strip() and not t.startswith("#")]


def _count(problem: Path, field: str, file: Path, lines: list[tuple[int, str]]) -> int:
    if not lines:
        raise LorrError(f"{problem}: field '{field}': {file} is empty (expected a count line)")
    number, text = lines[0]
    word = text.split(",")[0].strip()
    if not word.isdecimal():
        raise LorrError(f"{problem}: field '{field}': {file} line {number}: expected a count, got {text!r}")
    return int(word)


__all__ = [
    "DURATION_MODELS",
    "EVENT_MODELS",
    "DelayConfig",
    "LorrError",
    "LorrProblem",
    "is_lorr_problem",
    "load_lorr",
]
