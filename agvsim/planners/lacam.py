"""LaCAM (Okumura, AAAI 2023): complete one-shot MAPF by a lazy search over PIBT steps.

PIBT alone can circle for ever when goals must be reached simultaneously (two agents that must
trade places in a one-lane aisle, say). LaCAM searches the space of whole-fleet configurations
depth first, and generates each successor with one PIBT step. When that step leads somewhere
already seen, it asks for another by fixing the next cell of one more agent (a *constraint*):
constraints are enumerated lazily, agent by agent in priority order, cell by cell, breadth first,
so a configuration's successors are all reachable in the end and the search is complete (it
finds a solution whenever one exists, given time). In practice the first, unconstrained PIBT
step almost always works, so LaCAM runs at PIBT speed on easy instances.

Successors come from PIBT with the swap operation (``swap=True``, see :mod:`agvsim.planners.pibt`),
which lets agents pass in one-lane aisles: on the paper warehouse it finds plans for 50 agents
in tens of milliseconds, where plain PIBT steps need seconds of search.

Agents follow goal sequences: the state is the fleet's cells plus how many goals each agent has
visited, and the search ends when every agent has visited all of them and stands on its last.

With ``anytime=True`` the search does not stop at the first plan: it goes on as LaCAM*
(Okumura, IJCAI 2023; "Engineering LaCAM*", AAMAS 2024) until the time limit or ``max_nodes``.
Each configuration keeps ``g``, the cost of the best known way to it (an edge costs one per agent
that is not resting at its final goal in both configurations, so a plan's ``g`` is its sum of
costs when nobody is knocked off a goal), and the edges out of it. Reaching a known configuration
along a cheaper way *rewires* it: its parent changes and the saving spreads to every
configuration reached from it along the known edges. After the first plan, a
configuration whose ``g`` plus the sum of the agents' remaining distances cannot beat the best
plan is dropped. Every plan the search finds is scored by its true sum of costs and the
cheapest is kept, so the result never gets worse than the first plan. It pays on small fleets
(4 agents: 1.61x the lower bound to 1.08x in 2 s); with hundreds of agents a Python PIBT step
costs milliseconds and the search finds nothing cheaper within seconds, which is why the ``lns``
solver refines LaCAM's first plan by LNS instead (docs/planners-scale.md).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Sequence

import numpy as np

from ..layout import Layout
from .graph import plan_graph
from .instance import check_instance
from .paths import PlanResult, sum_of_costs, trim
from .pibt import pibt_step


class _Node:
    """A configuration of the high-level search with its lazily grown tree of constraints."""

    __slots__ = ("cells", "edges", "g", "h", "order", "parent", "pointers", "priority", "tree")

    def __init__(self, cells, pointers, priority, order, parent, g, h):
        self.cells: list[int] = cells
        self.pointers: tuple[int, ...] = pointers
        self.priority: list[float] = priority
        self.order: list[int] = order  # agents in constraint (and priority) order
        self.parent: _Node | None = parent
        self.tree: deque[tuple[tuple[int, int], ...]] = deque([()])  # constraint sets still to try
        self.g: int = g  # cost of the best known way here (LaCAM*)
        self.h: int = h  # sum of the agents' remaining shortest distances
        self.edges: dict[_Node, int] = {}  # configurations reached from here, with the edge cost


def lacam(
    layout: Layout,
    starts,
    goal_seqs: Sequence[Sequence[int]],
    time_limit: float = 10.0,
    rng: np.random.Generator | int = 0,
    swap: bool = True,
    prefer_free: bool = False,
    far_first: bool = False,
    anytime: bool = False,
    max_nodes: int | None = None,
) -> PlanResult:
    """A conflict-free plan through every agent's goal sequence, or an unsolved result.

    Unsolved means the time limit (or ``max_nodes``) passed before a first plan (``reason`` says
    so) or, rarely and only after an exhaustive search, that no plan exists. ``prefer_free`` is
    PIBT's tie-break towards cells nobody stands on (:func:`~agvsim.planners.pibt.pibt_step`).
    ``far_first`` orders the agents' base priorities by how far they have to go, farthest first
    (the seeded draw breaks ties), instead of by the draw alone: the agents that decide the
    makespan go first, and plans get shorter (with 200 and 400 random agents on the 63 x 161
    warehouse, both with ``prefer_free``: 1.45-1.54x the lower bound instead of 1.45-1.62x, and
    1.83-1.95x instead of 2.00-2.06x, found sooner).
    With ``anytime`` the search refines the plan as LaCAM* until the time limit or ``max_nodes``
    configurations (see the module docstring); a node budget makes the result independent of the
    machine's speed. ``stats`` holds ``nodes`` (configurations generated) and, when solved,
    ``first_seconds``, ``first_cost`` (sum of costs of the first plan), ``first_nodes`` and
    ``improvements`` (plans found cheaper than the one before).
    """
    begin = time.perf_counter()
    deadline = begin + time_limit
    starts, goals = check_instance(layout, starts, goal_seqs)
    graph = plan_graph(layout)
    succ = graph.succ
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    n = len(starts)
    finals = [seq[-1] if seq else s for seq, s in zip(goals, starts, strict=True)]
    lengths = [len(seq) for seq in goals]
    base = (rng.permutation(n) / max(n, 1)).tolist()
    if far_first:  # distance to go, then the draw; still distinct and below one
        far = [graph.chain_cost(s, seq) for s, seq in zip(starts, goals, strict=True)]
        top = max(far, default=0) + 2
        base = [(far[i] + base[i]) / top for i in range(n)]
    # Moves left after each goal of a sequence (the chain of shortest distances between them).
    rest = [[graph.chain_cost(g, seq[k + 1 :]) for k, g in enumerate(seq)] for seq in goals]
    fields = [[graph.dist(g) for g in seq] for seq in goals]
    # The field of the cell each agent heads for, by how many goals it has visited.
    goal_fields = [[*fields[i], graph.dist(finals[i])] for i in range(n)]

    def advance(cells: list[int], pointers: Sequence[int]) -> tuple[int, ...]:
        out = list(pointers)
        for i, c in enumerate(cells):
            seq, p = goals[i], out[i]
            while p < lengths[i] and seq[p] == c:
                p += 1
            out[i] = p
        return tuple(out)

    def targets(pointers: Sequence[int]) -> list[int]:
        return [goals[i][p] if p < lengths[i] else finals[i] for i, p in enumerate(pointers)]

    def heuristic(cells: list[int], pointers: Sequence[int]) -> int:
        total = 0
        for i, p in enumerate(pointers):
            if p < lengths[i]:
                total += fields[i][p][cells[i]] + rest[i][p]
        return total

    def resting(cells: list[int], pointers: Sequence[int]) -> list[bool]:
        return [p >= k and c == f for c, p, k, f in zip(cells, pointers, lengths, finals, strict=True)]

    def node(cells, pointers, priority, parent, g) -> _Node:
        tg = targets(pointers)
        order = sorted(range(n), key=lambda i: (cells[i] == tg[i], -priority[i]))
        return _Node(
            cells, pointers, priority, order, parent, g, heuristic(cells, pointers) if anytime else 0
        )

    root = node(list(starts), advance(starts, [0] * n), list(base), None, 0)
    explored = {(tuple(root.cells), root.pointers): root}
    stack = [root]
    generated = 0
    goal: _Node | None = None  # the goal configuration, once found (its g falls as LaCAM* rewires)
    best: tuple[tuple[int, ...], ...] | None = None  # the cheapest plan found so far
    best_cost = recorded_g = 0  # its sum of costs; the goal's g when a plan was last scored
    stats: dict = {}

    def record() -> None:
        """Keep the plan to ``goal`` if it is the first or cheaper than the best so far."""
        nonlocal best, best_cost, recorded_g
        recorded_g = goal.g
        paths = _paths(goal, n)
        cost = sum_of_costs(paths)
        if best is None:
            stats.update(
                first_seconds=time.perf_counter() - begin,
                first_cost=cost,
                first_nodes=generated,
                improvements=0,
            )
        elif cost < best_cost:
            stats["improvements"] += 1
        else:
            return
        best, best_cost = paths, cost

    while stack:
        here = stack[-1]
        if here is goal:
            stack.pop()  # found again: rewiring has scored any cheaper way to it
            continue
        if (
            goal is None
            and here.cells == finals
            and all(p >= k for p, k in zip(here.pointers, lengths, strict=True))
        ):
            goal = here
            record()
            if not anytime:
                break
            stack.pop()
            continue
        if time.perf_counter() > deadline or (max_nodes is not None and generated >= max_nodes):
            if best is not None:
                break
            budget = (
                f"time limit of {time_limit:g} s"
                if max_nodes is None or generated < max_nodes
                else f"node budget of {max_nodes}"
            )
            return PlanResult(
                False,
                reason=f"{budget} reached after {generated} LaCAM configurations",
                seconds=time.perf_counter() - begin,
                stats={"nodes": generated},
            )
        if goal is not None and here.g + here.h >= goal.g:
            stack.pop()  # cannot lead to a cheaper plan
            continue
        if not here.tree:
            stack.pop()
            continue
        constraint = here.tree.popleft()
        depth = len(constraint)
        if depth < n:  # grow the constraint tree by one more agent's next cell
            i = here.order[depth]
            options = succ[here.cells[i]]
            r = int(rng.integers(len(options)))
            for v in options[r:] + options[:r]:
                here.tree.append((*constraint, (i, v)))
        tg = targets(here.pointers)
        rotation = rng.integers(0, 5, n).tolist()
        nxt = pibt_step(
            graph,
            here.cells,
            tg,
            here.priority,
            rotation,
            fixed=dict(constraint),
            swap=swap,
            prefer_free=prefer_free,
            fields=[goal_fields[i][p] for i, p in enumerate(here.pointers)],
        )
        if nxt is None:
            continue
        pointers = advance(nxt, here.pointers)
        key = (tuple(nxt), pointers)
        known = explored.get(key)
        if known is not None:
            if anytime:
                cost = _edge_cost(resting(here.cells, here.pointers), resting(nxt, pointers))
                here.edges[known] = cost
                if _rewire(here, known, cost) and goal is not None and goal.g < recorded_g:
                    record()
            stack.append(known)
            continue
        cost = _edge_cost(resting(here.cells, here.pointers), resting(nxt, pointers)) if anytime else 0
        priority = [base[i] if nxt[i] == tg[i] else here.priority[i] + 1.0 for i in range(n)]
        child = node(nxt, pointers, priority, here, here.g + cost)
        here.edges[child] = cost
        explored[key] = child
        stack.append(child)
        generated += 1
    if best is None:
        return PlanResult(
            False, reason="no plan exists (search exhausted)", seconds=time.perf_counter() - begin
        )
    stats["nodes"] = generated
    return PlanResult(True, best, seconds=time.perf_counter() - begin, stats=stats)


def _edge_cost(before: list[bool], after: list[bool]) -> int:
    """LaCAM*'s edge cost: agents not resting at their final goal in both configurations."""
    return sum(not (a and b) for a, b in zip(before, after, strict=True))


def _rewire(parent: _Node, reached: _Node, cost: int) -> bool:
    """Make ``parent`` the parent of ``reached`` if that way is cheaper, and spread the saving
    over every configuration reached from it along known edges; whether anything changed.

    Edges cost at least one (two distinct configurations differ in some agent that is not
    resting), so a parent's ``g`` is always below its child's and parents never form a cycle."""
    if parent.g + cost >= reached.g:
        return False
    reached.g, reached.parent = parent.g + cost, parent
    queue = [reached]
    while queue:
        u = queue.pop()
        for v, c in u.edges.items():
            if u.g + c < v.g:
                v.g, v.parent = u.g + c, u
                queue.append(v)
    return True


def _paths(last: _Node, n: int) -> tuple[tuple[int, ...], ...]:
    configs = []
    node: _Node | None = last
    while node is not None:
        configs.append(node.cells)
        node = node.parent
    configs.reverse()
    return tuple(trim([cfg[i] for cfg in configs]) for i in range(n))
