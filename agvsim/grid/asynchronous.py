"""The grid world with random move durations: AGVs out of step, as in asynchronous physics.

A policy trained on :class:`~agvsim.grid.GridCore` has only ever seen every AGV move at once:
in asynchronous physics (:class:`~agvsim.physics.asynchronous.AsyncPhysicsCore`) turning takes
longer than driving straight, each AGV decides again when its own move ends, and a cell another
AGV is entering or leaving looks occupied. :class:`AsyncGridCore` brings exactly these to the
grid, at grid speed, so a policy can be trained (or fine-tuned) on them:

- **Durations.** A step is one tick (the grid's step time). A move that drives takes
  ``straight_steps`` ticks, plus ``turn_steps`` per quarter turn from the AGV's last direction of
  travel, plus a random extra: each further tick with probability ``jitter`` (a geometric tail, as
  the slow moves of physics have). A ``WAIT`` and a refused move take ``wait_steps``.
- **Out of step.** :attr:`AsyncGridCore.ready` marks the AGVs whose move ended; only their entries
  of the actions start moves, the others are ignored. A step's grid bookkeeping (reward terms,
  counters, arrivals, tasks: the one implementation in :class:`~agvsim.grid.GridCore`, through its
  ``_acting`` mask) counts only the AGVs whose move ended in it, each with the move it executed,
  as asynchronous physics does. Each AGV gets ``max_steps`` decisions (``step(actions, spent)``
  charges other amounts where an execution layer says so: :func:`charged`); the episode is truncated
  once every AGV on duty has used them and its last move has ended.
- **Claims.** A move is resolved when it starts, against every claimed cell: an AGV holds the cell
  it left until its move ends and the cell it drives into from the start (the observation's
  occupancy, like ``AsyncConfig.claims_occupy``), so nobody follows into a cell being left.
  Several AGVs starting into one free cell: the grid's priority rule picks one.
- **A calibrated table.** With ``table`` (a :class:`~agvsim.timing.TimingTable` file written
  by ``agvsim calibrate``, e.g. ``assets/timing/wheeled.toml``) the durations are physics':
  a tick is the table's ``tick_s`` seconds and each kind of move (straight, quarter turn, half
  turn, wait) takes its fitted ticks plus its own geometric tail. ``t`` then counts grid steps
  of simulated time (ticks x ``tick_s`` / the grid's step time), as in asynchronous physics, so
  task releases and deadlocks keep their meaning in time; :meth:`AsyncGridCore.clock` gives the
  seconds. Without it, a tick is one grid step and the four settings below apply.
- **Sensing noise.** Each direction of each AGV's rangefinder reads "blocked" with probability
  ``blocked_noise`` at every observation (a false echo): the observation shows it blocked and the
  mask forbids the move, as in physics, where masks come from what the sensors see.

Durations and noise come from per-env generators of their own (seeded from the episode seed), so
an episode's start cells and tasks are those of the same seed on the plain grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..layout import Layout
from ..moves import QUARTER_TURNS, Move
from ..seeding import EnvGenerators
from ..timing import TimingTable, load_table
from ..typed import check, setting
from ..worlds import StepResult
from .config import GridConfig
from .core import GridCore
from .lifecycle import IDLE

_WAIT = int(Move.WAIT)
_QUARTER_TURNS = QUARTER_TURNS.reshape(-1)
_EPS = 1e-9


@dataclass(frozen=True)
class AsyncGridConfig:
    """How long moves take in :class:`AsyncGridCore`, in ticks (grid steps), and how noisy sensing is.

    The defaults follow what asynchronous physics measures on the paper warehouse (README
    "Asynchronous execution"): a straight move about 2 s, a turn about 1 s more, a wait 1 s.
    """

    straight_steps: int = setting(2, ge=1)
    """Ticks a move that drives straight on takes."""
    turn_steps: int = setting(1, ge=0)
    """Extra ticks per quarter turn from the AGV's last direction of travel (a reversal is two)."""
    jitter: float = setting(0.25, ge=0, lt=1)
    """Probability of each further tick of a driving move (a geometric tail)."""
    wait_steps: int = setting(1, ge=1)
    """Ticks a ``WAIT`` (or a refused move) takes."""
    blocked_noise: float = setting(0.0, ge=0, le=1)
    """Probability that a direction reads blocked although it is free (per AGV, direction and tick)."""
    deadlock_steps: int = setting(20, ge=1)
    """An AGV on duty with decisions left that has not changed cell for this many ticks is
    deadlocked (physics: 20 s)."""
    table: str | None = None
    """A calibrated timing table (``agvsim calibrate``; ``assets/timing/wheeled.toml`` or
    ``planar.toml``): its tick and per-kind move durations replace ``straight_steps``,
    ``turn_steps``, ``jitter`` and ``wait_steps`` (module docstring). Relative paths are read
    from the working directory."""

    def __post_init__(self) -> None:
        check(self)


