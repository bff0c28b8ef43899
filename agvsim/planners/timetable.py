"""Safe-interval A* over a dense time table, compiled: the replanning step of LNS for hundreds of agents.

LNS (:mod:`agvsim.planners.lns`) spends nearly all its time replanning single agents around the
rest of the fleet. The safe-interval search of :mod:`agvsim.planners.spacetime` does that in
plain Python at 10-40 ms a path with 400 agents on the 63 x 161 warehouse, so in the 3 s left after
the first plan LNS got through a few dozen neighbourhoods. This module keeps the other agents'
paths as a table, ``occupied[cell, t]`` = the agent there at time ``t`` (or -1), and runs the
same search over it compiled by Numba: the same optimal costs (the table is the same reservation
set: vertices, swaps, and agents resting at their final cells for good; a test holds the two
searches to it), found in about 1 ms, which is what lets LNS sweep a 400-agent plan many times.
The Python search stays the one the other planners use: they need what the table cannot hold
(single forbidden moves for CBS, windows, goals held only up to arrival).

The table's last time holds the agents resting at their final cells and stands for every later
time: each path is shorter than the table (it grows when one would not be). ``changes[cell, t]``
says when the cell next turns free or taken, so the search steps from one free stretch of a
cell to the next in one look-up. The search's own agent must be able to rest at its final goal
for good too: it gets there after the last time another agent passes over that cell. States are
closed with a stamp per ``(goal index, free stretch, cell)`` kept between searches, so no search
clears memory. A search gives up (``None``, as when no path exists) after ``max_expansions``
states, or once its cost would pass ``max_cost``: that is how LNS stops paying for replans that
could not lower the sum of costs.
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence

import numpy as np
from numba import njit

from ..layout import UNREACHABLE
from .graph import PlanGraph

_GROWTH = 64  # rows added beyond a path that does not fit, so that the table grows rarely


class TimeTable:
    """Every agent's reserved path as ``occupied[cell, t]`` (a cell's times side by side, as the
    search scans them), and the compiled search around them.

    Args:
        graph: the layout as the planners search it (successors, one-way lanes respected).
        horizon: initial number of times the table holds (grown as paths need).
    """

    def __init__(self, graph: PlanGraph, horizon: int = 256):
        self.graph = graph
        n = graph.n_cells
        succ = graph.succ  # waiting first, then the moves
        self.indptr = np.zeros(n + 1, dtype=np.int64)
        self.indptr[1:] = np.cumsum([len(s) for s in succ])
        self.indices = np.array([c for s in succ for c in s], dtype=np.int64)
        self.occupied = np.full((n, max(2, horizon)), -1, dtype=np.int32)
        self.changes = np.full_like(self.occupied, self.occupied.shape[1])
        """``changes[cell, t]``: the first time after ``t`` the cell turns free or taken (the table's
        length if it never does): a search steps from stretch to stretch in one look-up."""
        self._fields: dict[int, np.ndarray] = {}
        self._stamps = np.zeros(0, dtype=np.int32)
        self._stamp = 0
        self._nodes = np.zeros((0, 5), dtype=np.int64)

    def reserve(self, agent: int, path: Sequence[int]) -> None:
        """Claim ``path`` for ``agent``: its cells in time, then its last cell for good."""
        path = np.asarray(path, dtype=np.int64)
        self._fit(len(path) + 1)
        _write(self.occupied, self.changes, path, agent, -1)

    def release(self, agent: int, path: Sequence[int]) -> None:
        """Lift ``path`` (reserved for ``agent`` before)."""
        _write(self.occupied, self.changes, np.asarray(path, dtype=np.int64), -1, agent)

    def plan(
        self,
        start: int,
        goals: Sequence[int],
        max_cost: int | None = None,
        max_expansions: int = 50_000,
    ) -> list[int] | None:
        """The cheapest path from ``start`` (at time 0) through ``goals`` that keeps clear of every
        reserved path and ends resting at the last goal, or ``None``: none, none of cost at most
        ``max_cost``, or none found within ``max_expansions`` states."""
        goals = [int(g) for g in goals] or [int(start)]
        fields = np.stack([self._field(g) for g in goals])
        rest = np.zeros(len(goals), dtype=np.int64)  # shortest moves from goal k through the later ones
        for k in range(len(goals) - 2, -1, -1):
            rest[k] = rest[k + 1] + int(fields[k + 1, goals[k]])
        h0 = int(fields[0, start]) + int(rest[0])
        if h0 >= UNREACHABLE or (max_cost is not None and h0 > max_cost):
            return None
        limit = self.occupied.shape[1] + 2 * h0 + _GROWTH  # no optimal path waits longer than this
        if max_cost is not None:
            limit = min(limit, max_cost + 1)
        size = len(goals) * limit * self.graph.n_cells
        if self._stamps.size < size:
            self._stamps = np.zeros(size, dtype=np.int32)
            self._stamp = 0
        if self._nodes.shape[0] < max_expansions * 8 + 1:
            self._nodes = np.zeros((max_expansions * 8 + 1, 5), dtype=np.int64)
        self._stamp += 1
        if self._stamp >= np.iinfo(np.int32).max:
            self._stamps[:] = 0
            self._stamp = 1
        path = _search(
            self.indptr,
            self.indices,
            self.occupied,
            self.changes,
            fields,
            rest,
            np.asarray(goals, dtype=np.int64),
            int(start),
            limit,
            max_expansions,
            self._stamps,
            self._stamp,
            self._nodes,
        )
        return None if path.size == 0 else path.tolist()

    def _field(self, goal: int) -> np.ndarray:
        field = self._fields.get(goal)
        if field is None:
            field = self._fields[goal] = np.asarray(self.graph.dist(goal), dtype=np.int64)
        return field

    def _fit(self, rows: int) -> None:
        """Grow the table to more than ``rows`` times; its last time (agents at rest) repeats."""
        old = self.occupied
        if rows < old.shape[1]:
            return
        grown = np.empty((old.shape[0], rows + _GROWTH), dtype=np.int32)
        grown[:, : old.shape[1]] = old
        grown[:, old.shape[1] :] = old[:, -1:]
        self.occupied = grown
        self.changes = np.empty_like(grown)
        _mark_all(grown, self.changes)


@njit(cache=True)
def _write(occupied, changes, path, value, expect):
    """Set ``path``'s cells (then its last cell to the table's end) to ``value`` where they hold ``expect``
    (``expect`` -1: reserving; an agent: lifting only what is its own), and mark the changes anew."""
    rows = occupied.shape[1]
    last = path.size - 1
    for t in range(rows):
        c = path[t] if t <= last else path[last]
        if expect < 0 or occupied[c, t] == expect:
            occupied[c, t] = value
    for t in range(last, -1, -1):  # each cell once, from the latest time the path is there
        c = path[t]
        seen = False
        for u in range(t + 1, last + 1):
            if path[u] == c:
                seen = True
                break
        if not seen:
            _mark_changes(occupied, changes, c, rows - 1 if t == last else t, _first(path, c))


@njit(cache=True)
def _first(path, c):
    for t in range(path.size):
        if path[t] == c:
            return t
    return path.size


@njit(cache=True)
def _mark_all(occupied, changes):
    for c in range(occupied.shape[0]):
        _mark_changes(occupied, changes, c, occupied.shape[1] - 1, 0)


@njit(cache=True)
def _mark_changes(occupied, changes, c, latest, earliest):
    """Renew ``changes[c]`` after times ``earliest``-``latest`` of ``c`` were written: every time from
    ``latest`` down to the first turn of the cell's state before ``earliest``."""
    rows = occupied.shape[1]
    for t in range(latest, -1, -1):
        if t == rows - 1:
            changes[c, t] = rows
        elif (occupied[c, t] < 0) != (occupied[c, t + 1] < 0):
            changes[c, t] = t + 1
            if t + 1 < earliest:
                return  # a turn the write did not touch: every earlier time still leads to it
        else:
            changes[c, t] = changes[c, t + 1]


