"""PettingZoo and Gymnasium envs of the physics warehouse: the grid adapters over a physics core.

Same constructor arguments, observation layout, masks, reward terms, events and metrics as
:func:`agvsim.grid.parallel_env` and ``agvsim/GridWarehouse-v0``, so any policy or planner runs
unchanged in either world; two extra keywords configure the physics:

- ``physics``: a :class:`~agvsim.physics.config.PhysicsConfig` (AGV, controller, timestep);
- ``traffic_control``: keep the grid's traffic rule (default) or drive every move as commanded.

Episode metrics add distance driven, simulated time, energy, macro-step timeouts, minimum
clearance between AGVs and contacts by kind.
"""

from __future__ import annotations

import os

from ..grid import GridConfig
from ..grid.gym_env import GridWarehouseEnv
from ..grid.pettingzoo_env import GridParallelEnv, make_config
from ..layout import Layout, resolve_layout
from .world import PhysicsCore

PHYSICS_KEYWORDS = ("physics", "traffic_control", "sense_range")


def make_physics_core(layout, n_agvs, config, overrides: dict) -> PhysicsCore:
    """A :class:`PhysicsCore` from the adapters' constructor arguments."""
    extra = {k: overrides.pop(k) for k in PHYSICS_KEYWORDS if k in overrides}
    return PhysicsCore(resolve_layout(layout), make_config(n_agvs, config, overrides), **extra)


class PhysicsParallelEnv(GridParallelEnv):
    """The physics warehouse as a PettingZoo parallel env."""

    metadata = {**GridParallelEnv.metadata, "name": "agvsim_physics_v0"}
    make_core = staticmethod(make_physics_core)


class PhysicsWarehouseEnv(GridWarehouseEnv):
    """The physics warehouse as one Gymnasium env controlling every AGV."""

    make_core = staticmethod(make_physics_core)


def parallel_env(
    layout: Layout | str | os.PathLike = "paper",
    n_agvs: int | None = None,
    config: GridConfig | None = None,
    render_mode: str | None = None,
    **overrides,
) -> PhysicsParallelEnv:
    """The physics warehouse as a PettingZoo parallel env (arguments as :func:`agvsim.grid.parallel_env`,
    plus ``physics=PhysicsConfig(...)`` and ``traffic_control=``)."""
    return PhysicsParallelEnv(layout, n_agvs, config, render_mode=render_mode, **overrides)
