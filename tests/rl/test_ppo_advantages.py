"""PPO's advantage normalisation really reaches the surrogate loss (a planted bug once dropped it)."""

from __future__ import annotations

import pytest
import torch

from agvsim.rl.config import PPOConfig
from agvsim.rl.ppo import ppo_loss

OLD = torch.log(torch.tensor([0.5, 0.5, 0.5, 0.5, 0.5]))
NEW = torch.log(torch.tensor([0.55, 0.45, 0.52, 0.6, 0.5]))  # ratios 1.1, 0.9, 1.04, 1.2, 1.0
ADV = torch.tensor([3.0, -1.0, 5.0, 2.0, 100.0])
WEIGHT = torch.tensor([1.0, 1.0, 1.0, 1.0, 0.0])  # the last sample is off duty


def _policy_loss(adv: torch.Tensor, norm_adv: bool) -> float:
    cfg = PPOConfig(clip=0.2, vf_coef=0.0, ent_coef=0.0, norm_adv=norm_adv)
    zeros = torch.zeros(5)
    _, stats = ppo_loss(NEW, OLD, adv, zeros, zeros, zeros, WEIGHT, cfg)
    return stats["policy_loss"]


def test_normalised_advantages_are_the_ones_the_loss_uses():
    on = ADV[:4]
    mean, std = on.mean(), on.std(unbiased=False)
    normalised = (ADV - mean) / (std + 1e-8)
    ratio = (NEW - OLD).exp()
    surrogate = torch.minimum(ratio * normalised, ratio.clamp(0.8, 1.2) * normalised)
    expected = -float((surrogate * WEIGHT).sum() / 4)
    assert _policy_loss(ADV, norm_adv=True) == pytest.approx(expected, rel=1e-5)
    assert _policy_loss(ADV, norm_adv=True) != pytest.approx(_policy_loss(ADV, norm_adv=False), rel=1e-3)


def test_normalised_loss_ignores_the_advantages_scale_and_offset():
    a = _policy_loss(ADV, norm_adv=True)
    assert _policy_loss(10.0 * ADV + 7.0, norm_adv=True) == pytest.approx(a, rel=1e-5)
    assert _policy_loss(10.0 * ADV + 7.0, norm_adv=False) != pytest.approx(
        _policy_loss(ADV, norm_adv=False), rel=1e-3
    )
