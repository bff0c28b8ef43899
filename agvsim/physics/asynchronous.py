"""Asynchronous execution in physics: every AGV decides again when its own move ends, with no referee.

The lock-step physics world (:class:`~agvsim.physics.world.PhysicsCore`) waits until every AGV
has settled and lets the grid's conflict rule referee every move first, so a fleet never meets
what continuous dynamics brings. :class:`AsyncPhysicsCore` drops both:

- **Out of step.** :meth:`~AsyncPhysicsCore.step` gives new moves to the AGVs that are
  :attr:`~AsyncPhysicsCore.ready` (the others' entries are ignored), then runs control ticks
  until at least one AGV's move has ended: it settled on its target, its wait ran out
  (``wait_s``), it timed out (``move_timeout_s``), or its bumper met something new. Turning takes
  longer than driving straight, so AGVs soon fall out of step. Only the AGVs whose move ended take
  part in the step's grid bookkeeping (reward terms, counters, arrivals, tasks: the one
  implementation in :class:`~agvsim.grid.GridCore`, through its ``_acting`` mask), each with the
  move it executed; the others neither act nor are counted. They are the ``ready`` ones next.
- **No referee.** Moves are refused only by the move table (static obstacles, the edge, one-way
  lanes). Observations and masks come from the poses at that moment (the cells the AGV centres
  are in) and the rangefinders (:meth:`PhysicsCore._sensed_blocked`). What keeps AGVs apart is
  what a real fleet has, in two variants (``AsyncConfig.safety``): ``"local"``, the safety layer
  of each AGV (:mod:`agvsim.physics.safety`) and the policy's own masks; ``"reservation"``, that
  plus decentralised cell tokens (:mod:`agvsim.physics.reservation`). The ``async-reserve`` rung
  is the second without the claims below (:data:`ASYNC_OF_EXECUTION`): there the tokens, not
  the masks, keep an AGV out of a cell another one holds.
- **What an AGV knows of the others.** A cell another AGV claims looks occupied in the
  observation and masks (the grid world's occupancy rule, ``AsyncConfig.claims_occupy``): the
  cell it stands on, and while it moves its source and target cells; with reservation, every
  cell whose token it holds. So a policy stops asking for a cell another AGV is entering.
- **Nobody waits for ever.** A move held still (waiting for a token, or stopped by the safety
  layer) for ``give_up_s`` ends where the AGV is, as a refused move, and the AGV asks its actor
  again, which now sees the cell claimed (with ``claims_occupy``; without, it may ask for the cell
  again and wait for its token once more). With reservation, a cycle of AGVs waiting for each
  other's tokens is found each tick and its highest-index AGV gives up at once
  (:meth:`~agvsim.physics.reservation.ReservationTable.cycle_yielders`). The safety layer also
  brakes for AGVs in the corridor ahead, not only on the ray straight ahead
  (``protective_field``), so AGVs converging on a junction from the side stop apart.

A move that ends off its target (a timeout, a bumper stop) or that touched another AGV counts as
a conflict, one that touched a static obstacle as an obstacle hit (both earn ``r_o``), as in
lock-step physics. The grid's counters keep their meaning per decision.

Episode length: each AGV gets ``max_steps`` decisions (moves, waits included; an execution
layer may say an action spends more or none: ``step(actions, spent)``, e.g. the plan steps of
ADG execution, whose holds are not the actor's decisions); the episode is
truncated once every AGV that is not finished or failed has used them and its last move has
ended, and terminated when every AGV is. ``t`` counts grid steps of simulated time
(``sim_time / step_time``, the grid's seconds per step), so task releases and ``Stop(steps=...)``
keep their meaning in time.

Metrics added to the physics world's: ``deadlocks`` (an AGV on duty, with decisions left, whose
pose has not moved by ``still_m`` for ``deadlock_s`` simulated seconds, counted once per stall;
an AGV that has used its ``max_steps`` decisions waits for the episode to end, which is no stall), ``safety_stops``
(times the safety layer brought an AGV that wanted to drive to a stop), ``reservation_waits``
(times an AGV had to wait for a cell's token), ``decisions`` and ``move_time_mean`` /
``move_time_max`` (seconds of the moves that drove: :attr:`AsyncPhysicsCore.moves` keeps every
move for a distribution), beside ``delivery_time_measured`` and the physical metrics.
:attr:`AsyncPhysicsCore.give_ups` counts the moves each AGV gave up.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from ..grid import GridConfig, GridCore
from ..grid.asynchronous import charged, out_of_decisions
from ..grid.lifecycle import IDLE
from ..layout import Layout
from ..moves import Move
from ..typed import check, setting
from ..worlds import EXECUTIONS
from .config import PhysicsConfig
from .driver import TickRun
from .index import AGV_KIND
from .reservation import ReservationTable
from .safety import SafetyLayer
from .world import PhysicsCore

SAFETY = ("local", "reservation")
"""The two ways :class:`AsyncPhysicsCore` keeps AGVs apart (``AsyncConfig.safety``)."""
ASYNC_METRICS = (
    "deadlocks",
    "safety_stops",
    "reservation_waits",
    "decisions",
    "move_time_mean",
    "move_time_max",
    "delivery_time_measured",
)
"""Episode metrics the asynchronous world adds to lock-step physics' (which reports the last too)."""

