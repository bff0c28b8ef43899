"""Masked multi-agent PPO-LSTM: networks, windows, sampling, loss, learning, checkpoints, resume."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from agvsim.grid import GridConfig, GridCore
from agvsim.layout import Layout
from agvsim.observation import PARTS, ObservationSpec
from agvsim.rl import MASKED_LOGIT, ActorCritic, PPOConfig, TrainConfig, Trainer
from agvsim.rl.checkpoint import CheckpointError, load_checkpoint
from agvsim.rl.networks import PART_WIDTHS
from agvsim.rl.ppo import advantages, collect, ppo_loss, sample_actions
from agvsim.rl.window import ObservationWindow


def small_config(tmp_path, **kw) -> TrainConfig:
    grid = kw.pop("grid", GridConfig(n_agvs=3, max_steps=20))
    defaults = dict(name="t", layout="small", n_envs=4, episodes=16, runs_dir=str(tmp_path), grid=grid)
    defaults.update(kw)
    return TrainConfig(**defaults)


# ---------------------------------------------------------------------- networks
def reference_agent(net: ActorCritic, agv: int, spec: ObservationSpec):
    """Separate torch modules for one AGV's actor and critic, with weights copied from ``net``."""
    role_groups = (agv, net.per_role + agv)  # actor group, critic group
    modules = []
    for role, g in enumerate(role_groups):
        parts = []
        for k, name in enumerate(PARTS):
            l1 = nn.Linear(spec.sizes[name], PART_WIDTHS[0])
            l2 = nn.Linear(PART_WIDTHS[0], PART_WIDTHS[1])
            i1, o1 = net.layer1.in_slices[k], net.layer1.out_slices[k]
            i2, o2 = net.layer2.in_slices[k], net.layer2.out_slices[k]
            with torch.no_grad():
                l1.weight.copy_(net.layer1.weight[g, i1, o1].T)
                l1.bias.copy_(net.layer1.bias[g, 0, o1])
                l2.weight.copy_(net.layer2.weight[g, i2, o2].T)
                l2.bias.copy_(net.layer2.bias[g, 0, o2])
            parts.append((spec.slices[name], l1, l2))
        lstm = nn.LSTM(16 * len(PARTS), net.core.hidden, batch_first=True)
        with torch.no_grad():
            lstm.weight_ih_l0.copy_(net.core.w_in[g].T)
            lstm.weight_hh_l0.copy_(net.core.w_rec[g].T)
            lstm.bias_ih_l0.copy_(net.core.bias[g, 0])
            lstm.bias_hh_l0.zero_()
        head = net.policy_head if role == 0 else net.value_head
        lin = nn.Linear(head.weight.shape[1], head.weight.shape[2])
        with torch.no_grad():
            lin.weight.copy_(head.weight[agv].T)
            lin.bias.copy_(head.bias[agv, 0])
        modules.append((parts, lstm, lin))
    return modules


def run_reference(modules, window: torch.Tensor):
    out = []
    for parts, lstm, lin in modules:
        feats = torch.cat([torch.tanh(l2(torch.tanh(l1(window[..., s])))) for s, l1, l2 in parts], dim=-1)
        _, (h, _) = lstm(feats)
        out.append(lin(h[0]))
    return out


def test_per_agent_batched_network_equals_separate_networks():
    spec = ObservationSpec.for_fleet(4)
    net = ActorCritic(spec, 4, recurrent=True, seed=3)
    window = torch.rand(6, 4, 5, spec.dim)
    mask = torch.ones(6, 4, 5, dtype=torch.int8)
    logits, value = net(window, mask)
    for agv in range(4):
        ref_logits, ref_value = run_reference(reference_agent(net, agv, spec), window[:, agv])
        torch.testing.assert_close(logits[:, agv], ref_logits, atol=1e-6, rtol=1e-5)
        torch.testing.assert_close(value[:, agv], ref_value[:, 0], atol=1e-6, rtol=1e-5)


