"""Space-time A* for one agent through a sequence of goals, around what other agents reserved.

The search runs over *safe intervals* (SIPP, Phillips & Likhachev 2011): for each cell, the
maximal stretches of time in which nobody has reserved it. A state is ``(cell, safe interval,
goal index)`` reached at its earliest possible time, and a successor is the earliest arrival in a
safe interval of a neighbouring cell, waiting as long as needed where the agent is. That is the
same search as A* over ``(cell, time)`` with waiting, with every run of waits folded into one
step, so it finds the same optimal paths while a long wait (common behind a dense fleet) costs
one state instead of hundreds.

An agent of the project's task model goes to a pick cell, then an output point, then a parking
cell: reaching each goal in turn advances the goal index. The heuristic is the true BFS distance
to the current goal plus the shortest distances between the remaining goals, which is consistent,
so the first time the final goal is popped the path is the cheapest one (CBS relies on that).

:class:`Reservations` holds what the agent must respect: cells taken at a time (vertex), moves it
may not make because another agent makes the opposite one (swap), and goal cells other agents hold
for good from some time on. The agent itself must be able to stay at its final goal forever, so it
must arrive there in the cell's last, unbounded safe interval. Every cell has finitely many safe
intervals, so the search space is finite and an impossible request ends with ``None`` instead of
running for ever. With a ``window`` only the first ``window`` steps are reserved, as windowed
(rolling-horizon) replanning needs.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Sequence

from ..layout import UNREACHABLE
from .graph import PlanGraph

FOREVER = 1 << 60
"""End of a safe interval that never ends."""


class SearchTimeout(Exception):
    """Raised by :func:`plan_path` when its deadline passes; planners turn it into a failed result."""


class Reservations:
    """What the agent being planned must avoid (see the module docstring for the rules).

    Args:
        n_cells: cells of the layout (move keys are ``(t * n_cells + a) * n_cells + b``).
        window: reserve only times ``<= window`` (``None``: all of them).
    """

    def __init__(self, n_cells: int, window: int | None = None):
        self.n_cells = n_cells
        self.window = window
        self.blocked: dict[int, set[int]] = {}
        """Cell -> times at which it is taken."""
        self.edge: set[int] = set()
        """``(t * n + a) * n + b``: the move ``a -> b`` from time ``t`` to ``t + 1`` is forbidden."""
        self.final: dict[int, int] = {}
        """Cell -> time from which another agent stays there for good."""
        self._intervals: dict[int, list[tuple[int, int]]] = {}

    def forbid_vertex(self, cell: int, t: int) -> None:
        """Keep the agent out of ``cell`` at time ``t``."""
        if self.window is not None and t > self.window:
            return
        self.blocked.setdefault(cell, set()).add(t)
        self._intervals.pop(cell, None)

    def forbid_move(self, a: int, b: int, t: int) -> None:
        """Forbid the move ``a -> b`` between times ``t`` and ``t + 1``."""
        if self.window is not None and t + 1 > self.window:
            return
        self.edge.add((t * self.n_cells + a) * self.n_cells + b)

    def reserve_path(self, path: Sequence[int], start_time: int = 0, stay: bool = True) -> None:
        """Claim another agent's path; with ``stay`` it then holds its last cell for good."""
        for t, c in enumerate(path, start_time):
            self.forbid_vertex(c, t)
        for t in range(len(path) - 1):
            a, b = path[t], path[t + 1]
            if a != b:
                self.forbid_move(b, a, start_time + t)  # the opposite move would swap with it
        if not stay:
            return
        end, cell = start_time + len(path) - 1, path[-1]
        if self.window is None:
            self.final[cell] = min(end, self.final.get(cell, end))
            self._intervals.pop(cell, None)
        else:
            for t in range(end + 1, self.window + 1):
                self.forbid_vertex(cell, t)

    def release_path(self, path: Sequence[int], start_time: int = 0, stay: bool = True) -> None:
        """Undo :meth:`reserve_path` of the same path (reservations of different paths must not overlap)."""
        n, window = self.n_cells, self.window
        for t, c in enumerate(path, start_time):
            if window is None or t <= window:
                self.blocked[c].discard(t)
                self._intervals.pop(c, None)
        for t in range(len(path) - 1):
            a, b = path[t], path[t + 1]
            if a != b:
                self.edge.discard(((start_time + t) * n + b) * n + a)
        if not stay:
            return
        end, cell = start_time + len(path) - 1, path[-1]
        if window is None:
            if self.final.get(cell) == end:
                del self.final[cell]
            self._intervals.pop(cell, None)
        else:
            for t in range(end + 1, window + 1):
                self.blocked[cell].discard(t)
            self._intervals.pop(cell, None)

    def intervals(self, cell: int) -> list[tuple[int, int]]:
        """Safe intervals ``(first, last)`` of ``cell`` in time order; the last may end at :data:`FOREVER`."""
        out = self._intervals.get(cell)
        if out is None:
            end = self.final.get(cell, FOREVER)  # first time the cell is taken for good
            out, lo = [], 0
            for t in sorted(self.blocked.get(cell, ())):
                if t >= end:
                    break
                if t > lo:
                    out.append((lo, t - 1))
                lo = max(lo, t + 1)
            hi = end - 1 if end < FOREVER else FOREVER
            if lo <= hi:
                out.append((lo, hi))
            self._intervals[cell] = out
        return out


