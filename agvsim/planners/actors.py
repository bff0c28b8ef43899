"""Every planner as an :class:`~agvsim.episode.Actor`: ``--policy pibt``, ``prioritised``, ``cbs``.

The planners of this package solve MAPF instances (start cells, goal sequences); an actor runs
one over the world's task model, step by step, in episode and lifelong mode. Each step it reads
the fleet view (cells, current targets, failed and finished AGVs, open I/O points) and returns a
move per AGV; the world still referees the moves with its traffic rule, so a plan that disagrees
with the world (a refused move, an event) is simply replanned from where the AGVs really are.

- ``pibt``: one PIBT step per world step towards each AGV's current target (priorities as in
  PIBT: they grow while an AGV is away from its goal and drop back on arrival; the swap
  operation in episode mode only, see :class:`PIBTActor`). No plan to disagree with; fast for
  big fleets.
- ``prioritised``: windowed prioritised planning (space-time A* in priority order, conflicts
  resolved for ``window`` steps, longest path first, then the agent that failed first, then
  random orders until the time limit). It replans every ``replan_every`` steps, when an AGV's
  target changes (a leg ended, a task was inserted, a point closed or opened), when an AGV fails
  or finishes, when the I/O points change, and when the fleet is off its plan; if no order is
  found in time the step is a PIBT step, so the fleet never stalls on a planning failure.
- ``cbs``: conflict-based search (optimal sum of costs) to every AGV's current target, replanned
  on the same events, for small fleets. CBS needs distinct goals, so of the AGVs heading for one
  cell (an output point) the nearest gets it and the others queue before it on their way
  (:func:`queue_goals`); when CBS cannot answer within its time limit, or queue cells still
  clash, the plan comes from windowed prioritised planning (and, failing that, a PIBT step).

Failed and finished AGVs are obstacles: the planners search a graph without their cells
(:class:`BlockedGraph`) and its distance fields route around them; an AGV whose target they cut
off waits (or is pushed aside) until the world gives it another. Each actor keeps ``stats``
(:class:`PlanStats`): planning time per step, replans, fallbacks, and moves the world did not
carry out as planned.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..grid.lifecycle import IDLE
from ..layout import UNREACHABLE, Layout
from ..layout.fields import DistanceFields, blocked_table
from .cbs import cbs
from .graph import PlanGraph, plan_graph
from .paths import PlanError
from .pibt import PIBT
from .prioritised import _plan_in_order, _untried, priority_order
from .spacetime import SearchTimeout

__all__ = ["CBSActor", "PIBTActor", "PlanStats", "PlannerActor", "PrioritisedActor", "register_planners"]


class BlockedGraph(PlanGraph):
    """A :class:`PlanGraph` in which the cells ``blocked`` (failed or finished AGVs) cannot be entered.

    A blocked cell keeps only its wait (its AGV stays), no other cell leads into it, and the
    distance fields route around it (``UNREACHABLE`` where it cuts a goal off). Built from the
    layout's shared graph by editing only the blocked cells and their neighbours.
    """

    def __init__(self, base: PlanGraph, blocked):
        layout = base.layout
        self.layout, self.n_cells, self.capacity = layout, base.n_cells, base.capacity
        blocked = sorted({int(b) for b in blocked})
        stop = set(blocked)
        succ = list(base.succ)
        width = layout.width
        for b in blocked:
            succ[b] = (b,)
            for c in (b - width, b + width, b - 1, b + 1):
                if 0 <= c < self.n_cells and c not in stop and b in succ[c]:
                    succ[c] = tuple(u for u in succ[c] if u not in stop)
        self.succ = succ
        self._fields = DistanceFields(
            blocked_table(layout.next_cell, blocked), layout.free_cells, eager=False
        )
        self._dist: OrderedDict[int, list[int]] = OrderedDict()

    def dist(self, goal: int) -> list[int]:
        cache = self._dist
        field = cache.get(goal)
        if field is None:
            row = self._fields.fields([self.layout.target_slot[int(goal)]])[0]
            field = cache[goal] = row.tolist()
            if len(cache) > self.capacity:
                cache.popitem(last=False)
        else:
            cache.move_to_end(goal)
        return field


@dataclass
class PlanStats:
    """What an actor's planning cost and how well the world followed it, over all envs since reset."""

    steps: int = 0
    """Env-steps planned (one per running env per world step)."""
    seconds: float = 0.0
    """Wall-clock seconds spent choosing moves (replans, fallbacks and PIBT steps)."""
    max_seconds: float = 0.0
    """The longest time one env-step took."""
    replans: int = 0
    """Plans computed (windowed prioritised, CBS)."""
    fallbacks: int = 0
    """Steps for which the planner found no plan in time and took a PIBT step instead."""
    fallback_plans: int = 0
    """CBS: plans that came from windowed prioritised planning (CBS had no answer in time, or
    queue cells clashed)."""
    off_plan: int = 0
    """AGVs found away from the cell the plan put them in (a move the world refused, an event)."""

    @property
    def ms_per_step(self) -> float:
        """Mean milliseconds of planning per env-step."""
        return 1000.0 * self.seconds / self.steps if self.steps else float("nan")

    def as_dict(self) -> dict[str, float]:
        out = {k: float(v) for k, v in vars(self).items()}
        out["ms_per_step"] = self.ms_per_step
        return out