def test_agents_have_independent_weights_and_off_block_weights_get_no_gradient():
    spec = ObservationSpec.for_fleet(3)
    net = ActorCritic(spec, 3, seed=0)
    window = torch.rand(5, 3, 5, spec.dim)
    logits, value = net(window, torch.ones(5, 3, 5, dtype=torch.int8))
    logits[:, 1].sum().backward()
    grad = net.layer1.weight.grad
    assert grad[0].abs().sum() == 0 and grad[2].abs().sum() == 0  # other AGVs' actors untouched
    assert grad[1].abs().sum() > 0
    assert (grad[1] * (1 - net.layer1.mask)).abs().sum() == 0  # parts never see each other's inputs


def test_episode_evaluation_matches_step_by_step_windows():
    spec = ObservationSpec.for_fleet(3)
    for shared in (False, True):
        for recurrent in (True, False):
            net = ActorCritic(spec, 3, recurrent=recurrent, shared=shared)
            obs = torch.rand(2, 9, 3, spec.dim)
            mask = (torch.rand(2, 9, 3, 5) > 0.3).to(torch.int8)
            mask[..., 0] = 1
            logits, value = net.evaluate_episodes(obs, mask, 5)
            window = ObservationWindow(2, 3, 5, spec.dim)
            window.start(obs[:, 0].numpy())
            for t in range(9):
                if t:
                    window.push(obs[:, t].numpy())
                step_logits, step_value = net(torch.from_numpy(window.current()), mask[:, t])
                torch.testing.assert_close(step_logits, logits[:, t], atol=1e-5, rtol=1e-5)
                torch.testing.assert_close(step_value, value[:, t], atol=1e-5, rtol=1e-5)


def test_window_pads_with_the_first_observation_and_never_mixes_episodes():
    w = ObservationWindow(2, 1, 3, 1)
    w.start(np.array([[[1.0]], [[10.0]]]))
    w.push(np.array([[[2.0]], [[20.0]]]))
    np.testing.assert_array_equal(w.current()[:, 0, :, 0], [[1, 1, 2], [10, 10, 20]])
    w.start(np.array([[[5.0]], [[50.0]]]), envs=np.array([True, False]))  # env 0: a new episode
    np.testing.assert_array_equal(w.current()[:, 0, :, 0], [[5, 5, 5], [10, 10, 20]])


# ---------------------------------------------------------------------- sampling and masks
def test_masked_actions_have_probability_zero_and_are_never_sampled():
    rng = np.random.default_rng(0)
    mask = (rng.random((2000, 5)) > 0.5).astype(np.int8)
    mask[:, 0] = 1
    logits = torch.randn(2000, 5) * 5
    masked = logits.masked_fill(torch.from_numpy(mask) == 0, MASKED_LOGIT)
    probs = torch.softmax(masked, dim=-1)
    assert (probs[torch.from_numpy(mask) == 0] == 0).all()
    for _ in range(5):
        actions, logp = sample_actions(rng, masked)
        assert mask[np.arange(2000), actions].all()
        assert np.isfinite(logp).all()


def test_rollouts_only_take_allowed_moves():
    layout = Layout.preset("small")
    core = GridCore(layout, GridConfig(n_agvs=3, max_steps=20), n_envs=3)
    net = ActorCritic(core.spec, 3, seed=1)
    ro = collect(core, net, 5, np.random.default_rng(0))
    taken = np.take_along_axis(ro.masks, ro.actions[..., None], axis=-1)[..., 0]
    assert (taken == 1).all()


