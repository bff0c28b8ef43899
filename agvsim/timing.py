"""A calibrated timing model: how long each kind of grid move takes in physics, as a table.

The grid worlds stand for AGVs whose moves take time. Out of the box they guess it: the grid
counts ``cell_size / speed`` seconds a step and ``turn_time`` a quarter turn, and the
asynchronous grid (:mod:`agvsim.grid.asynchronous`) draws whole ticks of that length. A
:class:`TimingTable` replaces the guess with what physics measured for one AGV model
(``agvsim calibrate``, :mod:`agvsim.calibrate`; the committed tables are
``assets/timing/wheeled.toml`` and ``assets/timing/planar.toml``):

- **Move durations** of the four kinds physics reports (:data:`KINDS`: straight on, quarter turn,
  half turn, wait), each as a whole number of ticks of ``tick_s`` seconds plus a geometric tail:
  each further tick with probability ``tail``. :func:`fit_move` chooses both from the measured
  seconds: the base near the 10th percentile (so the short moves are as short as in physics),
  the tail so that the mean is the measured mean (what throughput depends on).
- **The grid's step and turn**: ``step_s`` (the mean straight move, seconds a cell) and
  ``turn_time`` (the mean quarter turn's extra seconds over a straight move), the two
  settings behind the grid world's clock and its delivery-time estimate
  (:meth:`TimingTable.grid_config`).

A table is read with :func:`load_table` (one line naming the file and field on bad input) and
written with :func:`table_text`. This module imports nothing above the ground floor, so every
world can take a table.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np

from .tomlio import dumps
from .typed import ConfigError, check, read, setting

KINDS = ("straight", "quarter", "half", "wait")
"""The move kinds of a table, in the order of :data:`agvsim.physics.comparison.MOVE_KINDS`
(straight, quarter turn, half turn, wait), which names the same kinds for reports."""


class TimingError(ValueError):
    """A timing table that cannot be used; one line naming the file (and the field)."""


@dataclass(frozen=True)
class MoveTime:
    """How long one kind of move takes: ``ticks`` ticks, then each further tick with probability ``tail``."""

    ticks: int = setting(1, ge=1)
    """Ticks every move of this kind takes at least."""
    tail: float = setting(0.0, ge=0, lt=1)
    """Probability of each further tick (a geometric tail; the mean adds ``tail / (1 - tail)``)."""

    def mean_ticks(self) -> float:
        """The mean number of ticks."""
        return self.ticks + self.tail / (1.0 - self.tail)

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True)
class Measured:
    """What physics measured for one kind (seconds): the figures a table is fitted to."""

    count: int = setting(0, ge=0)
    mean_s: float = setting(0.0, ge=0)
    p10_s: float = setting(0.0, ge=0)
    p50_s: float = setting(0.0, ge=0)
    p90_s: float = setting(0.0, ge=0)


@dataclass(frozen=True)
class Calibration:
    """Where a table's figures come from: the episodes ``agvsim calibrate`` played in physics."""

    policy: str = "shortest-path"
    layout: str = "paper"
    n_agvs: int = setting(5, ge=1)
    episodes: int = setting(1, ge=1)
    seed: int = setting(0, ge=0)
    rung: str = "async"
    """The validation rung played (``async`` for the wheeled model, ``planar`` for the planar one)."""
    throughput: float = setting(0.0, ge=0)
    """Tasks per hour of simulated time physics delivered in those episodes."""
    straight: Measured = field(default_factory=Measured)
    quarter: Measured = field(default_factory=Measured)
    half: Measured = field(default_factory=Measured)
    wait: Measured = field(default_factory=Measured)