class PlannerActor:
    """Shared machinery: per-env state, the blocked graphs, goals from the view, moves from cells.

    Built as every actor is (``factory(layout, config)``); both are only for the registry's
    signature, everything the planners need comes from the view at :meth:`reset` and
    :meth:`act`. ``swap`` chooses PIBT's swap operation (``None``: in episode mode only).
    Subclasses implement :meth:`_env_reset` (per-env state) and :meth:`_next_cells` (the next
    cell of every AGV of one env).
    """

    name = "planner"

    def __init__(self, layout: Layout | None = None, config=None, swap: bool | None = None):
        self.config, self.swap = config, swap
        self.stats = PlanStats()
        self._envs: list = []
        self._graphs: OrderedDict[bytes, PlanGraph] = OrderedDict()

    # ------------------------------------------------------------------ the Actor protocol
    def reset(self, view, rngs: list[np.random.Generator]) -> None:
        self.layout = view.layout
        self.base = plan_graph(view.layout)
        self.stats = PlanStats()
        self._graphs.clear()
        self._envs = [self._env_reset(view, rng) for rng in rngs]

    def act(self, obs: np.ndarray, mask: np.ndarray, view) -> np.ndarray:
        pos, target, frozen = view.pos, view.target, view.frozen
        moves = np.zeros(pos.shape, dtype=np.int64)  # Move.WAIT
        for e in range(view.n_envs):
            if frozen[e].all():
                continue  # every AGV finished or failed: nothing to plan
            begin = time.perf_counter()
            graph = self._graph(pos[e][frozen[e]])
            cells = pos[e].tolist()
            goals = _goals(graph, cells, target[e].tolist(), frozen[e].tolist())
            nxt = self._next_cells(e, view, graph, cells, goals)
            moves[e] = _moves(self.layout, pos[e], nxt)
            took = time.perf_counter() - begin
            self.stats.steps += 1
            self.stats.seconds += took
            self.stats.max_seconds = max(self.stats.max_seconds, took)
        return moves

    # ------------------------------------------------------------------ for subclasses
    def _env_reset(self, view, rng: np.random.Generator):
        raise NotImplementedError

    def _next_cells(self, e: int, view, graph: PlanGraph, cells: list[int], goals: list[int]) -> list[int]:
        raise NotImplementedError

    def _pibt(self, view, rng: np.random.Generator) -> PIBT:
        """A fleet under PIBT for one env: with the swap operation in episode mode, without in
        lifelong mode (unless ``swap`` says otherwise; see :class:`PIBTActor`)."""
        swap = not view.lifelong if self.swap is None else self.swap
        return PIBT(view.layout, view.n_agvs, rng, swap=swap)

    def _graph(self, blocked: np.ndarray) -> PlanGraph:
        """The layout's graph with ``blocked`` cells removed (cached for the few sets in use)."""
        if not len(blocked):
            return self.base
        key = np.sort(blocked).tobytes()
        graph = self._graphs.get(key)
        if graph is None:
            graph = self._graphs[key] = BlockedGraph(self.base, blocked)
            if len(self._graphs) > 16:
                self._graphs.popitem(last=False)
        else:
            self._graphs.move_to_end(key)
        return graph


def _goals(graph: PlanGraph, cells: list[int], targets: list[int], frozen: list[bool]) -> list[int]:
    """The cell each AGV heads for: its target, or its own cell (it waits there and may be pushed
    aside) when it is frozen or cut off from its target."""
    out = []
    for c, g, f in zip(cells, targets, frozen, strict=True):
        out.append(c if f or graph.dist(g)[c] >= UNREACHABLE else g)
    return out


def _moves(layout: Layout, pos: np.ndarray, nxt) -> np.ndarray:
    """The move that takes each AGV from ``pos`` to ``nxt`` (``WAIT`` to stay, or where none does)."""
    match = layout.next_cell[pos] == np.asarray(nxt, dtype=np.int64)[:, None]  # [N, 5]; column 0 is WAIT
    return match.argmax(axis=1)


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
    a delivery, at a higher throughput.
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
        self.paths: list[tuple[int, ...]] | None = None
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
            off = sum(_at(p, state.t) != c for p, c in zip(state.paths, cells, strict=True))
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
        return [_at(p, state.t) for p in state.paths]

    def _plan(self, state: _PlanState, graph, cells, goals) -> tuple[list[tuple[int, ...]] | None, bool]:
        """``(paths or None, whether they are conflict-free for a window only)``."""
        return windowed_plan(graph, cells, goals, self.window, self.time_limit, state.rng, state.hold), True