# ---------------------------------------------------------------------- PPO loss
def test_ppo_loss_clips_as_computed_by_hand():
    cfg = PPOConfig(clip=0.2, vf_coef=0.5, ent_coef=0.0, norm_adv=False)
    old = torch.log(torch.tensor([0.5, 0.5, 0.5]))
    new = torch.log(torch.tensor([0.75, 0.25, 0.55]))  # ratios 1.5, 0.5, 1.1
    adv = torch.tensor([1.0, -1.0, 2.0])
    value, returns = torch.tensor([1.0, 0.0, 0.0]), torch.tensor([2.0, 0.0, 0.0])
    weight = torch.ones(3)
    loss, stats = ppo_loss(new, old, adv, value, returns, torch.zeros(3), weight, cfg)
    # min(r*A, clip(r)*A): 1.2*1 (clipped), min(-0.5, -0.8) = -0.8 (clipped), 1.1*2 = 2.2
    policy = -(1.2 - 0.8 + 2.2) / 3
    value_loss = 0.5 * (1.0 + 0 + 0) / 3
    assert stats["policy_loss"] == pytest.approx(policy, rel=1e-6)
    assert stats["value_loss"] == pytest.approx(value_loss, rel=1e-6)
    assert float(loss) == pytest.approx(policy + 0.5 * value_loss, rel=1e-6)
    assert stats["clip_frac"] == pytest.approx(2 / 3)


def test_ppo_loss_ignores_samples_with_zero_weight():
    cfg = PPOConfig(norm_adv=True)
    args = [torch.randn(6) for _ in range(6)]
    weight = torch.tensor([1.0, 1, 1, 0, 0, 0])
    a, _ = ppo_loss(*args, weight, cfg)
    changed = [x.clone() for x in args]
    for x in changed:
        x[3:] = 1e3
    b, _ = ppo_loss(*changed, weight, cfg)
    assert float(a) == pytest.approx(float(b))


def test_gae_on_a_hand_computed_trajectory():
    class R:  # a rollout of one env, one AGV, three steps, the last one terminal
        rewards = np.array([[[1.0]], [[0.0]], [[2.0]]], dtype=np.float32)
        values = np.array([[[0.5]], [[1.0]], [[0.0]]], dtype=np.float32)
        dones = np.array([[[False]], [[False]], [[True]]])

    adv, ret = advantages(R, gamma=0.9, lam=0.5)
    d2 = 2.0 - 0.0
    d1 = 0.0 + 0.9 * 0.0 - 1.0
    d0 = 1.0 + 0.9 * 1.0 - 0.5
    a2, a1 = d2, d1 + 0.45 * d2
    a0 = d0 + 0.45 * a1
    np.testing.assert_allclose(adv[:, 0, 0], [a0, a1, a2], rtol=1e-6)
    np.testing.assert_allclose(ret, adv + R.values, rtol=1e-6)


def test_non_finite_gradients_stop_training(tmp_path):
    trainer = Trainer(small_config(tmp_path, episodes=8))
    with torch.no_grad():
        trainer.net.layer1.weight[0, 0, 0] = float("nan")
    with pytest.raises(FloatingPointError, match="non-finite"):
        trainer.iterate()


# ---------------------------------------------------------------------- learning
LEARN_EPISODES = 160
"""Episode budget of the learning test (20 iterations of 8 envs)."""


@pytest.mark.slow
def test_a_tiny_run_learns(tmp_path):
    """On the small warehouse with one fixed task set, the sum of rewards clearly goes up."""
    cfg = small_config(
        tmp_path,
        episodes=240,
        n_envs=8,
        fixed_tasks=True,
        world_seed=1,
        stop_on_convergence=False,
        ppo=PPOConfig(lr=1e-3),
        grid=GridConfig(n_agvs=2, max_steps=20),
    )
    trainer = Trainer(cfg)
    trainer.run(progress=False)
    rewards = [row["reward"] for row in trainer.rows]
    first, last = np.mean(rewards[:24]), np.mean(rewards[-24:])
    assert last > first + 20, (first, last)