@dataclass(frozen=True)
class TimingTable:
    """The fitted timing of one AGV model (module docstring)."""

    agv_model: Literal["wheeled", "planar"] = "wheeled"
    tick_s: float = setting(0.5, gt=0)
    """Seconds per tick of the asynchronous grid."""
    step_s: float = setting(1.0, gt=0)
    """The grid's seconds per step: the mean straight move (one cell)."""
    turn_time: float = setting(1.0, ge=0)
    """The grid's seconds per quarter turn: the mean quarter turn's extra time over a straight move."""
    straight: MoveTime = field(default_factory=MoveTime)
    quarter: MoveTime = field(default_factory=MoveTime)
    half: MoveTime = field(default_factory=MoveTime)
    wait: MoveTime = field(default_factory=MoveTime)
    measured: Calibration | None = None
    """The physics episodes the table was fitted to (for the reader; nothing uses it)."""

    def __post_init__(self) -> None:
        check(self)

    def moves(self) -> tuple[MoveTime, ...]:
        """The four kinds' :class:`MoveTime`, in :data:`KINDS` order."""
        return tuple(getattr(self, kind) for kind in KINDS)

    def mean_seconds(self) -> dict[str, float]:
        """Each kind's mean duration in seconds, as the table gives it."""
        return {kind: move.mean_ticks() * self.tick_s for kind, move in zip(KINDS, self.moves(), strict=True)}

    def grid_config(self, config):
        """``config`` (a :class:`~agvsim.grid.GridConfig`) with the grid's ``speed`` and
        ``turn_time`` from this table, for a cell of ``config.cell_size`` metres: the grid world's
        step time (its clock, so its throughput per hour) and delivery-time estimate."""
        return replace(config, speed=config.cell_size / self.step_s, turn_time=self.turn_time)


def fit_move(seconds: Sequence[float], tick_s: float, kind: str = "move") -> MoveTime:
    """The :class:`MoveTime` of measured ``seconds`` in ticks of ``tick_s``: the base tick count
    near the 10th percentile (never above the mean, at least 1), the tail so the mean is kept."""
    if len(seconds) == 0:
        raise ValueError(f"no {kind} move was measured: play more episodes")
    ticks = np.asarray(seconds, dtype=np.float64) / tick_s
    mean = float(ticks.mean())
    base = max(1, min(int(round(float(np.percentile(ticks, 10)))), math.floor(mean + 1e-9)))
    extra = max(0.0, mean - base)
    return MoveTime(ticks=base, tail=extra / (1.0 + extra))


def measured(seconds: Sequence[float]) -> Measured:
    """Count, mean and percentiles of one kind's measured ``seconds``."""
    if len(seconds) == 0:
        return Measured()
    p10, p50, p90 = (float(v) for v in np.percentile(seconds, (10, 50, 90)))
    return Measured(len(seconds), float(np.mean(seconds)), p10, p50, p90)


def fit_table(
    by_kind: dict[str, Sequence[float]], agv_model: str, tick_s: float, calibration: Calibration | None = None
) -> TimingTable:
    """The table of measured seconds per kind (keys :data:`KINDS`) for ``agv_model``."""
    moves = {kind: fit_move(by_kind[kind], tick_s, kind) for kind in KINDS}
    straight = float(np.mean(by_kind["straight"]))
    quarter = float(np.mean(by_kind["quarter"]))
    return TimingTable(
        agv_model=agv_model,  # type: ignore[arg-type]
        tick_s=tick_s,
        step_s=straight,
        turn_time=max(0.0, quarter - straight),
        measured=calibration,
        **moves,
    )


def table_text(table: TimingTable, command: str) -> str:
    """The TOML text of ``table``, headed by the ``command`` that measured it."""
    head = (
        f"# Calibrated move durations of the {table.agv_model} AGV model, fitted to asynchronous physics.\n"
        f"# Written by: {command}\n"
        "# Each kind takes `ticks` ticks of `tick_s` seconds, then each further tick with probability `tail`.\n\n"
    )
    return head + dumps(asdict(table))


def load_table(path: str | Path) -> TimingTable:
    """The table in file ``path``; one :class:`TimingError` line naming the file and field otherwise."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TimingError(f"{path}: timing table not found (agvsim calibrate writes one)") from None
    except (OSError, UnicodeDecodeError) as err:
        raise TimingError(f"{path}: cannot read timing table: {err}") from None
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError, RecursionError) as err:
        raise TimingError(f"{path}: invalid TOML: {err}") from None
    try:
        return read(TimingTable, data, where=str(path))
    except ConfigError as err:
        raise TimingError(str(err)) from None


__all__ = [
    "KINDS",
    "Calibration",
    "Measured",
    "MoveTime",
    "TimingError",
    "TimingTable",
    "fit_move",
    "fit_table",
    "load_table",
    "measured",
    "table_text",
]
