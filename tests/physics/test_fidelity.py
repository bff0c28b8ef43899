"""The noise rungs of the fidelity ladder: off changes nothing, each rung changes the physics, seeds replay."""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest

from agvsim.actors import make_actor
from agvsim.episode import run_episodes
from agvsim.grid import GridConfig
from agvsim.layout import Layout
from agvsim.physics.config import FidelityConfig, PhysicsConfig
from agvsim.physics.driver import PhysicsDriver
from agvsim.physics.fidelity import RUNGS
from agvsim.physics.world import PhysicsCore
from agvsim.typed import ConfigError, read

LAYOUT = Layout.preset("small")


def episode(fidelity: FidelityConfig | None, steps: int = 4, seed: int = 3, n_agvs: int = 3):
    """One shortest-path episode: (metrics, poses [T + 1, N, 3], rangefinders after the last step)."""
    phys = PhysicsConfig() if fidelity is None else PhysicsConfig(fidelity=fidelity)
    core = PhysicsCore(LAYOUT, GridConfig(n_agvs=n_agvs, max_steps=steps), phys)
    res = run_episodes(core, make_actor("shortest-path", LAYOUT, core.config), seed=seed, trace=True)
    return res.metrics[0], res.traces[0].poses, core.driver.rangefinders()


@pytest.mark.slow
def test_with_everything_off_an_episode_is_what_it_was_before_the_fidelity_layer():
    # Figures of this exact episode measured on the code before FidelityConfig existed.
    metrics, _, _ = episode(None, steps=30)
    assert {k: metrics[k] for k in ("tasks_done", "steps", "reward", "timeouts", "conflicts")} == {
        "tasks_done": 3.0, "steps": 24.0, "reward": 204.0, "timeouts": 0.0, "conflicts": 0.0,
    }  # fmt: skip
    assert metrics["distance_driven"] == pytest.approx(58.90640922435668, rel=1e-9)
    assert metrics["sim_time"] == pytest.approx(80.39999999999402, rel=1e-9)
    assert metrics["energy"] == pytest.approx(5098.9875822412905, rel=1e-9)
    assert metrics["min_clearance"] == pytest.approx(0.21898486222617441, rel=1e-9)


def test_a_zero_fidelity_config_with_another_seed_is_still_the_ideal_model():
    _, ideal, ranges = episode(None)
    _, zero, zero_ranges = episode(FidelityConfig(seed=7))
    np.testing.assert_array_equal(ideal, zero)
    np.testing.assert_array_equal(ranges, zero_ranges)


@pytest.mark.slow
def test_each_rung_changes_the_physics_and_replays_identically_for_the_same_seed():
    _, previous, previous_ranges = episode(None)
    for name, rung in RUNGS.items():
        _, poses, ranges = episode(rung)
        _, again, again_ranges = episode(rung)
        np.testing.assert_array_equal(poses, again, err_msg=name)
        np.testing.assert_array_equal(ranges, again_ranges, err_msg=name)
        assert not np.array_equal(poses, previous), f"{name} drives exactly as the rung below it"
        previous = poses
    _, other, _ = episode(replace(RUNGS["variation"], seed=1))
    assert not np.array_equal(other, previous)  # another fidelity seed, other noise


def driver(**fields) -> PhysicsDriver:
    return PhysicsDriver(LAYOUT, 3, PhysicsConfig(fidelity=FidelityConfig(**fields)))


def test_rangefinder_noise_stays_in_range_and_dropout_reads_nothing():
    fid = driver(range_std=0.05, range_dropout=0.3).fidelity
    true = np.tile([0.4, 5.0, -1.0, 2.0], (3, 1))
    reads = np.stack([fid.ranges(true) for _ in range(200)])
    dropped = reads == -1.0
    assert 0.2 < dropped[:, :, [0, 1, 3]].mean() < 0.4
    assert dropped[:, :, 2].all()  # nothing seen stays nothing seen
    seen = reads[:, :, 0][~dropped[:, :, 0]]
    assert 0.02 < seen.std() < 0.08 and abs(seen.mean() - 0.4) < 0.02
    assert (reads[~dropped] <= 5.0).all() and (reads[~dropped] >= 0).all()


