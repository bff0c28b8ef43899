"""Executing planner plans through an action-dependency graph (Hönig et al., 2019), robust to delays.

A plan says where every AGV is at every time step, but real moves do not keep time: a turn takes
longer than a straight move, an AGV brakes for noise, one breaks down for a moment. Played back
step by step, a delayed plan collides. The *action-dependency graph* (ADG) keeps only what makes
the plan safe, the order in which AGVs pass through each cell:

- each AGV's plan compressed to its *actions*, the moves between distinct cells (action ``k``
  enters ``cells[i][k]``; waits disappear, they only served to keep the order);
- *type-1* dependencies: an AGV's actions in plan order;
- *type-2* dependencies: when AGV ``j`` enters cell ``c`` after AGV ``i`` was planned in ``c``,
  ``j``'s action entering ``c`` waits until ``i``'s action leaving ``c`` has *completed* (``i``
  stands in its next cell, at rest). Only the nearest earlier visit of each cell is kept (the
  transitive reduction along that cell's visits); ``reduce=False`` keeps every such pair. An agent
  that *leaves* its last cell after the plan (it gets its next leg there) may have later visitors:
  they wait for an action the plan does not hold (action ``len(cells[i])``), that is for the
  replan its arrival brings.

An AGV starts an action only when all its dependencies are met, so however the moves are delayed,
no AGV ever enters a cell another still occupies or is leaving, and the fleet passes every cell
in the planned order. If the ADG is acyclic it cannot deadlock: some action on a longest chain can
always go. A conflict-free plan gives an acyclic ADG unless AGVs *rotate* (three or more move
around a cycle of cells in one step, each following the next), which the planners allow and which
no asynchronous fleet can carry out; :func:`is_acyclic` finds those, and :class:`ADGActor` then
plans again.

:class:`ADGActor` (``--policy adg-prioritised``, ``adg-cbs``) plans the fleet's current legs with
complete one-shot plans (every AGV holds its goal: prioritised planning without a window, or CBS
with prioritised planning when CBS has no answer), then at every step gives each ready AGV its
next action once its dependencies are met, else ``WAIT``. Progress is read from the cells the AGVs
have actually reached (and ``view.ready`` where the world has it: an AGV whose move has not ended
has not completed it), so delays only postpone the actions that depend on them. When the plan is
exhausted or out of date (a leg ended and the world gave a new target, a task was inserted, a
point closed, an AGV failed) it replans at once, without waiting for the moves under way
(:class:`InFlight`): out of step, at most one AGV is ready at a time, so waiting for all of them
would never replan. An AGV still moving is planned from the cell it is heading to, and its plan
starts with that move, so the graph still orders every later visit of the cell it leaves after
its arrival. :class:`Makespan` (from :meth:`ADGActor.makespan`, or per episode from
:class:`MakespanHook`) says what the delays cost: the planned makespan of the progress made
beside the executed one, in steps and, where the world has a clock, simulated seconds. In a world
that counts each AGV's decisions (the asynchronous ones), a hold spends none and an action the
plan steps it spans (:meth:`ADGExecution.spent`), so delays cost time, not plan steps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..episode import FleetView, Hook
from ..planners.paths import PlanError
from ..worlds import simulated_seconds
from .base import PlannerActor
from .replan import cbs_paths, holds, plan_key, windowed_plan

__all__ = [
    "ADG",
    "ADG_ACTORS",
    "ADGActor",
    "ADGCBSActor",
    "ADGExecution",
    "ADGPrioritisedActor",
    "InFlight",
    "Makespan",
    "MakespanHook",
    "build_adg",
    "is_acyclic",
    "makespan",
    "plan_spent",
]


# ---------------------------------------------------------------------- the graph
@dataclass(frozen=True, eq=False)
class ADG:
    """The action-dependency graph of one plan (see the module docstring).

    Action ``k >= 1`` of agent ``i`` moves it from ``cells[i][k - 1]`` into ``cells[i][k]``, ending
    at planned time ``times[i][k]``; ``cells[i][0]`` is its start (``times[i][0] == 0``).
    """

    cells: tuple[tuple[int, ...], ...]
    """Per agent: the distinct cells its plan visits in order (a cell visited twice appears twice)."""
    times: tuple[tuple[int, ...], ...]
    """Per agent: the planned time step at which it arrives in each of ``cells``."""
    edges: np.ndarray
    """``[E, 4]`` int64 rows ``(j, m, i, k)``: agent ``i``'s action ``k`` waits for agent ``j``'s
    action ``m`` (type-2 dependencies; type-1 ones are implied by action order). ``m ==
    len(cells[j])``: for ``j`` to leave its last cell, after a replan."""
    needs: tuple[tuple[tuple[tuple[int, int], ...], ...], ...]
    """``needs[i][k]``: the ``(j, m)`` pairs action ``k`` of agent ``i`` waits for (``needs[i][0]`` empty)."""

    @property
    def n_agents(self) -> int:
        return len(self.cells)

    @property
    def n_actions(self) -> int:
        return sum(len(c) - 1 for c in self.cells)

    @property
    def makespan(self) -> int:
        """Planned time step at which the last agent ends its last action."""
        return max((t[-1] for t in self.times), default=0)


def build_adg(
    paths: Sequence[Sequence[int]], reduce: bool = True, leaves: Sequence[bool] | None = None
) -> ADG:
    """The ADG of ``paths`` (a cell per time step per agent, waits included; agents stay at their last cell).

    ``leaves[i]``: agent ``i`` leaves its last cell once there (the planner reserved it only up to
    its arrival), so later visits of that cell wait for the replan (module docstring).
    Raises :class:`~agvsim.planners.paths.PlanError` naming the agents, cell and time where the plan
    puts two agents in one cell (a vertex conflict, or an agent entering a cell another holds for
    good), which no execution order can fix. Swaps and rotations give cycles (:func:`is_acyclic`).
    """
    cells: list[tuple[int, ...]] = []
    times: list[tuple[int, ...]] = []
    for i, path in enumerate(paths):
        if len(path) == 0:
            raise PlanError(f"agent {i} has an empty path")
        cs, ts = [int(path[0])], [0]
        for t in range(1, len(path)):
            c = int(path[t])
            if c != cs[-1]:
                cs.append(c)
                ts.append(t)
        cells.append(tuple(cs))
        times.append(tuple(ts))
    visits: dict[int, list[tuple[int, int, int]]] = {}  # cell -> (arrival time, agent, action)
    for i, cs in enumerate(cells):
        for k, c in enumerate(cs):
            visits.setdefault(c, []).append((times[i][k], i, k))
    needs: list[list[list[tuple[int, int]]]] = [[[] for _ in cs] for cs in cells]
    for c, vs in visits.items():
        vs.sort()
        for v in range(1, len(vs)):
            t, j, k = vs[v]
            earlier = [vs[v - 1]] if reduce else vs[:v]
            for ti, i, ki in earlier:
                if i == j:
                    continue  # its own earlier visit: ordered by its own actions
                last = ki + 1 == len(cells[i])
                if ti == t or (last and not (leaves and leaves[i])) or (not last and times[i][ki + 1] > t):
                    raise PlanError(f"agents {i} and {j} are both planned in cell {c} at time {t}")
                needs[j][k].append((i, ki + 1))
    edges = [(j, m, i, k) for i, per in enumerate(needs) for k, ns in enumerate(per) for j, m in ns]
    return ADG(
        cells=tuple(cells),
        times=tuple(times),
        edges=np.array(edges, dtype=np.int64).reshape(-1, 4),
        needs=tuple(tuple(tuple(ns) for ns in per) for per in needs),
    )


def is_acyclic(adg: ADG) -> bool:
    """Whether every action of ``adg`` can run (no cycle of dependencies: a swap or a rotation)."""
    offset = np.cumsum([0] + [len(c) for c in adg.cells])
    n_nodes = int(offset[-1])
    succ: list[list[int]] = [[] for _ in range(n_nodes)]
    indegree = [0] * n_nodes
    for i, cs in enumerate(adg.cells):
        for k in range(1, len(cs)):
            succ[offset[i] + k - 1].append(int(offset[i] + k))
            indegree[offset[i] + k] += 1
    for j, m, i, k in adg.edges.tolist():
        if m == len(adg.cells[j]):
            continue  # waits for a replan, which comes once ``j`` has arrived (no cycle through it)
        succ[offset[j] + m].append(int(offset[i] + k))
        indegree[offset[i] + k] += 1
    ready = [v for v in range(n_nodes) if indegree[v] == 0]
    seen = 0
    while ready:
        v = ready.pop()
        seen += 1
        for w in succ[v]:
            indegree[w] -= 1
            if indegree[w] == 0:
                ready.append(w)
    return seen == n_nodes


# ---------------------------------------------------------------------- execution
class ADGExecution:
    """One plan being carried out: which actions each agent has completed, and what it may do next.

    Args:
        adg: the plan's graph.
        start: the time (world step) the plan starts from.
    """

    def __init__(self, adg: ADG, start: int = 0):
        self.adg, self.start = adg, int(start)
        n = adg.n_agents
        self.reached = [0] * n
        """Index in ``adg.cells[i]`` of the last plan cell agent ``i`` was seen in."""
        self.completed = [0] * n
        """Actions of agent ``i`` completed (it reached the cell and its move ended)."""
        self.done_at: list[list[int]] = [[self.start] for _ in range(n)]
        """``done_at[i][k]``: the step at which agent ``i``'s action ``k`` was seen completed."""

    def observe(self, cells: Sequence[int], ready: Sequence[bool], now: int) -> bool:
        """Advance every agent to the plan cell it stands in; False if one is off its plan.

        An agent not ``ready`` (its move has not ended) has not completed the action it is on,
        even where its centre is already in the next cell.
        """
        on_plan = True
        for i, (c, r) in enumerate(zip(cells, ready, strict=True)):
            seq, k = self.adg.cells[i], self.reached[i]
            if k + 1 < len(seq) and c == seq[k + 1]:
                self.reached[i] = k = k + 1
            elif c != seq[k]:
                on_plan = False
                continue
            if r and self.completed[i] < k:
                self.completed[i] = k
                self.done_at[i].append(int(now))
        return on_plan

    def allowed(self, i: int) -> bool:
        """Whether agent ``i`` may start its next action: it has one, and what it waits for is done."""
        k = self.completed[i] + 1
        if k >= len(self.adg.cells[i]):
            return False
        return all(self.completed[j] >= m for j, m in self.adg.needs[i][k])

    def next_cells(self, ready: Sequence[bool]) -> list[int]:
        """The cell each agent should head for now: its next plan cell where it is ready and allowed,
        else the cell it completed last (a ``WAIT``)."""
        out = []
        for i, r in enumerate(ready):
            k = self.completed[i] + (1 if r and self.allowed(i) else 0)
            out.append(self.adg.cells[i][k])
        return out

    def spent(self, ready: Sequence[bool], live: Sequence[bool] | None = None) -> list[int]:
        """The decisions each agent's action from :meth:`next_cells` spends: the plan steps it uses.

        Starting action ``k`` spends the steps it spans in the plan (``times[k] - times[k - 1]``:
        its move and the planned waits before it); an agent with nothing left in the plan waits a
        step and spends one, as in the grid; a *hold* (its next action waits for another agent's)
        spends nothing: the executor waits there, not the actor, and an asynchronous world that
        charged it would end the episode after fewer plan steps than the grid runs (a turn takes
        longer than a straight move, so out of step the fleet holds far more often than it
        waits in the plan). Only a hold for agents that can still act is free: one that waits for
        an agent not ``live`` (finished, failed or out of decisions: it will not move again in the
        episode) spends one, so the episode still ends. Agents not ``ready`` spend nothing (their
        move goes on).
        """
        out = []
        for i, r in enumerate(ready):
            k, times = self.completed[i] + 1, self.adg.times[i]
            if not r:
                out.append(0)
            elif k >= len(times):
                out.append(1)
            elif self.allowed(i):
                out.append(times[k] - times[k - 1])
            else:
                waits_on = [j for j, m in self.adg.needs[i][k] if self.completed[j] < m]
                out.append(0 if live is None or all(live[j] for j in waits_on) else 1)
        return out

    def through(self, ready: Sequence[bool]) -> bool:
        """A ``ready`` agent that had actions in the plan has completed them all: it would wait for
        the rest of the fleet to end theirs, so the plan is worth making again."""
        return any(
            r and k == len(c) - 1 > 0 for r, k, c in zip(ready, self.completed, self.adg.cells, strict=True)
        )

    @property
    def exhausted(self) -> bool:
        """Every agent has completed its whole plan."""
        return all(k == len(c) - 1 for k, c in zip(self.completed, self.adg.cells, strict=True))

    def progress(self) -> tuple[int, int, int]:
        """``(planned, executed, end)``: the planned makespan of the actions completed so far (the
        latest planned end among them), the steps they took, and the step the last one completed."""
        planned = max(t[k] for t, k in zip(self.adg.times, self.completed, strict=True))
        end = max(d[-1] for d in self.done_at)
        return planned, end - self.start, end


