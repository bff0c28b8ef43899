"""A trained checkpoint as an :class:`~agvsim.episode.Actor`: what ``--checkpoint F`` runs.

The actor steps through :class:`~agvsim.rl.ppo.PolicyStep`, the policy step the training
collector uses (sliding window of observations, masked logits, greedy or sampled), so a loaded
policy acts exactly as it did in training on the same observations. Sampled moves of env ``k``
come from the runner's ``rngs[k]`` only (the seed rule). In asynchronous physics an AGV's window
takes a new observation only when it is ready (its own move has ended, ``FleetView.ready``), so
each window holds that AGV's observations at its own decisions, as on the grid.

A checkpoint acts on the layout embedded in it, never on whatever its config's layout path
points at now, so it works from any directory and after the layout file has gone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..actors import Resolved, register_checkpoint_loader
from ..layout import Layout
from ..seeding import RowGenerators
from .config import TrainConfig
from .networks import ActorCritic
from .policy import TrainedPolicy, fleet_free, load_trained
from .ppo import PolicyStep


def window_length(cfg: TrainConfig) -> int:
    """Observations per window the network of ``cfg`` reads (1 for plain PPO)."""
    return cfg.window if cfg.method == "lstm" else 1


class CheckpointActor:
    """A trained policy: greedy (its most likely allowed move) or sampled, as in training."""

    def __init__(self, cfg: TrainConfig, net: ActorCritic, layout: Layout, greedy: bool = True, name=None):
        self.cfg, self.net, self.layout, self.greedy = cfg, net, layout, greedy
        self.name = name or f"{cfg.method} checkpoint ({'greedy' if greedy else 'sampled'})"
        self._step = PolicyStep(net, window_length(cfg))
        self._draw: RowGenerators | None = None
        self._started = False

    @classmethod
    def load(cls, checkpoint: str | Path, greedy: bool = True) -> CheckpointActor:
        cfg, net, layout = load_trained(checkpoint)
        torch.set_num_threads(cfg.torch_threads)
        mode = "greedy" if greedy else "sampled"
        return cls(cfg, net, layout, greedy, name=f"{Path(checkpoint)} ({cfg.method}, {mode})")

    def reset(self, view, rngs: list[np.random.Generator]) -> None:
        if not fleet_free(self.cfg):  # the local observation runs any layout and fleet
            if view.n_agvs != self.cfg.grid.n_agvs:
                raise ValueError(
                    f"{self.name}: trained for {self.cfg.grid.n_agvs} AGVs, the world has {view.n_agvs}"
                )
            if view.layout is not self.layout and view.layout != self.layout:
                raise ValueError(
                    f"{self.name}: trained on layout '{self.layout.name}', the world is '{view.layout.name}'"
                )
        self._draw = RowGenerators(rngs)
        self._started = False

    def act(self, obs: np.ndarray, mask: np.ndarray, view) -> np.ndarray:
        self._observe(obs, view)
        _, actions, _, _ = self._step(mask, self._draw, self.greedy)
        return actions

    def probabilities(self, obs: np.ndarray, mask: np.ndarray, view) -> np.ndarray:
        """``[n_envs, n_agvs, 5]`` move probabilities (masked moves 0), in place of :meth:`act`
        for one step (it takes the observation as ``act`` would): what a collision shield
        (:mod:`agvsim.execution.shield`) orders each AGV's candidate moves by."""
        self._observe(obs, view)
        _, logits, _ = self._step.forward(mask)
        return torch.softmax(logits, dim=-1).numpy()

    def _observe(self, obs: np.ndarray, view) -> None:
        """The step's observations into the window (the first of an episode fills it)."""
        if self._started:
            ready = None if view is None else view.ready
            # In asynchronous physics only the AGVs about to move have a new observation.
            self._step.push(obs, None if ready is None or ready.all() else ready)
        else:
            self._step.start(obs)
            self._started = True


def load_checkpoint_actor(checkpoint: str | Path, greedy: bool = True) -> Resolved:
    """What ``--checkpoint F`` resolves to (:func:`agvsim.actors.resolve_actor`): the actor of the
    checkpoint with the layout and grid config it was trained on."""
    actor = CheckpointActor.load(checkpoint, greedy=greedy)
    return Resolved(actor, actor.layout, actor.cfg.grid)


register_checkpoint_loader(load_checkpoint_actor)

__all__ = ["CheckpointActor", "TrainedPolicy", "load_checkpoint_actor", "load_trained", "window_length"]
