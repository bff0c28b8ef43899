"""The paper's actor and critic, batched over a fleet of AGVs that each own their weights.

Per time step, each of the four observation parts (``info_p``, ``info_o``, ``info_d``,
``info_s``) goes through its own two fully connected layers (32 then 16 units, tanh); the four
16-vectors are concatenated (64). PPO-LSTM feeds the last ``window`` (5) of these per-step
features to an LSTM with 32 hidden units and keeps only its last hidden state; the comparison
method (plain PPO) uses the current step only, through one dense 32-unit layer in the LSTM's
place. A linear head then gives action logits (actor) or the state value (critic). Actor and
critic are separate networks with the same structure, as in the paper.

How it is batched (so a fleet costs a handful of large matrix products, not a Python loop):

- Every weight has a leading *group* dimension and layers are batched products
  (``torch.baddbmm``). The groups are ``[actor of AGV 0..n-1, critic of AGV 0..n-1]``, or
  ``[actor, critic]`` with ``shared=True`` (then all AGVs are stacked into the batch).
- The four per-part layers are one block-diagonal layer: the weight is multiplied by a fixed
  0/1 block mask in every forward pass, so part ``p``'s outputs only ever see part ``p``'s
  inputs and off-block weights get no gradient: exactly four separate layers.

A test checks that group ``g`` computes what separate ``nn.Linear``/``nn.LSTM`` modules with
the same weights compute.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

from ..observation import PARTS, ObservationSpec

MASKED_LOGIT = -1e9
"""Logit of a masked move: large and negative, not ``-inf`` (an all-masked row would give NaN)."""

PART_WIDTHS = (32, 16)
"""Widths of the two per-part feature layers (the paper)."""


def _uniform(shape, bound: float, generator: torch.Generator) -> torch.Tensor:
    return (torch.rand(*shape, generator=generator) * 2 - 1) * bound


class GroupLinear(nn.Module):
    """``groups`` independent linear layers at once: ``[G, B, in] -> [G, B, out]``.

    Initialised like ``nn.Linear`` (uniform in ``±gain/sqrt(in)``) from the given generator, so
    one seed gives the same weights whatever else was drawn before.
    """

    def __init__(self, groups: int, n_in: int, n_out: int, generator: torch.Generator, gain: float = 1.0):
        super().__init__()
        bound = gain / math.sqrt(n_in)
        self.weight = nn.Parameter(_uniform((groups, n_in, n_out), bound, generator))
        self.bias = nn.Parameter(_uniform((groups, 1, n_out), bound, generator))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class BlockLinear(nn.Module):
    """Several independent layers on consecutive input slices, as one block-diagonal layer.

    ``blocks`` lists ``(n_in, n_out)`` per block; block ``k`` maps the ``k``-th input slice to
    the ``k``-th output slice and is initialised like ``nn.Linear(n_in, n_out)``.
    """

    def __init__(self, groups: int, blocks: list[tuple[int, int]], generator: torch.Generator):
        super().__init__()
        n_in, n_out = sum(b[0] for b in blocks), sum(b[1] for b in blocks)
        weight = torch.zeros(groups, n_in, n_out)
        bias = torch.zeros(groups, 1, n_out)
        mask = torch.zeros(n_in, n_out)
        self.in_slices, self.out_slices = [], []
        i = o = 0
        for bi, bo in blocks:
            bound = 1 / math.sqrt(bi)
            weight[:, i : i + bi, o : o + bo] = _uniform((groups, bi, bo), bound, generator)
            bias[:, :, o : o + bo] = _uniform((groups, 1, bo), bound, generator)
            mask[i : i + bi, o : o + bo] = 1
            self.in_slices.append(slice(i, i + bi))
            self.out_slices.append(slice(o, o + bo))
            i, o = i + bi, o + bo
        self.weight = nn.Parameter(weight)
        self.bias = nn.Parameter(bias)
        self.register_buffer("mask", mask)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight * self.mask)


class EpisodeWindows(torch.autograd.Function):
    """Per-step values ``[G, B, T, k]`` of whole episodes -> the windows' slots, ``window`` tensors
    ``[G, B * T, k]``: slot ``j`` of the window of step ``t`` holds step ``max(t - window + 1 + j, 0)``
    (the padding rule of :class:`~agvsim.rl.window.ObservationWindow`).

    It computes exactly what gathering ``x[:, :, idx]`` into ``[G, B, T, window, k]`` and taking
    its slots computes, forward and backward, bit for bit, but faster: each slot is one copy of
    a slice of the front-padded steps (no gather, and the LSTM reads contiguous slots), and the
    backward adds the slots' gradients into each step with a few shifted slice additions instead
    of a stack and a scattered accumulation. The additions run in the order the scatter runs them
    (by step ``t``, then by slot ``j``, starting from zero): a float sum in another order could
    differ in the last bit, and training results must not change.
    """

    @staticmethod
    def forward(ctx, x: torch.Tensor, window: int) -> tuple[torch.Tensor, ...]:
        ctx.window, ctx.shape = window, x.shape
        g, b, t, k = x.shape
        padded = torch.cat([x[:, :, :1].expand(g, b, window - 1, k), x], dim=2)
        return tuple(padded[:, :, j : j + t].reshape(g, b * t, k) for j in range(window))

    @staticmethod
    def backward(ctx, *grads: torch.Tensor) -> tuple[torch.Tensor, None]:
        w, (g, b, t, k) = ctx.window, ctx.shape
        slots = [grad.reshape(g, b, t, k) for grad in grads]  # unused slots arrive as zeros
        out = slots[0].new_zeros(g, b, t, k)
        first = out[:, :, 0]  # every slot that reads step 0, padding included, in scatter order
        for step in range(min(w, t)):
            for j in range(w - step):
                first += slots[j][:, :, step]
        for j in range(min(w, t - 1)):  # step s >= 1 is slot w-1-j of the window of step s+j
            out[:, :, 1 : t - j] += slots[w - 1 - j][:, :, 1 + j :]
        return out, None


class GroupLSTM(nn.Module):
    """A single-layer LSTM per group over a short sequence; returns the last hidden state.

    Gate order and equations are those of ``torch.nn.LSTM`` (input, forget, cell, output) with
    a zero initial state, so a group's weights copied into an ``nn.LSTM`` give the same output.
    """

    def __init__(self, groups: int, n_in: int, hidden: int, generator: torch.Generator):
        super().__init__()
        self.hidden = hidden
        bound = 1 / math.sqrt(hidden)  # nn.LSTM's initialisation
        self.w_in = nn.Parameter(_uniform((groups, n_in, 4 * hidden), bound, generator))
        self.w_rec = nn.Parameter(_uniform((groups, hidden, 4 * hidden), bound, generator))
        self.bias = nn.Parameter(_uniform((groups, 1, 4 * hidden), bound, generator))

    def input_gates(self, x: torch.Tensor) -> torch.Tensor:
        """The input's share of the gates, ``[G, ..., in] -> [G, ..., 4 * hidden]``.

        It depends on one time step only, so for overlapping windows it can be computed once
        per step and gathered into windows afterwards.
        """
        g, n_in = x.shape[0], x.shape[-1]
        out = torch.baddbmm(self.bias, x.reshape(g, -1, n_in), self.w_in)
        return out.reshape(*x.shape[:-1], -1)

    def recur(self, x_gates: Sequence[torch.Tensor]) -> torch.Tensor:
        """Input gates of each step, oldest first, each ``[G, B, 4 * hidden]`` -> last hidden state ``[G, B, hidden]``.

        Pass ``x.unbind(dim=2)`` for gates ``x`` ``[G, B, T, 4 * hidden]`` (not ``x[:, :, step]``:
        its backward would zero-fill a full-size gradient per step), or the slots of
        :class:`EpisodeWindows`.
        """
        # The first step starts from the zero state: no recurrent product and no forget gate,
        # the same numbers (0 + x is x) for one matrix product less per window.
        i, _, cell, o = x_gates[0].chunk(4, dim=-1)
        c = torch.sigmoid(i) * torch.tanh(cell)
        h = torch.sigmoid(o) * torch.tanh(c)
        for x_step in x_gates[1:]:
            gates = torch.baddbmm(x_step, h, self.w_rec)
            i, f, cell, o = gates.chunk(4, dim=-1)
            c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(cell)
            h = torch.sigmoid(o) * torch.tanh(c)
        return h

    def forward(self, seq: torch.Tensor) -> torch.Tensor:
        """``seq`` ``[G, B, T, in]`` -> last hidden state ``[G, B, hidden]``."""
        return self.recur(self.input_gates(seq).unbind(dim=2))


class ActorCritic(nn.Module):
    """Actor and critic of every AGV (or one shared pair), evaluated as one batched network."""

    def __init__(
        self,
        spec: ObservationSpec,
        n_agvs: int,
        recurrent: bool = True,
        shared: bool = False,
        hidden: int = 32,
        n_actions: int = 5,
        seed: int = 0,
    ):
        super().__init__()
        self.n_agvs, self.shared, self.recurrent = n_agvs, shared, recurrent
        self.per_role = 1 if shared else n_agvs  # weight groups of the actor (and of the critic)
        groups = 2 * self.per_role
        gen = torch.Generator().manual_seed(seed)
        sizes = [spec.sizes[name] for name in PARTS]
        w1, w2 = PART_WIDTHS
        self.layer1 = BlockLinear(groups, [(s, w1) for s in sizes], gen)
        self.layer2 = BlockLinear(groups, [(w1, w2)] * len(PARTS), gen)
        self.feature_dim = w2 * len(PARTS)
        if recurrent:
            self.core = GroupLSTM(groups, self.feature_dim, hidden, gen)
        else:
            self.core = GroupLinear(groups, self.feature_dim, hidden, gen)
        self.policy_head = GroupLinear(self.per_role, hidden, n_actions, gen, gain=0.01)
        self.value_head = GroupLinear(self.per_role, hidden, 1, gen)

    # ------------------------------------------------------------------ pieces
    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """``[G, B, dim]`` -> ``[G, B, 64]``: the per-part layers, concatenated."""
        return torch.tanh(self.layer2(torch.tanh(self.layer1(obs))))

    def _per_step(self, feats: torch.Tensor) -> torch.Tensor:
        """What the core computes from one step alone: the LSTM's input gates, or the dense layer."""
        if self.recurrent:
            return self.core.input_gates(feats)
        return torch.tanh(self.core(feats.reshape(feats.shape[0], -1, feats.shape[-1]))).reshape(
            *feats.shape[:-1], -1
        )

    def _summarise(self, per_step: torch.Tensor) -> torch.Tensor:
        """Windows of per-step outputs ``[G, B, T, k]`` -> ``[G, B, hidden]``."""
        if self.recurrent:
            return self.core.recur(per_step.unbind(dim=2))
        return per_step[:, :, -1]

    def _grouped(self, x: torch.Tensor) -> torch.Tensor:
        """``[B, N, ...]`` -> ``[2 * per_role, B', ...]``: one group per AGV (or shared), twice."""
        x = x.reshape(1, -1, *x.shape[2:]) if self.shared else x.transpose(0, 1)
        return torch.cat([x, x], dim=0)

    def _ungrouped(self, y: torch.Tensor, batch: int) -> torch.Tensor:
        """``[per_role, B', ...]`` -> ``[batch, N, ...]`` (inverse of :meth:`_grouped`)."""
        if self.shared:
            return y.reshape(batch, self.n_agvs, *y.shape[2:])
        return y.transpose(0, 1)

    def _heads(self, h: torch.Tensor, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Hidden states ``[G, B', *rest, H]`` -> logits ``[batch, N, *rest, 5]``, values ``[batch, N, *rest]``."""
        k, rest = self.per_role, h.shape[2:-1]
        flat = lambda x: x.reshape(k, -1, x.shape[-1])  # noqa: E731
        logits = self.policy_head(flat(h[:k])).reshape(k, h.shape[1], *rest, -1)
        value = self.value_head(flat(h[k:])).reshape(k, h.shape[1], *rest)
        return self._ungrouped(logits, batch), self._ungrouped(value, batch)

    # ------------------------------------------------------------------ entry points
    def forward(self, window: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Masked logits ``[B, N, 5]`` and values ``[B, N]`` from windows ``[B, N, T, dim]`` (oldest first)."""
        x = self._grouped(window)  # [G, B', T, dim]
        if not self.recurrent:
            x = x[:, :, -1:]
        g, b, t, d = x.shape
        feats = self.features(x.reshape(g, b * t, d)).reshape(g, b, t, -1)
        logits, value = self._heads(self._summarise(self._per_step(feats)), window.shape[0])
        return logits.masked_fill(mask == 0, MASKED_LOGIT), value

    def evaluate_episodes(
        self, obs: torch.Tensor, mask: torch.Tensor, window: int
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Logits ``[E, T, N, 5]`` and values ``[E, T, N]`` for whole episodes ``obs`` ``[E, T, N, dim]``.

        Every episode starts at ``t = 0``, so the window of step ``t`` is the observations of
        steps ``max(t - window + 1 + k, 0)`` for ``k = 0..window-1`` (the padding rule of
        :class:`~agvsim.rl.window.ObservationWindow`). Features are computed once per step and
        then gathered into windows, instead of once per window slot.
        """
        n_envs, steps, _, d = obs.shape
        x = self._grouped(obs.transpose(1, 2))  # [G, B', T, dim]
        g, b = x.shape[:2]
        per_step = self._per_step(self.features(x.reshape(g, b * steps, d)).reshape(g, b, steps, -1))
        # The LSTM reads each step's window of input gates; plain PPO the current step only.
        h = self.core.recur(EpisodeWindows.apply(per_step, window)) if self.recurrent else per_step
        h = h.reshape(g, b, steps, -1)
        logits, value = self._heads(h, n_envs)  # [E, N, T, ...]
        logits, value = logits.transpose(1, 2), value.transpose(1, 2)
        return logits.masked_fill(mask == 0, MASKED_LOGIT), value
