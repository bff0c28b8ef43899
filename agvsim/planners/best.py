"""The best known score of a task set: what the classical actors reach on it, as a yardstick.

A learned policy trained on one fixed task set (``agvsim train --world-seed S`` with
``fixed_tasks``: every episode is episode 0 of seed ``S``, the same start cells, tasks and
assignment) is judged by its sum of rewards on that set; the number means little without the
best anyone reaches there. :func:`best_known_score` runs every planner actor and
``shortest-path`` on that task set through the episode runner, with fresh actor seeds (tie
breaking, exploration and priority orders vary with them) until each actor's share of the
time limit is used, and keeps the highest sum of rewards (the paper's reward, fleet total).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from ..layout import Layout
from .solvers import fits

BEST_ACTORS = ("shortest-path", "pibt", "prioritised", "cbs")
"""The actors :func:`best_known_score` tries, each only on fleets its solver is meant for
(:func:`~agvsim.planners.solvers.fits`: ``cbs`` up to 10 AGVs, beyond which every replan times
out and falls back)."""


@dataclass(frozen=True)
class BestScore:
    """The outcome of a search for the best known score of one task set."""

    score: float
    """Highest sum of rewards reached."""
    actor: str
    """The actor that reached it."""
    seed: int
    """The runner seed of that episode: ``run_episodes(..., seed=seed, task_seed=world_seed)`` ..."""
    episode: int
    """... episode ``episode`` of it (its actor generators come from ``(seed, episode)``)."""
    by_actor: dict[str, float] = field(default_factory=dict)
    """Best sum of rewards of each actor tried."""
    episodes: dict[str, int] = field(default_factory=dict)
    """Episodes each actor played."""
    seconds: float = 0.0
    """Wall-clock time the search took."""


def search_best(
    layout: Layout,
    grid_config,
    world_seed: int,
    time_limit: float = 30.0,
    actors: Sequence[str] | None = None,
    batch: int = 4,
    rounds: int | None = None,
) -> BestScore:
    """Run each actor on the task set of ``world_seed`` for its share of ``time_limit``; see the module docstring.

    Every actor plays at least one batch of ``batch`` episodes (actor seeds 0, 1, ... of the
    runner), however short the time limit. With ``rounds``, every actor plays exactly that many
    batches and the time limit is ignored: the same score on every machine.
    """
    from ..actors import make_actor
    from ..episode import make_world, run_episodes

    if rounds is not None and rounds < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds}")
    if not time_limit > 0:
        raise ValueError(f"time_limit must be > 0 seconds, got {time_limit}")
    if actors is None:
        actors = [a for a in BEST_ACTORS if fits(a, grid_config.n_agvs)]
    begin = time.perf_counter()
    share = time_limit / len(actors)
    world = make_world("grid", layout, grid_config, batch)
    best = (-math.inf, "", 0, 0)
    by_actor: dict[str, float] = {}
    episodes: dict[str, int] = {}
    for name in actors:
        actor = make_actor(name, layout, grid_config)
        start, seed = time.perf_counter(), 0
        by_actor[name], episodes[name] = -math.inf, 0
        while seed == 0 or (seed < rounds if rounds is not None else time.perf_counter() - start < share):
            metrics = run_episodes(world, actor, batch, seed=seed, task_seed=world_seed).metrics
            for k, m in enumerate(metrics):
                if m["reward"] > by_actor[name]:
                    by_actor[name] = m["reward"]
                if m["reward"] > best[0]:
                    best = (m["reward"], name, seed, k)
            episodes[name] += batch
            seed += 1
    return BestScore(*best, by_actor, episodes, time.perf_counter() - begin)


def best_known_score(
    layout: Layout, grid_config, world_seed: int, time_limit: float = 30.0
) -> tuple[float, dict[str, float]]:
    """``(score, by_actor)``: the highest sum of rewards any planner (and ``shortest-path``) reaches on
    the fixed task set of ``world_seed`` within ``time_limit`` seconds, and each actor's best."""
    found = search_best(layout, grid_config, world_seed, time_limit)
    return found.score, found.by_actor
