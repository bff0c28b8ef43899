"""``--imitate``: behaviour cloning of a planner before PPO."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agvsim.actors import make_actor
from agvsim.cli import main
from agvsim.grid import GridConfig
from agvsim.rl.config import TrainConfig
from agvsim.rl.imitation import agreement, demonstrations, imitate
from agvsim.rl.train import Trainer
from agvsim.typed import ConfigError


def _cfg(tmp_path, obs="paper", **fields) -> TrainConfig:
    base = dict(
        name="im", layout="small", n_envs=4, episodes=4, imitate="pibt", imitate_episodes=16,
        imitate_epochs=20, runs_dir=str(tmp_path), grid=GridConfig(n_agvs=3, obs=obs),
    )  # fmt: skip
    return TrainConfig(**{**base, **fields})


def _chance(demos) -> float:
    """Agreement of a uniformly random allowed move."""
    allowed = np.maximum(demos.masks.sum(-1), 1)
    return float((demos.weight / allowed).sum() / demos.weight.sum())


@pytest.mark.slow
@pytest.mark.parametrize("obs", ["paper", "local"])
def test_the_imitating_policy_agrees_with_pibt_on_held_out_states(tmp_path, obs):
    trainer = Trainer(_cfg(tmp_path, obs))
    try:
        stats = imitate(trainer)
        held_out = demonstrations(
            trainer.core, make_actor("pibt", trainer.layout, trainer.core.config), 8, seed=12345
        )
        score, chance = agreement(trainer.net, held_out, trainer.window), _chance(held_out)
    finally:
        trainer.close()
    assert stats["samples"] > 0
    assert chance < 0.4 and score > 0.65, (score, chance)


@pytest.mark.slow
def test_same_seed_same_weights_and_then_ppo(tmp_path):
    nets = []
    for run in ("a", "b"):
        trainer = Trainer(_cfg(tmp_path / run, imitate_epochs=2, imitate_episodes=4))
        summary = trainer.run(progress=False)
        nets.append(trainer.net.state_dict())
        assert summary["imitation"]["planner"] == "pibt"
        assert summary["iterations"] == 1 and summary["episodes"] == 4  # PPO ran after imitation
        assert summary["last_update"]["gradient_steps"] > 0
    for key, tensor in nets[0].items():
        assert torch.equal(tensor, nets[1][key]), key


def test_an_unknown_planner_is_refused_in_one_line(tmp_path, capsys):
    with pytest.raises(ConfigError, match="imitate"):
        _cfg(tmp_path, imitate="pibt-x").validate()
    assert main(["train", "--imitate", "nope", "--runs-dir", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--imitate 'nope'" in err and "pibt" in err
    assert not any(tmp_path.iterdir())
