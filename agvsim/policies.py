"""Baseline policies that need no training: random masked moves and a shortest-path planner.

Both act on a whole batch at once and only draw from the generator they are given, so a seeded
rollout is reproducible. The planner is the yardstick a learned policy has to beat: each AGV
takes the allowed move that shortens its BFS distance to its target the most.
"""

from __future__ import annotations

import numpy as np

from .grid.lifecycle import IDLE
from .grid.routing import EnvDistances
from .layout import UNREACHABLE, Layout

_CUT_OFF = 10 * int(UNREACHABLE)  # static distance + this: behind every move that is not cut off


def random_masked(rng: np.random.Generator, mask: np.ndarray) -> np.ndarray:
    """A uniformly random allowed move for every AGV (``mask`` ``[..., 5]``; wait is always allowed)."""
    return np.argmax(rng.random(mask.shape) * mask, axis=-1)


class ShortestPath:
    """Greedy planner: the allowed move with the smallest path distance to the target.

    Built from a :class:`~agvsim.layout.Layout` it reads the layout's static distance fields.
    Built from a world (a :class:`~agvsim.grid.GridCore` or the physics core) it routes around
    the AGVs of each env that stand still: failed, finished (parked for good), and idle or waiting
    for an I/O point on their target cell. With ``GridConfig.finished="yield"`` a finished AGV is
    no obstacle: the planner drives up to it and the world sends it out of the way
    (:mod:`agvsim.grid.yielding`), as for every actor. Their cells are obstacles in per-env fields around them
    (:class:`~agvsim.grid.routing.EnvDistances`, cached by the set of stopped cells, computed only
    for the targets in use); a target they cut off entirely falls back to the static field. So a
    fleet does not queue for ever behind a broken-down or parked AGV.

    Ties go to the lowest move index, which is ``WAIT`` when standing still is as good as any
    move. With probability ``explore`` an AGV takes a random allowed move instead, which breaks
    the deadlocks a purely greedy fleet runs into in one-lane aisles.
    """

    def __init__(self, source, explore: float = 0.1):
        self.world = None if isinstance(source, Layout) else source
        self.layout: Layout = source if self.world is None else source.layout
        self.explore = explore
        self._routes: EnvDistances | None = None  # per env, around the AGVs that stand still

    def __call__(
        self, rng: np.random.Generator, mask: np.ndarray, pos: np.ndarray, target: np.ndarray
    ) -> np.ndarray:
        layout = self.layout
        nxt = layout.next_cell[pos]  # [E, N, 5]
        dist = layout.fields.lookup(layout.target_slot[target][..., None], nxt).astype(np.float64)
        if self.world is not None:
            self._route_around_stopped(dist, nxt, target)
        dist[mask == 0] = np.inf
        greedy = dist.argmin(axis=-1)
        explore = rng.random(pos.shape) < self.explore
        return np.where(explore, random_masked(rng, mask), greedy)

    def _route_around_stopped(self, dist: np.ndarray, nxt: np.ndarray, target: np.ndarray) -> None:
        """Overwrite ``dist`` ``[E, N, 5]`` in envs with stopped AGVs by fields that avoid them.

        A loop over those envs: this is a baseline for rollouts and tests, not a training path.
        """
        w = self.world
        resting = (w.phase == IDLE) | w.io_wait
        stopped = w.frozen | (resting & ~w.done & (w.target == w.pos))  # finished: frozen, or making way
        if self._routes is None:
            self._routes = EnvDistances(self.layout, stopped.shape[0], eager=False)
        for env in np.flatnonzero(stopped.any(axis=1)).tolist():
            movers = np.flatnonzero(~stopped[env])
            if not len(movers):
                continue
            self._routes.block(env, w.pos[env][stopped[env]])
            slots = self.layout.target_slot[target[env, movers]]
            d = self._routes.fields(env).lookup(slots[:, None], nxt[env, movers])  # [movers, 5]
            dist[env, movers] = np.where(d < UNREACHABLE, d, dist[env, movers] + _CUT_OFF)
