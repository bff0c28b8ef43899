"""Online execution of the classical planners: actors that plan, replan and execute step by step.

The one-shot solvers of :mod:`agvsim.planners` answer a MAPF instance once; the actors here run
them over the world's task model, in episode and lifelong mode, through events (failures,
closed points, inserted tasks), as ``--policy`` names:

- :mod:`~agvsim.execution.actors`: ``pibt``, ``prioritised`` (windowed prioritised planning, the
  lifelong replanner), ``lacam`` and ``cbs``;
- :mod:`~agvsim.execution.adg`: ``adg-prioritised`` and ``adg-cbs``, complete plans executed
  through their action-dependency graph, robust to delays;
- :mod:`~agvsim.execution.base` (what every actor shares), :mod:`~agvsim.execution.replan`
  (planning the current legs) and :mod:`~agvsim.execution.graphs` (the plan graph with stopped
  AGVs blocked).

This package imports the solvers, never the other way. :mod:`agvsim.actors` imports it the first
time a ``--policy`` name is not registered; importing it registers every actor here.
"""

from __future__ import annotations

from .actors import PLANNER_ACTORS, CBSActor, LaCAMActor, PIBTActor, PrioritisedActor
from .adg import (
    ADG,
    ADG_ACTORS,
    ADGActor,
    ADGCBSActor,
    ADGExecution,
    ADGPrioritisedActor,
    Makespan,
    MakespanHook,
    build_adg,
    is_acyclic,
    makespan,
)
from .base import PlannerActor, PlanStats
from .graphs import BlockedGraph
from .replan import cbs_paths, holds, lacam_paths, plan_key, queue_goals, windowed_plan

__all__ = [
    "ADG",
    "ADG_ACTORS",
    "ADGActor",
    "ADGCBSActor",
    "ADGExecution",
    "ADGPrioritisedActor",
    "EXECUTION_ACTORS",
    "PLANNER_ACTORS",
    "BlockedGraph",
    "CBSActor",
    "LaCAMActor",
    "Makespan",
    "MakespanHook",
    "PIBTActor",
    "PlanStats",
    "PlannerActor",
    "PrioritisedActor",
    "build_adg",
    "cbs_paths",
    "holds",
    "lacam_paths",
    "is_acyclic",
    "makespan",
    "plan_key",
    "queue_goals",
    "register_actors",
    "windowed_plan",
]

EXECUTION_ACTORS = {**PLANNER_ACTORS, **ADG_ACTORS}
"""Every actor of this package by ``--policy`` name."""


def register_actors(register) -> None:
    """Register every actor of this package with ``register(name, factory)``
    (:func:`agvsim.actors.register_actor`)."""
    for name, cls in EXECUTION_ACTORS.items():
        register(name, cls)


def _register_with_actors() -> None:
    from ..actors import register_actor  # agvsim.actors imports this package when a name is unknown

    register_actors(register_actor)


_register_with_actors()