class InFlight:
    """The move each AGV of each env is carrying out: the cell it left and the cell it heads for.

    A world with ``ready`` (asynchronous grid and physics) ignores the actions of AGVs whose
    move has not ended, so a plan made while some AGVs move must start them where their move
    ends and still keep the cell they leave until they arrive (:meth:`plan_from`, :meth:`paths`).
    """

    def __init__(self, pos: np.ndarray):
        self.src = np.array(pos, dtype=np.int64)
        """``[n_envs, n_agvs]``: the cell each AGV's last move left."""
        self.dst = np.array(pos, dtype=np.int64)
        """``[n_envs, n_agvs]``: the cell its last move heads for (its own cell for a ``WAIT``)."""

    def started(self, layout, view, moves: np.ndarray) -> None:
        """Record ``moves`` (one world step's actions) for the AGVs that were ready to take them."""
        pos, ready = view.pos, _ready_mask(view)
        self.src = np.where(ready, pos, self.src)
        self.dst = np.where(ready, layout.next_cell[pos, moves], self.dst)

    def plan_from(self, e: int, cells: Sequence[int], ready: Sequence[bool]) -> list[int]:
        """Where env ``e``'s plan starts each AGV: its cell when ready, else where its move ends."""
        return [c if r else int(d) for c, r, d in zip(cells, ready, self.dst[e].tolist(), strict=True)]

    def paths(self, e: int, ready: Sequence[bool], planned: Sequence[Sequence[int]]) -> list[list[int]]:
        """``planned`` (paths from :meth:`plan_from`) with each moving AGV's move in front (one step
        from the cell it leaves), and a one-step wait in front of the others; as they are when no
        AGV moves."""
        if all(ready):
            return [list(p) for p in planned]
        return [
            [int(p[0]) if r else int(s), *p]
            for p, r, s in zip(planned, ready, self.src[e].tolist(), strict=True)
        ]


