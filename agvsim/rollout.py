"""Seeded rollouts of a baseline policy in the grid world, for ``agvsim rollout`` and ``make demo``."""

from __future__ import annotations

from typing import Literal

import numpy as np

from .grid import GridConfig, GridCore
from .layout import Layout
from .policies import ShortestPath, random_masked

Policy = Literal["random", "shortest-path"]


def rollout(
    layout: Layout, config: GridConfig, policy: Policy = "random", episodes: int = 1, seed: int = 0
) -> list[dict[str, float]]:
    """Run ``episodes`` episodes (batched, one env each) and return their metrics.

    The world and the policy draw from generators seeded by ``seed``, so the same call gives
    the same numbers.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    core = GridCore(layout, config, n_envs=episodes)
    rng = np.random.default_rng([seed, 1])
    planner = ShortestPath(layout)
    _, mask = core.reset(seed=seed)
    finished: dict[int, dict[str, float]] = {}
    while len(finished) < episodes:
        if policy == "random":
            actions = random_masked(rng, mask)
        else:
            actions = planner(rng, mask, core.pos, core.target)
        result = core.step(actions)
        mask = result.mask
        for k, env in enumerate(result.final_envs):
            if int(env) not in finished:
                finished[int(env)] = {name: float(v[k]) for name, v in result.final.items()}
    return [finished[e] for e in range(episodes)]
