"""Planner actors handed a fleet no grid allows: two AGVs in one cell are planned around (they wait
as one, nobody enters their cell), an AGV off the graph is refused in one line naming it and its
cell; never an assertion. And the physical worlds never hand over either: an AGV that moved into a
cell another one is on, or over an obstacle, stays on its last cell."""

from __future__ import annotations

import numpy as np
import pytest

from agvsim.actors import make_actor
from agvsim.episode import FleetView, make_world
from agvsim.execution import PLANNER_ACTORS
from agvsim.grid import GridConfig
from agvsim.layout import Layout
from agvsim.physics.world import PhysicsCore
from agvsim.planners.paths import PlanError

PAPER = Layout.preset("paper")
CFG = GridConfig(n_agvs=5, max_steps=40)


def running(name: str):
    """A grid world 6 steps into episode 0 of seed 0 under actor ``name``, and the actor."""
    world = make_world("grid", PAPER, CFG, 1)
    world.reset(seed=0)
    actor = make_actor(name, PAPER, CFG)
    actor.reset(FleetView(world), [np.random.default_rng(0)])
    for _ in range(6):
        obs, mask = world.observe()
        world.step(actor.act(obs, mask, FleetView(world)))
    return world, actor


@pytest.mark.parametrize("name", PLANNER_ACTORS)
def test_two_agvs_in_one_cell_wait_there_as_one_and_nobody_enters_it(name):
    world, actor = running(name)
    world.pos[0, 1] = world.pos[0, 0]  # what pushed bodies could once make of a physical world
    obs, mask = world.observe()
    moves = actor.act(obs, mask, FleetView(world))[0]
    assert moves[0] == 0 and moves[1] == 0  # the pair waits where it is
    nxt = PAPER.next_cell[world.pos[0], moves]
    assert world.pos[0, 0] not in nxt[2:].tolist()  # nobody else enters the shared cell
    assert moves[2:].any()  # the rest of the fleet is planned as usual


@pytest.mark.parametrize("name", PLANNER_ACTORS)
def test_an_agv_off_the_graph_is_refused_in_one_line_naming_it_and_its_cell(name):
    world, actor = running(name)
    obs, mask = world.observe()
    shelf = int(np.flatnonzero(~PAPER.passable)[0])
    world.pos[0, 3] = shelf
    with pytest.raises(
        PlanError, match=rf"^env 0: AGV 3 is on cell {shelf} \(row \d+, col \d+\), an obstacle$"
    ):
        actor.act(obs, mask, FleetView(world))
    world.pos[0, 3] = PAPER.n_cells + 2
    with pytest.raises(PlanError, match=rf"^env 0: AGV 3 is on cell {PAPER.n_cells + 2}, outside the "):
        actor.act(obs, mask, FleetView(world))


def test_a_physical_world_keeps_two_agvs_out_of_one_cell_and_off_obstacles():
    core = PhysicsCore(Layout.preset("small"), GridConfig(n_agvs=3))
    small = core.layout
    last = np.array([small.cell(3, 2), small.cell(3, 3), small.cell(3, 5)])
    shelf = small.cell(1, 1)
    # 0 is pushed into 1's cell; 1 moved on into 2's, which stayed: both go back, in two rounds.
    seen = np.array([small.cell(3, 3), small.cell(3, 5), small.cell(3, 5)])
    assert core._grid_cells(seen, last).tolist() == last.tolist()
    seen = np.array([small.cell(3, 3), small.cell(3, 4), shelf])  # 2 over a shelf stays
    assert core._grid_cells(seen, last).tolist() == [small.cell(3, 3), small.cell(3, 4), last[2]]
    seen = np.array([-1, small.cell(3, 4), small.cell(3, 4)])  # 0 off the grid; 1 and 2 into one cell
    assert core._grid_cells(seen, last).tolist() == last.tolist()
    seen = np.array([small.cell(3, 1), small.cell(3, 2), small.cell(3, 4)])  # a chain moving on
    assert core._grid_cells(seen, last).tolist() == seen.tolist()
