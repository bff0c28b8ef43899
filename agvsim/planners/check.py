"""An independent plan checker: vertex and swap conflicts, illegal moves, missed goals.

It shares nothing with the planners but the layout's move table (no reservation table, no
successor lists, no distance fields), so a planner bug cannot hide behind the same bug here. The
rules are standard MAPF with the grid world's conflict rule: two agents may not share a cell at
a time step (vertex conflict) nor trade cells in one step (swap conflict); following an agent
that leaves its cell and rotating around a cycle are allowed. Every step must be a move of the
layout's table (waiting included), which also rules out jumps, walls and moving against one-way
lanes. After its last entry an agent stays in its last cell, or with ``disappear`` leaves the
grid (the convention of some one-shot benchmarks).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..layout import Layout
from .paths import PlanError


@dataclass(frozen=True)
class Conflict:
    """One broken rule: what, when, which agents and which cells."""

    kind: str
    """``vertex``, ``swap``, ``move`` (not in the move table), ``start`` (path does not begin at the
    start cell) or ``goal`` (goals not visited in order, or the path does not end at the last one)."""
    time: int
    """Time step of the vertex, or the step ``time -> time + 1`` of a swap or move."""
    agents: tuple[int, ...]
    cells: tuple[int, ...]

    def __str__(self) -> str:
        who = " and ".join(f"agent {a}" for a in self.agents)
        cells = ", ".join(str(c) for c in self.cells)
        return f"{self.kind} conflict of {who} at time {self.time} (cells {cells})"


@dataclass(frozen=True)
class Validation:
    """The outcome of :func:`validate_plan`: every conflict found, in time order, and plan totals."""

    conflicts: tuple[Conflict, ...]
    sum_of_costs: int
    makespan: int

    @property
    def ok(self) -> bool:
        return not self.conflicts

    def summary(self) -> str:
        if self.ok:
            return f"valid plan: sum of costs {self.sum_of_costs}, makespan {self.makespan}"
        more = f" (and {len(self.conflicts) - 1} more)" if len(self.conflicts) > 1 else ""
        return f"invalid plan: {self.conflicts[0]}{more}"


def validate_plan(
    layout: Layout,
    starts: Sequence[int],
    paths: Sequence[Sequence[int]],
    goals: Sequence[Sequence[int]] | None = None,
    disappear: bool = False,
) -> Validation:
    """Check ``paths`` (a cell per time step per agent) against the layout and each other.

    Args:
        layout: the grid; its move table decides which steps are legal.
        starts: start cell of each agent; ``paths[i][0]`` must equal it.
        paths: the plan; agents stay at their last cell afterwards unless ``disappear``.
        goals: optional goal sequence per agent: the path must visit them in order and end at the
            last one.
        disappear: agents leave the grid after their last entry (no conflicts afterwards).
    """
    n = len(paths)
    if len(starts) != n:
        raise PlanError(f"{n} paths but {len(starts)} start cells")
    if any(len(p) == 0 for p in paths):
        raise PlanError(f"agent {next(i for i, p in enumerate(paths) if len(p) == 0)} has an empty path")
    conflicts: list[Conflict] = []
    n_cells = layout.n_cells
    lengths = np.array([len(p) for p in paths], dtype=np.int64)
    horizon = int(lengths.max(initial=1))
    grid = np.empty((n, horizon), dtype=np.int64)  # cell of each agent at each time, padded by staying
    for i, p in enumerate(paths):
        grid[i, : len(p)] = np.asarray(p, dtype=np.int64)
        grid[i, len(p) :] = p[-1]
    present = np.arange(horizon)[None, :] < lengths[:, None] if disappear else np.ones_like(grid, bool)

    for i in range(n):
        if int(grid[i, 0]) != int(starts[i]):
            conflicts.append(Conflict("start", 0, (i,), (int(grid[i, 0]), int(starts[i]))))
    inside = (grid >= 0) & (grid < n_cells)
    safe = np.where(inside, grid, 0)
    passable = layout.passable[safe] & inside
    for i, t in zip(*np.nonzero(~passable & present), strict=True):
        conflicts.append(Conflict("move", int(t), (int(i),), (int(grid[i, t]),)))

    if horizon > 1:  # every step must be one of the move table's five moves
        here, there = safe[:, :-1], safe[:, 1:]
        legal = (layout.next_cell[here] == there[..., None]).any(axis=-1) & passable[:, :-1] & passable[:, 1:]
        for i, t in zip(*np.nonzero(~legal & present[:, 1:]), strict=True):
            conflicts.append(Conflict("move", int(t), (int(i),), (int(grid[i, t]), int(grid[i, t + 1]))))

    for t in range(horizon):  # vertex conflicts
        who = np.flatnonzero(present[:, t])
        cells = grid[who, t]
        order = np.argsort(cells, kind="stable")
        same = np.flatnonzero(cells[order][1:] == cells[order][:-1])
        for s in same:
            a, b = who[order[s]], who[order[s + 1]]
            conflicts.append(Conflict("vertex", t, (int(a), int(b)), (int(cells[order[s]]),)))

    for t in range(horizon - 1):  # swap conflicts: a goes u -> v while b goes v -> u
        both = present[:, t] & present[:, t + 1]
        moving = np.flatnonzero(both & (grid[:, t] != grid[:, t + 1]))
        edges = {(int(grid[i, t]), int(grid[i, t + 1])): int(i) for i in moving}
        for (u, v), a in edges.items():
            b = edges.get((v, u))
            if b is not None and a < b:
                conflicts.append(Conflict("swap", t, (a, b), (u, v)))

    if goals is not None:
        if len(goals) != n:
            raise PlanError(f"{n} paths but {len(goals)} goal sequences")
        for i, seq in enumerate(goals):
            k = 0
            seq = [int(g) for g in seq]
            for c in paths[i]:
                while k < len(seq) and int(c) == seq[k]:  # a repeated goal is reached in one visit
                    k += 1
            if k < len(seq) or (seq and int(paths[i][-1]) != seq[-1]):
                conflicts.append(Conflict("goal", len(paths[i]) - 1, (i,), tuple(seq)))

    conflicts.sort(key=lambda c: c.time)
    costs = [_cost(p) for p in paths]
    return Validation(tuple(conflicts), int(sum(costs)), int(max(costs, default=0)))


def assert_valid(
    layout: Layout,
    starts: Sequence[int],
    paths: Sequence[Sequence[int]],
    goals: Sequence[Sequence[int]] | None = None,
    disappear: bool = False,
) -> Validation:
    """:func:`validate_plan`, raising :class:`~agvsim.planners.paths.PlanError` on the first conflict."""
    result = validate_plan(layout, starts, paths, goals=goals, disappear=disappear)
    if not result.ok:
        raise PlanError(result.summary())
    return result


def _cost(path: Sequence[int]) -> int:
    end = len(path) - 1
    while end > 0 and int(path[end]) == int(path[end - 1]):
        end -= 1
    return end
