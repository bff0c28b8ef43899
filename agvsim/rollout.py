"""Seeded rollouts of any actor, for ``agvsim rollout`` and ``make demo``: one call of the episode runner.

Episode ``k`` is episode ``k`` of ``seed`` (the seed rule of :mod:`agvsim.seeding`), so the same
episode comes out whatever ``episodes`` is, in either world.
"""

from __future__ import annotations

from pathlib import Path

from .actors import resolve_actor
from .episode import Actor, Stop, World, make_world, run_episodes
from .grid import GridConfig
from .layout import Layout
from .runspec import RunSpec


def rollout(
    layout: Layout | str | None,
    config: GridConfig | None,
    policy: str = "random",
    episodes: int = 1,
    seed: int = 0,
    checkpoint: str | Path | None = None,
    world: World = "grid",
    stop: Stop | None = None,
    actor: Actor | None = None,
) -> list[dict[str, float]]:
    """Run ``episodes`` episodes of ``policy`` (a registered actor name) or of ``checkpoint``
    (greedy; it brings its own layout and config), or of a ready-made ``actor`` on ``layout`` and
    ``config``, and return their metrics, episode by episode.

    The grid world plays them in one batch, physics one after another. The world and the actor
    draw from generators seeded by ``(seed, k)``, so the same call gives the same numbers.
    """
    act, lay, cfg = resolve_actor(policy, checkpoint, layout, config, actor=actor)
    return play(RunSpec(lay, cfg, world, seed, act, policy, checkpoint), episodes, stop=stop)


def play(spec: RunSpec, episodes: int = 1, stop: Stop | None = None) -> list[dict[str, float]]:
    """Run ``episodes`` episodes of a resolved run spec (its actor, layout, config, world and seed)
    and return their metrics, episode by episode."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    env = make_world(spec.world, spec.layout, spec.config, episodes)
    return run_episodes(env, spec.actor, episodes, seed=spec.seed, stop=stop).metrics
