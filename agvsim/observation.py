"""The observation and action mask of every AGV, computed once for all AGVs of all envs.

State of one AGV at time t, as the paper describes it and the README makes precise:

- ``info_p`` (4): current and target ``(row, col)``, each divided by the grid's extent;
- ``info_o`` (4): 1 if the cell each move (north, south, west, east) leads to is blocked by a
  static obstacle, the grid edge, a one-way rule or an AGV, else 0 (waiting cannot collide);
- ``info_d`` (5): Euclidean distance from the cell each of the five moves leads to, to the
  target, divided by the grid diagonal; a move into a static obstacle, the edge or against a
  one-way lane leads nowhere (the cell is the current one), a move toward another AGV is
  measured to that AGV's cell (``info_o`` says it is blocked);
- ``info_s`` (k): Euclidean distance to each other AGV in index order, divided by the grid
  diagonal; fleets with more than ``max_neighbours + 1`` AGVs list the ``max_neighbours``
  nearest instead, nearest first. A fleet of one pads with a single 1.0.

The grid world and the physics world both call :func:`observe` with the AGVs' cells and an
occupancy grid (physics derives both from continuous poses), so there is one implementation.
The action mask is ``1 - info_o`` for the four moves, with waiting always allowed.

``GridConfig.obs`` chooses between this observation (``paper``, the default) and the
fleet-size- and layout-independent window of :mod:`agvsim.observation_local` (``local``):
:func:`make_observer` builds either behind the same :meth:`~Observer.observe` call, and
:func:`spec_for` gives the layout a network splits its input on, from the config alone.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .layout import Layout
from .moves import N_MOVES

PARTS = ("info_p", "info_o", "info_d", "info_s")


@dataclass(frozen=True)
class ObservationSpec:
    """Where each part sits in the flat observation vector (the networks split on it)."""

    n_neighbours: int
    """Entries of ``info_s``."""

    @property
    def sizes(self) -> dict[str, int]:
        return {"info_p": 4, "info_o": 4, "info_d": N_MOVES, "info_s": self.n_neighbours}

    @property
    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, size in self.sizes.items():
            out[name] = slice(start, start + size)
            start += size
        return out

    @property
    def dim(self) -> int:
        return sum(self.sizes.values())

    @classmethod
    def for_fleet(cls, n_agvs: int, max_neighbours: int = 10) -> ObservationSpec:
        return cls(n_neighbours=max(1, min(n_agvs - 1, max_neighbours)))


@functools.lru_cache(maxsize=16)
def _env_offsets(n_envs: int, n_cells: int) -> np.ndarray:
    """``[E, 1, 1]`` where each env's cells start in a flat ``[E * cells]`` array (cached: the
    mask is computed every step, and the same few batch shapes recur)."""
    offset = (np.arange(n_envs) * n_cells)[:, None, None]
    offset.flags.writeable = False
    return offset


def blocked_moves(nxt: np.ndarray, occupied: np.ndarray, sensed: np.ndarray | None) -> np.ndarray:
    """``[E, N, 4]`` bool: the four moves of each AGV blocked by an AGV (``occupied`` ``[E, cells]``
    at the cell ``nxt`` ``[E, N, 5]`` each move leads to; a refused move leads back to the AGV's
    own, occupied cell) or by ``sensed``: the action mask's one rule, whatever the observation."""
    blocked = occupied.reshape(-1)[nxt[..., 1:] + _env_offsets(nxt.shape[0], occupied.shape[1])]
    if sensed is not None:
        blocked |= sensed
    return blocked


#: Layouts up to this many cells get a dense cell-to-cell distance table (16 MiB at most).
DENSE_TABLE_CELLS = 2048


