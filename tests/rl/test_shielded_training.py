"""Training behind the collision shield (``shield = "pibt"``) and DAgger rounds of imitation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agvsim.execution.shield import PATIENCE, PIBTResolver, rank_moves, trained_patience, with_shield
from agvsim.grid import GridConfig
from agvsim.rl.actor import CheckpointActor
from agvsim.rl.config import TrainConfig
from agvsim.rl.imitation import imitate
from agvsim.rl.ppo import collect
from agvsim.rl.train import Trainer
from agvsim.typed import ConfigError


def _cfg(tmp_path, **fields) -> TrainConfig:
    base = dict(
        name="sh", layout="small", n_envs=2, episodes=2, runs_dir=str(tmp_path),
        grid=GridConfig(n_agvs=6, obs="local", lifelong=True, max_steps=30),
    )  # fmt: skip
    return TrainConfig(**{**base, **fields})


def test_rank_moves_puts_the_drawn_move_first_and_the_rest_by_probability():
    p = np.array([[[0.1, 0.4, 0.0, 0.3, 0.2]]])
    assert rank_moves(p).tolist() == [[[1, 3, 4, 0, 2]]]
    assert rank_moves(p, np.array([[4]])).tolist() == [[[4, 1, 3, 0, 2]]]


def test_the_shielded_collector_plays_no_conflict_and_learns_from_the_drawn_moves(tmp_path):
    trainer = Trainer(_cfg(tmp_path))
    try:
        core, net = trainer.core, trainer.net
        shielded = collect(
            core, net, trainer.window, np.random.default_rng(3), shield=PIBTResolver(patience=0)
        )
        plain = collect(core, net, trainer.window, np.random.default_rng(3))
    finally:
        trainer.close()
    assert sum(m["conflicts"] for m in shielded.episodes) == 0
    assert sum(m["conflicts"] for m in plain.episodes) > 0  # the same untrained policy clashes without it
    # PPO's samples are the policy's own draws: each one is a move its mask allows
    allowed = np.take_along_axis(shielded.masks, shielded.actions[..., None], axis=-1)[..., 0]
    assert (allowed[shielded.alive] > 0).all()


def test_training_behind_the_shield_is_deterministic_and_deploys_with_its_patience(tmp_path):
    nets = []
    for run in ("a", "b"):
        trainer = Trainer(_cfg(tmp_path / run, shield="pibt", shield_patience=0))
        summary = trainer.run(progress=False)
        nets.append(trainer.net.state_dict())
        assert summary["episodes"] == 2
        actor = CheckpointActor.load(trainer.run_dir / "checkpoint.pt")
    for key, tensor in nets[0].items():
        assert torch.equal(tensor, nets[1][key]), key
    assert trained_patience(actor) == 0 and with_shield(actor, "pibt").patience == 0
    assert with_shield(CheckpointActor(TrainConfig(), actor.net, actor.layout), "pibt").patience == PATIENCE


@pytest.mark.parametrize(
    ("fields", "field"),
    [
        (dict(shield="cbs"), "shield"),
        (dict(shield="pibt", world="async-grid"), "world"),
        (dict(imitate_rounds=1), "imitate_rounds"),
        (dict(imitate="pibt", imitate_stages=True), "imitate_stages"),
    ],
)
def test_unusable_shield_and_dagger_settings_are_refused_naming_the_field(tmp_path, fields, field):
    with pytest.raises(ConfigError, match=field):
        _cfg(tmp_path, **fields).validate()


@pytest.mark.slow
def test_dagger_rounds_label_the_shielded_policys_own_states(tmp_path):
    trainer = Trainer(_cfg(tmp_path, imitate="pibt", imitate_episodes=2, imitate_epochs=2, imitate_rounds=2))
    try:
        stats = imitate(trainer)
    finally:
        trainer.close()
    assert stats["rounds"] == 2
    # 2 cloned episodes, then 2 more a round, of 6 AGVs and up to 30 steps
    assert 2 * 6 * 30 < stats["samples"] <= 6 * 6 * 30
    assert 0 <= stats["agreement"] <= 1 and np.isfinite(stats["loss"])


@pytest.mark.slow
def test_stage_imitation_runs_again_at_the_start_of_each_curriculum_stage(tmp_path):
    from agvsim.rl.curriculum import CurriculumConfig

    cfg = _cfg(
        tmp_path, episodes=4, imitate="pibt", imitate_episodes=2, imitate_epochs=1, imitate_stages=True,
        stop_on_convergence=False, curriculum=CurriculumConfig(n_agvs=(4, 6), episodes=(2,)),
        grid=GridConfig(n_agvs=4, obs="local", lifelong=True, max_steps=30),
    )  # fmt: skip
    trainer = Trainer(cfg)
    summary = trainer.run(progress=False)
    assert summary["imitation"]["planner"] == "pibt"  # before the first iteration, on 4 AGVs
    assert summary["imitation"]["stage1"]["samples"] > 0  # again on the 6 AGVs of stage 1
