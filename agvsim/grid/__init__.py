"""The batched multi-AGV grid world and its PettingZoo / Gymnasium adapters."""

from .config import GridConfig
from .core import GridCore, StepResult

__all__ = ["GridConfig", "GridCore", "StepResult"]