def test_latency_delays_wheel_commands_by_exactly_its_ticks_and_restarts_each_episode():
    d = driver(latency_ticks=3)
    sent = [np.full((3, 2), float(k + 1)) for k in range(6)]
    got = [d.fidelity.command(w) for w in sent]
    for k in range(3):
        np.testing.assert_array_equal(got[k], 0.0)
    for k in range(3, 6):
        np.testing.assert_array_equal(got[k], sent[k - 3])
    d.reset(noise_key=(0, 0))
    np.testing.assert_array_equal(d.fidelity.command(sent[0]), 0.0)


def test_pose_error_is_held_within_a_cell_and_feeds_the_believed_cell():
    d = driver(pose_std=0.6, heading_std_deg=5.0, seed=2)
    x, y, yaw = np.array([1.5, 3.5, 5.5]), np.array([1.5, 1.5, 1.5]), np.zeros(3)
    bx, by, byaw = d.fidelity.believe(x, y, yaw)
    bx2, by2, byaw2 = d.fidelity.believe(x + 0.1, y, yaw)  # still in the same cells
    np.testing.assert_allclose(bx2 - (x + 0.1), bx - x)
    np.testing.assert_array_equal(by2, by)
    np.testing.assert_array_equal(byaw2, byaw)
    bx3, _, _ = d.fidelity.believe(x + 1.0, y, yaw)  # new cells, new errors
    assert not np.allclose(bx3 - (x + 1.0), bx - x)
    assert (d.believed_cells() != d.cells()).any()  # 0.6 m of error puts some AGV in another cell


def test_variation_draws_per_agv_parameters_within_bounds_the_same_for_the_same_key():
    d = driver(mass_spread=0.1, payload_max=30.0, friction_spread=0.2, motor_spread=0.1)
    f, m = d.fidelity, d.model
    mass0, force0 = f._mass0.copy(), f._force0.copy()
    d.reset(noise_key=(5, 0))
    mass, friction, force = (
        m.body_mass[f._bodies].copy(), m.pair_friction[f._pairs][..., 0].copy(),
        m.actuator_forcerange[d.index.motor].copy(),
    )  # fmt: skip
    assert len(np.unique(mass)) == 3 and len(np.unique(friction[:, 0])) == 3
    assert ((mass >= mass0 * 0.9) & (mass <= mass0 * 1.1 + 30.0)).all()
    assert ((friction >= 0.8) & (friction <= 1.2)).all()
    assert ((np.abs(force) >= np.abs(force0) * 0.9) & (np.abs(force) <= np.abs(force0) * 1.1)).all()
    d.reset(noise_key=(5, 1))
    assert not np.array_equal(m.body_mass[f._bodies], mass)  # another episode, other AGVs
    d.reset(noise_key=(5, 0))
    np.testing.assert_array_equal(m.body_mass[f._bodies], mass)


@pytest.mark.parametrize(
    ("fidelity", "says"),
    [
        ({"range_dropout": 1.5}, "field 'fidelity.range_dropout' = 1.5: expected a number in [0, 1]"),
        ({"latency_ticks": 1.5}, "field 'fidelity.latency_ticks' = 1.5: expected an integer in [0, 100]"),
        ({"pose_std": -0.1}, "field 'fidelity.pose_std' = -0.1: expected a number >= 0"),
        ({"mass_spread": 1.0}, "field 'fidelity.mass_spread' = 1.0: expected a number in [0, 1)"),
        ({"noise": 1}, "unknown field 'fidelity.noise'"),
        ({"seed": True}, "field 'fidelity.seed' = true: expected an integer >= 0"),
    ],
)
def test_bad_fidelity_fields_name_the_field_and_what_was_expected(fidelity, says):
    with pytest.raises(ConfigError, match="^x.toml: " + re.escape(says)):
        read(PhysicsConfig, {"fidelity": fidelity}, where="x.toml")
    with pytest.raises(ConfigError):
        FidelityConfig(**{k: v for k, v in fidelity.items() if k != "noise"} or {"seed": -1})
