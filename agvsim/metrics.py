"""Route metrics per AGV, accumulated by the step functions of both worlds.

The paper reports path length, waits, turns and an estimated delivery time; we add tasks done,
conflicts (moves refused because of another AGV) and obstacle hits (refused by a static
obstacle, the edge or a one-way rule). Turns are counted in quarter turns, so a reversal counts
two. The estimated time of a step is ``cell_size / speed`` plus ``turn_time`` per quarter turn
for a move, and one step's duration for a wait or a refused move; a task's delivery time runs
from its assignment to its drop-off.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from .reward import TERMS

COUNTERS = (
    "path_length",
    "waits",
    "turns",
    "conflicts",
    "obstacle_hits",
    "tasks_done",
    "delivery_time",
    "duty_steps",
)
"""Per-AGV accumulators kept by the worlds (``delivery_time`` sums over finished tasks)."""


def episode_summaries(
    counters: dict[str, np.ndarray], returns: np.ndarray, step_time: float, turn_time: float
) -> dict[str, np.ndarray]:
    """Episode summaries of several envs: fleet totals, mean delivery time per task, reward terms.

    Args:
        counters: per-AGV counters ``[n_envs, N]``.
        returns: summed reward terms ``[5, n_envs, N]`` in ``reward.TERMS`` order.
        step_time, turn_time: seconds per step on duty and per quarter turn.
    """
    out = {name: counters[name].sum(axis=-1) for name in COUNTERS}
    out["route_time"] = out["duty_steps"] * step_time + out["turns"] * turn_time
    done = out["tasks_done"]
    with np.errstate(invalid="ignore", divide="ignore"):
        out["delivery_time"] = np.where(done > 0, out["delivery_time"] / np.maximum(done, 1), np.nan)
    per_term = returns.sum(axis=-1)
    for name, value in zip(TERMS, per_term, strict=True):
        out[name] = value
    out["reward"] = per_term.sum(axis=0)
    return out


SUMMATIONS = ("numpy", "sequential", "in-place")
"""The orders :func:`nan_mean` can add in (see there)."""


def nan_mean(values: Iterable[float], summation: str = "numpy") -> float:
    """The mean of the ``values`` that are not NaN; NaN when none is (no episode delivered a task,
    success in lifelong mode), without numpy's warning for an empty mean.

    ``summation`` is the order the values are added in. It decides only the last bit of the mean,
    but a command's figures must stay bit for bit what they were, so each keeps the one it has
    always used: ``numpy`` is numpy's (pairwise) sum of the values kept (``np.mean``: compare,
    validate, experiment); ``sequential`` adds them left to right (Python's ``sum``: the mean
    column of rollout); ``in-place`` is numpy's sum of every value with NaN counted as 0 where it
    stands (``np.nanmean``: evaluate and keep-best). The three agree but for rounding.
    """
    values = list(values)
    kept = [v for v in values if v == v]
    if not kept:
        return math.nan
    if summation == "numpy":
        return float(np.mean(kept))
    if summation == "sequential":
        return sum(kept) / len(kept)
    if summation == "in-place":
        return float(np.nanmean(values))
    raise ValueError(f"summation must be one of {', '.join(SUMMATIONS)}, got {summation!r}")


# ---------------------------------------------------------------------- the registry of names
@dataclass(frozen=True)
class Metric:
    """One episode metric as every table, CSV log and report shows it."""

    name: str
    """Key in the metric dicts of the worlds and the runner."""
    label: str
    """Human label with its unit, e.g. ``path length (m)``."""
    fmt: str = ".1f"
    """Format spec of one value in a table (CSV logs keep full precision)."""
    doc: str = ""
    """What it counts, for help texts and reports."""

    def format(self, value: float) -> str:
        """``value`` for a table: ``fmt``, with ``nan`` for a value that does not exist (no task
        delivered, no success in lifelong mode)."""
        value = float(value)
        return "nan" if math.isnan(value) else format(value, self.fmt)


_CONTACT_KINDS = ("shelf", "pillar", "conveyor", "wall", "agv")  # agvsim.physics.index.CONTACT_KINDS
METRICS: dict[str, Metric] = {
    m.name: m
    for m in (
        Metric("reward", "sum of rewards", doc="the paper's sum of rewards per episode, fleet total"),
        Metric("r_d", "r_d target", doc="+5 at the pick cell and at the I/O point"),
        Metric("r_g", "r_g progress", doc="+5 / -5 for a step closer to / farther from the target"),
        Metric("r_w", "r_w wait", doc="-1 per chosen wait"),
        Metric("r_t", "r_t step", doc="-1 per step on duty"),
        Metric("r_o", "r_o obstacle", doc="-2 per refused move"),
        Metric("path_length", "path length (m)", doc="distance driven on the grid, fleet total"),
        Metric("waits", "waits", doc="chosen waits on duty"),
        Metric("turns", "turns (quarter)", doc="quarter turns (a reversal counts two)"),
        Metric("conflicts", "conflicts", doc="moves refused because of another AGV"),
        Metric(
            "obstacle_hits",
            "obstacle hits",
            doc="moves refused by a static obstacle, the edge or a one-way rule",
        ),
        Metric("tasks_done", "tasks done", doc="tasks delivered"),
        Metric("delivery_time", "delivery time (s)", doc="mean estimated time from assignment to drop-off"),
        Metric("route_time", "route time (s)", doc="estimated time on duty, fleet total"),
        Metric("duty_steps", "steps on duty", ".0f", doc="AGV-steps with a task or parking"),
        Metric("steps", "steps", ".0f", doc="steps the episode ran"),
        Metric("success", "success", ".2f", doc="1 when every task of the episode was delivered"),
        Metric("throughput", "throughput (tasks/1000 steps)", ".1f", "lifelong deliveries per 1000 steps"),
        Metric("distance_driven", "distance driven (m)", ".2f", doc="physics: odometry, fleet total"),
        Metric("sim_time", "simulated time (s)", ".2f", doc="physics: simulated seconds"),
        Metric("energy", "energy (J)", ".0f", doc="physics: wheel torque times speed, integrated"),
        Metric("timeouts", "macro-step timeouts", ".0f", doc="physics: moves that did not settle in time"),
        Metric("min_clearance", "min clearance (m)", ".3f", doc="physics: least gap between two AGVs"),
        Metric("min_box_gap", "min box gap (m)", ".3f", doc="physics: least gap between two chassis boxes"),
        Metric(
            "delivery_time_measured",
            "measured delivery time (s)",
            doc="physics: mean simulated seconds from assignment to drop-off",
        ),
        Metric("deadlocks", "deadlocks", ".0f", doc="async physics: AGVs on duty that stood still too long"),
        Metric("safety_stops", "safety stops", ".0f", doc="async physics: stops by an AGV's safety layer"),
        Metric("reservation_waits", "reservation waits", ".0f", doc="async physics: waits for a cell token"),
        Metric("decisions", "decisions", ".0f", doc="async physics: moves asked of the actor, fleet total"),
        Metric(
            "move_time_mean", "mean move time (s)", ".2f", doc="async physics: simulated seconds per move"
        ),
        Metric("move_time_max", "longest move (s)", ".2f", doc="async physics: the slowest move"),
        *(
            Metric(
                f"contacts_{kind}", f"contacts with {kind}s" if kind != "agv" else "AGV-AGV contacts", ".0f"
            )
            for kind in _CONTACT_KINDS
        ),
    )
}
"""Every metric a world reports, by name."""

REWARD_METRICS = ("reward", *TERMS)
"""The sum of rewards and its five terms."""
ROUTE_METRICS = (
    "reward",
    "path_length",
    "waits",
    "turns",
    "delivery_time",
    "conflicts",
    "obstacle_hits",
    "tasks_done",
    "success",
)
"""What ``agvsim evaluate`` and the experiment report compare."""
LIFELONG_ROUTE_METRICS = tuple("throughput" if name == "success" else name for name in ROUTE_METRICS)
"""``ROUTE_METRICS`` in lifelong mode, where no episode succeeds (``success`` is NaN): deliveries per
1000 steps take its place."""


def throughput(episode: dict[str, float]) -> float:
    """Deliveries per 1000 steps of one episode's metrics (its ``tasks_done`` and ``steps``): what a
    lifelong run is judged by, the same figure in ``agvsim evaluate`` and ``agvsim compare``."""
    return 1000.0 * episode["tasks_done"] / max(episode["steps"], 1)


ROLLOUT_METRICS = (
    *REWARD_METRICS,
    *(name for name in COUNTERS if name != "duty_steps"),
    "route_time",
    "success",
)
"""Rows of the ``agvsim rollout`` table: the rewards, every route counter but ``duty_steps`` (which
``route_time`` prices), then ``route_time`` and ``success``."""
TRAINING_CSV = (
    *REWARD_METRICS,
    "path_length",
    "waits",
    "turns",
    "delivery_time",
    "route_time",
    "conflicts",
    "obstacle_hits",
    "tasks_done",
    "steps",
)
"""Per-episode columns of a training run's ``metrics.csv`` (after episode, iteration, env steps)."""
PHYSICS_METRICS = (
    "distance_driven",
    "sim_time",
    "energy",
    "timeouts",
    "min_clearance",
    "min_box_gap",
    *(f"contacts_{kind}" for kind in _CONTACT_KINDS),
)
"""What the physics world adds (``agvsim.physics.world.PHYSICAL_METRICS``)."""


def metric(name: str) -> Metric:
    """The registered metric ``name``; an unregistered one gets its name as label."""
    return METRICS.get(name) or Metric(name, name.replace("_", " "))


def label(name: str) -> str:
    """The label of metric ``name`` (with its unit)."""
    return metric(name).label


def format_metric(name: str, value: float) -> str:
    """One value of metric ``name`` as tables show it."""
    return metric(name).format(value)


def csv_text(rows: Iterable[dict], fields: Sequence[str]) -> str:
    """Rows of metrics as CSV text with a header, floats to 6 significant digits: the one format of
    a run's ``metrics.csv`` and ``evals.csv``."""
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=list(fields), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    return out.getvalue()
