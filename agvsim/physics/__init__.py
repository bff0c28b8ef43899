"""The MuJoCo physics warehouse: procedural model, differential-drive AGVs, grid-action control.

- :mod:`~agvsim.physics.frames`: cells <-> metres, moves <-> headings (the world frame).
- :mod:`~agvsim.physics.config`: :class:`PhysicsConfig`, :class:`AGVConfig`, :class:`ControllerConfig`.
- :mod:`~agvsim.physics.names`: every model element name.
- :mod:`~agvsim.physics.assets`: trimesh rack meshes under ``assets/meshes``.
- :mod:`~agvsim.physics.model`: :func:`build_spec` / :func:`build_model` from a layout.
- :mod:`~agvsim.physics.sim`: :func:`step_checked` / :class:`PhysicsError`, poses, contacts.
- :mod:`~agvsim.physics.controller`: :class:`GridActionController` (moves -> wheel speeds).
- :mod:`~agvsim.physics.driver`: :class:`PhysicsDriver` macro-steps and :class:`MacroReport`.
- :mod:`~agvsim.physics.world`: :class:`PhysicsCore`, the grid world's rules with moves in MuJoCo.
- :mod:`~agvsim.physics.envs`: :func:`parallel_env` (PettingZoo) and ``agvsim/PhysicsWarehouse-v0``.
- :mod:`~agvsim.physics.bench`: :func:`benchmark_realtime`.
"""

from .assets import ensure_assets, model_assets, rack_mesh
from .config import AGVConfig, ControllerConfig, PhysicsConfig
from .controller import GridActionController, Phase
from .driver import MacroReport, PhysicsDriver
from .envs import PhysicsParallelEnv, PhysicsWarehouseEnv, parallel_env
from .frames import cell_to_xy, move_heading, xy_to_cell
from .index import CONTACT_KINDS, ModelIndex
from .model import build_model, build_spec, default_start_cells, model_from_xml
from .sim import ContactSummary, PhysicsError, contact_pairs, planar_state, set_poses, step_checked
from .world import PHYSICAL_METRICS, PhysicsCore

__all__ = [
    "CONTACT_KINDS",
    "PHYSICAL_METRICS",
    "PhysicsCore",
    "PhysicsParallelEnv",
    "PhysicsWarehouseEnv",
    "parallel_env",
    "AGVConfig",
    "ContactSummary",
    "ControllerConfig",
    "GridActionController",
    "MacroReport",
    "ModelIndex",
    "Phase",
    "PhysicsConfig",
    "PhysicsDriver",
    "PhysicsError",
    "build_model",
    "build_spec",
    "cell_to_xy",
    "contact_pairs",
    "default_start_cells",
    "ensure_assets",
    "model_assets",
    "model_from_xml",
    "move_heading",
    "planar_state",
    "rack_mesh",
    "set_poses",
    "step_checked",
    "xy_to_cell",
]
