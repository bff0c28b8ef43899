"""PPO diagnostics: what the update reports, that it recomputes exactly what the rollout sampled
with, what each per-AGV network learns from, and the step limit treated as a truncation."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from agvsim.grid import GridConfig
from agvsim.rl import PPOConfig, TrainConfig, Trainer
from agvsim.rl.ppo import advantages, collect, explained_variance, update

STATS = (
    "policy_loss",
    "value_loss",
    "entropy",
    "approx_kl",
    "clip_frac",
    "explained_variance",
    "samples_per_network",
    "minibatch_samples_per_network",
    "gradient_steps",
    "first_log_ratio",
)


def trainer(tmp_path, **kw) -> Trainer:
    defaults = dict(
        name="d",
        layout="small",
        n_envs=4,
        episodes=8,
        runs_dir=str(tmp_path),
        grid=GridConfig(n_agvs=3, max_steps=20),
    )
    defaults.update(kw)
    return Trainer(TrainConfig(**defaults))


def rollout(tr: Trainer):
    return collect(tr.core, tr.net, tr.window, tr.rng)


@pytest.mark.parametrize("method", ["lstm", "mlp"])
def test_the_update_recomputes_exactly_the_sampled_log_probabilities(tmp_path, method):
    """Before the first gradient step the ratio is exactly 1: same masks, same windows, same logits."""
    tr = trainer(tmp_path, method=method)
    ro = rollout(tr)
    assert ro.masks[ro.alive].min() >= 0 and (ro.masks[..., 0] == 1).all()  # waiting always allowed
    chosen = np.take_along_axis(ro.masks, ro.actions[..., None], axis=-1)[..., 0]
    assert (chosen == 1).all()  # never sampled a masked move
    obs = torch.from_numpy(np.ascontiguousarray(np.swapaxes(ro.obs, 0, 1)))
    masks = torch.from_numpy(np.ascontiguousarray(np.swapaxes(ro.masks, 0, 1)))
    with torch.no_grad():
        logits, values = tr.net.evaluate_episodes(obs, masks, tr.window)
    logp = torch.log_softmax(logits, -1).numpy().swapaxes(0, 1)
    recomputed = np.take_along_axis(logp, ro.actions[..., None], axis=-1)[..., 0]
    np.testing.assert_array_equal(recomputed, ro.logp)
    # Values go into GAE only (not into the ratio); they agree to float rounding of another batch shape.
    np.testing.assert_allclose(values.numpy().swapaxes(0, 1), ro.values, rtol=0, atol=1e-6)
    stats = update(tr.net, tr.optimizer, ro, tr.cfg.ppo, tr.rng, tr.window)
    assert stats["first_log_ratio"] == 0.0


def test_a_changed_policy_shows_in_the_first_log_ratio(tmp_path):
    """The check can fail: log-probabilities from another policy give a non-zero ratio."""
    tr = trainer(tmp_path)
    ro = rollout(tr)
    ro.logp = ro.logp - np.float32(0.25)
    stats = update(tr.net, tr.optimizer, ro, tr.cfg.ppo, tr.rng, tr.window)
    assert stats["first_log_ratio"] == pytest.approx(0.25, abs=1e-5)


@pytest.mark.parametrize("shared", [False, True])
def test_stats_count_the_samples_each_network_learns_from(tmp_path, shared):
    tr = trainer(tmp_path, shared=shared, ppo=PPOConfig(epochs=2, minibatches=2))
    ro = rollout(tr)
    stats = update(tr.net, tr.optimizer, ro, tr.cfg.ppo, tr.rng, tr.window)
    assert set(STATS) <= set(stats)
    assert all(np.isfinite(stats[k]) for k in STATS)
    on_duty = float(ro.alive.sum())
    assert stats["samples_per_network"] == (on_duty if shared else on_duty / 3)
    assert stats["minibatch_samples_per_network"] == stats["samples_per_network"] / 2
    assert stats["gradient_steps"] == 4
    assert stats["entropy"] <= np.log(5) + 1e-6 and stats["clip_frac"] >= 0


def test_explained_variance_by_hand():
    returns = np.array([1.0, 2.0, 3.0, 4.0], dtype=np.float32)
    weight = np.array([1, 1, 1, 0], dtype=bool)
    assert explained_variance(returns, returns, weight) == 1.0
    assert explained_variance(np.full(4, 2.0, np.float32), returns, weight) == pytest.approx(0.0)
    bad = np.array([3.0, 2.0, 1.0, 0.0], dtype=np.float32)  # var(err) = 8/3, var(ret) = 2/3
    assert explained_variance(bad, returns, weight) == pytest.approx(1 - 4.0)
    assert np.isnan(explained_variance(returns, np.ones(4, np.float32), weight))


def test_training_logs_the_diagnostics_to_tensorboard(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tr = trainer(tmp_path, episodes=4)
    tr.run(progress=False)
    events = EventAccumulator(str(tmp_path / "d" / "tb"))
    events.Reload()
    assert {f"train/{k}" for k in STATS} <= set(events.Tags()["scalars"])
    progress = json.loads((tmp_path / "d" / "progress.json").read_text())
    assert set(STATS) <= set(progress["last_update"])


# ---------------------------------------------------------------------- truncation
def test_collect_marks_the_agvs_cut_off_by_the_step_limit(tmp_path):
    tr = trainer(tmp_path, grid=GridConfig(n_agvs=3, max_steps=3))  # too short to finish anything
    ro = rollout(tr)
    assert ro.cut.all() and ro.dones[-1].all()
    assert np.isfinite(ro.last_values).all() and (ro.last_values != 0).any()
    long = trainer(tmp_path, name="e", n_envs=8, grid=GridConfig(n_agvs=2, max_steps=200))
    ro = rollout(long)  # untrained policies finish some tasks within 200 steps on the small warehouse...
    assert (~ro.cut).any() and not ro.cut[~ro.alive[-1]].any()  # ...and those that did are not cut


def test_bootstrapped_gae_by_hand(tmp_path):
    """At the step limit the return of an AGV on duty goes on with the critic's value of its last
    state; an AGV that finished earlier, or the terminal reading, gets nothing there."""
    tr = trainer(tmp_path, n_envs=1, grid=GridConfig(n_agvs=2, max_steps=2))
    ro = rollout(tr)
    ro.rewards = np.array([[[1.0, 1.0]], [[2.0, 0.0]]], dtype=np.float32)
    ro.values = np.array([[[0.5, 0.5]], [[0.25, 0.0]]], dtype=np.float32)
    ro.dones = np.array([[[False, True]], [[True, True]]])
    ro.cut = np.array([[True, False]])
    ro.last_values = np.array([[4.0, 9.0]], dtype=np.float32)
    g, lam = 0.9, 0.5
    adv, ret = advantages(ro, g, lam, bootstrap=True)
    d1 = 2.0 + g * 4.0 - 0.25
    d0 = 1.0 + g * 0.25 - 0.5
    np.testing.assert_allclose(adv[:, 0, 0], [d0 + g * lam * d1, d1], rtol=1e-6)
    np.testing.assert_allclose(adv[:, 0, 1], [1.0 - 0.5, 0.0 - 0.0], rtol=1e-6)
    terminal, _ = advantages(ro, g, lam, bootstrap=False)
    np.testing.assert_allclose(terminal[1, 0, 0], 2.0 - 0.25, rtol=1e-6)
    np.testing.assert_allclose(ret, adv + ro.values)


@pytest.mark.slow
def test_bootstrapping_is_deterministic_and_changes_training(tmp_path):
    def train(name, truncation):
        tr = trainer(tmp_path, name=name, ppo=PPOConfig(truncation=truncation))
        tr.run(progress=False)
        return (tmp_path / name / "metrics.csv").read_text(), tr.net.value_head.weight.detach()

    (a, wa), (b, wb), (_, wc) = train("a", "bootstrap"), train("b", "bootstrap"), train("c", "terminal")
    assert a == b and torch.equal(wa, wb)
    assert not torch.equal(wa, wc)


def test_truncation_is_a_checked_config_field(tmp_path):
    from agvsim.typed import ConfigError

    path = tmp_path / "x.toml"
    path.write_text('[ppo]\ntruncation = "sometimes"\n')
    from agvsim.rl.config import load_config

    with pytest.raises(ConfigError, match="ppo.truncation"):
        load_config(path)
    path.write_text('[ppo]\ntruncation = "bootstrap"\n')
    assert load_config(path).ppo == dataclasses.replace(PPOConfig(), truncation="bootstrap")