# ---------------------------------------------------------------------- what delays cost
@dataclass(frozen=True)
class Makespan:
    """Planned against executed makespan, summed over the plans of an episode."""

    planned: int
    """Steps the plans gave for the progress the fleet made."""
    executed: int
    """World steps that progress took."""
    seconds: float | None = None
    """Simulated seconds it took (worlds with a clock), else None."""
    plans: int = 0
    """Plans executed (one per replan)."""

    @property
    def ratio(self) -> float:
        """Executed over planned steps (1: on time; NaN when nothing was planned)."""
        return self.executed / self.planned if self.planned else math.nan

    def as_dict(self) -> dict[str, float]:
        seconds = math.nan if self.seconds is None else self.seconds
        return {
            "planned_makespan": float(self.planned),
            "executed_makespan": float(self.executed),
            "executed_seconds": float(seconds),
            "makespan_ratio": self.ratio,
            "plans": float(self.plans),
        }

    def summary(self) -> str:
        secs = "" if self.seconds is None else f" ({self.seconds:.1f} s simulated)"
        return (
            f"makespan planned {self.planned} steps, executed {self.executed} steps{secs}: "
            f"ratio {self.ratio:.3f} over {self.plans} plans"
        )


def makespan(runs: Sequence[ADGExecution], times: dict[int, float] | None = None) -> Makespan:
    """What delays cost over ``runs`` (the plans of one episode, in order).

    For each plan: the planned makespan of the actions it completed against the steps from its
    start to the last of them; with ``times`` (step -> simulated seconds, e.g. from
    :class:`MakespanHook`) also the seconds that took.
    """
    planned = executed = 0
    seconds = 0.0 if times is not None else None
    for run in runs:
        p, x, end = run.progress()
        planned, executed = planned + p, executed + x
        if seconds is not None and x:
            seconds += times[end] - times[run.start]
    return Makespan(planned, executed, seconds, len(runs))


