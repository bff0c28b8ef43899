"""Gymnasium registration of the agvsim envs.

``import agvsim`` calls :func:`register_envs`, after which
``gymnasium.make("agvsim/GridWarehouse-v0", n_agvs=5)`` works. Without importing agvsim first,
name the module in the id: ``gymnasium.make("agvsim:agvsim/GridWarehouse-v0")`` (Gymnasium 1.x
no longer loads the ``gymnasium.envs`` entry-point plugins that pyproject declares).
"""

from __future__ import annotations

import gymnasium

GRID_ENV_ID = "agvsim/GridWarehouse-v0"
PHYSICS_ENV_ID = "agvsim/PhysicsWarehouse-v0"
ENTRY_POINTS = {
    GRID_ENV_ID: "agvsim.grid.gym_env:GridWarehouseEnv",
    PHYSICS_ENV_ID: "agvsim.physics.envs:PhysicsWarehouseEnv",
}


def register_envs() -> None:
    """Register the agvsim envs with Gymnasium; calling it again does nothing."""
    for env_id, entry_point in ENTRY_POINTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point)