_WAIT = int(Move.WAIT)
_EPS = 1e-9


@dataclass(frozen=True)
class AsyncConfig:
    """How the asynchronous world executes moves and keeps AGVs apart."""

    safety: Literal["local", "reservation"] = "local"
    """``local``: each AGV's safety layer only; ``reservation``: plus cell tokens."""
    stop_gap: float = setting(0.1, gt=0)
    """The safety layer stops an AGV this many metres short of what its rangefinder ahead sees."""
    bumper_stop: bool = True
    """A new bumper contact ends the AGV's move where it is (it decides again)."""
    wait_s: float = setting(1.0, gt=0)
    """Seconds a ``WAIT`` (or a move the move table refuses) lasts; the grid's step is 1 m / 1 m/s."""
    move_timeout_s: float = setting(8.0, gt=0)
    """A move that has not settled after this many seconds ends where the AGV is."""
    deadlock_s: float = setting(20.0, gt=0)
    """An AGV on duty that has not moved for this many simulated seconds is deadlocked."""
    still_m: float = setting(0.05, gt=0)
    """Moving less than this many metres counts as not moving."""
    claims_occupy: bool = True
    """Observations and masks see a cell as occupied while another AGV claims it: the cell it
    stands on, the cell its move started from and the cell it drives into, and (with
    reservation) every cell whose token it holds. The grid world's occupancy rule, so a policy
    stops asking for a cell another AGV is entering; off, only the cells the AGV centres are in."""
    give_up_s: float = setting(2.0, ge=0)
    """A move still waiting for its cell's token, or held at a standstill by the safety layer,
    after this many seconds ends where the AGV is (a refused move): the AGV asks its actor again,
    which now sees the cell claimed, instead of waiting for ever (0: never, only ``move_timeout_s``)."""
    protective_field: bool = True
    """The safety layer also brakes for any AGV in the corridor its chassis sweeps ahead (a laser
    scanner's field, :meth:`~agvsim.physics.safety.SafetyLayer.field_limit`), not only for what
    the single ray straight ahead sees, so AGVs converging on a junction from the side stop apart."""
    yield_cycles: bool = True
    """With reservation, AGVs that wait for each other's tokens in a cycle (a deadlock no timing
    resolves) are found each tick, and the lowest-priority one of each cycle (the highest index)
    gives up its move at once."""

    def __post_init__(self) -> None:
        check(self)


