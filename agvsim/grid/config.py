"""Configuration of a grid world: fleet, episode, masks, reward and task stream."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from ..observation_local import valid_window
from ..reward import RewardConfig
from ..tasks import TaskConfig
from ..typed import check, setting


@dataclass(frozen=True)
class GridConfig:
    """Everything that defines a grid world except the layout; goes into every log and checkpoint."""

    n_agvs: int = setting(5, ge=1)
    """AGVs per environment (the paper trains with 5 and 10)."""
    max_steps: int = setting(50, ge=1)
    """Steps before an episode is truncated (the paper: 50)."""
    lifelong: bool = False
    """Keep AGVs working: a parked AGV takes the next task, and the stream refills the queue.
    Off (the paper's setting), an AGV that has parked with no task left is finished."""
    finished: Literal["park", "yield"] = "park"
    """What a finished AGV (episode mode) is: ``park`` (the paper) stays on its parking cell for
    good, a wall the planners route around, so 30 or more AGVs seal output points and pick cells;
    ``yield`` keeps it a movable agent that steps aside to a nearby free parking cell when a
    working AGV's way needs its cell (:mod:`agvsim.grid.yielding`). Failed AGVs stay obstacles."""
    action_masks: bool = True
    """Publish masks that remove moves into static obstacles, occupied cells and against one-way
    lanes. Off, every move is allowed and a refused move costs ``r_o``."""
    max_neighbours: int = setting(10, ge=1)
    """``info_s`` lists every other AGV up to this many; larger fleets list the k nearest."""
    obs: Literal["paper", "local"] = "paper"
    """What each AGV observes: the paper's state (coordinates, blocked flags, distances; its size
    depends on the fleet) or ``local``, an egocentric window of the layout, the other AGVs and
    the route, the same at any fleet size and layout (README "Fleet-scale observation")."""
    obs_window: int = setting(11, test=valid_window, says="an odd number of cells, at least 3")
    """Side of the ``local`` observation's square window around each AGV, in cells."""
    progress: Literal["euclidean", "path"] = "euclidean"
    """Distance behind ``r_g``: straight-line (the paper) or shortest path around shelves."""
    cell_size: float = setting(1.0, gt=0)
    """Metres per cell, for the estimated delivery time."""
    speed: float = setting(1.0, gt=0)
    """AGV speed in m/s (the paper: 1.0), for the estimated delivery time."""
    turn_time: float = setting(1.0, ge=0)
    """Seconds a quarter turn in place takes, for the estimated delivery time."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """Scales of the five reward terms."""
    tasks: TaskConfig = field(default_factory=TaskConfig)
    """Where tasks come from and how they are assigned."""

    def validate(self) -> None:
        """Raise :class:`~agvsim.typed.ConfigError` naming the first bad field (``tasks.n_tasks``...)."""
        check(self)
