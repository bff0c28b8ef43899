"""The fleet-scale observation and network: what the window's channels hold, the same mask rule as
the paper's, one network for any fleet (no fleet or layout dimension), acting from cached step
features equal to the full window, checkpoints that move to other layouts and fleets, and bad
window sizes refused in one line."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from agvsim.cli import main
from agvsim.grid import GridConfig, GridCore
from agvsim.grid.lifecycle import PHASES
from agvsim.layout import Layout, resolve_layout
from agvsim.moves import Move
from agvsim.observation import Observer
from agvsim.observation_local import CHANNELS, N_PHASES, LocalObserver, LocalSpec
from agvsim.observers import spec_for
from agvsim.rl.config import TrainConfig
from agvsim.rl.local_net import LocalActorCritic
from agvsim.rl.policy import build_policy, observation_spec
from agvsim.rl.ppo import PolicyStep
from agvsim.typed import ConfigError

LOCAL = GridConfig(obs="local", obs_window=5)


def _map(obs: np.ndarray, spec: LocalSpec, channel: str) -> np.ndarray:
    side = spec.window
    return obs[: spec.map_dim].reshape(spec.channels, side, side)[CHANNELS.index(channel)]


def test_the_phases_are_the_lifecycles():
    assert len(PHASES) == N_PHASES


def test_the_window_shows_walls_agvs_headings_and_the_route():
    layout = Layout.from_rows(["......", ".SS...", ".....O"], name="t")
    observer = LocalObserver(layout, 5)
    spec = observer.spec
    pos = np.array([[layout.cell(0, 0), layout.cell(2, 1)]])
    target = np.array([[layout.cell(0, 3), layout.cell(2, 1)]])
    occupied = np.zeros((1, layout.n_cells), dtype=bool)
    occupied[0, pos[0]] = True
    heading = np.array([[int(Move.EAST), int(Move.NORTH)]])
    obs, mask = observer.observe(pos, target, occupied, heading=heading, phase=np.array([[1, 0]]))
    first = obs[0, 0]
    obstacle = _map(first, spec, "obstacle")
    assert obstacle[:2].all() and obstacle[:, :2].all()  # beyond the north and west edges
    assert obstacle[3, 3] == 1 and obstacle[3, 4] == 1 and obstacle[2, 2] == 0  # the shelves
    agv = _map(first, spec, "agv")
    assert agv[2, 2] == 0 and agv[4, 3] == 1 and agv.sum() == 1  # the other AGV, not itself
    assert _map(first, spec, "heading_row")[4, 3] == -1  # it last moved north
    assert _map(first, spec, "heading_col")[2, 2] == 1  # its own last move: east
    cost = _map(first, spec, "cost_to_go")
    assert cost[2, 2] == 0 and cost[2, 3] == pytest.approx(-1 / 2) and cost[2, 4] == -1
    assert cost[0, 0] == 1  # off the grid
    assert _map(first, spec, "east")[2, 2] == 1 and _map(first, spec, "north")[2, 2] == 0
    scalars = first[spec.map_dim :]
    assert scalars[:4].tolist() == [1, 0, 1, 0]  # north and west lead nowhere: blocked, as in info_o
    assert scalars[4:9].tolist() == [0, 0, 1, 0, -1]  # wait, N (nowhere), S (away), W (nowhere), E
    assert scalars[9:13].tolist() == [0, 1, 0, 0]
    assert scalars[13] == pytest.approx(3 / 8) and scalars[14:16].tolist() == [0, 1]
    paper = Observer(layout, 2)
    assert (paper.observe(pos, target, occupied)[1] == mask).all()  # one mask rule


def test_one_way_lanes_show_as_allowed_moves():
    layout = resolve_layout("paper-oneway")
    assert layout.one_way
    observer = LocalObserver(layout, 3)
    cells = layout.free_cells
    obs, _ = observer.observe(cells[None, :50], cells[None, :50], np.zeros((1, layout.n_cells), bool))
    grid = obs[0, :, : observer.spec.map_dim].reshape(50, len(CHANNELS), 9)[:, 1:5, 4]  # centre
    assert (grid == (layout.next_cell[cells[:50], 1:] != cells[:50, None])).all()


def test_envs_are_observed_alike_whatever_the_batch():
    layout = resolve_layout("paper")
    core = GridCore(layout, dataclasses.replace(LOCAL, n_agvs=6), n_envs=3)
    obs, mask = core.reset(seed=4)
    for _ in range(5):
        result = core.step(np.random.default_rng(0).integers(0, 5, size=(3, 6)))
    obs, mask = result.obs, result.mask
    for e in range(3):
        occupied = (core.occupant >= 0).reshape(3, -1)[e : e + 1]
        one, one_mask = core.observer.observe(
            core.pos[e : e + 1], core.target[e : e + 1], occupied, heading=core.last_dir[e : e + 1],
            phase=core.phase[e : e + 1],
        )  # fmt: skip
        assert (one == obs[e : e + 1]).all() and (one_mask == mask[e : e + 1]).all()
    assert observation_spec(core.config) == core.spec == spec_for(core.config)


@pytest.mark.parametrize("size", [4, 1, 0, -3])
def test_a_bad_window_is_refused_naming_the_field(size):
    with pytest.raises(ConfigError, match="obs_window"):
        GridConfig(obs="local", obs_window=size).validate()


def test_the_network_has_no_fleet_dimension():
    net = LocalActorCritic(LocalSpec(5), seed=3)
    assert all(net.spec.dim not in p.shape or p.ndim > 1 for p in net.parameters())
    x = torch.rand(2, 7, 5, net.spec.dim)
    mask = torch.ones(2, 7, 5, dtype=torch.int8)
    logits, value = net(x, mask)
    few, few_value = net(x[:, 2:4], mask[:, 2:4])  # the same AGVs in a fleet of two
    assert torch.allclose(logits[:, 2:4], few, atol=1e-6) and torch.allclose(
        value[:, 2:4], few_value, atol=1e-6
    )
    again = LocalActorCritic(LocalSpec(5), seed=3)
    assert all(
        torch.equal(a, b) for a, b in zip(net.state_dict().values(), again.state_dict().values(), strict=True)
    )


@pytest.mark.parametrize("method", ["lstm", "mlp"])
def test_cached_step_features_act_as_the_full_window(method):
    cfg = TrainConfig(method=method, grid=dataclasses.replace(LOCAL, n_agvs=4))
    net = build_policy(cfg)
    assert isinstance(net, LocalActorCritic)
    core = GridCore(resolve_layout("small"), cfg.grid, n_envs=2)
    obs, mask = core.reset(seed=1)
    length = cfg.window if method == "lstm" else 1
    step = PolicyStep(net, length)
    step.start(obs)
    seen = [obs] * length
    episode = [obs]
    for _ in range(6):
        _, logits, value = step.forward(mask)
        window = torch.from_numpy(np.stack(seen[-length:], axis=2))
        full, full_value = net(window, torch.from_numpy(mask))
        assert torch.allclose(logits, full, atol=1e-5) and torch.allclose(value, full_value, atol=1e-5)
        result = core.step(logits.argmax(-1).numpy())
        obs, mask = result.obs, result.mask
        step.push(obs)
        seen.append(obs)
        episode.append(obs)
    steps = torch.from_numpy(np.stack(episode[:-1], axis=1))  # [E, T, N, dim]
    every, _ = net.evaluate_episodes(steps, torch.ones(*steps.shape[:-1], 5, dtype=torch.int8), length)
    last, _ = net(
        torch.from_numpy(np.stack(seen[-length - 1 : -1], axis=2)), torch.ones(2, 4, 5, dtype=torch.int8)
    )
    assert torch.allclose(every[:, -1], last, atol=1e-5)


@pytest.mark.slow
def test_a_tiny_local_run_trains_and_runs_on_another_layout_and_fleet(tmp_path, capsys):
    status = main(
        ["train", "--name", "t", "--layout", "small", "--grid.obs", "local", "--grid.obs-window", "7",
         "--grid.n-agvs", "3", "--grid.max-steps", "20", "--n-envs", "2", "--episodes", "4",
         "--runs-dir", str(tmp_path)]
    )  # fmt: skip
    assert status == 0
    capsys.readouterr()
    checkpoint = str(tmp_path / "t" / "checkpoint.pt")
    flags = ["--layout", "warehouse-10x10", "--n-agvs", "12", "--max-steps", "15", "--lifelong"]
    assert main(["evaluate", "--checkpoint", checkpoint, "--episodes", "1", *flags, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_agvs"] == 12 and np.isfinite(out["greedy"]["reward"])
    assert main(["rollout", "--checkpoint", checkpoint, "--episodes", "1", *flags, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["layout"], out["n_agvs"], out["max_steps"], out["lifelong"]) == (
        "warehouse-10x10",
        12,
        15,
        True,
    )
    assert main(["rollout", "--checkpoint", checkpoint, "--n-agvs", "500", "--episodes", "1"]) == 2
    assert "--n-agvs=500" in capsys.readouterr().err


def test_a_local_checkpoint_fine_tunes_on_another_layout_fleet_and_task_mode(tmp_path, capsys):
    """``init`` carries a fleet-scale network to any layout and fleet (the paper-episode fine-tune
    of training/fleet-paper-episode.toml); a paper-observation one still refuses another fleet."""
    base = ["--grid.max-steps", "12", "--n-envs", "2", "--episodes", "2", "--runs-dir", str(tmp_path)]
    local = ["--grid.obs", "local", "--grid.obs-window", "5"]
    assert main(["train", "--name", "a", "--layout", "small", *local, "--grid.n-agvs", "3", *base]) == 0
    first = tmp_path / "a" / "checkpoint.pt"
    tune = [
        "--layout",
        "paper",
        "--grid.n-agvs",
        "6",
        "--grid.no-lifelong",
        "--ppo.lr",
        "1e-12",
        "--seed",
        "1",
    ]
    assert main(["train", "--name", "b", "--init", str(first), *local, *tune, *base]) == 0
    before = torch.load(first, weights_only=True)["model"]
    after = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=True)["model"]
    assert all(torch.allclose(before[k], after[k], atol=1e-9) for k in before)  # the init's, not seed 1's
    assert main(["train", "--name", "p", "--layout", "small", "--grid.n-agvs", "3", *base]) == 0
    paper = str(tmp_path / "p" / "checkpoint.pt")
    capsys.readouterr()
    assert (
        main(["train", "--name", "q", "--init", paper, "--layout", "small", "--grid.n-agvs", "4", *base]) == 2
    )
    err = capsys.readouterr().err.strip()
    assert "checkpoint is for method 'lstm' with 3 AGVs (observation 'paper')" in err and "\n" not in err
