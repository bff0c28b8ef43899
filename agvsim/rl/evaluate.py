"""``agvsim evaluate``: an actor on seeded task sets; a trained policy greedy and sampled.

Evaluation episode ``k`` is episode ``k`` of ``seed`` (start cells, tasks, assignment; the seed
rule of :mod:`agvsim.seeding`), so two checkpoints or planners evaluated with the same ``seed``
face exactly the same warehouses, whatever the number of episodes. ``greedy`` takes the most
likely allowed move; ``sampled`` draws from the policy as in training (env ``k``'s draws from its
own generator). With ``task_seed`` every episode replays one fixed task set: episode 0 of that
seed, the set a run with ``fixed_tasks`` trained on.

A checkpoint is evaluated on the layout embedded in it, never on whatever its config's layout
path points at now, so it works from any directory and after the layout file has gone.
"""

from __future__ import annotations

import torch

from ..episode import Actor, World, make_world, run_episodes
from ..grid import GridConfig
from ..layout import Layout, resolve_layout
from ..metrics import ROUTE_METRICS, nan_mean
from .actor import CheckpointActor
from .config import TrainConfig
from .policy import TrainedPolicy, load_trained

__all__ = [
    "ROUTE_METRICS",
    "TrainedPolicy",
    "evaluate_actor",
    "evaluate_policy",
    "load_trained",
    "summarise_runs",
]

MODES = ("greedy", "sampled")


def evaluate_actor(
    actor: Actor,
    layout: Layout,
    config: GridConfig,
    episodes: int = 10,
    seed: int = 0,
    task_seed: int | None = None,
    world: World = "grid",
) -> list[dict[str, float]]:
    """Metrics of ``episodes`` seeded episodes of ``actor`` (see the module docstring)."""
    env = make_world(world, layout, config, episodes)
    return run_episodes(env, actor, episodes, seed=seed, task_seed=task_seed).metrics


def evaluate_policy(
    cfg: TrainConfig,
    net,
    episodes: int = 10,
    seed: int = 0,
    task_seed: int | None = None,
    layout: Layout | None = None,
    modes: tuple[str, ...] = MODES,
    world: World = "grid",
    wrap=None,
) -> dict:
    """Greedy and sampled episodes; returns ``{"greedy": [...], "sampled": [...]}`` of metric dicts.

    ``task_seed`` evaluates on one fixed task set (as a run with ``fixed_tasks`` trained on);
    otherwise episode ``k`` is episode ``k`` of ``seed``. ``success`` is 1 when every task was
    delivered within the episode. ``layout`` is the warehouse (a checkpoint's embedded one, from
    :func:`load_trained`); without it, ``cfg.layout`` is resolved. ``wrap`` (actor -> actor), if
    given, wraps each mode's actor (a collision shield, :func:`agvsim.execution.shield.with_shield`).
    """
    torch.set_num_threads(cfg.torch_threads)
    layout = resolve_layout(cfg.layout) if layout is None else layout
    wrap = wrap or (lambda actor: actor)
    return {
        mode: evaluate_actor(
            wrap(CheckpointActor(cfg, net, layout, greedy=mode == "greedy")),
            layout,
            cfg.grid,
            episodes,
            seed,
            task_seed,
            world,
        )
        for mode in modes
    }


def summarise_runs(results: list[dict[str, float]], names=ROUTE_METRICS) -> dict[str, float]:
    """Means over episodes (NaN-aware: delivery time is NaN when no task was finished)."""
    return {k: nan_mean([r[k] for r in results], summation="in-place") for k in names}
