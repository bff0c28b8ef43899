"""Lock-step physics' headway: the grid lets an AGV follow into a cell whose AGV leaves it in the
same step; the follower holds still until the leader's footprint has left, so it never rear-ends
a leader turning in place, and the step ends as the grid decided it."""

from __future__ import annotations

import numpy as np
import pytest

from agvsim.grid import GridConfig
from agvsim.layout import Layout
from agvsim.moves import Move
from agvsim.physics.world import PhysicsCore

SMALL = Layout.preset("small")  # row 3 is an aisle, column 4 a corridor south from it
E, S = int(Move.EAST), int(Move.SOUTH)


def step(headway: bool, cells, moves):
    """One lock-step step of two AGVs facing east on ``cells`` ((row, col)); its core and metrics."""
    core = PhysicsCore(SMALL, GridConfig(n_agvs=2, max_steps=10), headway=headway)
    core.reset(seed=0)
    flat = np.array([SMALL.cell(r, c) for r, c in cells])
    core.pos[0] = flat
    core.driver.reset(flat, np.zeros(2))
    core.observe()  # the referee reads the occupancy of these cells
    core.step(np.array([moves]))
    return core, {k: float(v[0]) for k, v in core.episode_metrics().items()}


def test_a_follower_waits_for_its_leader_to_leave_and_nobody_touches():
    # AGV 1 turns south in its cell, (3, 4), while AGV 0 follows it in from (3, 3).
    ends = [SMALL.cell(3, 4), SMALL.cell(4, 4)]
    _, behind = step(False, [(3, 3), (3, 4)], [E, S])
    assert behind["contacts_agv"] > 0  # without the headway the follower drives into the leader
    core, safe = step(True, [(3, 3), (3, 4)], [E, S])
    assert safe["contacts_agv"] == 0 and safe["timeouts"] == 0 and safe["conflicts"] == 0
    assert core.pos[0].tolist() == ends  # the grid's answer: both moved
    assert behind["timeouts"] > 0 and safe["min_box_gap"] > behind["min_box_gap"]  # jammed, then apart


@pytest.mark.parametrize("moves", [[E, E], [E, S]])
def test_a_step_without_followers_is_the_same_bit_for_bit(moves):
    """Nobody enters a cell an AGV starts on: the headway holds nobody and changes nothing."""
    plain, m_plain = step(False, [(3, 1), (3, 4)], moves)
    held, m_held = step(True, [(3, 1), (3, 4)], moves)
    assert np.array_equal(plain.poses(), held.poses()) and repr(m_plain) == repr(m_held)


def test_a_chain_of_followers_gets_the_timeout_from_each_start():
    """Four AGVs nose to tail, the head turning off: each waits for the one ahead, so the last
    starts seconds late; the timeout counts from each start, and every one of them arrives."""
    from agvsim.physics.driver import PhysicsDriver

    cells = np.array([SMALL.cell(3, c) for c in range(1, 5)])
    moves = np.array([E, E, E, S])
    driver = PhysicsDriver(SMALL, 4, start_cells=cells)
    driver.reset(cells, np.zeros(4))
    report = driver.macro_step(moves, timeout_s=4.0, current_cells=cells, headway=True)
    assert report.settled.all() and not report.timed_out and report.time_s > 4.0
    assert report.contact_ticks.sum() == 0
    assert report.cells.tolist() == [*cells[1:].tolist(), SMALL.cell(4, 4)]