ASYNC_OF_EXECUTION = dict(
    zip(
        EXECUTIONS,
        (None, AsyncConfig(safety="local"), AsyncConfig(safety="reservation", claims_occupy=False)),
        strict=True,
    )
)
"""The :class:`AsyncConfig` of each value of the ``physics`` world's ``execution`` parameter
(:data:`agvsim.worlds.EXECUTIONS`; ``lockstep``: none, the lock-step :class:`PhysicsCore`).

``async-reserve`` shows the policy only the cells the AGVs are in (``claims_occupy`` off), so the
cell tokens are what keep an AGV out of a cell another one is entering or leaving. With the claims
in the masks as well the masks refuse exactly what a token would, and the two rungs played the
same moves with no reservation wait (``docs/execution.md``, "The reservation rung")."""


def physics_world(
    layout: Layout,
    config: GridConfig | None = None,
    physics: PhysicsConfig | None = None,
    execution: str | AsyncConfig = "lockstep",
) -> PhysicsCore:
    """The registered ``physics`` world (:mod:`agvsim.worlds`): lock-step :class:`PhysicsCore`, or
    :class:`AsyncPhysicsCore` for an asynchronous ``execution`` (a name of
    :data:`agvsim.worlds.EXECUTIONS`, or an :class:`AsyncConfig`)."""
    if isinstance(execution, AsyncConfig):
        return AsyncPhysicsCore(layout, config, physics, execution)
    if execution not in ASYNC_OF_EXECUTION:
        raise ValueError(f"execution must be one of {', '.join(EXECUTIONS)}, got {execution!r}")
    asynchronous = ASYNC_OF_EXECUTION[execution]
    if asynchronous is None:
        return PhysicsCore(layout, config, physics)
    return AsyncPhysicsCore(layout, config, physics, asynchronous)


class MoveRecord(NamedTuple):
    """One executed move of one AGV."""

    agv: int
    move: int
    """The :class:`~agvsim.moves.Move` chosen."""
    seconds: float
    """Simulated seconds from its start to its end."""
    reached: bool
    """It ended on its target cell (settled, or a wait held its cell)."""
    drove: bool
    """A real move (not a wait, not refused by the move table)."""


