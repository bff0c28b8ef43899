"""The planner actors ``--policy pibt``, ``prioritised``, ``lacam`` and ``cbs``: a move per AGV per world step.

- ``pibt``: one PIBT step per world step towards each AGV's current target (priorities as in
  PIBT: they grow while an AGV is away from its goal and drop back on arrival; the swap
  operation in episode mode only, see :class:`PIBTActor`). No plan to disagree with; fast for
  big fleets.
- ``prioritised``: windowed prioritised planning (space-time A* in priority order, conflicts
  resolved for ``window`` steps, longest path first, then the agent that failed first, then
  random orders until the time limit). It replans every ``replan_every`` steps, when an AGV's
  target changes (a leg ended, a task was inserted, a point closed or opened), when an AGV fails
  or finishes, when the I/O points change, and when the fleet is off its plan; if no order is
  found in time the step is a PIBT step, so the fleet never stalls on a planning failure. This
  is the one lifelong replanner of the project.
- ``lacam``: LaCAM to every AGV's current target, as ``cbs`` does below (same queueing, events
  and fallback), for dense fleets.
- ``cbs``: conflict-based search (optimal sum of costs) to every AGV's current target, replanned
  on the same events, for small fleets. CBS needs distinct goals, so of the AGVs heading for one
  cell (an output point) the nearest gets it and the others queue before it on their way
  (:func:`~agvsim.execution.replan.queue_goals`); when CBS cannot answer within its time limit,
  or queue cells still clash, the plan comes from windowed prioritised planning (and, failing
  that, a PIBT step).

Frozen AGVs are obstacles (failed ones; finished ones too unless ``GridConfig.finished`` is
``"yield"``): the planners search a graph without their cells
(:class:`~agvsim.execution.graphs.BlockedGraph`) and its distance fields route around them; an
AGV whose target they cut off waits (or is pushed aside) until the world gives it another. With
``finished="yield"`` a finished AGV is an agent like any other, heading for its target (its
parking cell, or the cell the world sends it to make way, :mod:`agvsim.grid.yielding`): PIBT
pushes it aside, the planners plan its moves.
"""

from __future__ import annotations

import numpy as np

from ..layout import Layout
from ..planners.graph import PlanGraph
from ..planners.paths import PlanError
from ..planners.pibt import PIBT
from .base import PlannerActor
from .replan import cbs_paths, holds, lacam_paths, path_at, plan_key, windowed_plan

__all__ = ["PLANNER_ACTORS", "CBSActor", "LaCAMActor", "PIBTActor", "PrioritisedActor"]


# ---------------------------------------------------------------------- PIBT
class PIBTActor(PlannerActor):
    """One PIBT step per world step towards every AGV's current target.

    Base priorities and tie-breaking come from the env's own generator (the seed rule). The swap
    operation (``swap``; default: in episode mode only) lets two AGVs pass in a one-lane aisle
    when one of them must stay at its goal, as AGVs parked for good do in episode mode. In
    lifelong mode no AGV keeps its goal (the world gives it the next leg on arrival), plain PIBT
    keeps its reachability guarantee (the agent of highest priority gets to its goal), and the
    swap operation does harm: with 50 AGVs on the paper warehouse over 5000 steps it locked the
    fleet up in two of three seeds (two-way traffic in a full one-lane corridor by an output
    point), while plain PIBT ran 12 of 12 seeds without a stretch of more than 17 steps without
    a delivery, at a higher throughput. With ``GridConfig.finished="yield"`` no AGV keeps its
    goal for good either (a finished AGV is pushed aside), so the swap is off there too: with 50
    AGVs on the paper warehouse it cut the sum of costs from 1.89 to 1.66 times the lower bound
    (development seed 1, 3 episodes; every task done either way).
    """

    name = "pibt"

    def _env_reset(self, view, rng):
        return self._pibt(view, rng)

    def _next_cells(self, e, view, graph, cells, goals):
        return _pibt_step(self._envs[e], graph, cells, goals)


def _pibt_step(pibt: PIBT, graph: PlanGraph, cells: list[int], goals: list[int]) -> list[int]:
    """A step of ``pibt`` on ``graph`` (blocked cells have only their wait, so their AGVs stay)."""
    pibt.graph = graph
    return pibt.step(cells, goals)


