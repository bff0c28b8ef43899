"""An example world: the grid at half speed, AGVs moving on every other step (docs/worlds.md).

One module and one ``register_world`` call: the runner, hooks, traces and the conformance test
take it as they take the built-in worlds, because it keeps the :class:`agvsim.worlds.World`
protocol (it is a :class:`~agvsim.grid.GridCore`, and only changes which moves are carried out).
"""

from __future__ import annotations

import numpy as np

from agvsim.grid import GridCore
from agvsim.moves import Move
from agvsim.worlds import StepResult, register_world


class HalfSpeedGrid(GridCore):
    """The grid world whose AGVs move on even steps only and wait on odd ones."""

    def step(self, actions) -> StepResult:
        resting = (self.t % 2 == 1)[:, None]  # [n_envs, 1]: this step every AGV of the env waits
        return super().step(np.where(resting, int(Move.WAIT), np.asarray(actions)))


register_world(
    "half-speed-grid",
    HalfSpeedGrid,
    description="the grid with AGVs moving on every other step",
)
