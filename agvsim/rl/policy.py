"""The policy network of a training config, and a checkpoint's trained policy: beside the networks.

Training, the physics worker processes, evaluation and the checkpoint actor all build the same
:class:`~agvsim.rl.networks.ActorCritic` for a :class:`~agvsim.rl.config.TrainConfig`, so it is
built here, one floor below all of them (no module of ``rl`` imports the trainer to get a
network). The observation layout the network splits its input on depends only on the grid config
(the paper's: fleet size and ``max_neighbours``, :meth:`ObservationSpec.for_fleet`; the local one:
its window, :class:`~agvsim.observation_local.LocalSpec`), so it is computed from the config,
never read off a world built for the purpose. ``grid.obs`` picks the network: the paper's
:class:`~agvsim.rl.networks.ActorCritic` or the fleet-scale
:class:`~agvsim.rl.local_net.LocalActorCritic`.

A checkpoint is loaded once per process (:func:`load_trained` keeps what it read, keyed by the
file's path, size and modification time): a command that resolves its actor once and then plays
rungs, chunks or a film in the same process reads the file once.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

from ..grid import GridConfig
from ..layout import Layout
from ..observation import ObservationSpec
from ..observation_local import LocalSpec
from ..observers import spec_for
from .checkpoint import load_checkpoint, load_weights
from .config import TrainConfig
from .local_net import LocalActorCritic
from .networks import ActorCritic


def observation_spec(grid: GridConfig) -> ObservationSpec | LocalSpec:
    """Where each observation part sits for ``grid``: what any world of ``grid`` observes."""
    return spec_for(grid)


def fleet_free(cfg: TrainConfig) -> bool:
    """Whether a policy of ``cfg`` runs on any layout and fleet size (the ``local`` observation)."""
    return cfg.grid.obs == "local"


def build_policy(
    cfg: TrainConfig, spec: ObservationSpec | LocalSpec | None = None
) -> ActorCritic | LocalActorCritic:
    """The fresh (seeded) actor-critic of ``cfg``, for observations laid out as ``spec``
    (default: :func:`observation_spec` of ``cfg.grid``)."""
    if fleet_free(cfg):
        return LocalActorCritic(
            observation_spec(cfg.grid) if spec is None else spec,
            recurrent=cfg.method == "lstm",
            hidden=cfg.hidden,
            seed=cfg.seed,
        )
    return ActorCritic(
        observation_spec(cfg.grid) if spec is None else spec,
        cfg.grid.n_agvs,
        recurrent=cfg.method == "lstm",
        shared=cfg.shared,
        hidden=cfg.hidden,
        seed=cfg.seed,
    )


class TrainedPolicy(NamedTuple):
    """What a checkpoint holds for acting: its config, its network (in eval mode) and its layout."""

    cfg: TrainConfig
    net: ActorCritic | LocalActorCritic
    layout: Layout


_LOADED: dict[tuple, TrainedPolicy] = {}


def load_trained(checkpoint: str | Path) -> TrainedPolicy:
    """The config, policy network and embedded layout of a checkpoint (one-line ``CheckpointError``).

    Read once per process: loading the same unchanged file again returns the same network (it
    is only ever used for inference, in eval mode).
    """
    path = Path(checkpoint)
    try:
        stat = path.stat()
        key = (os.path.realpath(path), stat.st_size, stat.st_mtime_ns)
    except OSError:
        key = None  # load_checkpoint says what is wrong with the file
    if key is not None and key in _LOADED:
        return _LOADED[key]
    data = load_checkpoint(path)
    cfg, layout = data["config"], data["layout"]
    net = build_policy(cfg)
    load_weights(net, data["model"], checkpoint)
    net.eval()
    trained = TrainedPolicy(cfg, net, layout)
    if key is not None:
        _LOADED[key] = trained
    return trained


__all__ = ["TrainedPolicy", "build_policy", "fleet_free", "load_trained", "observation_spec"]
