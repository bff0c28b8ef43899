"""The one place that turns a name or a checkpoint path into an :class:`~agvsim.episode.Actor`.

``--policy NAME`` looks ``NAME`` up in a registry of actor factories; ``--checkpoint F`` goes to
the one registered checkpoint loader (:func:`register_checkpoint_loader`; ``agvsim.rl`` registers
:func:`agvsim.rl.actor.load_checkpoint_actor` when it is imported, which happens the first time a
checkpoint is asked for, so this floor never imports the learning code). Built in: ``random`` (a uniformly
random allowed move) and ``shortest-path`` (:class:`agvsim.policies.ShortestPath` on the fleet
view, routing around AGVs that stand still). Other modules add theirs with
:func:`register_actor`; the planners (``agvsim.planners``) are loaded the first time a name is
not found, so ``agvsim rollout --policy pibt`` works without importing them by hand.

A factory is called as ``factory(layout, config)`` (the warehouse and the
:class:`~agvsim.grid.GridConfig` the actor will run in) and returns a fresh actor. Actors draw
env ``k``'s random numbers from the runner's ``rngs[k]`` only (the seed rule).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .episode import Actor, FleetView
from .grid import GridConfig
from .layout import Layout, resolve_layout
from .policies import ShortestPath, random_masked
from .seeding import RowGenerators

ActorFactory = Callable[[Layout, GridConfig], Actor]
CheckpointLoader = Callable[..., "Resolved"]
"""``loader(checkpoint, greedy=True)``: the trained actor of a checkpoint file with its layout and config."""

PLUGINS = ("agvsim.execution",)
"""Modules imported (once) when a name is not registered: they register their actors on import."""

CHECKPOINT_PLUGIN = "agvsim.rl.actor"
"""The module imported (once) when a checkpoint is asked for and no loader is registered yet."""


class ActorError(ValueError):
    """An actor name nobody registered, or a policy and a checkpoint that do not fit together."""


_REGISTRY: dict[str, ActorFactory] = {}
_plugins_loaded = False
_checkpoint_loader: CheckpointLoader | None = None


def register_actor(name: str, factory: ActorFactory, replace: bool = False) -> None:
    """Make ``--policy name`` build actors with ``factory(layout, config)``.

    Names are lower-case words joined by ``-`` (``shortest-path``); registering a taken name
    again is refused unless ``replace``.
    """
    if not name or name != name.strip().lower() or " " in name:
        raise ActorError(f"actor name {name!r}: expected a lower-case name without spaces")
    if name in _REGISTRY and not replace and _REGISTRY[name] is not factory:
        raise ActorError(f"actor name {name!r} is already registered")
    _REGISTRY[name] = factory


def _load_plugins() -> None:
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for module in PLUGINS:
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as err:
            if err.name != module:
                raise


def actor_names() -> tuple[str, ...]:
    """Every registered actor name (plugins loaded), sorted."""
    _load_plugins()
    return tuple(sorted(_REGISTRY))


def make_actor(name: str, layout: Layout, config: GridConfig) -> Actor:
    """A fresh actor of registered name ``name`` for ``layout`` and ``config``."""
    if name not in _REGISTRY:
        _load_plugins()
    factory = _REGISTRY.get(name)
    if factory is None:
        raise ActorError(f"unknown policy {name!r}: expected one of {', '.join(actor_names())}")
    return factory(layout, config)


def register_checkpoint_loader(loader: CheckpointLoader) -> None:
    """Make ``--checkpoint F`` resolve through ``loader(F, greedy=...)`` (one loader; the last wins)."""
    global _checkpoint_loader
    _checkpoint_loader = loader


def load_checkpoint_actor(checkpoint: str | Path, greedy: bool = True) -> Resolved:
    """The trained actor of ``checkpoint`` with the layout and grid config it was trained on."""
    if _checkpoint_loader is None:
        importlib.import_module(CHECKPOINT_PLUGIN)
    if _checkpoint_loader is None:
        raise ActorError(f"no checkpoint loader registered ({CHECKPOINT_PLUGIN} registers none)")
    return _checkpoint_loader(checkpoint, greedy=greedy)


class Resolved(NamedTuple):
    """An actor with the warehouse and grid config it must run in."""

    actor: Actor
    layout: Layout
    config: GridConfig


def resolve_actor(
    policy: str | None = None,
    checkpoint: str | Path | None = None,
    layout: Layout | str | None = None,
    config: GridConfig | None = None,
    greedy: bool = True,
    actor: Actor | None = None,
) -> Resolved:
    """The actor of ``--policy`` or ``--checkpoint`` and the layout/config it runs in.

    With a checkpoint the policy is ignored and the checkpoint's own layout and grid config are
    used: giving a different ``layout`` or ``config`` is refused, but for a ``local``-observation
    checkpoint, which runs on the ``layout`` and ``config`` given (the config of its own
    observation, e.g. from :func:`agvsim.runspec.move_checkpoint`). Without one, ``policy``
    (default ``random``) runs on ``layout`` (default ``paper``) and ``config`` (default
    ``GridConfig()``). ``greedy`` picks the checkpoint's mode (most likely move, or sampled).
    An ``actor`` given ready-made is used as it is, on ``layout`` and ``config`` (both needed).
    """
    if actor is not None:
        if layout is None or config is None:
            raise ActorError("a ready-made actor needs the layout and config it runs in")
        return Resolved(actor, resolve_layout(layout), config)
    if checkpoint is None:
        lay = resolve_layout("paper" if layout is None else layout)
        config = config or GridConfig()
        return Resolved(make_actor(policy or "random", lay, config), lay, config)
    trained = load_checkpoint_actor(checkpoint, greedy=greedy)
    if trained.config.obs == "local":  # no fleet or layout dimension: it runs where it is given
        return _moved(trained, checkpoint, layout, config)
    if layout is not None and resolve_layout(layout) != trained.layout:
        raise ActorError(
            f"checkpoint {checkpoint} was trained on layout '{trained.layout.name}'; leave layout unset to use it"
        )
    if config is not None and config != trained.config:
        raise ActorError(f"checkpoint {checkpoint} carries its own grid config; leave config unset to use it")
    return trained


def _moved(trained: Resolved, checkpoint, layout, config: GridConfig | None) -> Resolved:
    """A ``local``-observation checkpoint on ``layout`` and ``config`` (each ``None``: its own);
    a config of another observation is refused in one line."""
    own = trained.config
    if config is not None and (config.obs, config.obs_window) != (own.obs, own.obs_window):
        raise ActorError(
            f"checkpoint {checkpoint} reads the local observation of window {own.obs_window}; the grid "
            f"config given has obs {config.obs!r}, window {config.obs_window}"
        )
    lay = trained.layout if layout is None else resolve_layout(layout)
    return Resolved(trained.actor, lay, own if config is None else config)


# ---------------------------------------------------------------------- built-in actors
class RandomActor:
    """A uniformly random allowed move for every AGV (:func:`agvsim.policies.random_masked`)."""

    name = "random"

    def __init__(self, layout: Layout | None = None, config: GridConfig | None = None):
        self._draw: RowGenerators | None = None

    def reset(self, view: FleetView, rngs: list[np.random.Generator]) -> None:
        self._draw = RowGenerators(rngs)

    def act(self, obs: np.ndarray, mask: np.ndarray, view: FleetView) -> np.ndarray:
        return random_masked(self._draw, mask)


class ShortestPathActor:
    """:class:`agvsim.policies.ShortestPath` built on the fleet view: the allowed move with the
    smallest path distance to the target, around AGVs that stand still, exploring with
    probability ``explore``."""

    name = "shortest-path"

    def __init__(self, layout: Layout | None = None, config: GridConfig | None = None, explore: float = 0.1):
        self.explore = explore
        self._draw: RowGenerators | None = None
        self._planner: ShortestPath | None = None

    def reset(self, view: FleetView, rngs: list[np.random.Generator]) -> None:
        self._draw = RowGenerators(rngs)
        self._planner = ShortestPath(view, explore=self.explore)  # fields cached per episode only

    def act(self, obs: np.ndarray, mask: np.ndarray, view: FleetView) -> np.ndarray:
        return self._planner(self._draw, mask, view.pos, view.target)


register_actor("random", RandomActor)
register_actor("shortest-path", ShortestPathActor)
