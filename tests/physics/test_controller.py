"""The grid-action controller: one cell per move, turns in place, timing, multi-AGV sequences."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from agvsim.layout import Cell, Layout
from agvsim.moves import DIRECTIONS, Move
from agvsim.physics import GridActionController, PhysicsConfig, PhysicsDriver, cell_to_xy, move_heading
from agvsim.physics.bench import benchmark_realtime, shuttle_cells
from agvsim.physics.frames import wrap_angle

CFG = PhysicsConfig()
POS_TOL = CFG.controller.pos_tol
YAW_TOL = np.deg2rad(CFG.controller.yaw_tol_deg)


@pytest.fixture(scope="module")
def paper() -> Layout:
    return Layout.preset("paper")


@pytest.fixture(scope="module")
def crossing(paper) -> int:
    """An aisle crossing whose four neighbours are all free aisle."""
    row, col = 3, 4
    assert all(paper.kind[row + dr, col + dc] == Cell.FREE for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)))
    return paper.cell(row, col)


@pytest.fixture(scope="module")
def driver(paper, crossing) -> PhysicsDriver:
    return PhysicsDriver(paper, 1, start_cells=[crossing])


def _pose_error(driver: PhysicsDriver, cell: int, yaw: float) -> tuple[float, float]:
    xy, heading = driver.poses()
    dist = float(np.linalg.norm(xy[0] - cell_to_xy(driver.layout, cell)))
    return dist, float(abs(wrap_angle(heading[0] - yaw)))


def _time_bounds(ctl: GridActionController, distance: float, turn: float) -> tuple[float, float]:
    """[lower, upper] for a move: the limits' minimum time, less what the tolerances forgive."""
    c = CFG.controller
    short = max(distance - c.pos_tol, 0.0)
    lower = ctl.nominal_time(short, max(abs(turn) - np.deg2rad(c.turn_done_deg), 0.0)) - 2 * CFG.control_dt
    theory = ctl.nominal_time(distance, turn)
    return lower, 2 * theory + ctl.nominal_time(0.0, turn)


@pytest.mark.parametrize("move", list(DIRECTIONS), ids=lambda m: Move(m).name)
def test_one_cell_each_direction(driver, crossing, move):
    driver.reset([crossing], [0.0])  # at rest, facing east
    target = driver.layout.next_cell[crossing, move]
    assert target != crossing
    report = driver.macro_step([move])
    yaw = float(move_heading(move))
    dist, yaw_err = _pose_error(driver, target, yaw)
    assert report.settled.all() and not report.timed_out
    assert dist < POS_TOL and yaw_err < YAW_TOL
    assert report.cells.tolist() == report.target_cells.tolist() == [target]
    lower, upper = _time_bounds(driver.controller, 1.0, float(wrap_angle(yaw)))
    assert lower <= report.time_s <= upper, (report.time_s, lower, upper)
    # 1 m at 1 m/s with 1 m/s^2 takes 2 s (triangular profile): no faster than the limits allow.
    assert report.distance[0] == pytest.approx(1.0, abs=0.03)
    assert report.energy[0] > 0.0 and report.min_clearance == np.inf
    assert report.contact_ticks.sum() == 0


@pytest.mark.parametrize("turn_deg", [90, -90, 180])
def test_turn_in_place(driver, crossing, turn_deg):
    driver.reset([crossing], [0.0])
    yaw = np.deg2rad(turn_deg)
    ctl = driver.controller
    ctl.command_targets([crossing], [yaw])
    # A pure turn goes through the same macro-step loop as a WAIT from the new targets.
    report = driver.macro_step([Move.WAIT])
    dist, yaw_err = _pose_error(driver, crossing, yaw)
    assert report.settled.all()
    assert dist < POS_TOL and yaw_err < YAW_TOL
    lower, upper = _time_bounds(ctl, 0.0, yaw)
    assert lower <= report.time_s <= upper, (report.time_s, lower, upper)
    assert report.distance[0] < 0.01  # turned about its own centre