def plan_path(
    graph: PlanGraph,
    start: int,
    goals: Sequence[int],
    reservations: Reservations | None = None,
    start_time: int = 0,
    deadline: float | None = None,
    max_expansions: int | None = None,
    arrive_by: int | None = None,
) -> list[int] | None:
    """The cheapest path from ``start`` through ``goals`` in order that respects ``reservations``.

    Returns the cell at each time from ``start_time`` on (``path[0] == start``), ending when the
    agent reaches its final goal for good (at time ``arrive_by`` at the latest, if given);
    ``None`` if no such path exists or none was found within ``max_expansions`` expanded states. An empty ``goals`` means staying at (or returning
    to) ``start``. Raises :class:`SearchTimeout` once ``time.perf_counter()`` passes ``deadline``.
    """
    goals = [int(g) for g in goals] or [int(start)]
    res = reservations if reservations is not None else Reservations(graph.n_cells)
    n, n_goals, last_k = graph.n_cells, len(goals), len(goals) - 1
    fields = [graph.dist(g) for g in goals]
    rest = [0] * n_goals  # shortest distance from goal k through the goals after it
    for k in range(n_goals - 2, -1, -1):
        rest[k] = rest[k + 1] + fields[k + 1][goals[k]]
    final_goal = goals[-1]
    if rest[0] + fields[0][start] >= UNREACHABLE or final_goal in res.final:
        return None
    first = next((j for j, (lo, hi) in enumerate(res.intervals(start)) if lo <= start_time <= hi), None)
    if first is None:
        return None  # the start cell is taken at the start time
    succ, edge, intervals, cached = graph.succ, res.edge, res.intervals, res._intervals

    k0 = 0
    while k0 < last_k and start == goals[k0]:
        k0 += 1
    # Nodes: cell, arrival time, safe interval (index and end), goal index, parent.
    cell_of, time_of, iv_of, end_of, k_of, parent = [start], [start_time], [first], [], [k0], [-1]
    end_of.append(intervals(start)[first][1])
    h0 = fields[k0][start] + rest[k0]
    latest = FOREVER if arrive_by is None else arrive_by
    # The final goal is held for good only from the start of its last safe interval, so no
    # path ends earlier: f = max(g + h, home - start_time) stays admissible and consistent, and
    # breaks the ties among all states that could be home by then towards the goal. Among equal
    # f and h the earlier arrival goes first: many arrivals in one safe interval share f = home,
    # and the interval's state is closed by the first popped, which must be the earliest (it
    # dominates, since the agent may wait there). Popping the newest first closed states at a
    # late arrival and lost plans that exist (a goal sequence that had to reach its pick cell on time).
    home = intervals(final_goal)[-1][0] - start_time
    if start_time + h0 > latest or home + start_time > latest:
        return None
    heap = [(max(h0, home), h0, start_time, 0)]
    closed: set[int] = set()
    expanded = 0
    while heap:
        idx = -heapq.heappop(heap)[3]  # ties: smaller h (deeper), earlier (see above), newest
        c, t, k, hi = cell_of[idx], time_of[idx], k_of[idx], end_of[idx]
        key = (iv_of[idx] * n_goals + k) * n + c
        if key in closed:
            continue
        closed.add(key)
        if c == final_goal and k == last_k and hi == FOREVER:
            return _unfold(idx, cell_of, time_of, parent)
        expanded += 1
        if not expanded & 255:
            if deadline is not None and time.perf_counter() > deadline:
                raise SearchTimeout
            if max_expansions is not None and expanded > max_expansions:
                return None
        goal_k = goals[k]
        for c1 in succ[c][1:]:  # succ[c][0] is c itself: waiting is folded into the departure time
            base = c * n + c1
            for j, (lo1, hi1) in enumerate(cached.get(c1) or intervals(c1)):
                if lo1 > hi + 1:
                    break  # this and later intervals open after the agent must have left c
                if hi1 <= t:
                    continue  # closed before the agent could get there
                dep = t if t >= lo1 - 1 else lo1 - 1
                while dep <= hi and dep < hi1 and (dep * n * n + base) in edge:
                    dep += 1  # that move is forbidden at this time: wait one more step
                if dep > hi or dep >= hi1:
                    continue
                t1 = dep + 1
                k1 = k
                if c1 == goal_k:
                    while k1 < last_k and c1 == goals[k1]:
                        k1 += 1
                h1 = fields[k1][c1] + rest[k1]
                if t1 + h1 > latest:
                    continue  # cannot reach the final goal in time from here
                cell_of.append(c1)
                time_of.append(t1)
                iv_of.append(j)
                end_of.append(hi1)
                k_of.append(k1)
                parent.append(idx)
                g1 = t1 - start_time
                heapq.heappush(heap, (g1 + h1 if g1 + h1 > home else home, h1, t1, 1 - len(parent)))
    return None


def _unfold(idx: int, cell_of: list[int], time_of: list[int], parent: list[int]) -> list[int]:
    """The path to node ``idx`` with every wait written out (one cell per time step)."""
    path: list[int] = []
    while idx >= 0:
        p = parent[idx]
        path.append(cell_of[idx])
        if p >= 0:
            path.extend([cell_of[p]] * (time_of[idx] - time_of[p] - 1))  # waited there before moving
        idx = p
    return path[::-1]
