"""The ablation configs of training/ablation/: each loads and changes what its row says, nothing else."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

from agvsim.rl.config import PAPER_PPO, TrainConfig, load_config, to_dict
from agvsim.rl.train import _flat

ROOT = Path(__file__).resolve().parents[2]


def _changes(cfg: TrainConfig) -> set[str]:
    mine, base = _flat(to_dict(cfg)), _flat(to_dict(TrainConfig()))
    return {k for k in mine if mine[k] != base[k] and k != "name"}


def _ablation():
    spec = importlib.util.spec_from_file_location("ablation", ROOT / "training" / "ablation.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_row_loads_and_changes_only_what_it_names():
    rows = _ablation().rows()
    expected = {
        "default": set(),
        "paper": {"shared", "ppo.lr", "ppo.ent_coef", "ppo.truncation"},
        "per-agv": {"shared"},
        "paper-lr": {"ppo.lr"},
        "paper-entropy": {"ppo.ent_coef"},
        "terminal-limit": {"ppo.truncation"},
        "no-reward-scale": {"ppo.reward_scale"},
        "epochs-4x4": {"ppo.epochs", "ppo.minibatches"},
        "envs-4": {"n_envs"},
        "path-progress": {"grid.progress"},
    }
    assert list(rows) == list(expected)
    for name, path in rows.items():
        cfg = load_config(path)
        assert cfg.name == name
        assert _changes(cfg) == expected[name], name


def test_the_paper_row_is_the_papers_reading():
    cfg = load_config(_ablation().rows()["paper"])
    assert not cfg.shared
    assert dataclasses.replace(cfg.ppo) == PAPER_PPO
