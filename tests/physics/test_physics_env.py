"""The physics warehouse behind the grid world's interface: same rules, moves driven by MuJoCo."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import agvsim  # noqa: F401  (registers the Gymnasium envs)
from agvsim.grid import GridConfig, GridCore
from agvsim.layout import Layout
from agvsim.moves import Move
from agvsim.physics.envs import parallel_env
from agvsim.physics.world import PHYSICAL_METRICS, PhysicsCore

W, N, S, WE, E = Move.WAIT, Move.NORTH, Move.SOUTH, Move.WEST, Move.EAST


def place(core, cells) -> None:
    """Put env 0's AGVs on ``cells`` ((row, col)) in the grid state and, for physics, in MuJoCo."""
    flat = np.array([core.layout.cell(r, c) for r, c in cells])
    occupant = core.occupant.reshape(core.n_envs, -1)
    occupant[0] = -1
    core.pos[0] = flat
    occupant[0, flat] = np.arange(len(flat))
    if isinstance(core, PhysicsCore):
        core.driver.reset(flat, np.zeros(len(flat)))


def test_scripted_moves_end_on_the_same_cells_and_rewards_as_the_grid_world():
    layout = Layout.preset("small")
    # Includes a move into a shelf (AGV 1's second move) and a vertex conflict (last step).
    script = [(E, N, W), (E, WE, W), (S, S, N), (S, E, N), (W, WE, WE), (E, W, WE)]
    ends, rewards = [], []
    for cls in (GridCore, PhysicsCore):
        core = cls(layout, GridConfig(n_agvs=3, max_steps=20))
        core.reset(seed=0)
        place(core, [(3, 1), (3, 4), (3, 7)])
        steps = [core.step(np.array([moves], dtype=np.int64)).reward.copy() for moves in script]
        ends.append(core.pos.copy())
        rewards.append(np.array(steps))
        if cls is PhysicsCore:
            assert core.last_report.settled.all()
            np.testing.assert_array_equal(core.driver.cells(), core.pos[0])
            assert core.episode_metrics(np.array([0]))["contacts_shelf"][0] == 0  # refused, not driven
    np.testing.assert_array_equal(ends[0], ends[1])
    np.testing.assert_array_equal(rewards[0], rewards[1])


def test_agvs_driven_into_each_other_touch_and_pay_the_obstacle_reward():
    layout = Layout.preset("small")
    core = PhysicsCore(layout, GridConfig(n_agvs=2, max_steps=20), traffic_control=False)
    core.reset(seed=0)
    place(core, [(3, 2), (3, 4)])
    core.phase[0] = 1  # on duty, so the reward counts
    res = core.step(np.array([[E, WE]]))  # both into (3, 3)
    report = core.last_report
    assert report.agv_pairs == ((0, 1),)
    assert (res.terms["r_o"][0] == -2).all()
    assert core.episode_metrics(np.array([0]))["contacts_agv"][0] > 0
    assert core.counters["conflicts"][0].sum() == 2


def test_with_traffic_control_the_same_moves_never_touch():
    layout = Layout.preset("small")
    core = PhysicsCore(layout, GridConfig(n_agvs=2, max_steps=20))
    core.reset(seed=0)
    place(core, [(3, 2), (3, 4)])
    core.step(np.array([[E, WE]]))
    assert core.last_report.agv_pairs == ()
    assert sorted(core.pos[0].tolist()) in (
        [layout.cell(3, 3), layout.cell(3, 4)],
        [layout.cell(3, 2), layout.cell(3, 3)],
    )


def test_observations_and_masks_match_the_grid_world_at_reset():
    layout = Layout.preset("paper")
    grid, phys = GridCore(layout, GridConfig(n_agvs=4)), PhysicsCore(layout, GridConfig(n_agvs=4))
    g_obs, g_mask = grid.reset(seed=7)
    p_obs, p_mask = phys.reset(seed=7)
    assert g_obs.shape == p_obs.shape and phys.spec == grid.spec
    np.testing.assert_array_equal(g_mask, p_mask)  # rangefinders agree with the occupancy grid
    np.testing.assert_allclose(g_obs, p_obs)


def test_rangefinders_mark_shelves_beside_the_agv():
    layout = Layout.preset("small")
    core = PhysicsCore(layout, GridConfig(n_agvs=1))
    core.reset(seed=0)
    place(core, [(0, 2)])  # the wall to the north, a shelf to the south, aisle east and west
    core._observe()
    sensed = core._sensed_blocked()[0, 0]  # north, south, west, east
    np.testing.assert_array_equal(sensed, [True, True, False, False])


@pytest.mark.slow
def test_parallel_api_and_gymnasium_checker():
    env = parallel_env("small", n_agvs=2, max_steps=8)
    parallel_api_test(env, num_cycles=10)
    from gymnasium.utils.env_checker import check_env

    genv = gymnasium.make("agvsim/PhysicsWarehouse-v0", layout="small", n_agvs=2, max_steps=8)
    check_env(genv.unwrapped, skip_render_check=True)


def test_episode_metrics_add_the_physical_ones():
    env = parallel_env("small", n_agvs=2, max_steps=6)
    obs, _ = env.reset(seed=1)
    infos = {}
    while env.agents:
        actions = {a: int(np.flatnonzero(obs[a]["action_mask"])[-1]) for a in env.agents}
        obs, _, _, _, infos = env.step(actions)
    episode = next(iter(infos.values()))["episode"]
    for name in PHYSICAL_METRICS:
        assert name in episode
    assert episode["distance_driven"] > 0 and episode["sim_time"] > 0 and episode["energy"] > 0


def test_unknown_physics_keyword_is_named():
    with pytest.raises(TypeError, match="traffic_contrl"):
        parallel_env("small", n_agvs=2, traffic_contrl=False)