FOREVER = 1 << 60
"""End of a safe interval that never ends."""


@njit(cache=True)
def _row(t, last_row):
    return t if t < last_row else last_row


@njit(cache=True)
def _free_until(changes, c, t, last_row):
    """Last time of the free stretch of ``c`` that holds time ``t`` (:data:`FOREVER` if it never ends)."""
    if t >= last_row:
        return FOREVER
    end = changes[c, t]
    return FOREVER if end > last_row else end - 1


@njit(cache=True)
def _search(
    indptr,
    indices,
    occupied,
    changes,
    fields,
    rest,
    goals,
    start,
    limit,
    max_expansions,
    stamps,
    stamp,
    nodes,
):
    """Safe-interval A* (the search of :mod:`agvsim.planners.spacetime`) over the table: the path as
    cells per time step, or an empty array.

    A state is a cell, the free stretch of time it is reached in (closed by its last time), and
    the goal index, reached at its earliest time; a successor is the earliest arrival in each free
    stretch of a neighbouring cell, waiting where the agent is as long as needed and allowed."""
    n, rows = occupied.shape
    last_row = rows - 1
    n_goals = goals.size
    final = goals[n_goals - 1]
    if occupied[final, last_row] >= 0 or occupied[start, 0] >= 0:
        return np.zeros(0, dtype=np.int64)  # somebody rests on the final goal, or stands on the start
    home = 0  # first time the final goal stays free for good
    for t in range(last_row - 1, -1, -1):
        if occupied[final, t] >= 0:
            home = t + 1
            break
    k = 0
    while k < n_goals - 1 and start == goals[k]:
        k += 1
    h = fields[k, start] + rest[k]
    # Nodes: cell, arrival time, goal index, parent, last time of the free stretch (which names it).
    nodes[0, 0], nodes[0, 1], nodes[0, 2], nodes[0, 3] = start, 0, k, -1
    nodes[0, 4] = _free_until(changes, start, 0, last_row)
    count = 1
    heap = [(max(h, home), h, 0, 0)]
    expanded = 0
    capacity = nodes.shape[0]
    while len(heap) > 0:
        idx = -heapq.heappop(heap)[3]  # ties: smaller h (deeper), earlier, newest
        c, t, k, hi = nodes[idx, 0], nodes[idx, 1], nodes[idx, 2], nodes[idx, 4]
        key = (k * limit + (hi if hi < limit else limit - 1)) * n + c
        if stamps[key] == stamp:
            continue
        stamps[key] = stamp
        if c == final and k == n_goals - 1 and hi == FOREVER:
            path = np.empty(t + 1, dtype=np.int64)
            while idx >= 0:
                p = nodes[idx, 3]
                first = nodes[p, 1] + 1 if p >= 0 else 0
                path[first : nodes[idx, 1] + 1] = nodes[idx, 0]  # waited where it was, then moved
                if p >= 0:
                    path[first : nodes[idx, 1]] = nodes[p, 0]
                idx = p
            return path
        expanded += 1
        if expanded > max_expansions:
            break
        latest = hi + 1 if hi + 1 < limit else limit - 1  # arrive by then: leave before the stretch ends
        for e in range(indptr[c] + 1, indptr[c + 1]):  # the first successor is c itself: waiting is folded in
            c1 = indices[e]
            a = t + 1
            while a <= latest:
                if occupied[c1, _row(a, last_row)] >= 0:
                    if a >= last_row or changes[c1, a] > last_row:
                        break  # taken for good
                    a = changes[c1, a]  # the next free stretch
                hi1 = _free_until(changes, c1, a, last_row)
                dep = a - 1
                while dep <= hi and dep + 1 <= hi1:  # a swap with the agent leaving c1 for c: wait more
                    j = occupied[c1, _row(dep, last_row)]
                    if j < 0 or occupied[c, _row(dep + 1, last_row)] != j:
                        break
                    dep += 1
                t1 = dep + 1
                if dep <= hi and t1 <= hi1:
                    k1 = k
                    while k1 < n_goals - 1 and c1 == goals[k1]:
                        k1 += 1
                    h1 = fields[k1, c1] + rest[k1]
                    if t1 + h1 >= limit:
                        break  # cannot be home within the limit, and later stretches are later
                    if stamps[(k1 * limit + (hi1 if hi1 < limit else limit - 1)) * n + c1] != stamp:
                        if count >= capacity:
                            return np.zeros(
                                0, dtype=np.int64
                            )  # out of node space: give up, as at max_expansions
                        nodes[count, 0], nodes[count, 1], nodes[count, 2], nodes[count, 3] = c1, t1, k1, idx
                        nodes[count, 4] = hi1
                        f1 = t1 + h1
                        heapq.heappush(heap, (f1 if f1 > home else home, h1, t1, -count))
                        count += 1
                if hi1 == FOREVER:
                    break
                a = hi1 + 2  # hi1 + 1 is taken
    return np.zeros(0, dtype=np.int64)
