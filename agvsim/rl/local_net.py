"""The fleet-scale actor-critic: a small CNN over each AGV's local window, then the paper's LSTM.

It reads the ``local`` observation (:mod:`agvsim.observation_local`): the map part
``[channels, window, window]`` goes through two 3x3 convolutions of stride 2 (16 then 32
channels, ReLU: an 11-cell window becomes 6x6 then 3x3) and one dense layer of 64 units (tanh),
the scalars through the paper's two per-part layers (32 then 16 units, tanh). Their
concatenation feeds an LSTM (``hidden`` units, the paper's 32) over the last ``window`` (5)
states that keeps its last hidden state; plain PPO (``method = "mlp"``) has one dense layer in
its place, as in :class:`~agvsim.rl.networks.ActorCritic`. A linear head gives the action logits
and another the value.

Every AGV runs the same weights and no layer has a fleet-size or layout dimension: AGVs are
only ever a batch dimension, so one checkpoint runs any fleet on any layout (the window's side
is the one size fixed by the checkpoint). Unlike the paper's separate actor and critic, the two
heads share the encoder and the LSTM: inference is one pass of the CNN per AGV and step, which
is what keeps a 200-AGV fleet step within a few milliseconds on one core.

Acting keeps a window of per-step features, not of observations (:meth:`step_features` then
:meth:`from_steps`, what :class:`~agvsim.rl.ppo.PolicyStep` does for a network that has them):
the CNN sees each observation once instead of once per window slot. :meth:`forward` (windows
of observations) and :meth:`evaluate_episodes` (whole episodes, for the PPO update) compute
the same thing.
"""

from __future__ import annotations

import torch
from torch import nn

from ..observation_local import LocalSpec
from .networks import MASKED_LOGIT, PART_WIDTHS, EpisodeWindows, GroupLinear, GroupLSTM

CONV_CHANNELS = (16, 32)
"""Output channels of the convolutions (3x3, stride 2: each halves the side, rounding up). A first
layer of stride 1 costs six times as much at inference (8.6 against 1.4 ms for 200 windows on
one core) for no gain in the short runs tried."""
MAP_FEATURES = 64
"""Width of the dense layer after the convolutions."""


def _conv_side(window: int) -> int:
    """Side of the last convolution's output for a ``window``-cell input (stride 2 each)."""
    side = window
    for _ in CONV_CHANNELS:
        side = (side + 1) // 2
    return side


class LocalActorCritic(nn.Module):
    """Actor and critic of every AGV of any fleet, on the ``local`` observation."""

    shared = True
    per_role = 1
    """One network for the whole fleet (PPO's statistics divide samples by this)."""

    def __init__(
        self, spec: LocalSpec, recurrent: bool = True, hidden: int = 32, n_actions: int = 5, seed: int = 0
    ):
        super().__init__()
        self.spec, self.recurrent = spec, recurrent
        gen = torch.Generator().manual_seed(seed)
        with torch.random.fork_rng(devices=[]):  # nn's initialisers draw from the global generator
            torch.manual_seed(seed)
            layers, n_in = [], spec.channels
            for n_out in CONV_CHANNELS:
                layers += [nn.Conv2d(n_in, n_out, 3, stride=2, padding=1), nn.ReLU()]
                n_in = n_out
            self.conv = nn.Sequential(*layers, nn.Flatten())
            self.map_fc = nn.Linear(n_in * _conv_side(spec.window) ** 2, MAP_FEATURES)
            w1, w2 = PART_WIDTHS
            self.scalars = nn.Sequential(
                nn.Linear(spec.n_scalars, w1), nn.Tanh(), nn.Linear(w1, w2), nn.Tanh()
            )
        self.feature_dim = MAP_FEATURES + PART_WIDTHS[1]
        if recurrent:
            self.core = GroupLSTM(1, self.feature_dim, hidden, gen)
        else:
            self.core = GroupLinear(1, self.feature_dim, hidden, gen)
        self.policy_head = GroupLinear(1, hidden, n_actions, gen, gain=0.01)
        self.value_head = GroupLinear(1, hidden, 1, gen)

    # ------------------------------------------------------------------ pieces
    def step_features(self, obs: torch.Tensor) -> torch.Tensor:
        """Observations ``[..., dim]`` -> what the core takes from one step ``[..., k]``: the LSTM's
        input gates (or plain PPO's dense layer), computed from that step alone."""
        lead, spec = obs.shape[:-1], self.spec
        flat = obs.reshape(-1, spec.dim)
        grid = flat[:, : spec.map_dim].reshape(-1, spec.channels, spec.window, spec.window)
        feats = torch.cat(
            [torch.tanh(self.map_fc(self.conv(grid))), self.scalars(flat[:, spec.map_dim :])], dim=-1
        )[None]  # [1, B, features]
        out = self.core.input_gates(feats) if self.recurrent else torch.tanh(self.core(feats))
        return out[0].reshape(*lead, -1)

    def _heads(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Hidden states ``[..., H]`` -> logits ``[..., 5]`` and values ``[...]``."""
        flat = h.reshape(1, -1, h.shape[-1])
        logits = self.policy_head(flat)[0].reshape(*h.shape[:-1], -1)
        value = self.value_head(flat)[0].reshape(h.shape[:-1])
        return logits, value

    # ------------------------------------------------------------------ entry points
    def from_steps(self, steps: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Masked logits ``[B, N, 5]`` and values ``[B, N]`` from windows of :meth:`step_features`
        ``[B, N, T, k]`` (oldest first)."""
        b, n, t, k = steps.shape
        if self.recurrent:
            h = self.core.recur(steps.reshape(1, b * n, t, k).unbind(dim=2))[0]
        else:
            h = steps[:, :, -1].reshape(b * n, k)
        logits, value = self._heads(h.reshape(b, n, -1))
        return logits.masked_fill(mask == 0, MASKED_LOGIT), value

    def forward(self, window: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Masked logits ``[B, N, 5]`` and values ``[B, N]`` from windows ``[B, N, T, dim]`` (oldest first)."""
        if not self.recurrent:
            window = window[:, :, -1:]
        return self.from_steps(self.step_features(window), mask)

    def evaluate_episodes(
        self, obs: torch.Tensor, mask: torch.Tensor, window: int
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Logits ``[E, T, N, 5]`` and values ``[E, T, N]`` for whole episodes ``obs`` ``[E, T, N, dim]``
        (the windows' padding rule of :class:`~agvsim.rl.window.ObservationWindow`)."""
        n_envs, steps, n, _ = obs.shape
        per_step = self.step_features(obs.transpose(1, 2))  # [E, N, T, k]
        k = per_step.shape[-1]
        if self.recurrent:
            slots = EpisodeWindows.apply(per_step.reshape(1, n_envs * n, steps, k), window)
            h = self.core.recur(slots)[0]  # [E * N * T, H]
        else:
            h = per_step
        logits, value = self._heads(h.reshape(n_envs, n, steps, -1))
        logits, value = logits.transpose(1, 2), value.transpose(1, 2)
        return logits.masked_fill(mask == 0, MASKED_LOGIT), value


__all__ = ["CONV_CHANNELS", "LocalActorCritic"]
