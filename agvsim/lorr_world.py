"""A LoRR problem played in the asynchronous grid world: LoRR's tasks, timing and delays.

:class:`LorrWorld` is an :class:`~agvsim.grid.AsyncGridCore` (so any agvsim actor drives it, and
conflicts, claims and move durations are that world's one implementation) with LoRR's rules in
place of the warehouse's task life cycle:

- **Tasks.** ``int(numTasksReveal x teamSize)`` tasks of the task file are revealed (cycling
  through the file, as the start kit does); each time one is finished, the next is revealed.
  A free robot takes the revealed, unassigned task whose first errand is fewest moves away (ties:
  lowest task id; free robots in id order), then visits its errands in order; ``target`` is the
  next errand. A robot is on ``LEG1`` while errands remain after its target and on ``LEG2`` on
  the last one, so the world's deliveries are LoRR's finished tasks. Robots never park.
- **Timing.** Robots start facing east (LoRR orientation 0). A forward move takes
  ``agentCounter`` ticks and so does each quarter turn before it (the asynchronous grid's
  ``straight_steps`` and ``turn_steps``); a wait, or a move the grid refuses, takes one tick.
- **Delays.** ``delayConfig`` draws, at every tick, which robots not already delayed are held up
  and for how long, with LoRR's procedure (Bernoulli per robot, or a Poisson count of randomly
  chosen robots; uniform or clipped-Gaussian durations) from the asynchronous grid's per-env
  timing generators, seeded from ``delayConfig.seed``: a delay of ``d`` ticks holds the robot's
  running move ``d`` ticks longer (or its next move, if it is about to start one).
- **Actions.** Every robot's LoRR action at every tick (``F``, ``R``, ``C``, ``W``) is recorded:
  a move's quarter turns (clockwise for a reversal), then its forward ticks, with delay ticks as
  waits where they fall; :mod:`agvsim.lorr_out` writes them as LoRR's ``actualPaths``.

A LoRR problem is one instance, so the world has one env.
"""

from __future__ import annotations

import numpy as np

from .grid import GridConfig
from .grid.asynchronous import AsyncGridConfig, AsyncGridCore
from .grid.lifecycle import IDLE, LEG1, LEG2
from .lorr import LorrProblem
from .moves import QUARTER_TURNS, Move
from .tasks import TaskBatch

#: LoRR orientation (0 east, 1 south, 2 west, 3 north) of each agvsim direction of travel.
ORIENTATION = {Move.EAST: 0, Move.SOUTH: 1, Move.WEST: 2, Move.NORTH: 3}
_ORI = np.array([-1, 3, 1, 2, 0])  # ORIENTATION by Move value; WAIT has none
FORWARD, CLOCKWISE, COUNTER_CLOCKWISE, WAIT = "F", "R", "C", "W"


def lorr_config(problem: LorrProblem, max_ticks: int) -> tuple[GridConfig, AsyncGridConfig]:
    """The grid and timing configs that play ``problem`` for ``max_ticks`` ticks: lifelong, one
    decision per tick at most, LoRR's action durations, no random jitter (delays replace it)."""
    k = problem.agent_counter
    config = GridConfig(n_agvs=problem.team_size, max_steps=max_ticks, lifelong=True)
    timing = AsyncGridConfig(straight_steps=k, turn_steps=k, jitter=0.0, wait_steps=1)
    return config, timing