@pytest.mark.slow
def test_a_small_fleet_learns_to_route_as_well_as_the_shortest_path_rule(tmp_path):
    """The default settings learn: 3 AGVs on the small warehouse, one fixed task set, a fixed
    budget of episodes; the greedy policy then delivers every task, hits nothing, and scores at
    least 90% of what the shortest-path rule scores on the same set (random moves: no task)."""
    from agvsim.actors import make_actor
    from agvsim.rl.evaluate import evaluate_actor, evaluate_policy

    grid = GridConfig(n_agvs=3, max_steps=20)
    cfg = small_config(
        tmp_path,
        episodes=LEARN_EPISODES,
        n_envs=8,
        fixed_tasks=True,
        world_seed=0,
        stop_on_convergence=False,
        grid=grid,
    )
    trainer = Trainer(cfg)
    layout = trainer.layout
    before = evaluate_policy(cfg, trainer.net, episodes=1, task_seed=0, layout=layout, modes=("greedy",))
    trainer.run(progress=False)
    after = evaluate_policy(cfg, trainer.net, episodes=1, task_seed=0, layout=layout, modes=("greedy",))
    rule = evaluate_actor(make_actor("shortest-path", layout, grid), layout, grid, 1, task_seed=0)[0]
    before, after = before["greedy"][0], after["greedy"][0]
    assert rule["tasks_done"] == 3
    assert before["tasks_done"] < 3
    assert after["tasks_done"] == 3 and after["obstacle_hits"] == 0, after
    assert after["reward"] >= 0.9 * rule["reward"], (after["reward"], rule["reward"])


# ---------------------------------------------------------------------- checkpoints, resume, determinism
@pytest.mark.slow
def test_same_seed_gives_identical_csv(tmp_path):
    texts = []
    for name in ("a", "b"):
        Trainer(small_config(tmp_path, name=name)).run(progress=False)
        texts.append((tmp_path / name / "metrics.csv").read_text())
    assert texts[0] == texts[1]
    assert len(texts[0].splitlines()) == 17  # header + 16 episodes
    Trainer(small_config(tmp_path, name="c", seed=5)).run(progress=False)
    assert (tmp_path / "c" / "metrics.csv").read_text() != texts[0]


@pytest.mark.slow
def test_resume_continues_bit_for_bit(tmp_path):
    full = Trainer(small_config(tmp_path, name="full", episodes=24))
    full.run(progress=False)
    part = Trainer(small_config(tmp_path, name="part", episodes=24, checkpoint_every=1))
    part.run(progress=False, stop_after=2)  # 8 of 24 episodes, then "crash"
    resumed = Trainer(small_config(tmp_path, name="part", episodes=24), resume=True)
    assert resumed.episodes == 8
    resumed.run(progress=False)
    assert (tmp_path / "full" / "metrics.csv").read_text() == (tmp_path / "part" / "metrics.csv").read_text()
    for key, value in full.net.state_dict().items():
        torch.testing.assert_close(value, resumed.net.state_dict()[key], rtol=0, atol=0)


@pytest.mark.slow
def test_saved_policy_acts_identically_after_loading(tmp_path):
    trainer = Trainer(small_config(tmp_path))
    trainer.run(progress=False)
    data = load_checkpoint(tmp_path / "t" / "checkpoint.pt")
    net = ActorCritic(trainer.core.spec, 3, shared=trainer.cfg.shared, seed=123)
    net.load_state_dict(data["model"])
    window = torch.rand(4, 3, 5, trainer.core.spec.dim)
    mask = torch.ones(4, 3, 5, dtype=torch.int8)
    torch.testing.assert_close(net(window, mask), trainer.net(window, mask), rtol=0, atol=0)


def test_resume_refuses_a_different_config_and_a_fresh_run_refuses_an_old_folder(tmp_path):
    Trainer(small_config(tmp_path, episodes=8)).run(progress=False)
    with pytest.raises(CheckpointError, match="method"):
        Trainer(small_config(tmp_path, episodes=8, method="mlp"), resume=True)
    with pytest.raises(ValueError, match="--resume"):
        Trainer(small_config(tmp_path, episodes=8))


