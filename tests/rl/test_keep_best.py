"""``keep = "best"``: periodic held-out evaluation, best.pt, determinism and resume."""

from __future__ import annotations

import csv

import pytest
import torch

from agvsim.cli import main
from agvsim.grid import GridConfig
from agvsim.rl.checkpoint import load_checkpoint
from agvsim.rl.config import TrainConfig
from agvsim.rl.evaluate import evaluate_policy, summarise_runs
from agvsim.rl.keep_best import BEST, EVALS, HELD_OUT_BASE, held_out_seed
from agvsim.rl.policy import load_trained
from agvsim.rl.train import Trainer
from agvsim.typed import ConfigError


def _cfg(tmp_path, name="kb", **fields) -> TrainConfig:
    base = dict(
        name=name, layout="small", n_envs=2, episodes=8, keep="best", eval_every=2, eval_episodes=2,
        runs_dir=str(tmp_path), grid=GridConfig(n_agvs=2, max_steps=20),
    )  # fmt: skip
    return TrainConfig(**{**base, **fields})


def _evals(run) -> list[dict]:
    with open(run / EVALS, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_best_pt_holds_the_best_logged_evaluation_and_scores_it_again(tmp_path):
    summary = Trainer(_cfg(tmp_path)).run(progress=False)
    run = tmp_path / "kb"
    rows = _evals(run)
    assert [int(r["episode"]) for r in rows] == [2, 4, 6, 8]
    rewards = [float(r["reward"]) for r in rows]
    best = load_checkpoint(run / BEST)
    assert best["keep_best"]["best"]["reward"] == pytest.approx(max(rewards), abs=1e-3)
    assert best["keep_best"]["best"]["episode"] == int(
        rows[rewards.index(max(rewards))]["episode"]
    )  # ties: earlier
    assert summary["keep_best"]["best"]["reward"] == best["keep_best"]["best"]["reward"]
    # best.pt is a checkpoint like any: evaluated again on the held-out seed, it scores what was logged.
    cfg, net, layout = load_trained(run / BEST)
    again = evaluate_policy(cfg, net, episodes=2, seed=held_out_seed(0), layout=layout, modes=("greedy",))
    assert summarise_runs(again["greedy"])["reward"] == pytest.approx(max(rewards), abs=1e-3)
    assert main(["evaluate", "--checkpoint", str(run / BEST), "--episodes", "1", "--json"]) == 0


@pytest.mark.slow
def test_same_seed_same_best_and_resume_keeps_it(tmp_path):
    Trainer(_cfg(tmp_path / "a")).run(progress=False)
    Trainer(_cfg(tmp_path / "b")).run(progress=False, stop_after=2)  # stopped after 4 episodes...
    Trainer(_cfg(tmp_path / "b"), resume=True).run(progress=False)  # ...and resumed
    a, b = (load_checkpoint(tmp_path / x / "kb" / BEST) for x in ("a", "b"))
    assert a["keep_best"] == b["keep_best"]
    for key, tensor in a["model"].items():
        assert torch.equal(tensor, b["model"][key]), key
    assert (tmp_path / "a" / "kb" / EVALS).read_bytes() == (tmp_path / "b" / "kb" / EVALS).read_bytes()
    last = [load_checkpoint(tmp_path / x / "kb" / "checkpoint.pt")["keep_best"] for x in ("a", "b")]
    assert last[0] == last[1] and last[1]["best"] == a["keep_best"]["best"]


def test_keep_last_writes_nothing_new(tmp_path):
    cfg = _cfg(tmp_path, keep="last", episodes=2)
    Trainer(cfg).run(progress=False)
    run = tmp_path / "kb"
    assert not (run / BEST).exists() and not (run / EVALS).exists()
    assert "keep_best" not in load_checkpoint(run / "checkpoint.pt")


def test_held_out_seeds_are_above_every_training_seed():
    assert held_out_seed(0) == HELD_OUT_BASE == 2**63  # next_seed draws below 2**63


def test_own_task_set_needs_fixed_tasks(tmp_path):
    with pytest.raises(ConfigError, match="eval_tasks"):
        _cfg(tmp_path, eval_tasks="own").validate()
    _cfg(tmp_path, eval_tasks="own", fixed_tasks=True).validate()


@pytest.mark.slow
def test_evaluations_leave_training_as_it_was(tmp_path):
    for keep in ("last", "best"):
        Trainer(_cfg(tmp_path / keep, keep=keep, episodes=4)).run(progress=False)
    last, best = (tmp_path / k / "kb" for k in ("last", "best"))
    assert (last / "metrics.csv").read_bytes() == (best / "metrics.csv").read_bytes()
    a, b = (load_checkpoint(r / "checkpoint.pt")["model"] for r in (last, best))
    assert all(torch.equal(a[k], b[k]) for k in a)
