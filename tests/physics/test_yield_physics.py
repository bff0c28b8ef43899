"""The physics world runs the grid's rule for finished AGVs that make way (``finished="yield"``)."""

from __future__ import annotations

import numpy as np
import pytest

from agvsim.grid import GridConfig, GridCore
from agvsim.grid.core import LEG1
from agvsim.layout import Layout
from agvsim.physics.world import PhysicsCore
from agvsim.policies import ShortestPath
from agvsim.tasks import TaskConfig

AISLE = ("O......", "##.####", "##.S###", "##.####")
"""As in tests/grid/test_yield_finished.py: the only pick cell, (2, 2), down a one-lane aisle."""


def episode(cls) -> tuple[list[int], list[float], int]:
    """The hand-built case in world ``cls``: ``(finished AGV's targets, tasks done, its last cell)``."""
    layout = Layout.from_rows(list(AISLE))
    config = GridConfig(n_agvs=2, max_steps=40, finished="yield", tasks=TaskConfig(n_tasks=1))
    core = cls(layout, config)
    core.reset(seed=0)
    (worker,) = np.flatnonzero(core.phase[0] == LEG1)
    other = 1 - worker
    cells = np.zeros(2, dtype=np.int64)
    cells[worker], cells[other] = layout.cell(0, 5), layout.cell(1, 2)
    occupant = core.occupant.reshape(core.n_envs, -1)
    occupant[0] = -1
    core.pos[0] = cells
    occupant[0, cells] = np.arange(2)
    core.target[0, other] = cells[other]
    if isinstance(core, PhysicsCore):
        core.driver.reset(cells, np.zeros(2))
    core._set_leg_target(np.array([0]), np.array([worker]))
    planner, rng = ShortestPath(core, explore=0.0), np.random.default_rng(0)
    _, mask = core.observe()
    targets = []
    while not core.ended[0]:
        res = core.step(planner(rng, mask, core.pos, core.target))
        mask = res.mask
        targets.append(int(core.target[0, other]))
        assert core.done[0, other]
    return targets, core.counters["tasks_done"][0].tolist(), int(core.pos[0, other])


@pytest.mark.slow
def test_physics_makes_way_as_the_grid_does():
    grid, physics = episode(GridCore), episode(PhysicsCore)
    assert sum(physics[1]) == 1 and physics[1] == grid[1]
    assert set(physics[0]) == set(grid[0]) and physics[2] == grid[2]  # the same cell made way to
