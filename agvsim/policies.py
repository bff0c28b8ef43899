"""Baseline policies that need no training: random masked moves and a shortest-path planner.

Both act on a whole batch at once and only draw from the generator they are given, so a seeded
rollout is reproducible. The planner is the yardstick a learned policy has to beat: each AGV
takes the allowed move that shortens its BFS distance to its target the most.
"""

from __future__ import annotations

import numpy as np

from .layout import Layout


def random_masked(rng: np.random.Generator, mask: np.ndarray) -> np.ndarray:
    """A uniformly random allowed move for every AGV (``mask`` ``[..., 5]``; wait is always allowed)."""
    return np.argmax(rng.random(mask.shape) * mask, axis=-1)


class ShortestPath:
    """Greedy planner: the allowed move with the smallest path distance to the target.

    Ties go to the lowest move index, which is ``WAIT`` when standing still is as good as any
    move. With probability ``explore`` an AGV takes a random allowed move instead, which breaks
    the deadlocks a purely greedy fleet runs into in one-lane aisles.
    """

    def __init__(self, layout: Layout, explore: float = 0.1):
        self.layout = layout
        self.explore = explore

    def __call__(
        self, rng: np.random.Generator, mask: np.ndarray, pos: np.ndarray, target: np.ndarray
    ) -> np.ndarray:
        layout = self.layout
        nxt = layout.next_cell[pos]  # [E, N, 5]
        dist = layout.path_dist[layout.target_slot[target][..., None], nxt].astype(np.float64)
        dist[mask == 0] = np.inf
        greedy = dist.argmin(axis=-1)
        explore = rng.random(pos.shape) < self.explore
        return np.where(explore, random_masked(rng, mask), greedy)
