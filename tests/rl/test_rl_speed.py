"""The training loop's speed work must not change a single bit of what it computes."""

from __future__ import annotations

import pytest
import torch

from agvsim.bench import profile_train
from agvsim.rl.networks import EpisodeWindows


def gathered_slots(x: torch.Tensor, window: int) -> tuple[torch.Tensor, ...]:
    """The plain reading of a window: gather ``x[:, :, idx]`` into ``[G, B, T, window, k]``, then its slots."""
    steps = x.shape[2]
    idx = (torch.arange(steps)[:, None] - window + 1 + torch.arange(window)[None, :]).clamp(min=0)
    windows = x[:, :, idx]
    return windows.reshape(x.shape[0], -1, window, x.shape[-1]).unbind(dim=2)


def wide_range(*shape: int, generator: torch.Generator) -> torch.Tensor:
    """Values spread over many orders of magnitude, so a sum taken in another order differs in its last bits."""
    return torch.randn(*shape, generator=generator) * torch.exp(3 * torch.randn(*shape, generator=generator))


@pytest.mark.parametrize(
    "shape", [(2, 10, 50, 128, 5), (2, 3, 7, 5, 3), (2, 4, 3, 6, 5), (1, 2, 1, 3, 5), (2, 3, 9, 4, 1)]
)
def test_episode_windows_equal_the_gather_bit_for_bit_forward_and_backward(shape):
    g, b, t, k, window = shape
    gen = torch.Generator().manual_seed(sum(shape))
    x = wide_range(g, b, t, k, generator=gen).requires_grad_()
    upstream = [wide_range(g, b * t, k, generator=gen) for _ in range(window)]
    expected = gathered_slots(x, window)
    torch.autograd.backward(expected, upstream)
    expected_grad, x.grad = x.grad.clone(), None
    got = EpisodeWindows.apply(x, window)
    torch.autograd.backward(got, upstream)
    assert len(got) == window
    for a, e in zip(got, expected, strict=True):
        assert torch.equal(a, e)
    assert torch.equal(x.grad, expected_grad)  # same sums, in the same order: the same bits


def test_the_check_above_would_see_another_summation_order():
    """Summing the same window gradients in another order moves the last bits, so the test above can fail."""
    gen = torch.Generator().manual_seed(0)
    slots = wide_range(5, 1000, generator=gen)
    forward = torch.zeros(1000)
    for s in slots:
        forward += s
    backward = torch.zeros(1000)
    for s in slots.flip(0):
        backward += s
    assert not torch.equal(forward, backward)


def test_profile_splits_an_iteration_into_parts_that_add_up():
    rows = profile_train(n_agvs=2, iterations=1, n_envs=2, epochs=1)
    parts = {(r["phase"], r["part"]) for r in rows}
    for part in ("world step", "policy forward", "forward (episodes)", "backward", "optimiser step"):
        assert any(p == part for _, p in parts)
    total = rows[-1]
    assert total["phase"] == "total" and total["s_per_iteration"] > 0
    assert sum(r["s_per_iteration"] for r in rows[:-1]) == pytest.approx(total["s_per_iteration"], rel=1e-6)
    named = [r for r in rows[:-1] if r["part"] != "other"]
    assert all(r["s_per_iteration"] >= 0 for r in named)
    assert sum(r["share"] for r in rows if r["phase"] == "update") > 0
