"""Gymnasium registration of the agvsim envs.

``import agvsim`` calls :func:`register_envs`, after which
``gymnasium.make("agvsim/GridWarehouse-v0", n_agvs=5)`` works. Without importing agvsim first,
name the module in the id: ``gymnasium.make("agvsim:agvsim/GridWarehouse-v0")`` (Gymnasium 1.x
no longer loads the ``gymnasium.envs`` entry-point plugins that pyproject declares).
"""

from __future__ import annotations

import gymnasium

GRID_ENV_ID = "agvsim/GridWarehouse-v0"


def register_envs() -> None:
    """Register the agvsim envs with Gymnasium; calling it again does nothing."""
    if GRID_ENV_ID not in gymnasium.registry:
        gymnasium.register(id=GRID_ENV_ID, entry_point="agvsim.grid.gym_env:GridWarehouseEnv")
