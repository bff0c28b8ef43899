"""The batched multi-AGV grid world and its PettingZoo / Gymnasium adapters."""

from .config import GridConfig
from .core import GridCore, StepResult
from .gym_env import GridWarehouseEnv
from .pettingzoo_env import GridParallelEnv, make_config, parallel_env

__all__ = [
    "GridConfig",
    "GridCore",
    "GridParallelEnv",
    "GridWarehouseEnv",
    "StepResult",
    "make_config",
    "parallel_env",
]
