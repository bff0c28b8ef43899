"""Any actor executed through an action-dependency graph: short plans rolled out in the grid model.

A grid-trained policy (or shortest-path, or PIBT) chooses one move per AGV per step and assumes
every AGV moves at once. Out of step (the asynchronous grid, asynchronous physics) its moves
race each other and fleets stall. :class:`RolledADG` (``--execution adg``) keeps the actor's
choices and only fixes their *order*:

1. **Roll.** From the cells the fleet holds now (an AGV whose move has not ended counts as
   standing in the cell it is heading to, and still holding the cell it leaves), a scratch
   lock-step :class:`~agvsim.grid.GridCore` with the world's targets, phases and I/O state is
   stepped ``window`` times with the wrapped actor (its own instance per env). The grid
   referees every step, so the rolled cells have no shared cell and no swap; rotations (three
   or more AGVs following round a cycle in one step), which no asynchronous fleet can carry
   out, are undone (those AGVs wait). A learned actor is rolled behind the PIBT collision
   shield (:mod:`agvsim.execution.shield`) in its lock-step form, so its plan is the
   conflict-free resolution of its own preferences. Legs do not advance in the model: an AGV
   that reaches its target keeps it (the world's new leg brings a replan).
2. **Execute.** The cells per AGV per step are compressed to the plan's action-dependency graph
   (:func:`~agvsim.execution.adg.build_adg`, the one ADG of the project) and carried out by
   :class:`~agvsim.execution.adg.ADGExecution`: an AGV enters a cell only after the AGVs
   planned through it earlier have left it. The graph of a plan without rotations is acyclic,
   so asynchronous execution cannot deadlock on it, whatever the actor.
3. **Replan** when the window is used up, when an AGV has carried out its part of the plan (it
   would wait for the rest of the fleet), when the fleet is off its plan, when a delay makes it
   stale (``stale`` times its planned makespan has passed), or when an event changes what it
   answers (a leg ends, a task is inserted, a point opens or closes, an AGV fails:
   :func:`~agvsim.execution.replan.plan_key`). Replanning never waits for every AGV to be
   ready: AGVs still moving keep their move (they wait one step in the model, where they stand
   in their destination) and the others are planned round them.

**The episode's budget is plan steps.** An asynchronous world gives each AGV ``max_steps``
decisions. A *hold* (an AGV waiting for a move it depends on to end) is the executor's wait, not
a decision of the actor, so it spends none; starting a plan action spends the plan steps it spans,
and waiting with nothing left in the plan spends one, as in the grid
(:meth:`~agvsim.execution.adg.ADGExecution.spent`, handed to the world as :attr:`RolledADG.spent`).
Out of step the fleet then carries out as many plan steps as the lock-step grid does in an
episode, and what the holds cost shows in time (makespan, throughput per hour), not in tasks
cut short. A hold for an AGV that will not move again (finished, failed, out of decisions)
spends one, so the episode still ends.

The actor's own state (a recurrent policy's memory, PIBT's priorities) runs on in the model from
plan to plan. :meth:`RolledADG.makespan` (and :class:`~agvsim.execution.adg.MakespanHook`) give
planned against executed makespan per env.
"""

from __future__ import annotations

import copy

import numpy as np

from ..episode import FleetView
from ..grid import GridConfig, GridCore
from ..moves import Move
from .adg import ADGExecution, InFlight, Makespan, build_adg, is_acyclic, makespan, plan_spent
from .base import PlanStats, moves_to
from .replan import plan_key

__all__ = ["EXECUTIONS", "WINDOW", "RolledADG", "check_execution", "with_execution"]

EXECUTIONS = ("adg",)
"""Names ``--execution`` takes."""

WINDOW = 8
"""Default :attr:`RolledADG.window` (steps rolled per plan); see README "Execution through
action-dependency graphs" for the measurement."""

STALE = 4
"""Default :attr:`RolledADG.stale`: a plan is replanned once this many times its planned makespan
(at least one step) has passed since it started."""

_WAIT = int(Move.WAIT)


class _EnvState:
    """One env: its actor copy and model, the plan being carried out and those before it."""

    def __init__(self, actor, model: GridCore):
        self.actor, self.model = actor, model
        self.run: ADGExecution | None = None
        self.key: tuple | None = None
        self.runs: list[ADGExecution] = []


