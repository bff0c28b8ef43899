"""Large neighbourhood search (Li et al., 2021, "Anytime multi-agent path finding via LNS") over a plan.

LaCAM finds a plan for dense instances quickly but with long detours. LNS then improves it while
time is left: pick a few agents (the *neighbourhood*), drop their paths, replan them one by one
with space-time A* around everybody else's paths, and keep the result if the sum of costs fell.
Every accepted plan is conflict-free, so the search can stop at any time. Three ways of picking
the neighbourhood are mixed adaptively (the one that has been improving more gets picked more):

- ``random``: agents drawn uniformly;
- ``delayed``: the agent furthest above its shortest path, plus agents whose paths cross the
  cells of its shortest path (those that made it wait or detour);
- ``place``: a random cell of a random agent's path at a random time, and the agents that pass
  that cell closest in time (the traffic at a crossing or an output point).

:func:`lns_plan` is the one-shot planner built on it: the best first plan of prioritised planning
and LaCAM, then LNS for the rest of the time limit.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from ..layout import Layout
from .check import assert_valid
from .graph import PlanGraph, plan_graph
from .instance import check_instance
from .lacam import lacam
from .paths import PlanResult, trim
from .prioritised import prioritised_plan
from .spacetime import Reservations, SearchTimeout, plan_path

_HEURISTICS = ("random", "delayed", "place")
_EXPANSIONS = 4_000  # per replanned agent: a failing search gives up instead of sweeping all space-time


def improve(
    layout: Layout,
    starts,
    goal_seqs: Sequence[Sequence[int]],
    paths: Sequence[Sequence[int]],
    time_limit: float = 1.0,
    rng: np.random.Generator | int = 0,
    size: int = 4,
) -> PlanResult:
    """Lower the sum of costs of a conflict-free plan ``paths`` by LNS until ``time_limit``.

    Returns a solved result whose paths are never worse than ``paths``; ``stats`` holds
    ``iterations``, ``accepted`` and ``initial_cost``. Raises :class:`~agvsim.planners.paths.PlanError` if ``paths`` is
    not a valid plan of the instance.
    """
    begin = time.perf_counter()
    deadline = begin + time_limit
    starts, goals = check_instance(layout, starts, goal_seqs)
    graph = plan_graph(layout)
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    n = len(starts)
    plan = [list(trim(p)) for p in paths]
    assert_valid(layout, starts, plan, goals=goals)  # the reservation bookkeeping assumes it
    costs = [len(p) - 1 for p in plan]
    initial = sum(costs)
    shortest = [graph.chain_cost(s, g) for s, g in zip(starts, goals, strict=True)]
    size = max(1, min(size, n))
    weights = np.ones(len(_HEURISTICS))
    iterations = accepted = 0
    reservations = Reservations(graph.n_cells)  # everybody's paths; a group's are lifted while it replans
    for path in plan:
        reservations.reserve_path(path)
    while n > 1 and time.perf_counter() < deadline:
        iterations += 1
        h = int(rng.choice(len(_HEURISTICS), p=weights / weights.sum()))
        if _HEURISTICS[h] == "random":
            group = rng.choice(n, size, replace=False).tolist()
        elif _HEURISTICS[h] == "delayed":
            group = _delayed_group(graph, starts, goals, plan, costs, shortest, size, rng)
        else:
            group = _place_group(plan, size, rng)
        new = _replan(graph, starts, goals, plan, group, reservations, rng, deadline)
        gain = 0 if new is None else sum(costs[i] for i in group) - sum(len(new[i]) - 1 for i in group)
        weights[h] = 0.9 * weights[h] + 0.1 * max(gain, 0) + 1e-3
        if new is not None and gain > 0:
            accepted += 1
            for i in group:
                plan[i] = new[i]
                costs[i] = len(new[i]) - 1
        elif new is not None:  # keep the old paths: lift all new ones first (old and new may overlap)
            for i in group:
                reservations.release_path(new[i])
            for i in group:
                reservations.reserve_path(plan[i])
    return PlanResult(
        True,
        tuple(tuple(p) for p in plan),
        seconds=time.perf_counter() - begin,
        stats={"iterations": iterations, "accepted": accepted, "initial_cost": initial},
    )


def lns_plan(
    layout: Layout,
    starts,
    goal_seqs: Sequence[Sequence[int]],
    time_limit: float = 10.0,
    rng: np.random.Generator | int = 0,
    size: int = 4,
    share: float = 0.15,
) -> PlanResult:
    """One-shot planning: the best of a few first plans, then LNS improvement until ``time_limit``.

    First plans, each given ``share`` of the time limit: prioritised planning (short plans when
    it works), LaCAM with PIBT's swap operation (fast and almost always solves; long plans where
    many agents share a goal, such as an output point) and LaCAM without it. The cheapest one
    seeds LNS. If none was found, LaCAM with swap gets the rest of the time. ``stats`` says which
    plan seeded LNS (``first``) and what each candidate cost (``candidates``).
    """
    begin = time.perf_counter()
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    # One generator per stage, so that how long one stage ran does not change what the next draws.
    pp_rng, swap_rng, plain_rng, lns_rng = rng.spawn(4)
    budget = time_limit * share
    candidates = {
        "prioritised": prioritised_plan(layout, starts, goal_seqs, time_limit=budget, rng=pp_rng),
        "lacam-swap": lacam(layout, starts, goal_seqs, time_limit=budget, rng=swap_rng, swap=True),
        "lacam": lacam(layout, starts, goal_seqs, time_limit=budget, rng=plain_rng, swap=False),
    }
    solved = {name: r for name, r in candidates.items() if r.solved}
    if not solved:
        last = lacam(layout, starts, goal_seqs, time_limit=time_limit - _since(begin), rng=swap_rng)
        if not last.solved:
            return last
        solved = {"lacam-swap": last}
    source = min(solved, key=lambda name: solved[name].sum_of_costs)
    first = solved[source]
    left = max(0.0, time_limit - _since(begin))
    better = improve(layout, starts, goal_seqs, first.paths, left, lns_rng, size)
    stats = {
        **better.stats,
        "first": source,
        "first_cost": first.sum_of_costs,
        "candidates": {name: r.sum_of_costs if r.solved else None for name, r in candidates.items()},
    }
    return PlanResult(True, better.paths, seconds=_since(begin), stats=stats)


def _replan(
    graph: PlanGraph,
    starts: list[int],
    goals: list[list[int]],
    plan: list[list[int]],
    group: list[int],
    reservations: Reservations,
    rng: np.random.Generator,
    deadline: float,
) -> dict[int, list[int]] | None:
    """New paths for ``group`` around everybody else's, in random order, or ``None`` if one fails.

    On success ``reservations`` hold the new paths; on failure (or timeout) the old ones again.
    """
    for i in group:
        reservations.release_path(plan[i])
    new: dict[int, list[int]] = {}
    try:
        for i in rng.permutation(group).tolist():
            path = plan_path(
                graph, starts[i], goals[i], reservations, deadline=deadline, max_expansions=_EXPANSIONS
            )
            if path is None:
                break
            reservations.reserve_path(path)
            new[i] = path
        else:
            return new
    except SearchTimeout:
        pass
    for path in new.values():
        reservations.release_path(path)
    for i in group:
        reservations.reserve_path(plan[i])
    return None


def _delayed_group(graph, starts, goals, plan, costs, shortest, size, rng) -> list[int]:
    """The most delayed agent (ties and near-ties drawn at random) and agents crossing its shortest path."""
    delay = np.array(costs) - np.array(shortest)
    if delay.max() <= 0:
        return rng.choice(len(plan), size, replace=False).tolist()
    top = np.flatnonzero(delay >= delay.max() * 0.5)
    a = int(rng.choice(top))
    cells = set(_shortest_cells(graph, starts[a], goals[a] or [starts[a]]))
    crossing = [j for j, p in enumerate(plan) if j != a and not cells.isdisjoint(p)]
    rng.shuffle(crossing)
    group = [a, *crossing[: size - 1]]
    if len(group) < size:
        others = [j for j in rng.permutation(len(plan)).tolist() if j not in group]
        group += others[: size - len(group)]
    return group


def _place_group(plan: list[list[int]], size: int, rng: np.random.Generator) -> list[int]:
    """Agents that pass one cell closest in time: a random step of a random agent, and who else was there."""
    a = int(rng.integers(len(plan)))
    t = int(rng.integers(len(plan[a])))
    cell = plan[a][t]
    gaps = []
    for j, p in enumerate(plan):
        times = [u for u, c in enumerate(p) if c == cell]
        if j != a and times:
            gaps.append((min(abs(u - t) for u in times), float(rng.random()), j))
    gaps.sort()
    group = [a, *(j for _, _, j in gaps[: size - 1])]
    if len(group) < size:
        group += [j for j in rng.permutation(len(plan)).tolist() if j not in group][: size - len(group)]
    return group


def _shortest_cells(graph: PlanGraph, start: int, goals: list[int]) -> list[int]:
    """Cells of one shortest path through ``goals`` (greedy descent of the distance fields)."""
    out, here = [start], start
    for g in goals:
        field = graph.dist(g)
        while here != g:
            here = min(graph.succ[here], key=field.__getitem__)
            out.append(here)
    return out


def _since(begin: float) -> float:
    return time.perf_counter() - begin