class MakespanHook(Hook):
    """Tracks an :class:`ADGActor`'s progress after every step and stores each episode's
    :class:`Makespan` in ``results[episode]`` (simulated seconds where the world has a clock)."""

    def __init__(self, actor: ADGActor):
        self.actor = actor
        self.results: dict[int, Makespan] = {}

    def on_reset(self, world, episodes):
        self._times = self._clock(world, [{} for _ in range(world.n_envs)])

    def on_step(self, world, actions, result, running):
        self.actor.track(FleetView(world))
        self._clock(world, self._times)

    def on_end(self, world, env, episode, metrics):
        times = self._times[env] if self._times is not None else None
        self.results[episode] = self.actor.makespan(env, times)

    @staticmethod
    def _clock(world, times):
        now = simulated_seconds(world)
        if now is None or times is None:
            return None
        for e, (t, s) in enumerate(zip(world.t.tolist(), now.tolist(), strict=True)):
            times[e][int(t)] = float(s)
        return times


# ---------------------------------------------------------------------- the actor
class _ADGState:
    """One env's execution: the current plan, what it answers, and the plans before it."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.run: ADGExecution | None = None
        self.key: tuple | None = None
        self.runs: list[ADGExecution] = []


class ADGActor(PlannerActor):
    """Complete plans of the current legs, executed through their ADG (see the module docstring).

    Args:
        planner: ``prioritised`` (space-time A* in priority order, every goal held, restarts until
            ``time_limit``) or ``cbs`` (CBS within ``cbs_time_limit``, else prioritised).
        time_limit: seconds for a prioritised plan.
        cbs_time_limit: seconds for CBS.

    ``stats`` counts replans, ``fallback_plans`` (CBS without an answer), ``fallbacks`` (steps on
    which no usable plan was found: every AGV waits and the actor tries again) and ``off_plan``.
    """

    name = "adg"
    planner = "prioritised"

    def __init__(
        self,
        layout=None,
        config=None,
        planner: str | None = None,
        time_limit: float = 0.2,
        cbs_time_limit: float = 0.2,
    ):
        super().__init__(layout, config)
        self.planner = planner or self.planner
        if self.planner not in ("prioritised", "cbs"):
            raise PlanError(f"ADG planner {self.planner!r}: expected 'prioritised' or 'cbs'")
        self.time_limit, self.cbs_time_limit = time_limit, cbs_time_limit

    def reset(self, view, rngs):
        super().reset(view, rngs)
        self._moves = InFlight(view.pos)
        self.spent: np.ndarray | None = None
        """Decisions the last moves spend (:meth:`ADGExecution.spent`: holds spend none)."""

    def act(self, obs, mask, view):
        moves = super().act(obs, mask, view)
        self._moves.started(self.layout, view, moves)
        self.spent = plan_spent([state.run for state in self._envs], view)
        return moves

    def _env_reset(self, view, rng):
        return _ADGState(rng)

    def _next_cells(self, e, view, graph, cells, goals):
        state: _ADGState = self._envs[e]
        ready = _ready(view, e)
        key = plan_key(view, e, goals)
        run = state.run
        if run is not None:
            if not run.observe(cells, ready, int(view.t[e])):
                self.stats.off_plan += 1
                state.key = None
            if run.exhausted or key != state.key:
                state.runs.append(run)
                state.run = run = None
        if run is None:
            state.run = run = self._plan(e, view, graph, cells, goals, ready)
            if run is None:  # no usable plan: everyone waits, and a new try next step
                self.stats.fallbacks += 1
                return list(cells)
            state.key = key
        return run.next_cells(ready)

    def _plan(self, e: int, view, graph, cells, goals, ready) -> ADGExecution | None:
        """A complete plan of the current legs from ``cells`` and its execution, or None (no plan in
        time, two AGVs in one cell, or its ADG has a cycle). AGVs not ``ready`` are planned from
        where their move ends, with that move in front (:class:`InFlight`).

        Prioritised plans reserve the goal of an AGV that gets a next leg there only up to its
        arrival (:func:`~agvsim.execution.replan.holds`), as the lifelong actors do: holding every
        goal for good often leaves no priority order (an AGV parked on a pick cell in a one-lane
        aisle); AGVs planned through such a goal wait for the replan its arrival brings."""
        state: _ADGState = self._envs[e]
        self.stats.replans += 1
        here = cells
        cells = self._moves.plan_from(e, here, ready)
        if len(set(cells)) < len(cells):
            return None  # a world that put two AGVs in one cell: no plan can start there
        goals = [c if g == h else g for g, h, c in zip(goals, here, cells, strict=True)]
        paths = None
        if self.planner == "cbs":
            paths = cbs_paths(graph, cells, goals, self.cbs_time_limit)
            if paths is None:
                self.stats.fallback_plans += 1
        leaves = None
        if paths is None:
            hold = holds(view, e, cells, goals)
            paths = windowed_plan(graph, cells, goals, None, self.time_limit, state.rng, hold)
            leaves = [not h for h in hold]
        if paths is None:
            return None
        adg = build_adg(self._moves.paths(e, ready, paths), leaves=leaves)
        return ADGExecution(adg, int(view.t[e])) if is_acyclic(adg) else None

    # ------------------------------------------------------------------ reports
    def track(self, view) -> None:
        """Bring every env's progress up to date with ``view`` (after a step; grants nothing)."""
        for e, state in enumerate(self._envs):
            if state.run is not None:
                state.run.observe(view.pos[e].tolist(), _ready(view, e), int(view.t[e]))

    def makespan(self, env: int = 0, times: dict[int, float] | None = None) -> Makespan:
        """What delays cost env ``env`` since reset (:func:`makespan` over its plans)."""
        state: _ADGState = self._envs[env]
        return makespan(state.runs + ([state.run] if state.run is not None else []), times)