class AsyncPhysicsCore(PhysicsCore):
    """One physics warehouse whose AGVs move out of step (see the module docstring).

    Args:
        layout: The warehouse.
        config: Grid config (fleet, ``max_steps`` as each AGV's decision budget, reward, tasks).
        physics: Physics config.
        execution: Safety variant and timings (:class:`AsyncConfig`).
        sense_range: As in :class:`PhysicsCore` (rangefinder range, in cells, that blocks a move).
    """

    def __init__(
        self,
        layout: Layout,
        config: GridConfig | None = None,
        physics: PhysicsConfig | None = None,
        execution: AsyncConfig | None = None,
        sense_range: float = 0.6,
    ):
        super().__init__(layout, config, physics, traffic_control=False, sense_range=sense_range)
        self.execution = ex = execution or AsyncConfig()
        n = self.n_agvs
        self.safety = SafetyLayer(self.physics, n, ex.stop_gap)
        self.reservations = None
        if ex.safety == "reservation":
            self.reservations = ReservationTable(
                layout, n, self.physics.cell_size, self.physics.agv.footprint_radius
            )
        self.ready = np.ones((1, n), dtype=bool)
        """``[1, N]`` AGVs whose next action :meth:`step` uses (their move has ended)."""
        self.decisions = np.zeros(n, dtype=np.int64)
        self.moves: list[MoveRecord] = []
        """Every move that ended this episode, in order."""
        self.events = {name: np.zeros(n) for name in ("deadlocks", "safety_stops", "reservation_waits")}
        self._chosen = np.zeros(n, dtype=np.int64)  # the move each AGV executes (for the grid's counters)
        self._driven = np.zeros(n, dtype=np.int64)  # what physics drives (WAIT for a refused move)
        self._t0 = np.zeros(n)
        self._hit = np.zeros(n, dtype=bool)  # refused by the move table
        self._contacts = np.zeros((n, len(self._kind)), dtype=np.int64)  # ticks of contact this move
        self._active = np.zeros(n, dtype=bool)  # has a move running
        self._wants = np.zeros(n, dtype=bool)  # waits for its target cell's token
        self._touching = np.zeros(n, dtype=bool)
        self._anchor = np.zeros((n, 2))
        self._still_since = np.zeros(n)
        self._deadlocked = np.zeros(n, dtype=bool)
        self._stalled_since = np.full(n, np.nan)  # when the running move was last held still
        self.give_ups = np.zeros(n, dtype=np.int64)
        """``[n]`` moves each AGV gave up this episode (held too long, or yielding in a wait cycle)."""
        self._result = None

    # ------------------------------------------------------------------ episodes
    def reset(self, seed: int | None = None, envs=None, replicate: bool = False, first_episode: int = 0):
        # Before the first observation: no move runs and no token is held (the claims the
        # observation reads must not be the last episode's).
        self._active[:] = False
        self._wants[:] = False
        if self.reservations is not None:
            self.reservations.clear()
        obs = super().reset(seed=seed, envs=envs, replicate=replicate, first_episode=first_episode)
        self.ready[:] = True
        self.decisions[:] = 0
        self.moves = []
        for value in self.events.values():
            value[:] = 0
        self._touching[:] = False
        self._deadlocked[:] = False
        self._stalled_since[:] = np.nan
        self.give_ups[:] = 0
        self._anchor[:] = self.driver.poses()[0]
        self._still_since[:] = 0.0
        self.safety.reset()
        self.driver.controller.speed_limit = np.full(self.n_agvs, np.inf)
        if self.reservations is not None:
            self.reservations.reset(self.pos[0])  # its own cell: the observation has it occupied
        return obs

    def step(self, actions, spent=None):
        """Start the ready AGVs' ``actions`` ``[1, N]``, run physics until a move ends, then count
        the AGVs whose move ended (module docstring). ``spent``: the decisions each action spends
        (:func:`~agvsim.grid.asynchronous.charged`; one each by default). Returns the grid's
        :class:`StepResult`."""
        a = self._check_actions(actions)[0]
        spend = charged(self.ready & ~self.frozen, spent)[0]
        if not (self.ready.any() or self._active.any()):
            raise ValueError("step: no AGV has a move left in this episode (it has ended); reset first")
        start = self.ready[0].copy()
        self._begin(start, np.where(self.frozen[0], _WAIT, a), spend)
        self._result = self._run()
        self._acting = self._result[4][None]
        try:
            result = GridCore.step(self, self._chosen[None].copy())
        finally:
            self._acting = None
        ended = self._result[4]
        self.ready[0] = ended & (~self._out_of_decisions() | self.frozen[0])
        return result

    def _begin(self, start: np.ndarray, a: np.ndarray, spend: np.ndarray) -> None:
        """Give the AGVs of mask ``start`` their moves ``a`` (the others go on), charging each the
        decisions ``spend``."""
        ctl = self.driver.controller
        waited = a == _WAIT
        dest, moving, static_hit = self._plan(a[None], waited[None])
        moving, hit = moving[0] & start, static_hit[0] & start
        driven = np.where(moving, a, _WAIT)
        ctl.command(driven, current_cells=self.pos[0], which=start)
        self._chosen[start], self._driven[start] = a[start], driven[start]
        self._hit[start] = hit[start]
        self._t0[start] = self.data.time
        self._stalled_since[start] = np.nan
        self._contacts[start] = 0
        self._active |= start
        self.decisions += spend
        if self.reservations is not None:
            self._wants[start] = moving[start] & (dest[0][start] != self.pos[0][start])
        self.ready[:] = False

    def _run(self):
        """Control ticks until a move ends; the grid facts of the step for :meth:`_move`."""
        drv, ex = self.driver, self.execution
        ctl = drv.controller
        run = drv.begin()
        waits = self._driven == _WAIT
        while True:
            hold, yielding = self._reserve(run)
            cap = self.safety.speed_limit(drv.rangefinders(), ctl.v_cmd)
            if ex.protective_field:
                cap = np.minimum(cap, self.safety.field_limit(*run.state[:3], ctl.v_cmd))
            cap[hold] = 0.0
            ctl.speed_limit = cap
            wheels, settled = drv.control(run)
            drv.advance(run, wheels)
            now = self.data.time
            touching = run.touching.any(axis=1)
            self._contacts += run.touching
            driving = self._active & ~waits & ~ctl.turning & ~settled & ~hold
            self.events["safety_stops"] += self.safety.update(cap, driving)
            self._watch_deadlocks(run, now)
            elapsed = now - self._t0
            timed_out = ~settled & (elapsed >= ex.move_timeout_s - _EPS)
            gave_up = self._give_up(hold | (driving & (cap <= 0.0)), now) | yielding
            done = np.where(waits, elapsed >= ex.wait_s - _EPS, settled) | timed_out | gave_up
            if ex.bumper_stop:
                done |= ~waits & touching & ~self._touching
            self._touching = touching
            ended = self._active & done
            if ended.any():
                self.give_ups += ended & gave_up & ~timed_out
                break
        return self._facts(run, ended, waits, timed_out & ended, elapsed)

    def _give_up(self, stalled: np.ndarray, now: float) -> np.ndarray:
        """``[n]`` running moves held still (``stalled``) for ``give_up_s``: they end where the AGV is."""
        since = self._stalled_since
        since[~stalled] = np.nan
        since[stalled & np.isnan(since)] = now
        limit = self.execution.give_up_s
        return self._active & stalled & (now - since >= limit - _EPS) if limit > 0 else stalled & False

    def _reserve(self, run: TickRun) -> tuple[np.ndarray, np.ndarray]:
        """``([n] AGVs still waiting for their target cell's token, [n] those that yield now)``.

        Without reservation nobody waits; without ``yield_cycles`` nobody yields.
        """
        res = self.reservations
        none = np.zeros(self.n_agvs, dtype=bool)
        if res is None:
            return none, none
        target = self.driver.controller.target_cell
        res.release(run.xy.T if run.xy is not None else np.column_stack(run.state[:2]), target)
        if self._wants.any():
            waiting_before = self._wants.copy()
            self._wants &= ~res.request(self._wants, target)
            # A wait is counted when a request is first refused (the tick the move starts).
            fresh = self._wants & waiting_before & (self.data.time - self._t0 < _EPS)
            self.events["reservation_waits"] += fresh
        yielding = none
        if self.execution.yield_cycles and self._wants.sum() >= 2:
            yielding = res.cycle_yielders(self._wants, target)
        return self._wants.copy(), yielding

    def _watch_deadlocks(self, run: TickRun, now: float) -> None:
        x, y = run.state[0], run.state[1]
        dx, dy = x - self._anchor[:, 0], y - self._anchor[:, 1]
        # An AGV that has used its decisions stands still until the episode ends: not a deadlock.
        on_duty = (self.phase[0] != IDLE) & ~self.frozen[0] & ~self._out_of_decisions()
        fresh = (dx * dx + dy * dy > self.execution.still_m**2) | ~on_duty
        if fresh.any():  # masked copies: the per-tick cost of fancy indexing without its gathers
            np.copyto(self._anchor[:, 0], x, where=fresh)
            np.copyto(self._anchor[:, 1], y, where=fresh)
            np.copyto(self._still_since, now, where=fresh)
            self._deadlocked &= ~fresh
        stuck = on_duty & ~self._deadlocked & (now - self._still_since >= self.execution.deadlock_s - _EPS)
        if stuck.any():
            self.events["deadlocks"] += stuck
            self._deadlocked |= stuck

    def _facts(self, run: TickRun, ended, waits, timed_out, elapsed):
        """What the step means for the grid: ``(new_pos, moved, static_hit, refused, ended)`` ``[N]``."""
        drv = self.driver
        target = drv.controller.target_cell
        pos = self.pos[0]
        cells = self._seen_cells()
        new_pos = self._grid_cells(np.where(ended, cells, pos), pos)
        reached = new_pos == target
        agv_contact = self._contacts[:, AGV_KIND] > 0
        static_contact = (self._contacts > 0).any(axis=1) & ~agv_contact
        drove = ~waits
        static_hit = ended & (self._hit | static_contact)
        refused = ended & (agv_contact | (drove & ~reached & ~static_contact))
        moved = ended & (new_pos != pos)
        for agv in np.flatnonzero(ended).tolist():
            self.moves.append(
                MoveRecord(
                    agv, int(self._chosen[agv]), float(elapsed[agv]), bool(reached[agv]), bool(drove[agv])
                )
            )
        self._active &= ~ended
        self._wants &= ~ended
        report = drv.report(run, ~timed_out, bool(timed_out.any()), target.copy())
        self.last_report = report
        self._tally(report)
        return new_pos[None], moved[None], static_hit[None], refused[None], ended

    # ------------------------------------------------------------------ GridCore hooks
    def _move(self, a: np.ndarray, waited: np.ndarray):
        new_pos, moved, static_hit, refused, _ = self._result
        return new_pos.astype(np.int64), moved, static_hit, refused

    def _advance_clock(self) -> None:
        self.t[:] = int(np.floor(self.data.time / self.step_time + _EPS))

    def _out_of_decisions(self) -> np.ndarray:
        return out_of_decisions(self.decisions, self._active, self.config.max_steps)

    def _out_of_steps(self) -> np.ndarray:
        return np.array([bool((self._out_of_decisions() | self.settled[0]).all())])

    def _observe(self):
        # Cells from the poses at this moment, for every AGV (there is no referee to agree with).
        cells = self._seen_cells()
        self._occupy(cells, self._mark_claims if self.execution.claims_occupy else None)
        return GridCore._observe(self, cells[None])

    def _mark_claims(self, occupant: np.ndarray) -> None:
        """Write into ``occupant`` ``[cells]`` the cells the AGVs claim besides the one they are in
        (``AsyncConfig.claims_occupy``): an AGV mid-move holds its source and target cells, and
        with reservation every cell whose token it holds. Tokens first, so a waiting AGV's target
        (which it does not hold) is not claimed for it."""
        agv = np.arange(self.n_agvs)
        moving = self._active & (self._driven != _WAIT)
        if self.reservations is not None:
            held = np.flatnonzero(self.reservations.holder >= 0)
            occupant[held] = self.reservations.holder[held]
            moving &= ~self._wants
        occupant[self.pos[0][moving]] = agv[moving]
        target = self.driver.controller.target_cell
        occupant[target[moving]] = agv[moving]

    # ------------------------------------------------------------------ metrics
    def move_durations(self, drove: bool = True) -> np.ndarray:
        """Seconds of every move that ended this episode (``drove``: only the moves that drove)."""
        return np.array([m.seconds for m in self.moves if m.drove or not drove])

    def episode_metrics(self, envs=0) -> dict[str, np.ndarray]:
        out = super().episode_metrics(envs)
        for name, value in self.events.items():
            out[name] = np.array([value.sum()])
        out["decisions"] = np.array([float(self.decisions.sum())])
        durations = self.move_durations()
        out["move_time_mean"] = np.array([durations.mean() if len(durations) else np.nan])
        out["move_time_max"] = np.array([durations.max() if len(durations) else np.nan])
        return out