class LorrWorld(AsyncGridCore):
    """The asynchronous grid playing a LoRR problem (module docstring)."""

    def __init__(self, problem: LorrProblem, max_ticks: int, config: GridConfig | None = None):
        base, timing = lorr_config(problem, max_ticks)
        super().__init__(problem.layout, config or base, n_envs=1, timing=timing)
        if self.n_agvs != problem.team_size:
            raise ValueError(f"a LoRR world needs n_agvs = teamSize = {problem.team_size}, got {self.n_agvs}")
        self.problem = problem
        self._lorr_on = False

    # ------------------------------------------------------------------ episodes
    def reset(self, seed=None, envs=None, replicate: bool = False, first_episode: int = 0):
        self._lorr_on = False  # the grid's reset draws start cells; LoRR's are placed below
        super().reset(seed=seed, envs=envs, replicate=replicate, first_episode=first_episode)
        n = self.n_agvs
        starts = np.asarray(self.problem.starts, dtype=np.int64)
        self.occupant[:] = -1
        self.pos[0] = starts
        self.occupant[starts] = np.arange(n)
        self.target[0] = starts
        self.last_dir[:] = int(Move.EAST)
        self.timing_rng.seed([0], self.problem.delay.seed, first_episode, child=True)
        self.delay_left = np.zeros(n, dtype=np.int64)
        self.delay_intervals: list[list[list[int]]] = [[] for _ in range(n)]
        self._pending = np.zeros(n, dtype=np.int64)  # delay ticks for a move about to start
        self._script: list[list[str]] = [[] for _ in range(n)]  # the running move's ticks left
        self.actions: list[list[str]] = [[] for _ in range(n)]
        """Each robot's LoRR action at every tick so far."""
        self.start_orientation = [ORIENTATION[Move.EAST]] * n
        self.revealed: dict[int, tuple[int, ...]] = {}  # open or assigned tasks by id
        self.unassigned: list[int] = []
        self.all_tasks: list[tuple[int, int, tuple[int, ...]]] = []
        """``(task id, tick revealed, errand cells)`` of every task revealed so far."""
        self.assigned = np.full(n, -1, dtype=np.int64)
        self.errand = np.zeros(n, dtype=np.int64)  # index of the errand each robot heads to
        self.events: list[list[int]] = []
        """LoRR events ``[tick, robot, task id, errands done]``, one per errand reached."""
        self.schedule: list[list[str]] = [[] for _ in range(n)]  # "tick:task" per assignment
        self.finished_tasks = 0
        self._next_task = 0
        self._lorr_on = True
        self._reveal()
        self._assign()
        return self._observe()

    def step(self, actions, spent=None):
        """Draw this tick's delays, step the asynchronous grid, record every robot's action."""
        self._draw_delays()
        result = super().step(actions, spent)
        for i, script in enumerate(self._script):
            self.actions[i].append(script.pop(0) if script else WAIT)
        return result

    # ------------------------------------------------------------------ delays
    def _draw_delays(self) -> None:
        """LoRR's delay generator for the tick about to run, from env 0's timing generator."""
        cfg = self.problem.delay
        self.delay_left = np.maximum(self.delay_left - 1, 0)
        if cfg.p_delay <= 0:
            return
        rng = self.timing_rng.generators[0]
        available = np.flatnonzero(self.delay_left == 0)
        if not len(available):
            return
        if cfg.event_model == "bernoulli":
            chosen = available[rng.random(len(available)) < cfg.p_delay]
        else:
            count = min(int(rng.poisson(self.n_agvs * cfg.p_delay)), len(available))
            chosen = rng.permutation(available)[:count] if count else available[:0]
        tick = int(self.t[0])
        for i in chosen.tolist():
            d = self._duration(rng)
            self.delay_left[i] = d
            self.delay_intervals[i].append([tick, tick + d])
            if self._active[0, i]:  # the running move pauses for d ticks
                self.ends_at[0, i] += d
                self._script[i][:0] = [WAIT] * d
            else:  # its next move (it starts one this tick) begins with them
                self._pending[i] += d

    def _duration(self, rng: np.random.Generator) -> int:
        cfg = self.problem.delay
        low, high = cfg.min_delay, cfg.max_delay
        if low == high:
            return low
        if cfg.duration_model == "uniform":
            return int(rng.integers(low, high + 1))
        span = high - low
        mean, std = low + span * cfg.gauss_mean_ratio, span * cfg.gauss_std_ratio
        value = mean if std <= 0 else rng.normal(mean, std)
        return int(min(max(np.floor(value + 0.5), low), high))  # rounded half up, clipped

    # ------------------------------------------------------------------ moves
    def _begin(self, start: np.ndarray, a: np.ndarray, spend: np.ndarray) -> None:
        turns_from = self.last_dir.copy()
        super()._begin(start, a, spend)
        k = self.problem.agent_counter
        for i in np.flatnonzero(start[0]).tolist():
            move = int(self._chosen[0, i])
            if self._dest[0, i] != self.pos[0, i]:  # it drives: turns, then forward
                turns = int(QUARTER_TURNS[turns_from[0, i], move])
                ori_from, ori_to = _ORI[turns_from[0, i]], _ORI[move]
                turn = COUNTER_CLOCKWISE if turns == 1 and (ori_from - ori_to) % 4 == 1 else CLOCKWISE
                script = [turn] * (k * turns) + [FORWARD] * k
            else:
                script = [WAIT] * self.timing.wait_steps
            pending = int(self._pending[i])
            if pending:
                self.ends_at[0, i] += pending
                self._pending[i] = 0
            self._script[i] = [WAIT] * pending + script

    # ------------------------------------------------------------------ LoRR's task rule
    def _new_tasks(self, envs, t0):
        return TaskBatch.empty(len(envs), 0)  # LoRR's tasks come from its task file, below

    def _reveal(self) -> None:
        tasks, tick = self.problem.tasks, int(self.t[0])
        while len(self.revealed) < self.problem.reveal:
            tid = self._next_task
            errands = tasks[tid % len(tasks)]
            self.revealed[tid] = errands
            self.unassigned.append(tid)
            self.all_tasks.append((tid, tick, errands))
            self.queue.created[0] += 1
            self._next_task += 1

    def _assign(self, envs=None) -> None:
        """Free robots, in id order, take the nearest revealed unassigned task (module docstring)."""
        if not self._lorr_on:
            return
        free = np.flatnonzero(self.assigned < 0)
        if not len(free) or not self.unassigned:
            return
        ids = np.array(self.unassigned, dtype=np.int64)
        firsts = np.array([self.revealed[t][0] for t in self.unassigned], dtype=np.int64)
        dist = self.path_distance(0, firsts[None, :], self.pos[0, free][:, None]).astype(np.int64)
        taken = np.zeros(len(ids), dtype=bool)
        tick = int(self.t[0])
        for row, i in enumerate(free.tolist()):
            if taken.all():
                break
            cost = np.where(taken, np.iinfo(np.int64).max, dist[row])
            j = int(np.argmin(cost))  # first minimum: the lowest id, as ids ascend
            taken[j] = True
            tid = int(ids[j])
            self.assigned[i], self.errand[i] = tid, 0
            self.task["task_id"][0, i] = tid
            self._task_start[0][0, i] = self.counters["duty_steps"][0, i]
            self._task_start[1][0, i] = self.counters["turns"][0, i]
            self.schedule[i].append(f"{tick}:{tid}")
            self._head_on(i)
        self.unassigned = [int(t) for t in ids[~taken]]

    def _head_on(self, i: int) -> None:
        errands = self.revealed[int(self.assigned[i])]
        self.target[0, i] = errands[self.errand[i]]
        self.phase[0, i] = LEG2 if self.errand[i] == len(errands) - 1 else LEG1

    def _advance(self, reached: np.ndarray, parked: np.ndarray) -> None:
        """Robots that reached their errand: the next errand, or the task is finished."""
        tick = int(self.t[0])
        for i in np.flatnonzero(reached[0]).tolist():
            tid = int(self.assigned[i])
            self.errand[i] += 1
            self.events.append([tick, i, tid, int(self.errand[i])])
            if self.errand[i] < len(self.revealed[tid]):
                self._head_on(i)
                continue
            self.counters["tasks_done"][0, i] += 1
            self.counters["delivery_time"][0, i] += self._time_on_task(np.array([0]), np.array([i]))[0]
            self.queue.done[0] += 1
            self.finished_tasks += 1
            del self.revealed[tid]
            self.assigned[i] = -1
            self.task["task_id"][0, i] = -1
            self.phase[0, i] = IDLE
            self.target[0, i] = self.pos[0, i]
        self._reveal()


__all__ = ["ORIENTATION", "LorrWorld", "lorr_config"]
