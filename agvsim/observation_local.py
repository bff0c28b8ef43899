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
Windows are gathered for every env and AGV at once from a padded grid with precomputed index
offsets; the action mask is the paper observer's (:func:`agvsim.observation.blocked_moves`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
        self.padded_width = w + 2 * r
        self.padded_cells = (h + 2 * r) * self.padded_width
        rows, cols = np.divmod(np.arange(layout.n_cells), w)
        self.pad_of = (rows + r) * self.padded_width + (cols + r)  # [cells] padded index
        d = np.arange(-r, r + 1)
        self.offsets = (d[:, None] * self.padded_width + d[None, :]).reshape(-1)  # [window^2]
        self.centre = len(self.offsets) // 2
        cell_of = np.full(self.padded_cells, -1, dtype=np.int64)
        cell_of[self.pad_of] = np.arange(layout.n_cells)
        self.cell_of = cell_of  # [padded] cell, -1 beyond the edge
        static = np.zeros((_STATIC, self.padded_cells), dtype=np.float32)
        static[0] = 1.0
        static[0, self.pad_of] = ~layout.passable
        cells = np.arange(layout.n_cells)
        for k, move in enumerate(DIRECTIONS):
            static[1 + k, self.pad_of] = layout.next_cell[:, move] != cells
        self.static = static
        self.next_cell = layout.next_cell
        self.slot = layout.target_slot
        self.fields = layout.fields
        self.coords = layout.coords
        self.deltas = DELTAS.astype(np.float32)
        self.distances = Euclidean(layout)
        """Straight-line distances (the world's ``r_g`` progress reads them, not the observation)."""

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
        spec, r, area = self.spec, self.radius, len(self.offsets)
        obs = np.zeros((n_envs, n, spec.dim), dtype=np.float32)
        grid = obs[..., : spec.map_dim].reshape(n_envs, n, spec.channels, area)
        idx = self.pad_of[pos][..., None] + self.offsets  # [E, N, area] padded indices
        grid[:, :, :_STATIC] = np.moveaxis(self.static[:, idx], 0, 2)
        env_base = (np.arange(n_envs) * self.padded_cells)[:, None, None]
        flat_idx = idx + env_base
        # Other AGVs: the occupancy, padded, gathered; the AGV's own cell is not another AGV.
        occ = np.zeros((n_envs, self.padded_cells), dtype=np.float32)
        occ[:, self.pad_of] = occupied
        agv = occ.reshape(-1)[flat_idx]
        agv[..., self.centre] = 0.0
        grid[:, :, _AGV] = agv
        if heading is not None:
            at = (self.pad_of[pos] + env_base[..., 0]).reshape(-1)
            delta = self.deltas[np.asarray(heading).reshape(-1)]
            for k in range(2):
                plane = np.zeros(n_envs * self.padded_cells, dtype=np.float32)
                plane[at] = delta[:, k]
                grid[:, :, _HEAD + k] = plane[flat_idx]
        # Cost to go: path moves from each window cell to the AGV's target, relative to its own.
        slot = self.slot[target][..., None]  # [E, N, 1]
        cells = self.cell_of[idx]
        inside = cells >= 0
        dist = self.fields.lookup(slot, np.where(inside, cells, pos[..., None])).astype(np.int64)
        own = self.fields.lookup(slot[..., 0], pos).astype(np.int64)  # [E, N]
        far = (dist == UNREACHABLE) | ~inside | (own == UNREACHABLE)[..., None]
        cost = np.clip((dist - own[..., None]) / r, -1.0, 1.0)
        cost[far] = 1.0
        grid[:, :, _COST] = cost
        # Scalars.
        nxt = self.next_cell[pos]  # [E, N, 5]
        blocked = blocked_moves(nxt, occupied, sensed)
        s = obs[..., spec.map_dim :]
        s[..., 0:4] = blocked
        step = self.fields.lookup(slot, nxt).astype(np.int64) - own[..., None]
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
