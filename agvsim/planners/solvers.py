"""Every one-shot solver behind one signature, by name: ``SOLVERS["lacam"].solve(layout, starts, goals, ...)``.

A solver answers one MAPF instance (start cells, goal sequences) once:
``solve(layout, starts, goal_seqs, *, time_limit, seed) -> PlanResult``. The registry is what
``agvsim plan --solver NAME``, ``agvsim bench plan``, the best-known-score search and ``compare``
pick solvers from; each entry wraps the solver's own function with its defaults, so a solver
run through the registry gives the same plan as its function called with ``rng=seed`` (or
``np.random.default_rng(seed)``) and the same time limit. ``max_agents`` is the largest fleet
a solver is meant for (CBS: its search grows exponentially with the conflicts), which the
commands that run planners on many fleet sizes respect (:func:`fits`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..layout import Layout
from .cbs import cbs
from .lacam import lacam
from .lns import lns_plan
from .paths import PlanError, PlanResult
from .pbs import pbs
from .pibt import pibt_solve
from .prioritised import prioritised_plan

__all__ = ["SOLVERS", "Solve", "Solver", "fits", "solver"]

Solve = Callable[..., PlanResult]
"""``solve(layout, starts, goal_seqs, *, time_limit, seed) -> PlanResult``."""


@dataclass(frozen=True)
class Solver:
    """One registered one-shot solver."""

    name: str
    solve: Solve
    """``solve(layout, starts, goal_seqs, *, time_limit, seed)``."""
    summary: str
    """One line: what it is and what it is good for."""
    max_agents: int | None = None
    """Largest fleet it is meant for (``None``: any)."""
    complete: bool = False
    """Finds a plan whenever one exists, given time."""
    anytime: bool = False
    """Goes on improving its plan until the time limit, so its plans depend on the machine's speed."""


def _prioritised(layout: Layout, starts, goal_seqs: Sequence[Sequence[int]], *, time_limit: float, seed: int):
    return prioritised_plan(layout, starts, goal_seqs, time_limit=time_limit, rng=np.random.default_rng(seed))


def _pbs(layout: Layout, starts, goal_seqs: Sequence[Sequence[int]], *, time_limit: float, seed: int):
    return pbs(layout, starts, goal_seqs, time_limit=time_limit)  # deterministic: no seed to use


def _pibt(layout: Layout, starts, goal_seqs: Sequence[Sequence[int]], *, time_limit: float, seed: int):
    return pibt_solve(layout, starts, goal_seqs, time_limit=time_limit, rng=seed)


def _lacam(layout: Layout, starts, goal_seqs: Sequence[Sequence[int]], *, time_limit: float, seed: int):
    return lacam(
        layout,
        starts,
        goal_seqs,
        time_limit=time_limit,
        rng=seed,
        prefer_free=True,
        far_first=True,
        anytime=True,
    )


def _lns(layout: Layout, starts, goal_seqs: Sequence[Sequence[int]], *, time_limit: float, seed: int):
    return lns_plan(layout, starts, goal_seqs, time_limit=time_limit, rng=seed)


def _cbs(layout: Layout, starts, goal_seqs: Sequence[Sequence[int]], *, time_limit: float, seed: int):
    return cbs(layout, starts, goal_seqs, time_limit=time_limit)  # deterministic: no seed to use


SOLVERS: dict[str, Solver] = {
    s.name: s
    for s in (
        Solver(
            "prioritised", _prioritised, "space-time A* in priority order, random restarts; fast, incomplete"
        ),
        Solver("pbs", _pbs, "priority-based search: searches the priority order; short plans, incomplete"),
        Solver("pibt", _pibt, "PIBT steps until every agent is home; fastest, for big fleets, incomplete"),
        Solver(
            "lacam",
            _lacam,
            "LaCAM*: complete search over PIBT steps, refined until the time limit; dense instances",
            complete=True,
            anytime=True,
        ),
        Solver(
            "lns",
            _lns,
            "LaCAM's first plan (or a cheaper prioritised one), then LNS improvement until the time limit; "
            "big fleets",
            anytime=True,
        ),
        Solver("cbs", _cbs, "conflict-based search: optimal sum of costs, small fleets", 10, complete=True),
    )
}
"""The one-shot solvers by name (``agvsim plan --solver NAME``)."""


def solver(name: str) -> Solver:
    """The registered solver ``name``, or a :class:`PlanError` listing the names there are."""
    found = SOLVERS.get(name)
    if found is None:
        raise PlanError(f"unknown solver {name!r}: expected one of {', '.join(SOLVERS)}")
    return found


def fits(name: str, n_agents: int) -> bool:
    """Whether planner ``name`` is meant for ``n_agents`` agents: names that are no solver (an
    actor such as ``shortest-path``) always are, solvers up to their ``max_agents``."""
    entry = SOLVERS.get(name)
    return entry is None or entry.max_agents is None or n_agents <= entry.max_agents
