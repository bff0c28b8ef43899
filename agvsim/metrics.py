"""Route metrics per AGV, accumulated by the step functions of both worlds.

The paper reports path length, waits, turns and an estimated delivery time; we add tasks done,
conflicts (moves refused because of another AGV) and obstacle hits (refused by a static
obstacle, the edge or a one-way rule). Turns are counted in quarter turns, so a reversal counts
two. The estimated time of a step is ``cell_size / speed`` plus ``turn_time`` per quarter turn
for a move, and one step's duration for a wait or a refused move; a task's delivery time runs
from its assignment to its drop-off.
"""

from __future__ import annotations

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


def summarise(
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
