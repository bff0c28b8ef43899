"""Curricula over fleet sizes and layout families: checks, stages, draws and resume."""

from __future__ import annotations

import pytest
import torch

from agvsim.grid import GridConfig
from agvsim.rl.config import TrainConfig
from agvsim.rl.curriculum import CurriculumConfig
from agvsim.rl.train import Trainer, rows_to_csv
from agvsim.typed import ConfigError


def _cfg(tmp_path, obs="local", **curriculum) -> TrainConfig:
    return TrainConfig(
        name="cu", layout="small", n_envs=2, episodes=6, runs_dir=str(tmp_path), stop_on_convergence=False,
        grid=GridConfig(n_agvs=2, max_steps=20, obs=obs, obs_window=5),
        curriculum=CurriculumConfig(**{"n_agvs": (2, 3), "episodes": (2,), **curriculum}),
    )  # fmt: skip


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"obs": "paper"}, "grid.obs"),
        ({"layouts": "heldout"}, "curriculum.layouts"),
        ({"layouts": "nowhere"}, "curriculum.layouts"),
        ({"episodes": (2, 2)}, "curriculum.episodes"),
        ({"episodes": ()}, "curriculum.n_agvs"),
        ({"n_agvs": (1, 3)}, "grid.n_agvs"),
    ],
)
def test_a_curriculum_that_cannot_run_is_refused_naming_the_field(tmp_path, changes, field):
    obs = changes.pop("obs", "local")
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        _cfg(tmp_path, obs, **changes).validate()


def test_the_paper_observation_may_keep_its_fleet_and_layout(tmp_path):
    _cfg(tmp_path, "paper", n_agvs=(2,), episodes=()).validate()


@pytest.mark.slow
def test_stages_change_the_fleet_and_draws_the_layout(tmp_path):
    trainer = Trainer(_cfg(tmp_path, layouts="train", redraw_every=1, episodes=(4,)))
    names = []
    original = trainer.curriculum.build

    def build(t):
        original(t)
        names.append((t.core.n_agvs, t.layout.name))

    trainer.curriculum.build = build
    summary = trainer.run(progress=False)
    assert summary["curriculum"]["stage"] == 1 and trainer.core.n_agvs == 3
    # A fresh draw after each iteration; the stage ends after 4 episodes (2 iterations of 2 envs).
    assert names == [(2, "family:train:0.0.1"), (3, "family:train:0.1.0"), (3, "family:train:0.1.1")]
    assert len({lay for _, lay in names}) == 3


@pytest.mark.slow
def test_a_resumed_curriculum_run_goes_on_bit_for_bit(tmp_path):
    whole = Trainer(_cfg(tmp_path / "a", layouts="train"))
    whole.run(progress=False)
    Trainer(_cfg(tmp_path / "b", layouts="train")).run(progress=False, stop_after=2)  # in stage 1
    resumed = Trainer(_cfg(tmp_path / "b", layouts="train"), resume=True)
    assert resumed.core.n_agvs == 3 and resumed.layout.name == "family:train:0.1.0"
    resumed.run(progress=False)
    assert rows_to_csv(resumed.rows) == rows_to_csv(whole.rows)  # NaN delivery times compare as text
    for key, tensor in whole.net.state_dict().items():
        assert torch.equal(tensor, resumed.net.state_dict()[key]), key