def test_energy_integrates_every_physics_step(paper, crossing):
    """The history-buffer energy equals a step-by-step sum of |torque x wheel speed| dt."""
    driver = PhysicsDriver(paper, 1, start_cells=[crossing])
    commands: list[np.ndarray] = []
    write = driver._write_ctrl
    driver._write_ctrl = lambda wheels: (commands.append(wheels.copy()), write(wheels))
    report = driver.macro_step([Move.NORTH])
    replay = PhysicsDriver(paper, 1, start_cells=[crossing])
    m, d = replay.model, replay.data
    energy = 0.0
    for wheels in commands:
        d.ctrl[replay.index.motor.reshape(-1)] = wheels.reshape(-1)
        for _ in range(CFG.control_decimation):
            mujoco.mj_step(m, d)
            energy += np.abs(d.actuator_force * d.actuator_velocity).sum() * CFG.timestep
    assert report.energy[0] == pytest.approx(energy, rel=1e-9)
    # Roughly: spin up and brake the 60 kg AGV and its rotors, twice (turn, then drive).
    assert 50.0 < energy < 250.0


def test_wait_holds_position(driver, crossing):
    driver.reset([crossing], [np.pi / 2])
    report = driver.macro_step([Move.WAIT])
    assert report.settled.all() and report.time_s == 0.0
    dist, yaw_err = _pose_error(driver, crossing, np.pi / 2)
    assert dist < 1e-6 and yaw_err < 1e-6


def test_recovers_from_a_lateral_push(paper, crossing):
    driver = PhysicsDriver(paper, 1, start_cells=[crossing])
    driver.data.qpos[1] += 0.08  # pushed 8 cm north, across its eastbound path
    mujoco.mj_forward(driver.model, driver.data)
    target = paper.next_cell[crossing, Move.EAST]
    report = driver.macro_step([Move.EAST])
    dist, yaw_err = _pose_error(driver, target, 0.0)
    assert report.settled.all() and dist < POS_TOL and yaw_err < YAW_TOL


def test_three_agv_sequence_ends_on_grid_cells(paper):
    starts = [paper.cell(3, 1), paper.cell(6, 8), paper.cell(12, 16)]
    script = [
        [Move.EAST, Move.NORTH, Move.WEST],
        [Move.EAST, Move.NORTH, Move.WEST],
        [Move.EAST, Move.NORTH, Move.WAIT],
        [Move.NORTH, Move.EAST, Move.WEST],
        [Move.NORTH, Move.EAST, Move.WEST],
        [Move.WAIT, Move.WAIT, Move.SOUTH],
    ]
    driver = PhysicsDriver(paper, 3, start_cells=starts)
    grid = np.array(starts)
    for moves in script:
        nxt = paper.next_cell[grid, moves]  # the grid world's move table; no conflicts here
        assert ((nxt != grid) == (np.array(moves) != Move.WAIT)).all()  # every move is legal
        grid = nxt
        report = driver.macro_step(moves)
        assert report.settled.all(), report
        assert report.cells.tolist() == grid.tolist()
        assert report.contact_ticks.sum() == 0 and report.min_clearance > 0.0
    assert driver.cells().tolist() == grid.tolist()
    assert (driver.controller.target_cell == grid).all()


def test_controller_is_vectorised_over_many_agvs(paper):
    cells = shuttle_cells(paper, 40)
    ctl = GridActionController(paper, CFG, len(cells))
    ctl.reset(cells)
    ctl.command(np.full(len(cells), Move.EAST))
    xy = cell_to_xy(paper, cells)
    zeros = np.zeros(len(cells))
    left, right, settled = ctl.update(xy, zeros, zeros, zeros)
    assert left.shape == right.shape == settled.shape == (len(cells),)
    assert not settled.any() and (left == right).all() and (left > 0).all()  # facing east: drive
    with pytest.raises(ValueError, match="off the grid"):
        ctl.command(np.full(len(cells), Move.NORTH), current_cells=np.zeros(len(cells), dtype=int))


@pytest.mark.slow
def test_benchmark_runs(paper):
    result = benchmark_realtime(2, seconds=2.0, layout=paper)
    assert result.bare_rtf > 1.0 and result.controller_rtf > 1.0 and result.macro_steps_per_s > 0
