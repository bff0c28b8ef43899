"""The asynchronous grid, the decision-indexed collector, ``init`` and training in physics."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agvsim.actors import resolve_actor
from agvsim.episode import run_episodes
from agvsim.grid import GridConfig, GridCore
from agvsim.grid.asynchronous import AsyncGridConfig, AsyncGridCore
from agvsim.layout import resolve_layout
from agvsim.moves import QUARTER_TURNS, Move
from agvsim.rl import TrainConfig, Trainer
from agvsim.rl.checkpoint import CheckpointError, load_checkpoint
from agvsim.rl.decisions import collect_decisions
from agvsim.rl.ppo import update

UNIT = AsyncGridConfig(straight_steps=1, turn_steps=0, jitter=0.0, wait_steps=1)
PAPER = resolve_layout("paper")


@pytest.mark.parametrize("policy", ["shortest-path", "random"])
def test_with_unit_durations_the_asynchronous_grid_is_the_grid(policy):
    cfg = GridConfig(n_agvs=5)
    actor, _, _ = resolve_actor(policy, None, PAPER, cfg)
    grid = run_episodes(GridCore(PAPER, cfg, n_envs=3), actor, 3, seed=3, trace=True)
    out_of_step = run_episodes(AsyncGridCore(PAPER, cfg, n_envs=3, timing=UNIT), actor, 3, seed=3, trace=True)
    for a, b in zip(grid.traces, out_of_step.traces, strict=True):
        assert np.array_equal(a.cells, b.cells)
    for a, b in zip(grid.metrics, out_of_step.metrics, strict=True):
        assert (a["reward"], a["tasks_done"]) == (b["reward"], b["tasks_done"])


def _two_agvs(timing: AsyncGridConfig) -> AsyncGridCore:
    world = AsyncGridCore(resolve_layout("small"), GridConfig(n_agvs=2, max_steps=30), timing=timing)
    world.reset(seed=0)
    return world


def _free_move(world: AsyncGridCore, agv: int) -> int:
    """A move the mask allows AGV ``agv`` (not WAIT)."""
    _, mask = world.observe()
    return int(np.flatnonzero(mask[0, agv, 1:])[0]) + 1


def test_a_move_takes_its_ticks_and_its_cells_stay_claimed_until_it_ends():
    world = _two_agvs(AsyncGridConfig(straight_steps=3, turn_steps=0, jitter=0.0))
    src = int(world.pos[0, 0])
    move = _free_move(world, 0)
    dest = int(world.next_flat[src * len(Move) + move])
    for tick in range(3):
        world.step(np.array([[move if tick == 0 else 0, Move.WAIT]]))
        moving = tick < 2
        assert bool(world.ready[0, 0]) is not moving
        assert world.ready[0, 1]  # a WAIT takes one tick
        assert int(world.pos[0, 0]) == (src if moving else dest)
        if moving:  # both cells of the running move look occupied to everybody
            assert world.occupant[src] == 0 and world.occupant[dest] == 0
    assert world.occupant[src] == -1 and world.occupant[dest] == 0
    assert world.decisions[0].tolist() == [1, 3]


def test_turns_take_longer_and_the_jitter_is_seeded():
    timing = AsyncGridConfig(straight_steps=2, turn_steps=1, jitter=0.5)
    first = run_episodes(AsyncGridCore(PAPER, GridConfig(), n_envs=2, timing=timing), _sp(), 2, seed=1)
    again = run_episodes(AsyncGridCore(PAPER, GridConfig(), n_envs=2, timing=timing), _sp(), 2, seed=1)
    assert first.metrics == again.metrics
    world = AsyncGridCore(
        PAPER, GridConfig(), timing=AsyncGridConfig(straight_steps=2, turn_steps=1, jitter=0)
    )
    world.reset(seed=0)
    world.last_dir[:] = Move.NORTH
    _, mask = world.observe()
    moves = np.array([int(np.flatnonzero(mask[0, i, 1:])[-1]) + 1 for i in range(5)])
    world.step(moves[None])
    expected = 2 + QUARTER_TURNS[Move.NORTH, moves]  # straight on: 2 ticks, a quarter turn: 3, a reversal: 4
    assert world.ends_at[0].tolist() == expected.tolist()


def _sp():
    return resolve_actor("shortest-path", None, PAPER, GridConfig())[0]


def test_durations_and_noise_leave_the_episode_set_up_of_the_seed():
    noisy = AsyncGridCore(PAPER, GridConfig(), n_envs=2, timing=AsyncGridConfig(blocked_noise=0.3))
    grid = GridCore(PAPER, GridConfig(), n_envs=2)
    for world in (noisy, grid):
        world.reset(seed=7)
    assert np.array_equal(noisy.pos, grid.pos) and np.array_equal(noisy.target, grid.target)
    assert np.array_equal(noisy.queue.shelf, grid.queue.shelf)
    obs_noisy, _ = noisy.observe()
    obs_grid, _ = grid.observe()
    assert not np.array_equal(obs_noisy, obs_grid)  # false echoes: some free direction reads blocked


def test_an_agv_that_waits_on_duty_is_counted_deadlocked_once():
    world = _two_agvs(AsyncGridConfig(deadlock_steps=5))
    for _ in range(12):
        world.step(np.full((1, 2), Move.WAIT))
    on_duty = world.phase[0] != 0
    assert world.deadlocks[0].tolist() == on_duty.astype(float).tolist()
    assert world.episode_metrics(0)["deadlocks"][0] == on_duty.sum()


def test_neither_a_long_drive_nor_a_spent_decision_budget_is_a_deadlock():
    world = AsyncGridCore(
        resolve_layout("small"),
        GridConfig(n_agvs=2, max_steps=3),
        timing=AsyncGridConfig(straight_steps=30, jitter=0.0, deadlock_steps=5),
    )
    world.reset(seed=0)
    drive = _free_move(world, 1)
    for tick in range(25):  # AGV 0 waits out its 3 decisions, AGV 1 is 30 ticks into one move
        world.step(np.array([[Move.WAIT, drive if tick == 0 else Move.WAIT]]))
    assert world.decisions[0].tolist() == [3, 1] and not world.ended[0]
    assert (world.phase[0] != 0).all()  # both still on duty
    assert world.deadlocks[0].tolist() == [0, 0]


def test_a_step_charges_the_decisions_it_is_told_and_refuses_a_bad_charge():
    world = _two_agvs(AsyncGridConfig(jitter=0.0))
    world.step(np.full((1, 2), Move.WAIT), spent=np.array([[0, 3]]))  # a hold, then a 3-step action
    assert world.decisions[0].tolist() == [0, 3]
    assert world.view.decisions_left[0].tolist() == [world.config.max_steps, world.config.max_steps - 3]
    for bad in (np.array([[1]]), np.array([[-1, 1]]), np.array([[0.5, 1.0]])):
        with pytest.raises(ValueError, match="spent must be"):
            world.step(np.full((1, 2), Move.WAIT), spent=bad)
    assert GridCore(resolve_layout("small"), GridConfig(n_agvs=2)).view.decisions_left is None


def _net(n_agvs: int = 3):
    from agvsim.rl.train import build_policy

    cfg = TrainConfig(grid=GridConfig(n_agvs=n_agvs))
    world = AsyncGridCore(PAPER, cfg.grid, n_envs=2)
    return cfg, world, build_policy(cfg, world.spec)


def test_the_decision_rollout_holds_every_decision_and_every_reward():
    cfg, world, net = _net()
    ro = collect_decisions(world, net, cfg.window, np.random.default_rng(0), seed=5)
    decisions = world.decisions
    assert np.array_equal(ro.alive.sum(axis=0), decisions)  # one live slot per decision
    assert np.allclose(ro.rewards.sum(axis=(0, 2)), world.returns.sum(axis=(0, 2)))
    assert len(ro.episodes) == 2 and ro.dones[-1].all()


def test_the_update_rebuilds_the_windows_the_policy_acted_on():
    """The first minibatch's log-ratio is 0 only if every rebuilt window equals the acting one."""
    cfg, world, net = _net()
    ro = collect_decisions(world, net, cfg.window, np.random.default_rng(0), seed=5)
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
    stats = update(net, optimizer, ro, cfg.ppo, np.random.default_rng(0), cfg.window)
    assert abs(stats["first_log_ratio"]) < 1e-6


