"""PIBT: priority inheritance with backtracking (Okumura et al., 2019/2022), one step at a time.

Each step, agents in decreasing priority pick the free neighbouring cell (or their own) nearest
their goal. An agent that wants the cell of an agent that has not moved yet lends it its priority:
the other agent must move first, anywhere but back into the asker's cell, and if it cannot, the
asker tries its next cell. The step is conflict-free by construction (no shared cell, no swap;
following and rotation are fine). Priorities grow by one every step an agent is away from its
goal and drop back to a small distinct base on arrival, so every agent eventually gets to go
first: in a graph where every cell lies on a cycle, each agent reaches its goal (the paper's
reachability result). That makes PIBT the fast, large-fleet planner that lifelong MAPF builds on.

Plain PIBT cannot make two agents pass each other in a one-lane aisle, which the paper's
warehouse is made of; the swap operation of LaCAM3 (see :class:`_Swap`) can, and with it PIBT
alone brings 50 agents with random goals on the paper warehouse all home at once.

The step runs in plain Python over lists (the move table as successor tuples and one distance
field per goal, see :mod:`agvsim.planners.graph`) with an explicit stack instead of recursion,
so long push chains of big fleets cannot hit the recursion limit. Ties between equally good
cells are broken by a seeded random rotation of each agent's candidate list.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from ..layout import Layout
from .graph import PlanGraph, as_cells, plan_graph
from .instance import check_instance
from .paths import PlanError, PlanResult, trim


def pibt_step(
    graph: PlanGraph,
    cells: Sequence[int],
    goals: Sequence[int],
    priorities: Sequence[float],
    rotation: Sequence[int] | None = None,
    fixed: dict[int, int] | None = None,
    swap: bool = True,
    orders: Sequence[Sequence[int]] | None = None,
    prefer_free: bool = False,
    fields: Sequence[Sequence[int]] | None = None,
) -> list[int] | None:
    """Next cell of every agent after one PIBT step.

    Args:
        graph: successor lists and distance fields of the layout.
        cells: current cell of each agent (distinct).
        goals: the cell each agent is heading for now.
        priorities: higher goes first; should be distinct (ties go to the lower index).
        rotation: per agent, how far to rotate its candidate list before the stable sort by
            distance (seeded tie-breaking); ``None`` keeps the move-table order.
        fixed: agent -> next cell decided beforehand (LaCAM's constraints; each must be a
            successor of the agent's cell).
        swap: use the swap operation (see :class:`_Swap`) so agents can pass in one-lane aisles.
        orders: per agent, its candidate cells in order of preference (distinct successors of
            its cell), tried instead of the cells nearest its goal first; ``rotation`` is then
            unused. What a collision shield gives (:mod:`agvsim.execution.shield`): a learned
            policy's preferences, resolved by priority inheritance. An agent that cannot take
            any of them stays.
        prefer_free: between cells equally near its goal, an agent takes one nobody stands on
            before one it would have to push somebody out of (LaCAM3's tie-break: fewer pushes,
            fewer agents knocked off their goals); the seeded rotation breaks the remaining ties.
        fields: each agent's distance field to its goal (``graph.dist(goals[i])``), when the
            caller keeps them (LaCAM, whose goals rarely change, saves looking them up each step).

    Returns:
        The next cells, or ``None`` when ``fixed`` leaves no conflict-free step (without
        ``fixed`` there always is one).
    """
    n = len(cells)
    succ = graph.succ
    if fields is None and (swap or orders is None):  # orders alone need none
        fields = [graph.dist(g) for g in goals]
    occupied = {c: i for i, c in enumerate(cells)}  # who stands on each cell now
    claimed: dict[int, int] = {}  # who goes to each cell next
    nxt = [-1] * n
    for i, u in (fixed or {}).items():
        k = occupied.get(u, -1)
        if u in claimed or (k >= 0 and nxt[k] == cells[i]):
            return None  # two constraints on one cell, or two that swap
        claimed[u] = i
        nxt[i] = u
    helper = _Swap(succ, fields, cells, goals, occupied, nxt) if swap else None

    def frame(i: int) -> list:
        if orders is not None:
            cands = list(orders[i])
        else:
            cands = _candidates(succ, fields, cells, rotation, i, occupied if prefer_free else None)
        puller = helper.partner(i, cands) if helper is not None else -1
        if puller >= 0:
            cands.reverse()  # step back from the goal and pull the partner along (see _Swap)
        return [i, cands, 0, puller]

    for root in sorted(range(n), key=priorities.__getitem__, reverse=True):
        if nxt[root] >= 0:
            continue
        # Frames of the push chain: [agent, candidates, next candidate index, swap partner]; a
        # negative index means "waiting for the agent pushed by the candidate before it".
        stack = [frame(root)]
        while stack:
            top = stack[-1]
            i, cands, pos, _ = top
            pos = -pos if pos < 0 else pos
            child = -1
            moved = False
            while pos < len(cands):
                u = cands[pos]
                pos += 1
                if u in claimed:
                    continue
                k = occupied.get(u, -1)
                if k >= 0 and nxt[k] == cells[i]:
                    continue  # k is coming here: taking its cell would swap
                claimed[u] = i
                nxt[i] = u
                top[2] = -pos  # the candidate in use (and where to resume if its push fails)
                if k >= 0 and k != i and nxt[k] < 0:
                    child = k
                else:
                    moved = True
                break
            if child >= 0:
                stack.append(frame(child))
                continue
            if moved:  # success propagates up the whole push chain
                while stack:
                    j, _, used, puller = stack.pop()
                    if used == -1 and puller >= 0 and nxt[puller] < 0 and cells[j] not in claimed:
                        claimed[cells[j]] = puller  # the partner follows into the cell j left
                        nxt[puller] = cells[j]
                continue
            stack.pop()  # no candidate: stay (only whoever pushed this agent could have claimed its cell)
            nxt[i] = cells[i]
            if not stack and claimed.get(cells[i], i) != i:
                return None  # a fixed agent takes the root's cell and the root cannot leave
            claimed[cells[i]] = i
    return nxt


class _Swap:
    """PIBT's swap operation (Okumura, LaCAM3): let two agents trade places through a corridor.

    Plain PIBT cannot make two agents facing each other in a one-lane aisle pass: each pushes
    the other back and forth. When the agent in the way would have to be pushed down a corridor
    that leads nowhere useful (*required*) and a little further on there is a cell with room to
    step aside (*possible*), the asking agent instead steps back, away from its goal, and pulls
    the other one after it, until the pair reaches that room and can pass.
    """

    def __init__(self, succ, fields, cells, goals, occupied, nxt):
        self.succ, self.fields, self.cells, self.goals = succ, fields, cells, goals
        self.occupied, self.nxt = occupied, nxt

    def partner(self, i: int, cands: list[int]) -> int:
        """The agent ``i`` should pull (a swap is required and possible), or -1."""
        cells, best = self.cells, cands[0]
        if best == cells[i]:
            return -1
        j = self.occupied.get(best, -1)
        goals = self.goals  # agents heading for the same cell (an output point) never need to swap
        if (
            j >= 0
            and self.nxt[j] < 0
            and goals[j] != goals[i]
            and self._required(i, j, cells[i], cells[j])
            and self._possible(cells[j], cells[i])
        ):
            return j
        for u in self.succ[cells[i]][1:]:  # clear the way for a neighbour heading through i's cell
            k = self.occupied.get(u, -1)
            if k < 0 or best == cells[k] or goals[k] == goals[i]:
                continue
            if self._required(k, i, cells[i], best) and self._possible(best, cells[i]):
                return k
        return -1

    def _exits(self, here: int, came_from: int) -> tuple[int, int]:
        """Neighbours of ``here`` one could move on to (not back, not a dead end an agent rests in)."""
        count, last = 0, -1
        for u in self.succ[here][1:]:
            k = self.occupied.get(u, -1)
            if u == came_from or (len(self.succ[u]) == 2 and k >= 0 and self.goals[k] == u):
                continue
            count += 1
            last = u
        return count, last

    def _required(self, pusher: int, puller: int, at_pusher: int, at_puller: int) -> bool:
        dp, dq = self.fields[pusher], self.fields[puller]
        while dp[at_puller] < dp[at_pusher]:
            count, nxt = self._exits(at_puller, at_pusher)
            if count >= 2:
                return False  # room to pass here: no swap needed
            if count == 0:
                break
            at_pusher, at_puller = at_puller, nxt
        return dq[at_pusher] < dq[at_puller] and (dp[at_pusher] == 0 or dp[at_puller] < dp[at_pusher])

    def _possible(self, at_pusher: int, at_puller: int) -> bool:
        origin = at_pusher
        while at_puller != origin:
            count, nxt = self._exits(at_puller, at_pusher)
            if count >= 2:
                return True
            if count == 0:
                return False
            at_pusher, at_puller = at_puller, nxt
        return False


def _candidates(succ, fields, cells, rotation, i, occupied=None) -> list[int]:
    """Agent ``i``'s next cells, nearest its goal first; with ``occupied``, free cells first among equals."""
    here = cells[i]
    cands = succ[here]
    if rotation is not None:
        r = rotation[i] % len(cands)
        cands = cands[r:] + cands[:r]
    field = fields[i]
    if occupied is None:
        return sorted(cands, key=field.__getitem__)
    return sorted(cands, key=lambda c: 2 * field[c] + (c != here and c in occupied))


class PIBT:
    """A fleet under PIBT with its own priorities and seeded tie-breaking; one :meth:`step` per tick.

    Args:
        layout: the warehouse.
        n_agents: fleet size.
        rng: a generator or seed for the tie-breaking and the distinct base priorities.
        swap: PIBT's swap operation (:class:`_Swap`).
        prefer_free: the free-cell tie-break of :func:`pibt_step` (off by default; see
            :func:`pibt_solve`).
    """

    def __init__(
        self,
        layout: Layout,
        n_agents: int,
        rng: np.random.Generator | int = 0,
        swap: bool = True,
        prefer_free: bool = False,
    ):
        self.graph = plan_graph(layout)
        self.swap = swap
        self.prefer_free = prefer_free
        self.n_agents = n_agents
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.base = (self.rng.permutation(n_agents) / max(n_agents, 1)).tolist()
        self.priority = list(self.base)

    def step(
        self,
        cells: Sequence[int],
        goals: Sequence[int],
        orders: Sequence[Sequence[int]] | None = None,
        fixed: dict[int, int] | None = None,
    ) -> list[int]:
        """Next cells for ``cells`` heading to ``goals``; then priorities rise or reset.

        ``orders`` (per agent, its candidate cells by preference; no tie-breaking is drawn then)
        and ``fixed`` (agents held where they stand) as in :func:`pibt_step`.
        """
        cells, goals = as_cells(cells), as_cells(goals)
        rotation = self.rng.integers(0, 5, self.n_agents).tolist() if orders is None else None
        if len(set(cells)) < len(cells):
            nxt = _shared_cells_step(self, cells, goals, rotation, fixed, orders)
        else:
            nxt = pibt_step(
                self.graph, cells, goals, self.priority, rotation, fixed, self.swap, orders, self.prefer_free
            )
        if nxt is None:
            raise PlanError(
                f"PIBT: the constraints on agents {sorted(fixed or {})} leave no conflict-free step"
            )
        priority, base = self.priority, self.base
        for i in range(self.n_agents):
            priority[i] = base[i] if nxt[i] == goals[i] else priority[i] + 1.0
        return nxt


def _shared_cells_step(
    fleet: PIBT, cells: list[int], goals: list[int], rotation, fixed, orders
) -> list[int] | None:
    """One step of ``fleet`` where some agents share a cell, which no grid allows but a physical
    world can hand over (two AGVs whose centres are in one cell): the agents of a shared cell wait
    there as one (nobody enters it) and the rest take a normal PIBT step around them."""
    first: dict[int, int] = {}
    for i, c in enumerate(cells):
        first.setdefault(c, i)
    keep = sorted(first.values())
    shared = {c for c in cells if cells.count(c) > 1}
    index = {i: k for k, i in enumerate(keep)}
    sub_fixed = {index[i]: cells[i] for i in keep if cells[i] in shared}
    for i, u in (fixed or {}).items():
        if i in index and index[i] not in sub_fixed:
            sub_fixed[index[i]] = u
    step = pibt_step(
        fleet.graph,
        [cells[i] for i in keep],
        [goals[i] for i in keep],
        [fleet.priority[i] for i in keep],
        None if rotation is None else [rotation[i] for i in keep],
        sub_fixed,
        fleet.swap,
        None if orders is None else [orders[i] for i in keep],
        fleet.prefer_free,
    )
    if step is None:
        return None
    nxt = list(cells)
    for k, i in enumerate(keep):
        nxt[i] = step[k]
    return nxt


def pibt_solve(
    layout: Layout,
    starts,
    goal_seqs: Sequence[Sequence[int]],
    max_steps: int = 1000,
    time_limit: float = 10.0,
    rng: np.random.Generator | int = 0,
    swap: bool = True,
    prefer_free: bool = False,
) -> PlanResult:
    """Run PIBT until every agent has visited its goals in order and all stand on their last goal.

    An agent heads for its next unvisited goal; after its last one it keeps heading there (and may
    be pushed off and come back). Fails cleanly when ``max_steps`` or ``time_limit`` runs out.
    ``prefer_free``: the free-cell tie-break of :func:`pibt_step`, off by default: PIBT alone has
    no search to leave a cycle by, and with it 2 of 3 random 400-agent instances on the 63 x 161
    warehouse ended in agents circling (1000 steps), against none without (LaCAM, which searches,
    gains from it).
    """
    begin = time.perf_counter()
    starts, goals = check_instance(layout, starts, goal_seqs)
    n = len(starts)
    planner = PIBT(layout, n, rng, swap, prefer_free)
    finals = [seq[-1] if seq else s for seq, s in zip(goals, starts, strict=True)]
    pointer = [0] * n
    cells = list(starts)
    paths = [[c] for c in cells]
    _advance(cells, goals, pointer)
    for step in range(1, max_steps + 1):
        targets = [seq[p] if p < len(seq) else f for seq, p, f in zip(goals, pointer, finals, strict=True)]
        cells = planner.step(cells, targets)
        for i, c in enumerate(cells):
            paths[i].append(c)
        _advance(cells, goals, pointer)
        if all(p >= len(seq) for p, seq in zip(pointer, goals, strict=True)) and cells == finals:
            return PlanResult(
                True,
                tuple(trim(p) for p in paths),
                seconds=time.perf_counter() - begin,
                stats={"steps": step},
            )
        if time.perf_counter() - begin > time_limit:
            why = f"time limit of {time_limit:g} s reached after {step} steps"
            break
    else:
        why = f"step budget of {max_steps} steps exhausted"
    away = sum(c != f for c, f in zip(cells, finals, strict=True))
    return PlanResult(
        False, reason=f"{why} with {away} agents off their goal", seconds=time.perf_counter() - begin
    )


def _advance(cells: list[int], goals: list[list[int]], pointer: list[int]) -> None:
    """Move each agent's goal pointer past the goals it stands on."""
    for i, c in enumerate(cells):
        seq, p = goals[i], pointer[i]
        while p < len(seq) and seq[p] == c:
            p += 1
        pointer[i] = p