def charged(start: np.ndarray, spent) -> np.ndarray:
    """Decisions the AGVs of mask ``start`` spend as their actions start: one each, or ``spent``
    (``[E, N]`` integers >= 0, from an execution layer whose holds are its own, not the actor's:
    :meth:`agvsim.execution.adg.ADGExecution.spent`); a one-line ValueError for a bad ``spent``."""
    if spent is None:
        return start.astype(np.int64)
    spent = np.asarray(spent)
    if spent.shape != start.shape or spent.dtype.kind not in "iu" or (spent < 0).any():
        raise ValueError(
            f"spent must be {list(start.shape)} integers >= 0, got {spent.dtype} {list(spent.shape)}"
        )
    return np.where(start, spent, 0).astype(np.int64)


def out_of_decisions(decisions: np.ndarray, active: np.ndarray, max_steps: int) -> np.ndarray:
    """AGVs that have used their ``max_steps`` decisions and have no move running: they stand
    until the episode ends, neither ready nor deadlocked, and once every AGV on duty has, the
    episode is truncated. The episode-length rule of both asynchronous worlds (this one and
    :class:`~agvsim.physics.asynchronous.AsyncPhysicsCore`)."""
    return (decisions >= max_steps) & ~active


class AsyncGridCore(GridCore):
    """Batched grid world whose AGVs move out of step (module docstring)."""

    def __init__(
        self,
        layout: Layout,
        config: GridConfig | None = None,
        n_envs: int = 1,
        timing: AsyncGridConfig | None = None,
    ):
        super().__init__(layout, config, n_envs)
        self.timing = timing or AsyncGridConfig()
        self.table: TimingTable | None = None if self.timing.table is None else load_table(self.timing.table)
        """The calibrated timing table, or None (the ``timing`` settings' whole ticks)."""
        self.tick_s = self.step_time if self.table is None else self.table.tick_s
        """Seconds per tick: the grid's step time, or the table's tick."""
        self.ticks = np.zeros(n_envs, dtype=np.int64)
        """``[E]`` ticks since each env's episode began (``t`` without a table)."""
        shape = self.pos.shape
        self.ready = np.ones(shape, dtype=bool)
        """``[E, N]`` AGVs whose next action :meth:`step` uses (their move has ended)."""
        self.decisions = np.zeros(shape, dtype=np.int64)
        self.ends_at = np.zeros(shape, dtype=np.int64)  # the tick each AGV's running move ends
        self._chosen = np.zeros(shape, dtype=np.int64)  # the move each AGV executes
        self._dest = np.zeros(shape, dtype=np.int64)  # the cell it ends in (its own, if not driving)
        self._static_hit = np.zeros(shape, dtype=bool)
        self._refused = np.zeros(shape, dtype=bool)
        self._active = np.zeros(shape, dtype=bool)  # has a move running
        self._still_since = np.zeros(shape, dtype=np.int64)  # tick of its last change of cell
        self._deadlocked = np.zeros(shape, dtype=bool)
        self.deadlocks = np.zeros(shape)
        """``[E, N]`` stalls counted this episode (once per stall, as in asynchronous physics)."""
        self._ending = np.zeros(shape, dtype=bool)
        self.timing_rng = EnvGenerators(n_envs)
        """Each env's draws of move durations and false echoes (children of its episode seeds)."""

    # ------------------------------------------------------------------ episodes
    def reset(self, seed=None, envs=None, replicate: bool = False, first_episode: int = 0):
        envs = np.ones(self.n_envs, dtype=bool) if envs is None else np.asarray(envs)
        idx = np.flatnonzero(envs)
        if seed is not None and len(idx):
            self.timing_rng.seed((idx[:1] if replicate else idx).tolist(), seed, first_episode, child=True)
            if replicate:
                self.timing_rng.copy(idx[0], idx[1:].tolist())
        out = super().reset(seed=seed, envs=envs, replicate=replicate, first_episode=first_episode)
        self.ticks[envs] = 0
        self.ready[envs] = True
        self.decisions[envs] = 0
        self.ends_at[envs] = 0
        self._active[envs] = False
        self._still_since[envs] = 0
        self._deadlocked[envs] = False
        self.deadlocks[envs] = 0
        return out

    def step(self, actions, spent=None) -> StepResult:
        """Start the ready AGVs' ``actions`` ``[E, N]``, advance one tick, then count the AGVs
        whose move ended in it. ``spent``: the decisions each action spends (:func:`charged`; one
        each by default). Returns the worlds' :class:`~agvsim.worlds.StepResult`."""
        a = self._check_actions(actions)
        running = ~self.ended[:, None]
        start = self.ready & running
        spend = charged(start & ~self.frozen, spent)  # checked before anything changes
        self._begin(start, np.where(self.frozen, _WAIT, a), spend)
        now = self.ticks[:, None] + 1
        self._ending = self._active & running & (self.ends_at <= now)
        self._active &= ~self._ending
        self._acting = self._ending
        before = self.pos
        try:
            result = GridCore.step(self, self._chosen.copy())
        finally:
            self._acting = None
        self.ready = self._ending & (~self._out_of_decisions() | self.frozen)
        self._watch_deadlocks(before)
        return result

    def _watch_deadlocks(self, before: np.ndarray) -> None:
        """Count the AGVs on duty, with decisions left, that have just spent ``deadlock_steps``
        ticks on one cell."""
        spent = self._out_of_decisions()  # waits for the episode's end
        driving = self._active & (self._dest != self.pos)  # on its way: moving, as a pose would
        fresh = (self.pos != before) | (self.phase == IDLE) | self.frozen | spent | driving
        self._still_since = np.where(fresh, self.t[:, None], self._still_since)
        self._deadlocked &= ~fresh
        stuck = ~self._deadlocked & (self.t[:, None] - self._still_since >= self.timing.deadlock_steps)
        self.deadlocks += stuck
        self._deadlocked |= stuck

    def _begin(self, start: np.ndarray, a: np.ndarray, spend: np.ndarray) -> None:
        """Resolve the moves ``a`` of the AGVs of mask ``start`` against every claimed cell, claim
        the cells of those that drive, draw how long each takes and charge each the decisions
        ``spend``."""
        self.decisions += spend
        if not start.any():
            return
        a = np.where(start, a, _WAIT)
        waited = a == _WAIT
        dest, moving, static_hit = self._plan(a, waited)
        refused = self._resolve(self.pos, dest, moving)
        claimed = self.occupant[dest + self._cell_offset] >= 0
        refused |= moving & claimed  # nobody enters a cell held by an AGV that is leaving it
        drives = moving & ~refused
        self.occupant[(dest + self._cell_offset)[drives]] = self._agent_id[drives]
        turns = _QUARTER_TURNS[self.last_dir * len(Move) + a]
        if self.table is None:
            ticks = np.full(a.shape, self.timing.wait_steps, dtype=np.int64)
            ticks[drives] = self.timing.straight_steps + self.timing.turn_steps * turns[drives]
            if self.timing.jitter > 0:
                ticks += drives * self._extra_ticks(drives.any(axis=1), self.timing.jitter)
        else:
            ticks = self._table_ticks(start, drives, turns)
        self._chosen[start], self._dest[start] = a[start], np.where(drives, dest, self.pos)[start]
        self._static_hit[start], self._refused[start] = static_hit[start], refused[start]
        self.ends_at[start] = (self.ticks[:, None] + ticks)[start]
        self._active |= start

    def _table_ticks(self, start: np.ndarray, drives: np.ndarray, turns: np.ndarray) -> np.ndarray:
        """``[E, N]`` ticks of the moves starting (mask ``start``) from the calibrated table: a
        drive's kind is its quarter turns (0, 1, 2), anything else (a wait, a refused move) waits."""
        moves = self.table.moves()  # straight, quarter, half, wait
        kind = np.where(drives, turns, 3)
        ticks = np.array([m.ticks for m in moves], dtype=np.int64)[kind]
        tail = np.array([m.tail for m in moves])[kind]
        return ticks + start * self._extra_ticks(start.any(axis=1), tail)

    def _extra_ticks(self, envs: np.ndarray, tail) -> np.ndarray:
        """``[E, N]`` geometric extra ticks (failures before the first success, each further
        tick with probability ``tail``: a number, or ``[E, N]`` per AGV) for the ``envs`` where a
        move starts, each drawn from that env's generator only (0 elsewhere): an env's durations
        must not depend on what the other envs of its batch do (the seed rule)."""
        per_agv = np.ndim(tail) > 0
        p = 1.0 - (np.asarray(tail) if per_agv else float(tail))
        extra = np.zeros((self.n_envs, self.n_agvs), dtype=np.int64)
        generators = self.timing_rng.generators
        for e in np.flatnonzero(envs).tolist():
            extra[e] = generators[e].geometric(p[e] if per_agv else p, self.n_agvs) - 1
        return extra

    def _out_of_decisions(self) -> np.ndarray:
        return out_of_decisions(self.decisions, self._active, self.config.max_steps)

    def clock(self) -> np.ndarray:
        """``[E]`` seconds since each env's episode began: ticks x :attr:`tick_s`."""
        return self.ticks.astype(np.float64) * self.tick_s

    # ------------------------------------------------------------------ GridCore hooks
    def _advance_clock(self) -> None:
        self.ticks += 1
        if self.table is None:
            self.t += 1
        else:  # grid steps of simulated time, as asynchronous physics counts them
            self.t[:] = np.floor(self.ticks * (self.tick_s / self.step_time) + _EPS).astype(np.int64)

    def _move(self, a: np.ndarray, waited: np.ndarray):
        end = self._ending
        new_pos = np.where(end, self._dest, self.pos)
        moved = end & (new_pos != self.pos)
        return new_pos, moved, end & self._static_hit, end & self._refused

    def _out_of_steps(self) -> np.ndarray:
        return (self._out_of_decisions() | self.settled).all(axis=1)

    def _sensed_blocked(self) -> np.ndarray | None:
        p = self.timing.blocked_noise
        if p <= 0:
            return None
        draws = self.timing_rng.random(np.arange(self.n_envs), 4 * self.n_agvs)
        return draws.reshape(self.n_envs, self.n_agvs, 4) < p

    def episode_metrics(self, envs) -> dict[str, np.ndarray]:
        out = super().episode_metrics(envs)
        envs = np.atleast_1d(envs)
        out["decisions"] = self.decisions[envs].sum(axis=1).astype(np.float64)
        out["deadlocks"] = self.deadlocks[envs].sum(axis=1)
        return out


__all__ = ["AsyncGridConfig", "AsyncGridCore", "charged", "out_of_decisions"]