def _tiny(tmp_path, **kw) -> TrainConfig:
    base = dict(name="a", layout="small", n_envs=2, episodes=4, runs_dir=str(tmp_path))
    base["grid"] = GridConfig(n_agvs=2, max_steps=6)
    base.update(kw)
    return TrainConfig(**base)


def test_init_starts_from_the_checkpoint_weights_and_names_a_misfit(tmp_path):
    Trainer(_tiny(tmp_path, name="base")).run(progress=False)
    start = tmp_path / "base" / "checkpoint.pt"
    tuned = Trainer(_tiny(tmp_path, name="tuned", world="async-grid", init=str(start)))
    weights = load_checkpoint(start)["model"]
    assert all(torch.equal(v, weights[k]) for k, v in tuned.net.state_dict().items())
    tuned.run(progress=False)
    assert (tmp_path / "tuned" / "checkpoint.pt").is_file()
    with pytest.raises(
        CheckpointError, match="base/checkpoint.pt: checkpoint is for method 'lstm' with 2 AGVs"
    ):
        Trainer(_tiny(tmp_path, name="c", init=str(start), grid=GridConfig(n_agvs=3, max_steps=6)))
    with pytest.raises(CheckpointError, match="trained on layout 'small'"):
        Trainer(_tiny(tmp_path, name="d", init=str(start), layout="paper"))