def test_truncated_and_foreign_checkpoints_give_clear_errors(tmp_path):
    Trainer(small_config(tmp_path, episodes=8)).run(progress=False)
    path = tmp_path / "t" / "checkpoint.pt"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or damaged"):
        load_checkpoint(path)
    torch.save({"weights": torch.zeros(3)}, path)
    with pytest.raises(CheckpointError, match="not an agvsim checkpoint"):
        load_checkpoint(path)
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "nope.pt")


def test_a_failed_save_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    trainer = Trainer(small_config(tmp_path, episodes=8))
    trainer.run(progress=False)
    path = tmp_path / "t" / "checkpoint.pt"
    before = path.read_bytes()

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr("os.replace", boom)
    with pytest.raises(OSError, match="disk full"):
        trainer.save()
    assert path.read_bytes() == before
    assert [p.name for p in path.parent.iterdir() if p.name.endswith(".tmp")] == []


def test_convergence_is_recorded_where_the_rolling_mean_holds(tmp_path):
    trainer = Trainer(small_config(tmp_path, threshold=10.0, stable_episodes=3, stable_hold=2))
    for i, reward in enumerate([0, 20, 0, 20, 20, 0, 20]):
        trainer.env_steps += 10
        trainer._record({"reward": float(reward), "steps": 10.0})
        if i < 4:
            assert trainer.convergence.episode is None
    # Rolling means of 3 from episode 2 on: 6.7, 13.3, 13.3 -> at or above 10 twice running at episode 4.
    assert trainer.convergence.episode == 4
    assert trainer.convergence.env_steps == 50


def test_every_training_config_loads():
    from pathlib import Path

    from agvsim.rl import load_config

    configs = sorted(Path(__file__).parents[2].joinpath("training").glob("*.toml"))
    assert len(configs) >= 5
    for path in configs:
        cfg = load_config(path)
        assert cfg.name == path.stem


def test_paper_configs_pin_the_papers_reading_and_default_configs_use_the_defaults():
    """The defaults moved away from the paper (README "Training"); the paper's configs must not move with them."""
    from pathlib import Path

    from agvsim.rl import load_config

    training = Path(__file__).parents[2] / "training"
    for path in sorted(training.glob("paper-*.toml")):
        cfg = load_config(path)
        assert (cfg.shared, cfg.window, cfg.hidden, cfg.n_envs, cfg.episodes) == (False, 5, 32, 8, 800), path
        assert (cfg.ppo.lr, cfg.ppo.gamma, cfg.ppo.clip) == (1e-4, 0.99, 0.2), path
        assert (cfg.ppo.ent_coef, cfg.ppo.truncation) == (0.01, "terminal"), path
    for path in sorted(training.glob("default-*.toml")):
        cfg, defaults = load_config(path), TrainConfig()
        assert (cfg.shared, cfg.ppo) == (defaults.shared, defaults.ppo), path


def test_experiment_paper_runs_defaults_or_the_papers_reading_on_world_seeds_from_zero():
    """By default the experiment trains with what works (the project's defaults); ``settings = "paper"``
    is the literal Table 1 whatever ``shared`` and ``ppo`` say. Groups are world seeds 0, 1, ..."""
    from agvsim.rl.experiment import ExperimentConfig, plan

    defaults = TrainConfig()
    runs = plan(ExperimentConfig(groups=2, seeds=1, fleets=(5,)))
    assert runs and all((r.shared, r.ppo) == (defaults.shared, defaults.ppo) for r in runs)
    assert sorted({r.world_seed for r in runs}) == [0, 1]
    paper = plan(ExperimentConfig(groups=2, seeds=1, fleets=(5,), settings="paper", shared=True))
    assert paper and all(not r.shared for r in paper)
    assert all((r.ppo.lr, r.ppo.ent_coef, r.ppo.truncation) == (1e-4, 0.01, "terminal") for r in paper)
