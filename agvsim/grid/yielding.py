"""Finished AGVs that make way (``GridConfig.finished = "yield"``): the rule every world shares.

In the paper's episode mode an AGV that has finished parks for good and becomes a wall; with 30
or more AGVs on the paper warehouse the parked fleet seals output points and pick cells and no
actor finishes its tasks. With ``finished = "yield"`` a finished AGV stays in the fleet as a
movable agent (``done`` but not ``frozen``; only failed AGVs are frozen), and the world moves it
out of the way when a working AGV needs its cell, through its target, which every actor reads
the same way (planners, shortest-path, learned policies):

- **Who is in the way**: after each step, an AGV that works (on duty, or itself making way) and
  is *stuck* (every move that brings it closer to its target leads into an occupied cell) with a
  finished AGV on one of those cells (the first in move order) asks that AGV to make way.
- **Where it goes**: the nearest parking candidate (:attr:`~agvsim.grid.core.GridCore.parking`,
  never an I/O cell) that nobody stands on or heads for, off every shortest path of the asking
  AGV from the finished AGV's cell to its target, reached without driving through the asking
  AGV (within :data:`YIELD_RADIUS` moves; ties: the better parking tier, then the lower cell).
  The cell becomes its target and ``yielding`` is set; none found, it stays and is asked again.
- **Back to parking**: the cell is a parking cell, so on arrival it is parked there again
  (``yielding`` cleared; target = its cell).

Accounting: a finished AGV stays ``done`` (success, ``agent_done``, termination) while it makes
way. It is off duty, so its moves earn no reward and count no waits, conflicts or duty steps,
and it never touches the task counters; they count in ``path_length`` and ``turns`` (driven
distance, as any move does). The physics worlds are grid worlds underneath
(:class:`~agvsim.physics.world.PhysicsCore` subclasses :class:`~agvsim.grid.GridCore`), so they
run this same rule on the cells their poses are in.
"""

from __future__ import annotations

import numpy as np

from ..moves import N_MOVES
from .lifecycle import IDLE
from .routing import reachable

YIELD_RADIUS = 16
"""Moves a finished AGV drives at most to make way (farther candidates are not looked at)."""


class YieldRule:
    """Mixin of :class:`~agvsim.grid.core.GridCore`: finished AGVs make way (module docstring)."""

    def _yield_arrived(self) -> None:
        """AGVs making way that reached their cell are parked there again."""
        arrived = self.yielding & (self.pos == self.target)
        if arrived.any():
            self.yielding[arrived] = False

    def _make_way(self) -> None:
        """Give a yield target to each finished AGV that stands where a stuck working AGV must go."""
        work = ~self.failed & (self.target != self.pos) & ((self.phase != IDLE) | self.yielding)
        if not work.any():
            return
        e, i = np.nonzero(work)
        pos, goal = self.pos[e, i], self.target[e, i]
        nxt = self.next_flat[pos[:, None] * N_MOVES + np.arange(1, N_MOVES)[None, :]]  # [k, 4]
        here = self.path_distance(e, goal, pos)
        ahead = self.path_distance(e[:, None], goal[:, None], nxt)
        forward = (nxt != pos[:, None]) & (ahead < here[:, None]) & reachable(ahead)
        occ = self.occupant[nxt + self._cell_offset[e]]  # [k, 4] flat AGV id, -1: free
        stuck = forward.any(axis=1) & (~forward | (occ >= 0)).all(axis=1)
        if not stuck.any():
            return
        flat_done = (self.done & ~self.yielding).reshape(-1)
        in_way = forward & (occ >= 0) & flat_done[np.maximum(occ, 0)]
        asks = np.flatnonzero(stuck & in_way.any(axis=1))
        n = self.n_agvs
        for k in asks.tolist():  # envs, then AGVs, in index order: deterministic
            col = int(in_way[k].argmax())
            agv = int(occ[k, col]) - int(e[k]) * n
            env = int(e[k])
            if self.yielding[env, agv]:  # asked by an AGV before this one in the same step
                continue
            cell = self._yield_cell(env, int(self.pos[env, agv]), int(pos[k]), int(goal[k]))
            if cell >= 0:
                self.target[env, agv] = cell
                self.yielding[env, agv] = True

    def _yield_cell(self, env: int, start: int, asker: int, goal: int) -> int:
        """The cell a finished AGV on ``start`` makes way to for the AGV on ``asker`` heading to
        ``goal`` in env ``env`` (module docstring); -1: none within :data:`YIELD_RADIUS`."""
        n_cells = self.layout.n_cells
        moves = self.next_flat.reshape(n_cells, N_MOVES)[:, 1:]
        wall = np.zeros(n_cells, dtype=bool)
        wall[self.pos[env][self.failed[env]]] = True
        wall[asker] = True
        dist = np.full(n_cells, -1, dtype=np.int64)
        dist[start] = 0
        frontier = np.array([start], dtype=np.int64)
        for level in range(1, YIELD_RADIUS + 1):
            reached = np.unique(moves[frontier].reshape(-1))
            reached = reached[(dist[reached] < 0) & ~wall[reached]]
            if not len(reached):
                break
            dist[reached] = level
            frontier = reached
        cells = np.flatnonzero(dist > 0)
        held = np.zeros(n_cells, dtype=bool)
        working = ~self.failed[env]
        held[self.pos[env]] = True
        held[self.target[env][working]] = True
        cells = cells[np.isfinite(self.park_extra[cells]) & ~held[cells]]
        if not len(cells):
            return -1
        to_goal = self.path_distance(env, goal, cells).astype(np.int64)
        from_start = int(self.path_distance(env, goal, start))
        off_way = dist[cells] + to_goal > from_start  # on no shortest path from start to the goal
        cells = cells[off_way]
        if not len(cells):
            return -1
        best = np.lexsort((cells, self.park_extra[cells], dist[cells]))[0]
        return int(cells[best])