def test_async_grid_training_is_deterministic(tmp_path):
    runs = []
    for name in ("x", "y"):
        Trainer(_tiny(tmp_path, name=name, world="async-grid")).run(progress=False)
        runs.append((tmp_path / name / "metrics.csv").read_bytes())
    assert runs[0] == runs[1]


@pytest.mark.slow
def test_physics_training_gives_the_same_run_in_one_process_or_two(tmp_path):
    runs = []
    for name, workers in (("p1", 1), ("p2", 2)):
        cfg = _tiny(tmp_path, name=name, world="physics", workers=workers, episodes=2)
        cfg = TrainConfig(**{**cfg.__dict__, "grid": GridConfig(n_agvs=2, max_steps=3)})
        trainer = Trainer(cfg)
        assert (trainer.core._pool is not None) == (workers == 2)  # episodes in worker processes
        summary = trainer.run(progress=False)
        assert summary["episodes"] == 2
        runs.append((tmp_path / name / "metrics.csv").read_bytes())
    assert runs[0] == runs[1]


def test_train_fine_tunes_a_checkpoint_from_the_command_line(tmp_path, tiny_checkpoint, capsys):
    from agvsim.cli import main

    start = tiny_checkpoint(n_agvs=2, max_steps=6)
    argv = ["train", "--world", "async-grid", "--init", str(start), "--layout", "small", "--n-agvs", "2"]
    argv += ["--grid.max-steps", "6", "--n-envs", "2", "--episodes", "2", "--runs-dir", str(tmp_path)]
    assert main([*argv, "--name", "ok", "--quiet"]) == 0
    saved = load_checkpoint(tmp_path / "ok" / "checkpoint.pt")["config"]
    assert (saved.world, saved.init) == ("async-grid", str(start))
    assert main([*argv, "--name", "bad", "--world", "warp", "--quiet"]) == 2
    assert "warp" in capsys.readouterr().err


def test_backoff_moves_an_agv_that_waits_while_it_could_move():
    from agvsim.backoff import BackOff
    from agvsim.episode import FleetView

    class Waiter:
        name = "waiter"

        def reset(self, view, rngs):
            pass

        def act(self, obs, mask, view):
            return np.zeros((view.n_envs, view.n_agvs), dtype=np.int64)

    world = GridCore(resolve_layout("small"), GridConfig(n_agvs=2), n_envs=2)
    obs, mask = world.reset(seed=0)
    actor = BackOff(Waiter(), patience=3)
    view = FleetView(world)
    actor.reset(view, [np.random.default_rng(k) for k in range(2)])
    moved = [actor.act(obs, mask, view) for _ in range(3)]
    assert (moved[0] == Move.WAIT).all() and (moved[1] == Move.WAIT).all()
    can_move = (mask[..., 1:] > 0).any(axis=-1) & (world.phase != 0)
    assert ((moved[2] != Move.WAIT) == can_move).all() and actor.backoffs == can_move.sum()
    assert mask[np.arange(2)[:, None], np.arange(2)[None], moved[2]].all()  # only allowed moves
    with pytest.raises(ValueError, match="patience"):
        BackOff(Waiter(), patience=0)
