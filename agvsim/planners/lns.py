"""Large neighbourhood search (Li et al., 2021, "Anytime multi-agent path finding via LNS") over a plan.

LaCAM finds a plan for dense instances quickly but with long detours. LNS then improves it while
time is left: pick a few agents (the *neighbourhood*), drop their paths, replan them one by one
with space-time A* around everybody else's paths, and keep the result if the sum of costs fell.
Every accepted plan is conflict-free, so the search can stop at any time. The paths live in a
:class:`~agvsim.planners.timetable.TimeTable` and each replan is its compiled safe-interval
search, bounded by what the neighbourhood may still spend (as LaCAM3's refiner does): about
1 ms a path with 400 agents on the 63 x 161 warehouse, where the Python search of
:mod:`agvsim.planners.spacetime` took 10-40 ms, so LNS gets through hundreds of neighbourhoods
instead of dozens in a 5 s budget. The table also answers who passes a cell when, which the
neighbourhoods below ask. Four ways of picking the neighbourhood and three sizes of it (half,
once and twice ``size`` agents) are mixed adaptively: the heuristic and the size that have been
lowering the cost more per agent replanned get picked more (big neighbourhoods pay on sparse
random instances, small ones where goal sequences share output points).

- ``random``: agents drawn uniformly;
- ``delayed``: the agent furthest above its shortest path, plus agents whose paths cross the
  cells of its shortest path (those that made it wait or detour);
- ``place``: a random cell of a random agent's path at a random time, and the agents that pass
  that cell closest in time (the traffic at a crossing or an output point);
- ``goal``: a delayed agent and the agents that pass over its final goal after it could have
  been resting there (who knocked it off its goal, or kept it from settling), replanned with it
  first. PIBT-based first plans (LaCAM) lose most of their cost this way: agents get to their
  goals about on time, and are pushed off again by agents passing through one-lane aisles.

:func:`lns_plan` is the one-shot planner built on it: LaCAM's first plan (or a cheaper prioritised
one), then LNS for the rest of the time limit.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..layout import Layout
from .check import assert_valid
from .graph import PlanGraph, plan_graph
from .instance import check_instance
from .lacam import lacam
from .paths import PlanResult, trim
from .prioritised import prioritised_plan

if TYPE_CHECKING:
    from .timetable import TimeTable

_HEURISTICS = ("random", "delayed", "place", "goal")
_EXPANSIONS = 20_000  # per replanned agent: a failing search gives up instead of sweeping all space-time


def improve(
    layout: Layout,
    starts,
    goal_seqs: Sequence[Sequence[int]],
    paths: Sequence[Sequence[int]],
    time_limit: float = 1.0,
    rng: np.random.Generator | int = 0,
    size: int = 4,
    max_iterations: int | None = None,
) -> PlanResult:
    """Lower the sum of costs of a conflict-free plan ``paths`` by LNS until ``time_limit``
    (or ``max_iterations`` neighbourhoods: a budget that makes the result the same on any machine).

    Returns a solved result whose paths are never worse than ``paths``; ``stats`` holds
    ``iterations``, ``accepted`` and ``initial_cost``. Raises :class:`~agvsim.planners.paths.PlanError` if ``paths`` is
    not a valid plan of the instance.
    """
    from .timetable import TimeTable  # Numba takes half a second to import: only when LNS runs

    begin = time.perf_counter()
    deadline = begin + time_limit
    starts, goals = check_instance(layout, starts, goal_seqs)
    graph = plan_graph(layout)
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    n = len(starts)
    plan = [list(trim(p)) for p in paths]
    assert_valid(layout, starts, plan, goals=goals)  # the table's bookkeeping assumes it
    costs = [len(p) - 1 for p in plan]
    initial = sum(costs)
    shortest = [graph.chain_cost(s, g) for s, g in zip(starts, goals, strict=True)]
    # Two adaptive choices: the heuristic, and the neighbourhood size (half, once, twice ``size``).
    sizes = sorted({max(1, min(k, n)) for k in (size // 2, size, 2 * size)})
    weights, size_weights = np.ones(len(_HEURISTICS)), np.ones(len(sizes))
    iterations = accepted = 0
    # Everybody's paths; a group's are lifted while it replans.
    table = TimeTable(graph, max(costs, default=0) + 2)
    for i, path in enumerate(plan):
        table.reserve(i, path)
    while (
        n > 1 and time.perf_counter() < deadline and (max_iterations is None or iterations < max_iterations)
    ):
        iterations += 1
        h = int(rng.choice(len(_HEURISTICS), p=weights / weights.sum()))
        z = int(rng.choice(len(sizes), p=size_weights / size_weights.sum()))
        heuristic, k = _HEURISTICS[h], sizes[z]
        if heuristic == "random":
            group = rng.choice(n, k, replace=False).tolist()
        elif heuristic == "delayed":
            group = _delayed_group(graph, table, starts, goals, costs, shortest, k, rng)
        elif heuristic == "place":
            group = _place_group(table, plan, k, rng)
        else:
            group = _goal_group(table, plan, costs, shortest, k, rng)
        new = _replan(starts, goals, plan, costs, shortest, group, table, rng, deadline, heuristic == "goal")
        gain = 0 if new is None else sum(costs[i] for i in group) - sum(len(new[i]) - 1 for i in group)
        reward = 0.1 * gain / k + 1e-3  # gain per agent replanned
        weights[h] = 0.9 * weights[h] + reward
        size_weights[z] = 0.9 * size_weights[z] + reward
        if new is not None:  # always cheaper: the searches' bounds see to it
            accepted += 1
            for i in group:
                plan[i] = new[i]
                costs[i] = len(new[i]) - 1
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
    size: int = 8,
    share: float = 0.1,
    max_iterations: int | None = None,
) -> PlanResult:
    """One-shot planning: LaCAM's first plan or a cheaper prioritised one, then LNS until ``time_limit``.

    LaCAM with PIBT's swap operation, its free-cell tie-break and the farthest agents first
    (:func:`~agvsim.planners.lacam.lacam`) comes first: it almost always solves,
    and fast, so it may take the whole time limit and LNS always has a plan to start from when
    there is one. Prioritised planning then gets ``share`` of the time limit (at most what is
    left; nothing when LaCAM took longer than that) and seeds LNS instead if it is cheaper (short plans when it works; it fails on dense
    instances). LaCAM without the swap operation, once a third candidate, never gave the
    cheapest plan on the paper warehouse's task and random instances and is no longer tried.
    ``stats`` says which plan seeded LNS (``first``), what it cost (``first_cost``), when the
    first plan was there (``first_seconds``) and what each candidate cost (``candidates``;
    ``None``: none within its budget, or no budget left). ``size``: agents per neighbourhood, as in :func:`improve`
    (8: with 200 agents on the 63 x 161 warehouse, 40 neighbourhoods of 8 took LaCAM's plans
    from 1.45-1.62x the lower bound to 1.11-1.13x, of 4 to 1.24-1.26x, in about 20 % more time,
    measured with the Python search before the table);
    ``max_iterations`` bounds the LNS neighbourhoods as there.
    """
    begin = time.perf_counter()
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    # One generator per stage, so that how long one stage ran does not change what the next draws.
    pp_rng, swap_rng, _, lns_rng = rng.spawn(4)
    first_try = lacam(
        layout, starts, goal_seqs, time_limit=time_limit, rng=swap_rng, prefer_free=True, far_first=True
    )
    if not first_try.solved:
        return first_try
    first_seconds = _since(begin)
    # Prioritised planning runs one space-time search per agent where LaCAM takes one PIBT step
    # for all of them: when LaCAM alone took more than the share, prioritised cannot finish in it.
    budget = time_limit * share if first_seconds <= time_limit * share else 0.0
    budget = max(0.0, min(budget, time_limit - first_seconds))
    candidates: dict[str, PlanResult | None] = {"lacam-swap": first_try, "prioritised": None}
    if budget > 0:  # prioritised planning tries one order whatever its time limit
        candidates["prioritised"] = prioritised_plan(layout, starts, goal_seqs, time_limit=budget, rng=pp_rng)
    solved = {name: r for name, r in candidates.items() if r is not None and r.solved}
    source = min(solved, key=lambda name: solved[name].sum_of_costs)
    first = solved[source]
    left = max(0.0, time_limit - _since(begin))
    better = improve(layout, starts, goal_seqs, first.paths, left, lns_rng, size, max_iterations)
    stats = {
        **better.stats,
        "first": source,
        "first_cost": first.sum_of_costs,
        "first_seconds": first_seconds,
        "candidates": {name: r.sum_of_costs if r and r.solved else None for name, r in candidates.items()},
    }
    return PlanResult(True, better.paths, seconds=_since(begin), stats=stats)


def _replan(
    starts: list[int],
    goals: list[list[int]],
    plan: list[list[int]],
    costs: list[int],
    shortest: list[int],
    group: list[int],
    table: TimeTable,
    rng: np.random.Generator,
    deadline: float,
    lead: bool = False,
) -> dict[int, list[int]] | None:
    """New paths for ``group`` around everybody else's, in random order (with ``lead``, its first
    agent first and the rest in random order), or ``None`` if one fails.

    Only a cheaper group is ever kept, so each agent's search is bounded by what the group may
    still spend: its old cost, less one, less the new paths so far and the shortest paths of
    the agents after it (LaCAM3's refiner bounds its searches the same way). A search that
    cannot meet its bound stops early instead of finding a path that would be thrown away.
    On success ``table`` holds the new paths; on failure (or timeout) the old ones again.
    """
    for i in group:
        table.release(i, plan[i])
    order = [group[0], *rng.permutation(group[1:]).tolist()] if lead else rng.permutation(group).tolist()
    budget = sum(costs[i] for i in group) - 1
    after = sum(shortest[i] for i in group)
    new: dict[int, list[int]] = {}
    for i in order:
        after -= shortest[i]
        if time.perf_counter() > deadline:
            break
        path = table.plan(starts[i], goals[i], max_cost=budget - after, max_expansions=_EXPANSIONS)
        if path is None:
            break
        table.reserve(i, path)
        new[i] = path
        budget -= len(path) - 1
    else:
        return new
    for i, path in new.items():
        table.release(i, path)
    for i in group:
        table.reserve(i, plan[i])
    return None


def _delayed_group(graph, table, starts, goals, costs, shortest, size, rng) -> list[int]:
    """The most delayed agent (ties and near-ties drawn at random) and agents crossing its shortest path."""
    delay = np.array(costs) - np.array(shortest)
    if delay.max() <= 0:
        return rng.choice(len(costs), size, replace=False).tolist()
    top = np.flatnonzero(delay >= delay.max() * 0.5)
    a = int(rng.choice(top))
    cells = _shortest_cells(graph, starts[a], goals[a] or [starts[a]])
    crossing = np.unique(table.occupied[cells])
    crossing = crossing[(crossing >= 0) & (crossing != a)].tolist()
    rng.shuffle(crossing)
    return _fill([a, *crossing[: size - 1]], len(costs), size, rng)


def _goal_group(table, plan, costs, shortest, size, rng) -> list[int]:
    """A delayed agent (the most delayed half drawn at random) and the agents that stand on its
    final goal after the time it could have reached it, earliest first."""
    delay = np.array(costs) - np.array(shortest)
    if delay.max() <= 0:
        return rng.choice(len(plan), size, replace=False).tolist()
    a = int(rng.choice(np.flatnonzero(delay >= delay.max() * 0.5)))
    passers = _first_visits(table.occupied[plan[a][-1], shortest[a] :], a)
    return _fill([a, *passers[: size - 1]], len(plan), size, rng)


def _place_group(table, plan, size: int, rng: np.random.Generator) -> list[int]:
    """Agents that pass one cell closest in time: a random step of a random agent, and who else was there."""
    a = int(rng.integers(len(plan)))
    t = int(rng.integers(len(plan[a])))
    row = table.occupied[plan[a][t]]
    times = np.flatnonzero(row >= 0)
    gaps = np.abs(times - t)
    order = np.lexsort((rng.random(times.size), gaps))  # closest in time first, ties at random
    return _fill([a, *_first_visits(row[times[order]], a)[: size - 1]], len(plan), size, rng)


def _first_visits(agents: np.ndarray, leave_out: int) -> list[int]:
    """The agents of ``agents`` (-1: nobody) in the order they first appear, without ``leave_out``."""
    seen, first = np.unique(agents, return_index=True)
    keep = (seen >= 0) & (seen != leave_out)
    return seen[keep][np.argsort(first[keep], kind="stable")].tolist()


def _fill(group: list[int], n: int, size: int, rng: np.random.Generator) -> list[int]:
    """``group`` topped up to ``size`` agents with random others."""
    if len(group) < size:
        group = group + [j for j in rng.permutation(n).tolist() if j not in group][: size - len(group)]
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
