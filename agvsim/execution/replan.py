"""Planning the fleet's current legs from where it stands: what the replanning actors share.

- :func:`windowed_plan`: prioritised planning on the graph with stopped AGVs blocked, conflicts
  resolved for ``window`` steps (``None``: the whole plan), restarts until the time limit;
- :func:`cbs_paths` and :func:`lacam_paths`: a complete CBS or LaCAM plan, goals made distinct by
  :func:`queue_goals`;
- :func:`holds` and :func:`plan_key`: which AGVs stay where their plan ends, and what a plan
  answers (a plan whose key differs from the view's is out of date).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..grid.lifecycle import IDLE
from ..planners.cbs import cbs
from ..planners.graph import PlanGraph
from ..planners.lacam import lacam
from ..planners.paths import PlanError
from ..planners.prioritised import prioritised_plan

__all__ = ["cbs_paths", "holds", "lacam_paths", "path_at", "plan_key", "queue_goals", "windowed_plan"]


def windowed_plan(
    graph: PlanGraph,
    cells: list[int],
    goals: list[int],
    window: int | None,
    time_limit: float,
    rng: np.random.Generator,
    hold: list[bool] | None = None,
) -> tuple[tuple[int, ...], ...] | None:
    """Paths from ``cells`` to ``goals`` on ``graph``, conflict-free for ``window`` steps, or None.

    :func:`~agvsim.planners.prioritised.prioritised_plan` on the graph with the failed and
    finished AGVs blocked: longest shortest path first, then the order with the agent that failed
    moved to the front, then random orders, until ``time_limit`` passes. An agent whose ``hold``
    is false reserves its goal only up to its arrival: the world gives it its next leg there, and
    the actor replans before it moves again. (Holding every goal for the rest of the window, as
    one-shot planning must, makes the AGVs queueing for an output point wait until the one before
    them has left the window.) The cells are the world's, unchecked: it referees its own fleet.
    """
    seqs = [[g] for g in goals]
    result = prioritised_plan(
        graph.layout,
        cells,
        seqs,
        "distance",
        time_limit,
        rng,
        True,
        window,
        graph=graph,
        hold=hold,
        failed_first=True,
        check=False,
    )
    return result.paths if result.solved else None


def cbs_paths(graph: PlanGraph, cells: list[int], goals: list[int], time_limit: float) -> list | None:
    """A complete CBS plan from ``cells`` to ``goals`` (queued with :func:`queue_goals`), or None
    when CBS has no answer in ``time_limit`` or the instance is refused (queue cells clash).

    CBS searches the layout's own graph: the AGVs blocked in ``graph`` take part, staying put
    (a plan that moves one is refused too)."""
    return _complete_plan(graph, cells, goals, lambda layout, c, s: cbs(layout, c, s, time_limit=time_limit))


def lacam_paths(
    graph: PlanGraph, cells: list[int], goals: list[int], time_limit: float, rng: np.random.Generator
) -> list | None:
    """A complete LaCAM plan from ``cells`` to ``goals``, or None, as :func:`cbs_paths` (LaCAM too
    searches the layout's own graph)."""
    return _complete_plan(
        graph, cells, goals, lambda layout, c, s: lacam(layout, c, s, time_limit=time_limit, rng=rng)
    )


def _complete_plan(graph: PlanGraph, cells: list[int], goals: list[int], solve) -> list | None:
    """``solve(layout, cells, goal_seqs)`` on the queued goals; None when it refuses the instance,
    finds no plan, or moves an AGV that ``graph`` blocks."""
    blocked = {c for c in cells if graph.succ[c] == (c,)}
    try:
        seqs = [[g] for g in queue_goals(graph, cells, goals)]
        result = solve(graph.layout, cells, seqs)
    except PlanError:  # e.g. two AGVs heading for the same output point
        return None
    if not result.solved:
        return None
    paths = list(result.paths)
    if any(len(p) != 1 for p, c in zip(paths, cells, strict=True) if c in blocked):
        return None
    return paths


def queue_goals(graph: PlanGraph, cells: list[int], goals: list[int]) -> list[int]:
    """Distinct goals for one-shot planners: of the AGVs heading for one cell (an output point),
    the nearest keeps it and the ``r``-th next one queues ``r`` moves before it, on its own
    shortest path (or waits where it is when already that close). Queue cells may still clash;
    the planner then refuses the instance."""
    out = list(goals)
    heading: dict[int, list[int]] = {}
    for i, (c, g) in enumerate(zip(cells, goals, strict=True)):
        if g != c:
            heading.setdefault(g, []).append(i)
    for g, agents in heading.items():
        if len(agents) < 2:
            continue
        field = graph.dist(g)
        for rank, i in enumerate(sorted(agents, key=lambda i: (field[cells[i]], i))[1:], start=1):
            here = cells[i]
            while field[here] > rank:  # walk the shortest path until ``rank`` moves are left
                here = min(graph.succ[here], key=field.__getitem__)
            out[i] = here
    return out


def holds(view, e: int, cells: list[int], goals: list[int]) -> list[bool]:
    """The AGVs of env ``e`` that stay where their plan ends: idle, waiting for a point, or cut off.
    The others get their next leg on arrival, which replans before they move again."""
    phase, io_wait = view.phase[e], view.io_wait[e]
    return [g == c or p == IDLE or w for g, c, p, w in zip(goals, cells, phase, io_wait, strict=True)]


def plan_key(view, e: int, goals: list[int]) -> tuple:
    """What a plan of env ``e`` answers: goals, phases, I/O waits, open points and frozen cells; a plan
    whose key differs from the view's is out of date."""
    key = (tuple(goals), view.phase[e].tobytes(), view.io_wait[e].tobytes(), view.io_open[e].tobytes())
    return key + (tuple(view.pos[e][view.frozen[e]].tolist()),)


def path_at(path: Sequence[int], t: int) -> int:
    """The cell of ``path`` at time ``t`` (the last one after its end: the agent stays there)."""
    return path[t] if t < len(path) else path[-1]
