"""Prioritised planning: agents plan one after another with space-time A*, each around the earlier ones.

The order matters and no single order always works, so the planner tries a first order (``fixed``:
agent index; ``distance``: longest shortest path first, the usual choice since long paths have the
fewest detours; ``random``) and then, while time is left, seeded random orders (restarts). It
gives up cleanly: when every order of a small fleet has failed, or the time limit passes, the
result says so and holds no paths; it never hangs or raises for an unsolvable instance.

For lifelong use the same loop replans the whole fleet from its current cells with a rolling
horizon (``window``: conflicts are resolved for the first steps only, the rest is each agent's
shortest continuation) on a graph with stopped AGVs blocked (``graph``) and goals held only up
to arrival (``hold``); the online actors of :mod:`agvsim.execution` call it so.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from ..layout import Layout
from .graph import PlanGraph, as_cells, plan_graph
from .instance import check_instance
from .paths import PlanError, PlanResult, trim
from .spacetime import Reservations, SearchTimeout, plan_path

ORDERS = ("fixed", "distance", "random")


def priority_order(
    graph: PlanGraph, starts: list[int], goals: list[list[int]], order, rng: np.random.Generator
) -> list[int]:
    """Agent indices, highest priority first, for an order name or an explicit sequence."""
    n = len(starts)
    if not isinstance(order, str):
        explicit = [int(i) for i in order]
        if sorted(explicit) != list(range(n)):
            raise PlanError(f"priority order must be a permutation of 0..{n - 1}, got {explicit}")
        return explicit
    if order == "fixed":
        return list(range(n))
    if order == "distance":
        cost = [graph.chain_cost(s, g) for s, g in zip(starts, goals, strict=True)]
        return sorted(range(n), key=lambda i: (-cost[i], i))
    if order == "random":
        return rng.permutation(n).tolist()
    raise PlanError(f"unknown priority order {order!r}; choose one of: {', '.join(ORDERS)}")


def prioritised_plan(
    layout: Layout,
    starts,
    goal_seqs: Sequence[Sequence[int]],
    order="distance",
    time_limit: float = 1.0,
    rng: np.random.Generator | None = None,
    restarts: bool = True,
    window: int | None = None,
    *,
    graph: PlanGraph | None = None,
    hold: Sequence[bool] | None = None,
    failed_first: bool = False,
    check: bool = True,
) -> PlanResult:
    """Plan every agent with space-time A* in priority order, restarting with random orders on failure.

    Args:
        layout: the warehouse.
        starts: start cell per agent (distinct).
        goal_seqs: goal cells per agent, visited in order; the last is held for good.
        order: ``fixed``, ``distance``, ``random`` or an explicit permutation (highest first).
        time_limit: seconds for the whole call, restarts included.
        rng: source of the random orders (default: ``np.random.default_rng(0)``).
        restarts: after the first order fails, keep trying other orders until time runs out.
        window: resolve conflicts for the first ``window`` steps only (rolling horizon).
        graph: the graph to search (default: the layout's own, :func:`plan_graph`); online
            actors pass one with the cells of failed and finished AGVs blocked.
        hold: per agent, whether it holds its last goal for good once there (default: all do,
            as one-shot planning must). An agent that does not is reserved there only up to its
            arrival: lifelong actors give it its next leg there and replan before it moves on.
            Agents that do not hold may share a last goal (AGVs queueing for an output point).
        failed_first: restart with the agent that failed moved to the front before falling back
            to random orders (what the online actors do; one-shot planning restarts at random).
        check: refuse a bad instance (:func:`~agvsim.planners.instance.check_instance`). The
            online actors plan from the cells the world reports and skip it: the world referees
            its own fleet (a physics AGV between two cells may be reported in another's).

    Returns:
        A solved :class:`PlanResult`, or an unsolved one whose ``reason`` says why.
        ``stats`` has ``orders`` (orders tried) and ``order`` (the one that worked).
    """
    begin = time.perf_counter()
    deadline = begin + time_limit
    rng = rng if rng is not None else np.random.default_rng(0)
    if check:
        distinct = window is None and hold is None
        starts, goals = check_instance(layout, starts, goal_seqs, distinct_goals=distinct)
    else:
        starts, goals = as_cells(starts), [as_cells(g) for g in goal_seqs]
    graph = plan_graph(layout) if graph is None else graph
    n = len(starts)
    current = priority_order(graph, starts, goals, order, rng)
    tried: set[tuple[int, ...]] = set()
    all_orders = math.factorial(n) if n <= 12 else None
    while True:
        tried.add(tuple(current))
        try:
            paths, failed = _plan_in_order(graph, starts, goals, current, window, deadline, hold)
        except SearchTimeout:
            reason = f"time limit of {time_limit:g} s reached after {len(tried)} priority orders"
            break
        if paths is not None:
            return PlanResult(
                True,
                tuple(trim(p) for p in paths),
                seconds=time.perf_counter() - begin,
                stats={"orders": len(tried), "order": tuple(current)},
            )
        if not restarts:
            reason = f"agent {failed} has no path under the {_order_name(order)} priority order"
            break
        if all_orders is not None and len(tried) >= all_orders:
            reason = f"all {all_orders} priority orders fail"
            break
        if time.perf_counter() >= deadline:
            reason = f"time limit of {time_limit:g} s reached after {len(tried)} priority orders"
            break
        first = [failed, *(i for i in current if i != failed)] if failed_first else None
        current = first if first is not None and tuple(first) not in tried else _untried(rng, n, tried)
    return PlanResult(False, reason=reason, seconds=time.perf_counter() - begin, stats={"orders": len(tried)})


def _plan_in_order(
    graph: PlanGraph,
    starts: list[int],
    goals: list[list[int]],
    order: list[int],
    window: int | None,
    deadline: float,
    hold: Sequence[bool] | None = None,
) -> tuple[list[list[int]] | None, int]:
    """Paths of all agents planned in ``order``, or ``(None, first agent without a path)``.

    Each planned agent holds its last cell for good (one-shot planning), or, where ``hold`` is
    false, only up to its arrival (lifelong actors, which get a next leg there and replan).
    """
    reservations = Reservations(graph.n_cells, window)
    paths: list[list[int]] = [[] for _ in starts]
    for i in order:
        path = plan_path(graph, starts[i], goals[i], reservations, deadline=deadline)
        if path is None:
            return None, i
        reservations.reserve_path(path, stay=hold is None or hold[i])
        paths[i] = path
    return paths, -1


def _untried(rng: np.random.Generator, n: int, tried: set[tuple[int, ...]]) -> list[int]:
    """A random order not tried yet (a few draws; the last draw is used even if tried)."""
    for _ in range(20):
        candidate = rng.permutation(n).tolist()
        if tuple(candidate) not in tried:
            break
    return candidate


def _order_name(order) -> str:
    return order if isinstance(order, str) else "given"
