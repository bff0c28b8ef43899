"""Planning speed (``agvsim bench plan``): measured, never asserted in tests.

Four cases, each timed for about ``wall_seconds``:

- ``pibt step``: one PIBT step for 200 AGVs on a large generated warehouse (12 x 16 groups,
  37 x 65 cells), lifelong (a new random goal on arrival); the first step, which computes the
  200 distance fields, is not timed, later new goals' fields are.
- ``prioritised plan``: the ``prioritised`` solver of the registry
  (:data:`~agvsim.planners.solvers.SOLVERS`) on 10 AGVs with one task each (pick cell, nearest
  output point, parking cell) on the paper warehouse, per AGV-task (plan time / 10);
  :func:`bench_solver` times any registered solver so.
- ``pibt actor`` and ``prioritised actor``: the actors of :mod:`agvsim.execution` in the
  grid world, lifelong, 50 AGVs on the paper warehouse: planning time per fleet step, replans
  and fallbacks included.
- ``local observation`` and ``local policy step``: the fleet-scale learned policy for 200 AGVs on
  the ``pibt step`` warehouse, one core, per fleet step (:func:`agvsim.bench.bench_policy_step`).
"""

from __future__ import annotations

import time

import numpy as np

from ..layout import Layout, WarehouseConfig
from .instance import random_instance, task_instance
from .pibt import PIBT
from .solvers import solver

LARGE = WarehouseConfig(name="large-12x16", group_rows=12, group_cols=16)


def timing_row(case: str, layout: Layout, n: int, unit: str, samples_ms: list[float]) -> dict:
    """One row of ``bench plan``: the case, where it ran and its timings (mean, median, p99 ms)."""
    ms = np.asarray(samples_ms)
    return {
        "case": case,
        "layout": f"{layout.name.split('-')[0]} {layout.height}x{layout.width}",
        "n_agents": n,
        "unit": unit,
        "samples": len(ms),
        "ms_mean": float(ms.mean()),
        "ms_median": float(np.median(ms)),
        "ms_p99": float(np.percentile(ms, 99)),
    }


def bench_pibt_step(wall_seconds: float, seed: int = 0, n: int = 200) -> dict:
    layout = Layout.from_config(LARGE)
    starts, goals = random_instance(layout, n, np.random.default_rng(seed))
    rng = np.random.default_rng(seed + 1)
    fleet = PIBT(layout, n, rng=seed)
    cells, targets = list(starts), [g[0] for g in goals]
    cells = fleet.step(cells, targets)  # computes the first 200 fields: not timed
    times, begin = [], time.perf_counter()
    while time.perf_counter() - begin < wall_seconds or len(times) < 10:
        t0 = time.perf_counter()
        cells = fleet.step(cells, targets)
        times.append(1e3 * (time.perf_counter() - t0))
        for i, c in enumerate(cells):
            if c == targets[i]:
                targets[i] = int(rng.choice(layout.free_cells))
    return timing_row("pibt step", layout, n, "step", times)


def bench_solver(name: str, wall_seconds: float, seed: int = 0, n: int = 10) -> dict:
    """Registered solver ``name`` on task instances of ``n`` AGVs, per AGV-task (solved ones only)."""
    solve = solver(name).solve
    layout = Layout.preset("paper")
    per_task, k, begin = [], seed, time.perf_counter()
    while (time.perf_counter() - begin < wall_seconds or len(per_task) < 5) and k - seed < 1000:
        starts, goals = task_instance(layout, n, np.random.default_rng(k))
        result = solve(layout, starts, goals, time_limit=5.0, seed=0)
        if result.solved:
            per_task.append(1e3 * result.seconds / n)
        k += 1
    row = timing_row(f"{name} plan", layout, n, "AGV-task", per_task)
    row["solved"] = f"{len(per_task)}/{k - seed}"
    return row


def bench_actor(name: str, wall_seconds: float, seed: int = 0, n: int = 50) -> dict:
    from ..actors import make_actor
    from ..episode import Stop, make_world, run_episodes
    from ..grid import GridConfig

    layout = Layout.preset("paper")
    config = GridConfig(n_agvs=n, max_steps=100_000, lifelong=True)
    world = make_world("grid", layout, config)
    actor = make_actor(name, layout, config)
    samples: list[float] = []
    steps = 50  # per sample: a fresh lifelong episode of this many steps
    begin = time.perf_counter()
    while not samples or time.perf_counter() - begin < wall_seconds:
        run_episodes(world, actor, 1, seed=seed + len(samples), stop=Stop(steps=steps))
        samples.append(actor.stats.ms_per_step)
    return timing_row(f"{name} actor", layout, n, "world step", samples)


def bench_plan(wall_seconds: float = 2.0, seed: int = 0) -> list[dict]:
    """Every case of the module docstring, about ``wall_seconds`` each."""
    return [
        bench_pibt_step(wall_seconds, seed),
        bench_solver("prioritised", wall_seconds, seed),
        bench_actor("pibt", wall_seconds, seed),
        bench_actor("prioritised", wall_seconds, seed),
    ]