# ---------------------------------------------------------------------- prioritised
class _PlanState:
    """One env's plan: paths from the time they were planned, steps executed, what they answered."""

    def __init__(self, pibt: PIBT, rng: np.random.Generator):
        self.pibt, self.rng = pibt, rng
        self.paths: tuple[tuple[int, ...], ...] | list | None = None
        self.t = 0
        self.windowed = True  # the plan is conflict-free for a window only (replan when due)
        self.key: tuple | None = None  # (goals, phases, blocked cells, open points) the plan answers
        self.hold: list[bool] = []  # AGVs that stay at the end of their path


class PrioritisedActor(PlannerActor):
    """Windowed prioritised planning with replanning on events and a PIBT fallback (module docstring).

    Args:
        window: steps over which each plan is conflict-free.
        replan_every: steps executed from one plan before a full replan (at most ``window``).
        time_limit: seconds per replan, restarts included; then the step is a PIBT step.
    """

    name = "prioritised"

    def __init__(
        self,
        layout: Layout | None = None,
        config=None,
        window: int = 16,
        replan_every: int = 8,
        time_limit: float = 0.2,
        swap: bool | None = None,
    ):
        if not 1 <= replan_every <= window:
            raise PlanError(f"replan_every must be between 1 and window={window}, got {replan_every}")
        super().__init__(layout, config, swap)
        self.window, self.replan_every, self.time_limit = window, replan_every, time_limit

    def _env_reset(self, view, rng):
        return _PlanState(self._pibt(view, rng), rng)

    def _next_cells(self, e, view, graph, cells, goals):
        state: _PlanState = self._envs[e]
        state.hold = holds(view, e, cells, goals)
        key = plan_key(view, e, goals)
        if state.paths is not None:
            off = sum(path_at(p, state.t) != c for p, c in zip(state.paths, cells, strict=True))
            self.stats.off_plan += off
            due = state.windowed and state.t >= self.replan_every
            if off or due or key != state.key:
                state.paths = None
        if state.paths is None:
            self.stats.replans += 1
            state.paths, state.windowed = self._plan(state, graph, cells, goals)
            state.t, state.key = 0, key
        if state.paths is None:  # no plan in time: one PIBT step, and a new try next step
            self.stats.fallbacks += 1
            return _pibt_step(state.pibt, graph, cells, goals)
        state.t += 1
        return [path_at(p, state.t) for p in state.paths]

    def _plan(self, state: _PlanState, graph, cells, goals) -> tuple[tuple | list | None, bool]:
        """``(paths or None, whether they are conflict-free for a window only)``."""
        return windowed_plan(graph, cells, goals, self.window, self.time_limit, state.rng, state.hold), True


# ---------------------------------------------------------------------- CBS
class CBSActor(PrioritisedActor):
    """CBS to every AGV's current target (or queue cell), replanned on events; windowed prioritised
    planning when CBS has no answer within ``cbs_time_limit`` (see the module docstring). For
    small fleets: with 10 AGVs on the paper warehouse CBS answers about 90 % of the replans
    within 0.2 s, at about 10-17 ms of planning per step."""

    name = "cbs"

    def __init__(self, layout: Layout | None = None, config=None, cbs_time_limit: float = 0.2, **kw):
        super().__init__(layout, config, **kw)
        self.cbs_time_limit = cbs_time_limit

    def _plan(self, state, graph, cells, goals):
        paths = cbs_paths(graph, cells, goals, self.cbs_time_limit)
        if paths is not None:
            return paths, False  # complete: replanned on events only, never when due
        self.stats.fallback_plans += 1
        return super()._plan(state, graph, cells, goals)


# ---------------------------------------------------------------------- LaCAM
class LaCAMActor(PrioritisedActor):
    """LaCAM (:func:`~agvsim.planners.lacam.lacam`) to every AGV's current target (or queue cell),
    replanned on the same events as CBS; windowed prioritised planning when LaCAM has no answer
    within ``lacam_time_limit`` or its plan would move a failed AGV. A thin wrapper: the complete
    solver for dense fleets, at about PIBT's cost per plan."""

    name = "lacam"

    def __init__(self, layout: Layout | None = None, config=None, lacam_time_limit: float = 0.5, **kw):
        super().__init__(layout, config, **kw)
        self.lacam_time_limit = lacam_time_limit

    def _plan(self, state, graph, cells, goals):
        paths = lacam_paths(graph, cells, goals, self.lacam_time_limit, state.rng)
        if paths is not None:
            return paths, False  # complete: replanned on events only
        self.stats.fallback_plans += 1
        return super()._plan(state, graph, cells, goals)


PLANNER_ACTORS = {"pibt": PIBTActor, "prioritised": PrioritisedActor, "cbs": CBSActor, "lacam": LaCAMActor}
"""The planner actors by ``--policy`` name."""
