"""Speed benchmarks (``agvsim bench ...``): measured, never asserted in tests.

``grid``: agent-steps per second of the batched grid world under random masked moves,
including action sampling and auto-resets, for the fleet/batch sizes the issues name.
"""

from __future__ import annotations

import platform
import time

import numpy as np

from .grid import GridConfig, GridCore
from .layout import Layout
from .policies import random_masked

GRID_CASES = ((1, 5), (1, 10), (256, 10), (64, 50))
"""(n_envs, n_agvs) pairs of ``agvsim bench grid``."""


def bench_grid(layout: Layout, cases=GRID_CASES, seconds: float = 2.0, seed: int = 0) -> list[dict]:
    """Step each case for about ``seconds`` (after a short warm-up) and report its throughput."""
    rows = []
    for n_envs, n_agvs in cases:
        core = GridCore(layout, GridConfig(n_agvs=n_agvs), n_envs=n_envs, autoreset=True)
        rng = np.random.default_rng(seed)
        _, mask = core.reset(seed=seed)
        for _ in range(20):  # warm-up: caches, first allocations
            mask = core.step(random_masked(rng, mask)).mask
        steps, start = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - start) < seconds:
            for _ in range(10):
                mask = core.step(random_masked(rng, mask)).mask
            steps += 10
        rows.append(
            {
                "n_envs": n_envs,
                "n_agvs": n_agvs,
                "env_steps_per_s": steps * n_envs / elapsed,
                "agent_steps_per_s": steps * n_envs * n_agvs / elapsed,
                "us_per_step": elapsed / steps * 1e6,
            }
        )
    return rows


def machine() -> dict:
    """What the figures were measured on."""
    import os

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "cpus": os.cpu_count(),
        "machine": platform.machine(),
    }
