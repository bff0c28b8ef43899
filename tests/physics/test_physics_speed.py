"""The physics hot path: its shortcuts give exactly the values of the plain computations."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from agvsim.layout import Layout
from agvsim.moves import Move
from agvsim.physics import PhysicsDriver, PhysicsError
from agvsim.physics.bench import shuttle_cells
from agvsim.physics.driver import _strided_view
from agvsim.physics.sim import CheckedStepper, PlanarReader, planar_arrays


@pytest.fixture(scope="module")
def driven() -> PhysicsDriver:
    """Three AGVs part-way through a turn and a drive, so every pose and speed is non-trivial."""
    paper = Layout.preset("paper")
    driver = PhysicsDriver(paper, 3, start_cells=shuttle_cells(paper, 3), start_headings=[0.3, -2.0, 1.0])
    driver.macro_step([Move.EAST, Move.WEST, Move.EAST], timeout_s=1.3)
    return driver


def test_strided_reads_equal_the_gathered_ones_bit_for_bit(driven):
    gathering = dataclasses.replace(driven.index, qpos_stride=0, qvel_stride=0)
    xy, yaw, speed, yaw_rate = PlanarReader(driven.data, driven.index).read()
    slow = PlanarReader(driven.data, gathering).read()
    assert driven._planar._views is not None and PlanarReader(driven.data, gathering)._views is None
    for fast, plain in zip((xy, yaw, speed, yaw_rate), slow, strict=True):
        assert fast.tobytes() == plain.tobytes()
    assert np.abs(speed).max() > 0.01 and np.abs(yaw_rate).max() > 0.01  # it really is moving
    # Bit for bit the rotation-matrix formula written out plainly.
    w, qx, qy, qz = driven.data.qpos[driven.index.pose_qpos[:, 3:]].T
    vx, vy, wz = driven.data.qvel[driven.index.planar_qvel].T
    c, s = 1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (w * qz + qx * qy)
    assert yaw.tobytes() == np.arctan2(s, c).tobytes()
    assert speed.tobytes() == (vx * c + vy * s).tobytes() and yaw_rate.tobytes() == wz.tobytes()
    # The yaw is the heading of the chassis x axis as MuJoCo computes it from the same qpos.
    mujoco.mj_kinematics(driven.model, driven.data)
    xmat = driven.data.xmat[driven.index.chassis_body].reshape(-1, 3, 3)
    np.testing.assert_allclose(yaw, np.arctan2(xmat[:, 1, 0], xmat[:, 0, 0]), atol=1e-9)
    x, y, *_ = planar_arrays(driven.data, driven.index)
    assert x.tobytes() == xy[0].tobytes() and y.tobytes() == xy[1].tobytes()


def test_reads_are_fresh_arrays(driven):
    reader = PlanarReader(driven.data, driven.index)
    xy, _, _, yaw_rate = reader.read()
    before = driven.data.qpos.copy()
    xy += 1.0
    yaw_rate += 1.0
    assert np.array_equal(driven.data.qpos, before)


def test_min_gap_equals_the_plain_pairwise_minimum(driven):
    xy = np.random.default_rng(0).uniform(0, 20, (2, 3))
    dx, dy = np.subtract.outer(xy[0], xy[0]), np.subtract.outer(xy[1], xy[1])
    plain = min(
        float(dx[i, j] * dx[i, j] + dy[i, j] * dy[i, j]) for i in range(3) for j in range(3) if i != j
    )
    assert driven._min_gap2(xy) == plain


def test_strided_view_is_live_or_refused():
    a = np.arange(20.0)
    view = _strided_view(a, np.array([3, 7, 11]))
    assert view is not None and view.tolist() == [3.0, 7.0, 11.0]
    a[7] = -1.0
    assert view[1] == -1.0  # a view, not a copy
    assert _strided_view(a, np.array([3, 7, 12])) is None
    assert _strided_view(a, np.array([7, 3])) is None
    assert _strided_view(a, np.array([5])).tolist() == [5.0]


def test_stepper_ignores_warnings_it_does_not_watch_and_catches_nan():
    driver = PhysicsDriver(Layout.preset("paper"), 3)
    model, data, index = driver.model, driver.data, driver.index
    stepper = CheckedStepper(model, data, index)
    data.warning[int(mujoco.mjtWarning.mjWARN_CONTACTFULL)].number += 1  # not a divergence
    stepper.step(2)
    data.qvel[index.free_dof[2, 0]] = np.nan
    with pytest.raises(PhysicsError, match="agv2"):
        stepper.step(2)