def plan_spent(runs: Sequence[ADGExecution | None], view: FleetView) -> np.ndarray | None:
    """``[n_envs, n_agvs]`` decisions the actions just chosen from ``runs`` (one per env; None: no
    plan, every AGV waits a step) spend (:meth:`ADGExecution.spent`): what an execution layer hands
    a world that counts decisions (:func:`agvsim.worlds.step_world`) as its ``spent``; None in a
    world that does not count them."""
    left = view.decisions_left
    if left is None:
        return None
    ready, live = _ready_mask(view), (left > 0) & ~np.asarray(view.frozen, dtype=bool)
    out = np.ones(ready.shape, dtype=np.int64)
    for e, run in enumerate(runs):
        if run is not None:
            out[e] = run.spent(ready[e].tolist(), live[e].tolist())
    return out


def _ready(view, e: int) -> list[bool]:
    """Env ``e``'s AGVs whose move has ended (all of them in worlds without ``ready``)."""
    return _ready_mask(view)[e].tolist()


def _ready_mask(view) -> np.ndarray:
    """``[n_envs, n_agvs]``: the AGVs whose move has ended (all of them in worlds without ``ready``)."""
    ready = getattr(view, "ready", None)
    return np.ones(view.pos.shape, dtype=bool) if ready is None else np.asarray(ready, dtype=bool)


class ADGPrioritisedActor(ADGActor):
    """``adg-prioritised``: prioritised plans executed through their ADG."""

    name = "adg-prioritised"
    planner = "prioritised"


class ADGCBSActor(ADGActor):
    """``adg-cbs``: CBS plans (prioritised where CBS has no answer) executed through their ADG."""

    name = "adg-cbs"
    planner = "cbs"


ADG_ACTORS = {"adg-prioritised": ADGPrioritisedActor, "adg-cbs": ADGCBSActor}
"""The ADG actors by ``--policy`` name."""