def windowed_plan(
    graph: PlanGraph,
    cells: list[int],
    goals: list[int],
    window: int,
    time_limit: float,
    rng: np.random.Generator,
    hold: list[bool] | None = None,
) -> list[tuple[int, ...]] | None:
    """Paths from ``cells`` to ``goals`` on ``graph``, conflict-free for ``window`` steps, or None.

    Priority orders: longest shortest path first, then the order with the agent that failed
    moved to the front, then random orders, until ``time_limit`` passes. (``prioritised_plan``
    does the same on the layout's own graph; here the graph has the failed and finished AGVs
    blocked, and an agent whose ``hold`` is false reserves its goal only up to its arrival: the
    world gives it its next leg there, and the actor replans before it moves again. Holding
    every goal for the rest of the window, as one-shot planning must, makes the AGVs queueing for
    an output point wait until the one before them has left the window.)
    """
    deadline = time.perf_counter() + time_limit
    seqs = [[g] for g in goals]
    order = priority_order(graph, cells, seqs, "distance", rng)
    tried: set[tuple[int, ...]] = set()
    while True:
        tried.add(tuple(order))
        try:
            paths, failed = _plan_in_order(graph, cells, seqs, order, window, deadline, hold)
        except SearchTimeout:
            return None
        if paths is not None:
            return [tuple(p) for p in paths]
        if time.perf_counter() >= deadline:
            return None
        first = [failed, *(i for i in order if i != failed)]
        order = first if tuple(first) not in tried else _untried(rng, len(cells), tried)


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


def holds(view, e: int, cells: list[int], goals: list[int]) -> list[bool]:
    """The AGVs of env ``e`` that stay where their plan ends: idle, waiting for a point, or cut off.
    The others get their next leg on arrival, which replans before they move again."""
    phase, io_wait = view.phase[e], view.io_wait[e]
    return [g == c or p == IDLE or w for g, c, p, w in zip(goals, cells, phase, io_wait, strict=True)]


def plan_key(view, e: int, goals: list[int]) -> tuple:
    """What a plan of env ``e`` answers: goals, phases, I/O waits, open points and frozen cells; a plan
    whose key differs from the view's is out of date."""
    key = (tuple(goals), view.phase[e].tobytes(), view.io_wait[e].tobytes(), view.io_open[e].tobytes())
    return key + (tuple(view.pos[e][view.frozen[e]].tolist()),)


def cbs_paths(graph: PlanGraph, cells: list[int], goals: list[int], time_limit: float) -> list | None:
    """A complete CBS plan from ``cells`` to ``goals`` (queued with :func:`queue_goals`), or None
    when CBS has no answer in ``time_limit`` or the instance is refused (queue cells clash).

    CBS searches the layout's own graph: the AGVs blocked in ``graph`` take part, staying put
    (a plan that moves one is refused too)."""
    blocked = {c for c in cells if graph.succ[c] == (c,)}
    try:
        seqs = [[g] for g in queue_goals(graph, cells, goals)]
        result = cbs(graph.layout, cells, seqs, time_limit=time_limit)
    except PlanError:  # e.g. two AGVs heading for the same output point
        return None
    if not result.solved:
        return None
    paths = list(result.paths)
    if any(len(p) != 1 for p, c in zip(paths, cells, strict=True) if c in blocked):
        return None
    return paths


def queue_goals(graph: PlanGraph, cells: list[int], goals: list[int]) -> list[int]:
    """Distinct goals for one-shot planners: of the AGVs heading for one cell (an output point),
    the nearest keeps it and the ``r``-th next one queues ``r`` moves before it, on its own
    shortest path (or waits where it is when already that close). Queue cells may still clash;
    the planner then refuses the instance."""
    out = list(goals)
    heading: dict[int, list[int]] = {}
    for i, (c, g) in enumerate(zip(cells, goals, strict=True)):
        if g != c:
            heading.setdefault(g, []).append(i)
    for g, agents in heading.items():
        if len(agents) < 2:
            continue
        field = graph.dist(g)
        for rank, i in enumerate(sorted(agents, key=lambda i: (field[cells[i]], i))[1:], start=1):
            here = cells[i]
            while field[here] > rank:  # walk the shortest path until ``rank`` moves are left
                here = min(graph.succ[here], key=field.__getitem__)
            out[i] = here
    return out


def _at(path, t: int) -> int:
    return path[t] if t < len(path) else path[-1]


# ---------------------------------------------------------------------- registry
PLANNER_ACTORS = {"pibt": PIBTActor, "prioritised": PrioritisedActor, "cbs": CBSActor}
"""The planner actors by ``--policy`` name."""


def register_planners(register) -> None:
    """Register every planner actor with ``register(name, factory)`` (:func:`agvsim.actors.register_actor`)."""
    for name, cls in PLANNER_ACTORS.items():
        register(name, cls)


def _register_with_actors() -> None:
    from ..actors import register_actor  # agvsim.actors loads this package when a name is unknown

    register_planners(register_actor)
    from .adg import register_adg  # built on the actors above, so imported once they exist

    register_adg(register_actor)


_register_with_actors()
