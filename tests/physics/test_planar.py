"""The planar AGV model: builds, drives and collides like the wheeled reference, replays, is a rung."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agvsim.actors import make_actor
from agvsim.episode import run_episodes
from agvsim.grid import GridConfig
from agvsim.layout import Layout
from agvsim.moves import Move
from agvsim.physics import names as N
from agvsim.physics.comparison import move_kinds
from agvsim.physics.config import PhysicsConfig, model_config
from agvsim.physics.driver import PhysicsDriver
from agvsim.physics.index import AGV_KIND, CONTACT_KINDS
from agvsim.physics.model import build_model
from agvsim.typed import ConfigError
from agvsim.validate import RUNGS, ValidateConfig, run_validation
from agvsim.worlds import make_world

SMALL = Layout.preset("small")
PLANAR = model_config("planar")
WHEELED = PhysicsConfig()
# From the start cell (row 0, column 1): three cells east, a quarter turn south, back north
# (a half turn), a quarter turn west, a half turn east, a wait.
ROUTE = (
    Move.EAST,
    Move.EAST,
    Move.EAST,
    Move.SOUTH,
    Move.SOUTH,
    Move.NORTH,
    Move.NORTH,
    Move.WEST,
    Move.EAST,
)


def test_the_planar_model_has_three_joints_per_agv_and_no_wheel_contacts():
    model = build_model(SMALL, 3, PLANAR)
    assert model.nq == model.nv == 9 and model.nu == 9 and model.npair == 0
    for i in range(3):
        assert model.body(N.agv_name(i, N.CHASSIS)).mass[0] == pytest.approx(PLANAR.agv.mass)
    driver = PhysicsDriver(SMALL, 3, PLANAR)
    assert driver.index.agv_model == "planar" and driver.index.qpos_stride == 3
    assert PhysicsDriver(SMALL, 3, WHEELED).index.agv_model == "wheeled"
    xy, yaw = driver.poses()  # qpos is the world pose: the start cells, facing east
    assert np.allclose(xy, [[1.5, 6.5], [2.5, 6.5], [3.5, 6.5]]) and np.allclose(yaw, 0.0)


def test_a_start_heading_is_the_pose_the_model_resets_to():
    driver = PhysicsDriver(SMALL, 2, PLANAR, start_headings=[np.pi / 2, -np.pi / 2])
    driver.reset()
    xy, yaw = driver.poses()
    assert np.allclose(yaw, [np.pi / 2, -np.pi / 2]) and np.allclose(xy, [[1.5, 6.5], [2.5, 6.5]])


def _route(cfg: PhysicsConfig) -> list[tuple[float, float]]:
    driver = PhysicsDriver(SMALL, 1, cfg)
    out = []
    for move in ROUTE:
        report = driver.macro_step([move])
        assert not report.timed_out and report.settled.all()
        error = float(np.linalg.norm(driver.poses()[0][0] - driver.controller.target_xy[0]))
        out.append((report.time_s, error))
    return out


@pytest.mark.slow
def test_straight_moves_and_turns_take_the_wheeled_models_time_and_stop_on_the_cell():
    wheeled, planar = _route(WHEELED), _route(PLANAR)
    for (t_w, _), (t_p, error) in zip(wheeled, planar, strict=True):
        assert t_p == pytest.approx(t_w, rel=0.15)
        assert error < PLANAR.controller.pos_tol
    kinds = [kind for kind, _ in move_kinds(_Records(ROUTE))]
    assert kinds == ["straight"] * 3 + ["quarter turn", "straight", "half turn", "straight"] + [
        "quarter turn",
        "half turn",
    ]


class _Records(list):
    """Move records of one AGV driving ``moves`` (for :func:`move_kinds`)."""

    def __init__(self, moves):
        from agvsim.physics.asynchronous import MoveRecord

        super().__init__(MoveRecord(0, int(m), 1.0, True, m != Move.WAIT) for m in moves)


def _contacts(cfg: PhysicsConfig, moves) -> np.ndarray:
    """Contact ticks by kind, summed over AGVs, of one macro-step driven without a referee."""
    driver = PhysicsDriver(SMALL, 2, cfg)
    return driver.macro_step(moves, timeout_s=3.0).contact_ticks.sum(axis=0)


@pytest.mark.parametrize("cfg", [WHEELED, PLANAR], ids=["wheeled", "planar"])
def test_agv_and_shelf_contacts_register_in_both_models(cfg):
    rear_end = _contacts(cfg, [Move.EAST, Move.WAIT])  # AGV 0 drives into AGV 1's cell
    assert rear_end[AGV_KIND] > 0 and rear_end[:AGV_KIND].sum() == 0
    shelf = _contacts(cfg, [Move.SOUTH, Move.WAIT])  # a shelf is south of the first start cell
    assert shelf[CONTACT_KINDS.index("shelf")] > 0 and shelf[AGV_KIND] == 0


def _episode(seed: int) -> dict:
    config = GridConfig(n_agvs=3, max_steps=40)
    world = make_world("physics", SMALL, config, physics=PLANAR, execution="async")
    return run_episodes(world, make_actor("shortest-path", SMALL, config), seed=seed).metrics[0]


@pytest.mark.slow
def test_an_asynchronous_episode_completes_tasks_and_replays_byte_for_byte():
    first = _episode(4)
    assert first["tasks_done"] > 0 and first["contacts_agv"] == 0
    assert json.dumps(first, sort_keys=True) == json.dumps(_episode(4), sort_keys=True)


def test_a_bad_agv_model_is_one_line_naming_the_field():
    with pytest.raises(ConfigError, match=r"^field 'agv_model' = \"tracked\": expected one of") as err:
        PhysicsConfig(agv_model="tracked")
    assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match="agv_model"):
        model_config("tracked")


def test_the_planar_config_keeps_the_control_rate():
    assert PLANAR.agv_model == "planar" and PLANAR.control_dt == pytest.approx(WHEELED.control_dt)
    assert PLANAR.timestep > WHEELED.timestep and model_config("wheeled") == WHEELED


@pytest.mark.slow
def test_the_planar_rung_runs_on_request_and_is_compared_with_async(tmp_path):
    assert "planar" not in RUNGS  # not in the default ladder: default reports stay as they were
    common = dict(policy="shortest-path", layout="small", n_agvs=3, episodes=1, workers=1, video=False)
    only = run_validation(ValidateConfig(**common, rungs=("planar",), out_dir=str(tmp_path), name="p"))
    assert list(only["rungs"]) == ["grid", "planar"] and "planar_vs_wheeled" not in only
    both = run_validation(
        ValidateConfig(**common, rungs=("planar", "async"), out_dir=str(tmp_path), name="b")
    )
    assert list(both["rungs"]) == ["grid", "async", "planar"]
    comparison = both["planar_vs_wheeled"]
    straight = comparison["move_durations"]["straight"]
    assert straight["wheeled"]["count"] > 0 and straight["mean_ratio"] == pytest.approx(1.0, rel=0.15)
    assert 0 <= comparison["paths"]["identical"] <= 1 and comparison["paths"]["count"] == 3
    text = (tmp_path / "b" / "report.md").read_text()
    assert (
        "## Planar against wheeled" in text
        and "Planar against" not in (tmp_path / "p" / "report.md").read_text()
    )


def test_per_agv_variation_keeps_the_planar_agvs_on_their_cells():
    from dataclasses import replace

    from agvsim.physics.fidelity import VARIATION

    driver = PhysicsDriver(SMALL, 2, replace(PLANAR, fidelity=VARIATION), start_headings=[0.5, 0.0])
    driver.reset(noise_key=(1, 0))  # mj_setConst (the mass draw) must leave the start poses
    xy, yaw = driver.poses()
    assert np.allclose(xy, [[1.5, 6.5], [2.5, 6.5]]) and np.allclose(yaw, [0.5, 0.0])
    assert driver.fidelity.factors["mass"].std() > 0