class RolledADG:
    """``actor`` executed through the ADGs of ``window``-step plans rolled out in the grid (module docstring).

    Args:
        actor: any actor (a learned one is rolled behind the lock-step PIBT collision shield).
        config: the world's grid configuration (the model's rules, fleet and task mode).
        window: steps rolled out per plan (>= 1).
        stale: replan once this many times a plan's makespan has passed (>= 1).
    """

    def __init__(self, actor, config: GridConfig, window: int = WINDOW, stale: float = STALE):
        if not isinstance(window, int) or isinstance(window, bool) or window < 1:
            raise ValueError(f"--execution-window must be an integer >= 1 (steps), got {window!r}")
        if not stale >= 1:
            raise ValueError(f"ADG execution stale factor must be >= 1, got {stale!r}")
        self.actor, self.config, self.window, self.stale = _lockstep(actor), config, window, stale
        self.name = f"{actor.name}, ADG execution of {window}-step plans"
        self.stats = PlanStats()
        """``replans``, ``fallbacks`` (no usable plan: every ready AGV waits) and ``off_plan``."""
        self.spent: np.ndarray | None = None
        """``[n_envs, n_agvs]`` decisions the last :meth:`act`'s moves spend in a world that counts
        them (module docstring, :func:`~agvsim.worlds.step_world`); None elsewhere."""
        self._envs: list[_EnvState] = []

    # ------------------------------------------------------------------ the Actor protocol
    def reset(self, view: FleetView, rngs: list[np.random.Generator]) -> None:
        self.layout, self.stats = view.layout, PlanStats()
        self._envs = []
        for rng in rngs:
            model = GridCore(view.layout, self.config, 1)
            model.reset(seed=0)
            actor = copy.deepcopy(self.actor)
            actor.reset(FleetView(model), [rng.spawn(1)[0]])
            self._envs.append(_EnvState(actor, model))
        self._moves = InFlight(view.pos)

    def act(self, obs: np.ndarray, mask: np.ndarray, view: FleetView) -> np.ndarray:
        pos, ready = view.pos, np.asarray(view.ready, dtype=bool)
        moves = np.full(pos.shape, _WAIT, dtype=np.int64)
        left = view.decisions_left
        if left is not None:  # out of decisions and its last move over: it stands, for good
            ready = ready | ((left == 0) & (pos == self._moves.dst))
        for e, state in enumerate(self._envs):
            if view.frozen[e].all():
                continue
            cells, rdy, now = pos[e].tolist(), ready[e].tolist(), int(view.t[e])
            # an AGV out of decisions stands still to the end: the plan goes round it from then on
            out = () if left is None else tuple((left[e] == 0).tolist())
            key = (plan_key(view, e, view.target[e].tolist()), out)
            run = state.run
            if run is not None:
                on_plan = run.observe(cells, rdy, now)
                self.stats.off_plan += not on_plan
                due = now - run.start >= self.stale * max(run.adg.makespan, 1)
                if not on_plan or run.exhausted or run.through(rdy) or key != state.key or due:
                    state.runs.append(run)
                    state.run = run = None
            if run is None:
                self.stats.replans += 1
                state.run = run = self._plan(e, view, state, ready[e])
                state.key = key
                if run is None:  # no usable plan (an impossible state): the ready AGVs wait
                    self.stats.fallbacks += 1
                    continue
                run.observe(cells, rdy, now)
            nxt = np.asarray(run.next_cells(rdy), dtype=np.int64)
            moves[e] = moves_to(self.layout, pos[e], nxt)
        self._moves.started(self.layout, view, moves)
        self.spent = plan_spent([state.run for state in self._envs], view)
        self.stats.steps += 1
        return moves

    # ------------------------------------------------------------------ planning
    def _plan(self, e: int, view: FleetView, state: _EnvState, ready: np.ndarray) -> ADGExecution | None:
        """Roll env ``e``'s actor ``window`` steps in its model from where the fleet stands and
        return the plan's execution, or None when no usable plan comes out (two AGVs in one cell,
        a cycle left in the graph). ``ready``: the AGVs that stand in their cell (their move is
        over), the others are planned from where their move ends."""
        moving = ~ready
        start = np.asarray(self._moves.plan_from(e, view.pos[e].tolist(), (~moving).tolist()))
        if len(set(start.tolist())) < len(start):
            return None
        model = state.model
        model.t[0] = view.t[e]
        model.load_env_state(view.env_state(e), start)
        left = view.decisions_left
        if left is not None:  # out of decisions, an AGV stands still to the end (see act)
            model.frozen[0] |= left[e] == 0
        # a moving AGV holds the cell it leaves until its move ends (its first model step is a wait)
        paths = [[int(c)] for c in np.where(moving, self._moves.src[e], start)]
        snapshot = model.env_state(0)  # legs do not advance in the model
        mview = FleetView(model)
        for step in range(self.window):
            obs, mask = model.observe()
            actions = np.array(state.actor.act(obs, mask, mview), dtype=np.int64)
            if step == 0:
                actions[0, moving] = _WAIT  # its move goes on: it waits in its destination
            before = model.pos[0].copy()
            model.step(actions)
            after = _without_rotations(before, model.pos[0].copy())
            model.load_env_state(snapshot, after)
            for i, c in enumerate(after.tolist()):
                paths[i].append(c)
        try:
            adg = build_adg(paths)
        except ValueError:
            return None
        return ADGExecution(adg, int(view.t[e])) if is_acyclic(adg) else None

    # ------------------------------------------------------------------ reports
    def track(self, view: FleetView) -> None:
        """Bring every env's progress up to date with ``view`` (after a step; grants nothing)."""
        for e, state in enumerate(self._envs):
            if state.run is not None:
                state.run.observe(view.pos[e].tolist(), np.asarray(view.ready[e]).tolist(), int(view.t[e]))

    def makespan(self, env: int = 0, times: dict[int, float] | None = None) -> Makespan:
        """Planned against executed makespan of env ``env`` since reset."""
        state = self._envs[env]
        return makespan(state.runs + ([state.run] if state.run is not None else []), times)