class Euclidean:
    """Straight-line distances between the cells of one layout, in grid diagonals: ``info_d`` and
    ``info_s`` here, and the ``r_g`` progress of ``GridConfig.progress = "euclidean"`` (whatever
    the observation, so both observers carry one)."""

    def __init__(self, layout: Layout):
        self.diag = float(np.hypot(layout.height - 1, layout.width - 1)) or 1.0
        self.unit = (layout.coords / self.diag).astype(np.float32)  # coordinates in diagonals
        self._row, self._col = self.unit[:, 0].copy(), self.unit[:, 1].copy()
        self.n_cells = layout.n_cells
        self.table = None  # flat [n_cells * n_cells] distances, or None for large layouts
        if layout.n_cells <= DENSE_TABLE_CELLS:  # one gather instead of a subtract-square-sqrt
            cells = np.arange(layout.n_cells)
            self.table = self._compute(cells[:, None], cells[None, :]).reshape(-1)

    def _compute(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        # Per axis rather than a sum over a trailing axis of 2: the same float32 values, several
        # times faster for the fleet's all-pairs distances (O(N^2) a step for large fleets).
        dr = self._row[a] - self._row[b]
        dc = self._col[a] - self._col[b]
        return np.sqrt(dr * dr + dc * dc)

    def __call__(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Euclidean distance between cells ``a`` and ``b`` (broadcast), in grid diagonals."""
        if self.table is not None:
            return self.table[a * self.n_cells + b]
        return self._compute(a, b)


class Observer:
    """Precomputed tables for one layout and fleet size; :meth:`observe` is the hot path."""

    def __init__(self, layout: Layout, n_agvs: int, max_neighbours: int = 10):
        self.layout = layout
        self.n_agvs = n_agvs
        self.spec = ObservationSpec.for_fleet(n_agvs, max_neighbours)
        slices = self.spec.slices
        self._o, self._d, self._s = slices["info_o"], slices["info_d"], slices["info_s"]
        extent = np.array([max(layout.height - 1, 1), max(layout.width - 1, 1)], dtype=np.float64)
        self.scaled = (layout.coords / extent).astype(np.float32)  # for info_p
        self.distances = Euclidean(layout)
        """Euclidean distance between cells ``a`` and ``b`` (broadcast), in grid diagonals."""
        self.next_cell = layout.next_cell
        n = n_agvs
        # Column indices of "every other AGV" for each AGV: row i is 0..n-1 without i.
        skip = np.arange(max(n - 1, 0))[None, :]
        self.others = skip + (skip >= np.arange(n)[:, None])
        self.sorted_neighbours = n - 1 > self.spec.n_neighbours

    def observe(
        self,
        pos: np.ndarray,
        target: np.ndarray,
        occupied: np.ndarray,
        sensed: np.ndarray | None = None,
        heading: np.ndarray | None = None,
        phase: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Observations ``[E, N, dim]`` float32 and action masks ``[E, N, 5]`` int8 (fresh arrays).

        Args:
            pos, target: ``[E, N]`` flat cells of each AGV and of its current target.
            occupied: ``[E, n_cells]`` bool, True where an AGV stands (including the AGV itself:
                a blocked move leads back to its own cell, which is how it shows up as blocked).
            sensed: optional ``[E, N, 4]`` bool, more blocked directions from sensors (the physics
                world's rangefinders and contacts); OR-ed into ``info_o`` and the masks.
            heading, phase: each AGV's last move and task phase; the paper's observation has
                neither (the local one reads them), so they are ignored here.
        """
        n_envs, n = pos.shape
        obs = np.empty((n_envs, n, self.spec.dim), dtype=np.float32)
        obs[..., 0:2] = self.scaled[pos]
        obs[..., 2:4] = self.scaled[target]
        nxt = self.next_cell[pos]  # [E, N, 5]
        blocked = blocked_moves(nxt, occupied, sensed)  # [E, N, 4]
        obs[..., self._o] = blocked
        obs[..., self._d] = self.distances(nxt, target[..., None])
        if n == 1:
            obs[..., self._s] = 1.0
        else:
            other = self.distances(pos[:, :, None], pos[:, self.others])  # [E, N, N-1]
            if self.sorted_neighbours:
                k = self.spec.n_neighbours
                other = np.sort(np.partition(other, k - 1, axis=2)[..., :k], axis=2)
            obs[..., self._s] = other
        mask = np.ones((n_envs, n, N_MOVES), dtype=np.int8)
        np.logical_not(blocked, out=mask[..., 1:])
        return obs, mask
