"""The fleet-size- and layout-independent observation: an egocentric window plus scale-free scalars.

The paper's observation (:mod:`agvsim.observation`) lists coordinates normalised by the grid's
extent and distances to other AGVs in index order, so its size and meaning change with the
fleet and the layout. This one (``GridConfig.obs = "local"``) has neither: every AGV sees the
same ``window x window`` cells around itself, whatever the warehouse, so one network (and one
checkpoint) runs any layout and fleet size. The window is odd, centred on the AGV; row 0 is
north. Its channels, in this order:

- ``obstacle``: 1 on shelves, walls and cells beyond the grid's edge;
- ``north``, ``south``, ``west``, ``east``: 1 where the layout allows that move out of the cell
  (the one-way lanes and the walls, straight from the layout's move table);
- ``agv``: 1 where another AGV stands (the world's occupancy, the AGV's own cell left out; in
  asynchronous physics with reservation, cells claimed by a moving AGV count too);
- ``heading_row``, ``heading_col``: the ``(d_row, d_col)`` of the last move of each AGV in the
  window (its own at the centre), 0 for one that never moved. The last move, not an announced
  next cell, because every world keeps it (``GridCore.last_dir``, physics included);
- ``cost_to_go``: path moves from the cell to the AGV's own target (one-way lanes respected,
  from the layout's distance fields) minus the AGV's own, divided by ``window // 2`` and
  clipped to ``[-1, 1]``; 1 where the target cannot be reached (obstacles, the edge). The
  route is the way down this slope.

Then the scalars, each meaningful at any size:

- ``blocked`` (4): the paper's ``info_o``, 1 where a move is blocked (the action mask's rule);
- ``progress`` (5): the change of the path distance to the target each move would make on an
  empty floor, clipped to ``[-1, 1]`` (the paper's ``info_d`` as path deltas; waiting is 0);
- ``phase`` (4): one-hot idle, leg 1, leg 2, parking (:data:`agvsim.grid.lifecycle.PHASES`);
- ``distance`` (1): the path distance ``d`` to the target squashed as ``d / (d + window)``;
- ``bearing`` (2): the straight-line direction to the target as a unit ``(d_row, d_col)``.

The flat vector is the map, channel-major (``[channels, window, window]`` row-major), then the
scalars, so rollout buffers keep their ``[.., n_agvs, dim]`` shape and the network reshapes.
Windows are gathered for every env and AGV at once from padded planes, as slices of a sliding-window
view (each window's rows copied whole); the action mask is the paper observer's (:func:`agvsim.observation.blocked_moves`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from .layout import UNREACHABLE, Layout
from .moves import DELTAS, DIRECTIONS, N_MOVES
from .observation import Euclidean, blocked_moves

CHANNELS = ("obstacle", "north", "south", "west", "east", "agv", "heading_row", "heading_col", "cost_to_go")
N_PHASES = 4
"""Phases of the task life cycle (``agvsim.grid.lifecycle.PHASES``; not imported: that package
imports this one)."""
SCALARS = {"blocked": 4, "progress": N_MOVES, "phase": N_PHASES, "distance": 1, "bearing": 2}
_STATIC = 5  # obstacle and the four allowed-move channels come from the layout alone
_AGV, _HEAD, _COST = CHANNELS.index("agv"), CHANNELS.index("heading_row"), CHANNELS.index("cost_to_go")


def valid_window(size: int) -> bool:
    """A window is odd (centred on the AGV) and at least 3 cells wide (it sees its neighbours)."""
    return isinstance(size, int) and size >= 3 and size % 2 == 1


@dataclass(frozen=True)
class LocalSpec:
    """Where the map and the scalars sit in the flat local observation (the network splits on it)."""

    window: int
    """Side of the square window, odd."""

    @property
    def channels(self) -> int:
        return len(CHANNELS)

    @property
    def map_dim(self) -> int:
        return self.channels * self.window * self.window

    @property
    def n_scalars(self) -> int:
        return sum(SCALARS.values())

    @property
    def dim(self) -> int:
        return self.map_dim + self.n_scalars


class LocalObserver:
    """Precomputed padded tables of one layout; :meth:`observe` is the hot path (no loop over AGVs)."""

    def __init__(self, layout: Layout, window: int):
        if not valid_window(window):
            raise ValueError(f"obs_window must be odd and at least 3, got {window}")
        self.layout, self.spec = layout, LocalSpec(window)
        r = window // 2
        self.radius = r
        h, w = layout.height, layout.width
        self.layout_shape, self.padded_shape = (h, w), (h + 2 * r, w + 2 * r)
        self.top, self.left = np.divmod(np.arange(layout.n_cells), w)
        """Each cell's window corner in the padded grid (a cell's own row and column: the padding)."""
        inner = (slice(r, r + h), slice(r, r + w))
        cell_of = np.full(self.padded_shape, -1, dtype=np.int64)
        cell_of[inner] = np.arange(layout.n_cells).reshape(h, w)
        self.cell_of = cell_of  # [padded rows, padded cols] cell, -1 beyond the edge
        self.inner = inner
        static = np.zeros((_STATIC, *self.padded_shape), dtype=np.float32)
        static[0] = 1.0
        static[(0, *inner)] = ~layout.passable.reshape(h, w)
        cells = np.arange(layout.n_cells)
        for k, move in enumerate(DIRECTIONS):
            static[(1 + k, *inner)] = (layout.next_cell[:, move] != cells).reshape(h, w)
        self.static = static
        self._static_windows = self._windows(static)
        self._cell_windows = self._windows(cell_of)
        self._planes: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.next_cell = layout.next_cell
        self.slot = layout.target_slot
        self.fields = layout.fields
        self.coords = layout.coords
        self.deltas = DELTAS.astype(np.float32)
        self.distances = Euclidean(layout)
        """Straight-line distances (the world's ``r_g`` progress reads them, not the observation)."""

    def _windows(self, plane: np.ndarray) -> np.ndarray:
        """``[..., padded rows, padded cols] -> [..., rows, cols, window, window]``: every cell's
        window of ``plane`` as a view (no copy); indexing it with window corners copies each
        window's rows whole, several times faster than gathering its cells one by one."""
        side = self.spec.window
        return sliding_window_view(plane, (side, side), axis=(-2, -1))

    def _plane(self, n_envs: int) -> tuple[np.ndarray, np.ndarray]:
        """A padded float32 scratch plane per env (``[E, padded rows, padded cols]``, its padding
        0) and its windows, kept per env count: allocating them each step costs more than the
        gather at small fleets."""
        if n_envs not in self._planes:
            plane = np.zeros((n_envs, *self.padded_shape), dtype=np.float32)
            self._planes[n_envs] = plane, self._windows(plane)
        return self._planes[n_envs]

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

        Args as :meth:`agvsim.observation.Observer.observe`, plus ``heading`` ``[E, N]`` each
        AGV's last move (``GridCore.last_dir``; None: nobody moved) and ``phase`` ``[E, N]``
        its task phase (None: all idle).
        """
        n_envs, n = pos.shape
        spec, r = self.spec, self.radius
        obs = np.zeros((n_envs, n, spec.dim), dtype=np.float32)
        grid = obs[..., : spec.map_dim].reshape(n_envs, n, spec.channels, spec.window, spec.window)
        top, left = self.top[pos], self.left[pos]  # [E, N] window corners in the padded grid
        env = np.arange(n_envs)[:, None]
        grid[:, :, :_STATIC] = np.moveaxis(self._static_windows[:, top, left], 0, 2)
        plane, windows = self._plane(n_envs)
        # Other AGVs: the occupancy, padded, gathered; the AGV's own cell is not another AGV.
        plane[(slice(None), *self.inner)] = occupied.reshape(n_envs, *self.layout_shape)
        grid[:, :, _AGV] = windows[env, top, left]
        grid[:, :, _AGV, r, r] = 0.0
        if heading is not None:
            delta = self.deltas[np.asarray(heading)]  # [E, N, 2]
            rows, cols = top + r, left + r  # the AGVs' own cells, padded
            for k in range(2):
                plane.fill(0.0)
                plane[env, rows, cols] = delta[..., k]
                grid[:, :, _HEAD + k] = windows[env, top, left]
        # Cost to go: path moves from each window cell to the AGV's target, relative to its own.
        slot = self.slot[target][..., None, None]  # [E, N, 1, 1]
        cells = self._cell_windows[top, left]  # [E, N, window, window]
        inside = cells >= 0
        dist = self.fields.lookup(slot, np.where(inside, cells, pos[..., None, None])).astype(np.int64)
        own = self.fields.lookup(slot[..., 0, 0], pos).astype(np.int64)  # [E, N]
        far = (dist == UNREACHABLE) | ~inside | (own == UNREACHABLE)[..., None, None]
        cost = np.clip((dist - own[..., None, None]) / r, -1.0, 1.0)
        cost[far] = 1.0
        grid[:, :, _COST] = cost
        # Scalars.
        nxt = self.next_cell[pos]  # [E, N, 5]
        blocked = blocked_moves(nxt, occupied, sensed)
        s = obs[..., spec.map_dim :]
        s[..., 0:4] = blocked
        step = self.fields.lookup(slot[..., 0], nxt).astype(np.int64) - own[..., None]
        progress = np.clip(step, -1, 1).astype(np.float32)
        progress[(own[..., None] == UNREACHABLE) | (step > 1)] = 1.0
        s[..., 4:9] = progress
        if phase is not None:
            s[..., 9:13] = np.asarray(phase)[..., None] == np.arange(N_PHASES)
        reach = own != UNREACHABLE
        s[..., 13] = np.where(reach, own / (own + spec.window), 1.0)
        diff = self.coords[target] - self.coords[pos]  # [E, N, 2]
        norm = np.hypot(diff[..., 0], diff[..., 1])
        s[..., 14:16] = diff / np.maximum(norm, 1.0)[..., None]
        mask = np.ones((n_envs, n, N_MOVES), dtype=np.int8)
        np.logical_not(blocked, out=mask[..., 1:])
        return obs, mask


__all__ = ["CHANNELS", "SCALARS", "LocalObserver", "LocalSpec", "valid_window"]