def _lockstep(actor):
    """The actor rolled in the model: a learned one behind the lock-step PIBT collision shield."""
    from .shield import CollisionShield, PreferenceActor, trained_patience

    if isinstance(actor, CollisionShield):
        return CollisionShield(actor.actor, follow=True, patience=actor.patience)
    if isinstance(actor, PreferenceActor):
        return CollisionShield(actor, follow=True, patience=trained_patience(actor))
    return actor


def _without_rotations(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """``after`` with every rotation undone (module docstring): the AGVs of a cycle of followers
    wait, and so, in turn, does every AGV that would enter a cell an AGV now keeps."""
    held = {int(c): i for i, c in enumerate(before.tolist())}
    moved = before != after
    stay = np.zeros(len(before), dtype=bool)
    for i in np.flatnonzero(moved).tolist():
        seen, j = [], i
        while moved[j] and not stay[j] and j not in seen:
            seen.append(j)
            j = held.get(int(after[j]), -1)
            if j < 0:
                break
        if j == i and len(seen) >= 3:
            stay[seen] = True
    changed = stay.any()
    while changed:
        after = np.where(stay, before, after)
        taken = {int(c): i for i, c in enumerate(after.tolist()) if stay[i] or not moved[i]}
        changed = False
        for i in np.flatnonzero(moved & ~stay).tolist():
            if taken.get(int(after[i]), i) != i:
                stay[i] = changed = True
    return np.where(stay, before, after)


def with_execution(actor, execution: str | None, config: GridConfig, window: int | None = None):
    """``actor`` under execution rule ``execution`` (:data:`EXECUTIONS`; ``None``: as it is); a
    one-line ValueError naming ``--execution`` for an unknown name, ``--execution-window`` for a
    window below 1."""
    check_execution(execution, window)
    if execution is None:
        return actor
    return RolledADG(actor, config, WINDOW if window is None else window)


def check_execution(execution: str | None, window: int | None) -> None:
    """A one-line ValueError for an unknown ``--execution``, a ``--execution-window`` below 1 or one
    without ``--execution``; what commands check before any work."""
    if execution is None:
        if window is not None:
            raise ValueError("--execution-window without --execution adg")
        return
    if execution not in EXECUTIONS:
        raise ValueError(
            f"--execution {execution!r}: unknown execution, expected one of {', '.join(EXECUTIONS)}"
        )
    if window is not None and (not isinstance(window, int) or isinstance(window, bool) or window < 1):
        raise ValueError(f"--execution-window must be an integer >= 1 (steps), got {window!r}")
