"""Configuration of a grid world: fleet, episode, masks, reward and task stream."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from ..reward import RewardConfig
from ..tasks import TaskConfig


@dataclass(frozen=True)
class GridConfig:
    """Everything that defines a grid world except the layout; goes into every log and checkpoint."""

    n_agvs: int = 5
    """AGVs per environment (the paper trains with 5 and 10)."""
    max_steps: int = 50
    """Steps before an episode is truncated (the paper: 50)."""
    lifelong: bool = False
    """Keep AGVs working: a parked AGV takes the next task, and the stream refills the queue.
    Off (the paper's setting), an AGV that has parked with no task left is finished."""
    action_masks: bool = True
    """Publish masks that remove moves into static obstacles, occupied cells and against one-way
    lanes. Off, every move is allowed and a refused move costs ``r_o``."""
    max_neighbours: int = 10
    """``info_s`` lists every other AGV up to this many; larger fleets list the k nearest."""
    progress: Literal["euclidean", "path"] = "euclidean"
    """Distance behind ``r_g``: straight-line (the paper) or shortest path around shelves."""
    cell_size: float = 1.0
    """Metres per cell, for the estimated delivery time."""
    speed: float = 1.0
    """AGV speed in m/s (the paper: 1.0), for the estimated delivery time."""
    turn_time: float = 1.0
    """Seconds a quarter turn in place takes, for the estimated delivery time."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """Scales of the five reward terms."""
    tasks: TaskConfig = field(default_factory=TaskConfig)
    """Where tasks come from and how they are assigned."""

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad field."""
        checks = {
            "n_agvs": self.n_agvs >= 1,
            "max_steps": self.max_steps >= 1,
            "max_neighbours": self.max_neighbours >= 1,
            "cell_size": self.cell_size > 0,
            "speed": self.speed > 0,
            "turn_time": self.turn_time >= 0,
            "progress": self.progress in ("euclidean", "path"),
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"grid config field '{name}' is invalid: {getattr(self, name)!r}")
        self.tasks.validate()
