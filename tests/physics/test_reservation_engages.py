"""The ``async-reserve`` rung: its cell tokens, not its masks, keep two AGVs out of one cell.

A scripted episode on the small warehouse: AGV 0 comes along the aisle of row 3 from the west and
turns into it first, so the two fall out of step; AGV 1 comes down the corridor of column 4 and
decides to enter the junction (3, 4) while AGV 0 is already driving into it, its centre still in
(3, 3). Both follow their masks, as a policy does. The rung's masks show only the cells AGVs are
in, so the junction looks free to AGV 1: without tokens (the same masks, reservation off) both
bodies stand in the junction at once and only the safety layer stops them; with them AGV 1 waits
for the token and never enters while AGV 0 is there.
"""

from __future__ import annotations

import numpy as np

from agvsim.episode import make_world
from agvsim.grid import GridConfig
from agvsim.layout import Layout
from agvsim.moves import Move
from agvsim.physics.asynchronous import ASYNC_OF_EXECUTION, AsyncConfig
from agvsim.physics.frames import cell_to_xy

SMALL = Layout.preset("small")  # row 3 is an aisle; column 4 a one-wide corridor through the shelves
JUNCTION = SMALL.cell(3, 4)


def play(execution) -> tuple[int, dict]:
    """Control ticks with both AGVs' footprints in the junction, and the episode's metrics."""
    core = make_world("physics", SMALL, GridConfig(n_agvs=2, max_steps=12), execution=execution)
    core.reset(seed=0)
    cells = np.array([SMALL.cell(3, 2), SMALL.cell(0, 4)])
    core.pos[0], core.phase[0] = cells, 1  # on duty
    core.target[0] = [SMALL.cell(3, 8), SMALL.cell(6, 4)]
    core.driver.reset(cells, np.array([np.pi / 2, -np.pi / 2]))  # AGV 0 must turn east first
    core._anchor[:] = core.driver.poses()[0]
    if core.reservations is not None:
        core.reservations.reset(cells)
    centre = cell_to_xy(SMALL, np.array([JUNCTION]), core.physics.cell_size)[0]
    half, radius = 0.5 * core.physics.cell_size, core.physics.agv.footprint_radius
    both = 0
    advance = core.driver.advance

    def watched(run, wheels):  # after every control tick: is each footprint over the junction?
        nonlocal both
        advance(run, wheels)
        d = np.maximum(np.abs(run.xy.T - centre) - half, 0.0)
        both += int(((d * d).sum(axis=1) < radius * radius).all())

    core.driver.advance = watched
    wanted = (int(Move.EAST), int(Move.SOUTH))
    for _ in range(16):
        _, mask = core.observe()
        core.step(np.array([[w if mask[0, i, w] else int(Move.WAIT) for i, w in enumerate(wanted)]]))
        if core.ended[0]:
            break
    assert core.pos[0].tolist() != cells.tolist()  # the episode went somewhere
    return both, {k: float(v[0]) for k, v in core.episode_metrics().items()}


def test_without_tokens_two_agvs_enter_one_cell_from_two_sides_and_with_them_they_do_not():
    rung = ASYNC_OF_EXECUTION["async-reserve"]
    assert rung.safety == "reservation" and not rung.claims_occupy
    untokened = AsyncConfig(safety="local", claims_occupy=False)  # the rung's masks, no reservation
    both_without, without = play(untokened)
    both_with, with_tokens = play("async-reserve")
    assert both_without > 0 and without["safety_stops"] > 0  # only the safety layer parted them
    assert both_with == 0 and with_tokens["reservation_waits"] >= 1 and with_tokens["safety_stops"] == 0
    assert with_tokens["contacts_agv"] == 0 and with_tokens["min_box_gap"] > without["min_box_gap"]
    # The async rung's masks show the claims, which keep AGV 1 out as well (the rung unchanged).
    both_async, on_async = play("async")
    assert both_async == 0 and on_async["reservation_waits"] == 0
