"""Contacts are counted in every physics step, not sampled once per control tick.

An independent reading classifies ``data.contact`` after every single ``mj_step`` (no bumper
gate); the driver's tick counts must be exactly the ticks in which any step had a contact of
each kind, and the driver's own stepping must be MuJoCo's (the same states as ``nstep`` steps).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from agvsim.layout import Layout
from agvsim.moves import Move
from agvsim.physics.driver import PhysicsDriver
from agvsim.physics.gaps import box_gaps
from agvsim.physics.index import AGV_KIND
from agvsim.physics.sim import contact_pairs

SMALL = Layout.preset("small")


def _watched(moves, timeout_s: float = 3.0):
    """One macro-step without a referee, with every physics step's contacts read independently:
    ``(report, per-tick lists of per-step [n, kinds] flags)``."""
    driver = PhysicsDriver(SMALL, 2, None)
    stepper, ticks = driver._stepper, []
    watch = stepper.each

    def each() -> None:
        watch()
        ticks[-1].append(contact_pairs(driver.model, driver.data, driver.index).flags)

    def step(nstep: int) -> None:
        ticks.append([])
        type(stepper).step(stepper, nstep)

    stepper.each, stepper.step = each, step
    return driver.macro_step(moves, timeout_s=timeout_s), ticks


def test_every_step_of_every_tick_is_counted():
    report, ticks = _watched([Move.EAST, Move.WAIT])  # AGV 0 drives into AGV 1's cell
    per_tick = np.array([np.any(steps, axis=0) for steps in ticks])  # [ticks, n, kinds]
    assert np.array_equal(report.contact_ticks, per_tick.sum(axis=0))
    assert report.contact_ticks[:, AGV_KIND].min() > 0 and report.agv_pairs == ((0, 1),)
    sampled = np.array([steps[-1] for steps in ticks]).sum(axis=0)  # the old reading: last step only
    assert (report.contact_ticks >= sampled).all()


def test_stepping_one_at_a_time_takes_mujocos_own_steps():
    a, b = PhysicsDriver(SMALL, 2, None), PhysicsDriver(SMALL, 2, None)
    b._stepper.each = None  # MuJoCo's nstep loop
    for driver in (a, b):
        driver.data.ctrl[:] = 3.0
        driver._stepper.step(25)
    assert a.data.time == b.data.time and np.array_equal(a.data.qpos, b.data.qpos)
    assert np.array_equal(a.data.qvel, b.data.qvel)
    mujoco.mj_step(a.model, a.data)  # still a plain simulation
    assert a.data.time > b.data.time


def _sampled_gap(xa, ya, xb, yb, half) -> float:
    """Least distance between dense samples of the two box outlines (the brute-force reference)."""
    t = np.linspace(-1.0, 1.0, 401)
    one = np.ones_like(t)
    edge = np.concatenate([np.stack(p, axis=1) for p in ((t, one), (t, -one), (one, t), (-one, t))]) * half

    def outline(xy, yaw):
        c, s = np.cos(yaw), np.sin(yaw)
        return edge @ np.array([[c, s], [-s, c]]) + xy

    a, b = outline(xa, ya), outline(xb, yb)
    return float(np.sqrt(((a[:, None] - b[None]) ** 2).sum(axis=-1)).min())


def test_box_gaps_match_the_outlines_and_overlaps_are_negative():
    rng, half = np.random.default_rng(0), np.array([0.3, 0.25])
    xa, xb = rng.uniform(-1, 1, (60, 2)), rng.uniform(-1, 1, (60, 2))
    ya, yb = rng.uniform(-3, 3, 60), rng.uniform(-3, 3, 60)
    gaps = box_gaps(xa, ya, xb, yb, half)
    apart = np.flatnonzero(gaps > 0)
    assert 10 < len(apart) < 60
    for i in apart.tolist():
        assert abs(gaps[i] - _sampled_gap(xa[i], ya[i], xb[i], yb[i], half)) < 1e-4
    zero = np.zeros(1)
    assert box_gaps(np.zeros((1, 2)), zero, np.array([[0.5, 0.0]]), zero, half)[0] == pytest.approx(-0.1)


def test_the_driver_reports_the_box_gap_beside_the_circle_clearance():
    driver = PhysicsDriver(SMALL, 2, None)  # two AGVs nose to tail in neighbouring cells, at rest
    report = driver.macro_step([Move.WAIT, Move.WAIT], timeout_s=0.5)
    agv, cell = driver.cfg.agv, driver.cfg.cell_size
    assert report.min_box_gap == pytest.approx(cell - agv.chassis_length, abs=1e-3)
    assert report.min_clearance == pytest.approx(cell - 2 * agv.footprint_radius, abs=1e-3)
    assert report.min_box_gap > report.min_clearance
    rear_end = driver.macro_step([Move.EAST, Move.WAIT], timeout_s=3.0)
    assert rear_end.min_box_gap < 1e-2  # it drove into the other box
