"""The PettingZoo and Gymnasium adapters: API conformance, determinism, masks, events, bad input."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

import agvsim
from agvsim.grid import GridConfig, GridParallelEnv, GridWarehouseEnv, make_config, parallel_env
from agvsim.layout import LayoutError
from agvsim.moves import N_MOVES, Move
from agvsim.registration import GRID_ENV_ID, register_envs
from agvsim.reward import TERMS
from agvsim.tasks import TaskConfig, TaskError

pytestmark = pytest.mark.filterwarnings("error")  # the API checkers report problems as warnings


# ---------------------------------------------------------------------- helpers
def masked_actions(env: GridParallelEnv, obs: dict, rng: np.random.Generator) -> dict[str, int]:
    """A uniformly random allowed move for every live agent."""
    return {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}


def oracle_moves(env) -> np.ndarray:
    """Shortest-path move of every AGV towards its current target (WAIT once there)."""
    core = env.core
    layout = core.layout
    pos, target = core.pos[0], core.target[0]
    cand = layout.next_cell.reshape(-1, N_MOVES)[pos]  # [N, 5] cell each move leads to
    dist = layout.path_dist[layout.target_slot[target][:, None], cand]
    return dist.argmin(axis=1)  # WAIT (0) wins ties, so an AGV at its target stays


def rollout(env: GridParallelEnv, seed: int, action_seed: int, steps: int) -> list:
    """Everything the env returns over ``steps`` steps, resetting (unseeded) after each episode."""
    rng = np.random.default_rng(action_seed)
    obs, infos = env.reset(seed=seed)
    record = [("reset", obs, infos)]
    for _ in range(steps):
        if not env.agents:
            obs, infos = env.reset()
            record.append(("reset", obs, infos))
        out = env.step(masked_actions(env, obs, rng))
        obs = out[0]
        for name, o in obs.items():
            assert o in env.observation_space(name)
        record.append(out)
    return record


# ---------------------------------------------------------------------- PettingZoo API
@pytest.mark.parametrize(
    "kwargs",
    [
        {"layout": "paper", "n_agvs": 5},
        {"layout": "small", "n_agvs": 3, "lifelong": True, "max_steps": 30},
        {"layout": "paper", "n_agvs": 5, "action_masks": False},
    ],
    ids=["paper", "small-lifelong", "no-masks"],
)
def test_parallel_api(kwargs):
    parallel_api_test(parallel_env(**kwargs), num_cycles=120)


def test_parallel_seed_test():
    parallel_seed_test(lambda: parallel_env("small", n_agvs=3))


def test_spaces_and_dtypes():
    env = parallel_env("paper", n_agvs=5)
    assert env.metadata["name"] == "agvsim_grid_v0"
    assert env.possible_agents == [f"agv_{i}" for i in range(5)]
    dim = env.core.spec.dim
    obs, infos = env.reset(seed=3)
    assert env.agents == env.possible_agents and set(infos) == set(env.agents)
    for name in env.agents:
        assert env.action_space(name) == gymnasium.spaces.Discrete(5)
        assert obs[name]["observation"].shape == (dim,) and obs[name]["observation"].dtype == np.float32
        assert obs[name]["action_mask"].dtype == np.int8 and obs[name]["action_mask"][Move.WAIT] == 1
    assert env.state().shape == (5, dim) and env.state() in env.state_space
    # Fresh arrays: the user may keep or modify what they get.
    obs2, *_ = env.step({})
    assert not np.shares_memory(obs["agv_0"]["observation"], obs2["agv_0"]["observation"])
    obs2["agv_0"]["observation"][:] = -5.0
    assert (env.state() >= 0).all()


@pytest.mark.parametrize("layout", ["paper-oneway", "depot"])
def test_observations_stay_in_space_and_masks_allow_only_real_moves_on_every_preset(layout):
    env = parallel_env(layout, n_agvs=8, max_steps=40)
    core, rng = env.core, np.random.default_rng(2)
    obs, _ = env.reset(seed=1)
    resets = 0
    for _ in range(45):
        if not env.agents:
            obs, _ = env.reset()
            resets += 1
        for name in env.agents:
            assert obs[name] in env.observation_space(name), f"{layout}: {name}'s observation left its space"
        # An allowed move leads to another cell: never into a shelf, off the grid or against a
        # one-way lane (those lead nowhere, next_cell is the AGV's own cell), never onto an AGV.
        mask = np.stack([obs[f"agv_{i}"]["action_mask"] for i in range(core.n_agvs)])
        pos = core.pos[0]
        lead = core.layout.next_cell.reshape(-1, N_MOVES)[pos]
        moves = mask[:, 1:].astype(bool)
        assert (lead[:, 1:][moves] != np.repeat(pos, 4).reshape(-1, 4)[moves]).all(), layout
        assert not np.isin(lead[:, 1:][moves], pos).any(), f"{layout}: a mask allows a move onto an AGV"
        assert (mask[:, Move.WAIT] == 1).all()
        obs = env.step(masked_actions(env, obs, rng))[0]
        assert len(set(core.pos[0].tolist())) == core.n_agvs, f"{layout}: two AGVs share a cell"
    assert resets == 1, f"{layout}: 45 steps of 40-step episodes reset once, not {resets} times"


def test_missing_actions_wait_and_infos_hold_terms():
    env = parallel_env("paper", n_agvs=5)
    env.reset(seed=0)
    _, rewards, terminations, truncations, infos = env.step({})
    wait = env.config.reward.wait
    for name in env.possible_agents:
        info = infos[name]
        assert set(info) == set(TERMS)
        assert info["r_w"] == wait  # every AGV has a task at step 0, so it is on duty and waited
        assert isinstance(rewards[name], float) and rewards[name] == pytest.approx(sum(info.values()))
        assert terminations[name] is False and truncations[name] is False
    with pytest.raises(KeyError, match="agv_9"):
        env.step({"agv_9": 0})
    with pytest.raises(ValueError, match="Move values"):
        env.step({"agv_0": 7})


def test_episode_end_reports_metrics_and_empties_agents():
    env = parallel_env("small", n_agvs=2, max_steps=7)
    obs, _ = env.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(7):
        assert env.agents
        obs, _, _, truncations, infos = env.step(masked_actions(env, obs, rng))
    assert env.agents == []
    assert all(truncations.values())
    for info in infos.values():
        episode = info["episode"]
        assert episode["steps"] == 7.0 and all(isinstance(v, float) for v in episode.values())
        assert episode["reward"] == pytest.approx(sum(episode[k] for k in TERMS))
    assert infos["agv_0"]["episode"] is not infos["agv_1"]["episode"]
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_finished_agent_terminates_and_leaves():
    """A shortest-path driver finishes the single task: the agent terminates, the episode ends."""
    env = parallel_env("small", n_agvs=1, max_steps=200)
    env.reset(seed=2)
    for _ in range(200):
        _, _, terminations, truncations, infos = env.step({"agv_0": int(oracle_moves(env)[0])})
        if terminations["agv_0"]:
            break
    assert terminations == {"agv_0": True} and truncations == {"agv_0": False}
    assert env.agents == []
    assert infos["agv_0"]["episode"]["tasks_done"] == 1.0
    assert env.metrics()["tasks_done"] == 1.0


# ---------------------------------------------------------------------- determinism
def test_n_step_determinism_across_episodes():
    """Same seeds give the same 70 steps bit for bit (over episode ends and unseeded resets)."""
    make = lambda: parallel_env("small", n_agvs=3, max_steps=25)  # noqa: E731
    a = rollout(make(), seed=7, action_seed=11, steps=70)
    b = rollout(make(), seed=7, action_seed=11, steps=70)
    assert sum(1 for r in a if r[0] == "reset") >= 3  # the rollout crossed episode ends
    np.testing.assert_equal(a, b)  # recursive, exact, NaN-aware (delivery_time can be NaN)
    c = rollout(make(), seed=8, action_seed=11, steps=70)
    with pytest.raises(AssertionError):
        np.testing.assert_equal(a, c)


def test_gym_and_pettingzoo_agree():
    """Both adapters are thin: the same seed and moves give the same world."""
    par = parallel_env("small", n_agvs=3, max_steps=20)
    gym_env = GridWarehouseEnv("small", n_agvs=3, max_steps=20)
    obs_p, _ = par.reset(seed=4)
    obs_g, _ = gym_env.reset(seed=4)
    rng = np.random.default_rng(1)
    for _ in range(20):
        np.testing.assert_array_equal(
            obs_g["observation"], np.stack([obs_p[a]["observation"] for a in par.possible_agents])
        )
        joint = rng.integers(0, N_MOVES, 3)
        obs_p, rew_p, *_ = par.step({a: int(joint[i]) for i, a in enumerate(par.agents)})
        obs_g, rew_g, term, trunc, info = gym_env.step(joint)
        assert rew_g == pytest.approx(sum(rew_p.values()))
        assert rew_g == pytest.approx(sum(info["terms"].values()))
        if term or trunc:
            break
    assert "episode" in info


# ---------------------------------------------------------------------- masks
def test_masked_single_agv_never_collides():
    env = parallel_env("paper", n_agvs=1, lifelong=True, max_steps=100)
    record = rollout(env, seed=0, action_seed=0, steps=200)
    steps = [r for r in record if r[0] != "reset"]
    assert len(steps) == 200
    assert all(r[4]["agv_0"]["r_o"] == 0.0 for r in steps)


def test_unmasked_single_agv_eventually_collides():
    env = parallel_env("paper", n_agvs=1, lifelong=True, max_steps=200, action_masks=False)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(200):
        assert (obs["agv_0"]["action_mask"] == 1).all()
        obs, _, _, _, infos = env.step({"agv_0": int(rng.integers(N_MOVES))})
        hits += infos["agv_0"]["r_o"] < 0
    assert hits > 0
    assert env.metrics()["obstacle_hits"] == hits


def test_masks_rule_out_static_obstacles_for_a_fleet():
    """With masks only AGV-AGV conflicts remain (one-way lanes included)."""
    env = parallel_env("paper-oneway", n_agvs=8, lifelong=True, max_steps=100)
    rollout(env, seed=3, action_seed=3, steps=100)
    assert env.metrics()["obstacle_hits"] == 0.0


# ---------------------------------------------------------------------- events
def _accounting_ok(env) -> dict[str, int]:
    acc = env.task_accounting()
    assert acc == env.core.task_accounting(0)
    assert acc["created"] == acc["queued"] + acc["in_progress"] + acc["done"]
    return acc


def test_fail_agv_terminates_agent_and_requeues_its_task():
    # Two tasks released one at a time: one AGV starts working, the other waits idle for the next.
    tasks = TaskConfig(n_tasks=2, batch_size=1, batch_interval=40)
    env = parallel_env("small", n_agvs=2, max_steps=60, tasks=tasks)
    env.reset(seed=1)
    core = env.core
    busy = int(np.flatnonzero(core.task["task_id"][0] >= 0)[0])
    other = 1 - busy
    task_id = int(core.task["task_id"][0, busy])
    assert core.task["task_id"][0, other] == -1
    before = _accounting_ok(env)
    env.fail_agv(f"agv_{busy}")
    pos_busy = int(core.pos[0, busy])
    after = _accounting_ok(env)
    assert after["queued"] == before["queued"] + 1 and after["in_progress"] == before["in_progress"] - 1
    _, rewards, terminations, _, _ = env.step({})
    assert terminations[f"agv_{busy}"] is True and terminations[f"agv_{other}"] is False
    assert rewards[f"agv_{busy}"] == 0.0
    assert env.agents == [f"agv_{other}"]
    env.step({f"agv_{busy}": int(Move.NORTH)})  # an action for a departed agent is ignored
    assert core.pos[0, busy] == pos_busy
    assert core.task["task_id"][0, other] == task_id  # the idle AGV took the failed AGV's task
    _accounting_ok(env)
    env.fail_agv(other)  # by index this time: no AGV left, so the episode terminates
    _, _, terminations, truncations, infos = env.step({})
    assert terminations == {f"agv_{other}": True} and truncations == {f"agv_{other}": False}
    assert env.agents == [] and "episode" in infos[f"agv_{other}"]
    _accounting_ok(env)
    with pytest.raises(KeyError, match="agv_7"):
        env.fail_agv("agv_7")
    with pytest.raises(ValueError, match="out of range"):
        env.fail_agv(5)


def test_set_io_closes_an_output_point():
    env = parallel_env("small", n_agvs=1, max_steps=200)
    env.reset(seed=0)
    core = env.core
    while core.target_io[0, 0] < 0:  # drive to the shelf; leg 2 heads to an output point
        env.step({"agv_0": int(oracle_moves(env)[0])})
    io = int(core.target_io[0, 0])
    env.set_io(io, False)
    assert not core.io_open[0, io]
    env.step({"agv_0": int(oracle_moves(env)[0])})
    new_io = int(core.target_io[0, 0])
    assert new_io >= 0 and new_io != io and core.layout.io_is_output[new_io]
    assert core.target[0, 0] == core.layout.io_cells[new_io]
    while env.agents:
        _, _, terminations, _, infos = env.step({"agv_0": int(oracle_moves(env)[0])})
    assert terminations["agv_0"] and infos["agv_0"]["episode"]["tasks_done"] == 1.0
    with pytest.raises(ValueError, match="io"):
        env.set_io(99, True)


def test_insert_task_adds_work():
    env = parallel_env("small", n_agvs=1, max_steps=300)
    env.reset(seed=0)
    before = _accounting_ok(env)
    env.insert_task(shelf=3)
    after = _accounting_ok(env)
    assert after["created"] == before["created"] + 1 and after["queued"] == before["queued"] + 1
    while env.agents:
        _, _, _, truncations, infos = env.step({"agv_0": int(oracle_moves(env)[0])})
    assert not truncations["agv_0"]
    assert infos["agv_0"]["episode"]["tasks_done"] == 2.0  # the inserted task was done too
    assert _accounting_ok(env)["done"] == 2
    with pytest.raises(TaskError, match="shelf"):
        env.insert_task(shelf=10_000)
    with pytest.raises(TaskError, match="input"):
        env.insert_task(shelf=0, kind=1)  # the small warehouse has no input point


def test_render_ansi():
    env = parallel_env("small", n_agvs=3, render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    rows = text.split("\n")
    assert len(rows) == env.layout.height and all(len(r) == env.layout.width for r in rows)
    r, c = env.layout.rc(env.core.pos[0])
    assert [rows[i][j] for i, j in zip(r, c, strict=True)] == ["0", "1", "2"]
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env("small", render_mode="human")


# ---------------------------------------------------------------------- Gymnasium
def test_gym_make_and_check_env():
    env = gymnasium.make(GRID_ENV_ID, n_agvs=5)
    check_env(env.unwrapped)
    assert env.observation_space["observation"].shape == (5, env.unwrapped.core.spec.dim)
    assert env.observation_space["action_mask"].shape == (5, 5)
    assert env.action_space == gymnasium.spaces.MultiDiscrete([5] * 5)
    env.close()


def test_gym_step_contents():
    env = gymnasium.make(GRID_ENV_ID, layout="small", n_agvs=3, max_steps=10)
    obs, _ = env.reset(seed=0)
    assert obs["action_mask"].dtype == np.int8
    steps = 0
    for _ in range(10):
        steps += 1
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert isinstance(reward, float) and type(terminated) is bool and type(truncated) is bool
        assert set(info["terms"]) == set(TERMS)
        assert info["agent_reward"].shape == (3,) and reward == pytest.approx(info["agent_reward"].sum())
        assert ("episode" in info) == (terminated or truncated)
        if terminated or truncated:
            break
    assert steps == 10 and truncated and info["episode"]["steps"] == 10.0
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2, dtype=np.int64))


def test_gym_determinism_across_episodes():
    def run(seed):
        env = GridWarehouseEnv("small", n_agvs=3, max_steps=15)
        env.action_space.seed(0)
        out = [env.reset(seed=seed)]
        for _ in range(40):
            step = env.step(env.action_space.sample())
            out.append(step)
            if step[2] or step[3]:
                out.append(env.reset())
        return out

    np.testing.assert_equal(run(1), run(1))
    with pytest.raises(AssertionError):
        np.testing.assert_equal(run(1), run(2))


def test_registration_is_idempotent():
    register_envs()
    register_envs()  # a second call must not warn about overriding (warnings are errors here)
    assert gymnasium.spec(GRID_ENV_ID).entry_point == "agvsim.grid.gym_env:GridWarehouseEnv"
    assert agvsim.register_envs is register_envs


def test_gym_make_without_importing_agvsim():
    """Gymnasium 1.x does not load entry-point plugins; naming the module in the id works."""
    code = (
        "import sys, gymnasium\n"
        "assert 'agvsim' not in sys.modules\n"
        "env = gymnasium.make('agvsim:agvsim/GridWarehouse-v0', n_agvs=2)\n"
        "obs, _ = env.reset(seed=0)\n"
        "assert obs['observation'].shape[0] == 2\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize("factory", [parallel_env, GridWarehouseEnv], ids=["pettingzoo", "gym"])
def test_bad_constructor_input(factory):
    with pytest.raises(TypeError, match="max_step'"):
        factory("small", max_step=10)
    with pytest.raises(LayoutError, match="no-such-warehouse"):
        factory("no-such-warehouse")
    with pytest.raises(ValueError, match="n_agvs"):
        factory("small", n_agvs=0)
    with pytest.raises(TypeError, match="n_agvs"):
        factory("small", n_agvs="3")
    with pytest.raises(LayoutError, match="n_agvs=1000"):
        factory("small", n_agvs=1000)
    with pytest.raises(ValueError, match="max_steps"):
        factory("small", max_steps=0)
    with pytest.raises(TypeError, match="GridConfig"):
        factory("small", config={"n_agvs": 3})


def test_gym_make_rejects_unknown_override():
    with pytest.raises(TypeError, match="lifelog"):
        gymnasium.make(GRID_ENV_ID, lifelog=True)


def test_make_config_layers():
    base = GridConfig(n_agvs=7, max_steps=80)
    assert make_config(None, base, {}) is base  # nothing to change: n_agvs=None keeps the config's
    cfg = make_config(3, base, {"lifelong": True})
    assert (cfg.n_agvs, cfg.max_steps, cfg.lifelong) == (3, 80, True)
    assert make_config(None, None, {}) == GridConfig()
    env = parallel_env("small", config=base, max_steps=12)
    assert env.config.n_agvs == 7 and env.config.max_steps == 12 and len(env.possible_agents) == 7


def test_no_warnings_on_plain_use():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gymnasium.make(GRID_ENV_ID, layout="small", n_agvs=2)
        env.reset(seed=0)
        env.step(env.action_space.sample())
