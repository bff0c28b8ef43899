"""The batched multi-AGV grid world: ``n_envs`` warehouses x ``n_agvs`` AGVs stepped as arrays.

Every per-AGV quantity is an ``[n_envs, n_agvs]`` array and :meth:`GridCore.step` is array code
over all of them; the only Python loops run over conflict-resolution rounds, over the few
AGVs that need a parking cell or a task in the same step, and over the envs that draw random
numbers in that step (each env has its own generator: the seed rule of :mod:`agvsim.seeding`),
never over AGVs or all envs.

Conflict rule (deterministic; no two AGVs ever share a cell or pass through each other):
  1. A move into a static obstacle, off the grid or against a one-way lane is refused.
  2. A move into a cell whose AGV stays is refused.
  3. Two AGVs that would swap cells are both refused.
  4. Of several AGVs moving into one cell, the one with the highest priority moves and the
     others are refused; priority rotates every step (AGV ``(t + k) mod n`` has the k-th
     highest priority at step ``t``), so no AGV is favoured for ever.
  Refused AGVs stay, which can refuse the AGVs behind them: rule 2 repeats until nothing
  changes. A refused AGV earns ``r_o``. Following an AGV that leaves its cell is allowed.

The task life cycle (legs, parking, assignment) is in :mod:`agvsim.grid.lifecycle`; ``r_d`` is
paid at the end of ``LEG1`` (the shelf, or the input point) and ``LEG2`` (the output point, or
the shelf).

Events while running (each names an env; a bad env, AGV or I/O index, or an env whose episode
has ended or not started, raises :class:`EventError` naming the event, the env and the value):

- ``insert_task(env, shelf, kind, io, release)``: the task joins the env's queue with release
  ``release`` (default: now; earlier than the env's current step is refused); an idle AGV takes
  it at the end of the next step from its release on. Finished AGVs of the env become available
  again (episode mode), so the episode does not end while it is queued and a working AGV exists.
- ``fail_agv(env, agv)``: the AGV stops where it is for the rest of the episode and becomes an
  obstacle: the env's distance fields route around it from now on (:mod:`agvsim.grid.routing`).
  Its task, if it had one, goes back to the queue (same id and release) and finished AGVs become
  available again. Every other AGV of the env whose target it cut off chooses again: another
  side of the shelf, another I/O point, another parking cell, or it gives its task back.
- ``set_io(env, io, open)``: closing a point turns the AGVs heading there to the nearest usable
  point of its role, or makes them wait for one at a parking cell (``io_wait``); opening one sends
  the nearest waiting AGV of its role there (the next one once that one has left its approach).

``task_accounting(env)`` proves every task is queued, in progress or done exactly once, and
counts the queued tasks that failed AGVs made unreachable (``blocked``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..layout import Layout
from ..metrics import COUNTERS, episode_summaries
from ..moves import N_MOVES, QUARTER_TURNS, Move
from ..observers import make_observer
from ..reward import TERMS, as_dict, reward_terms, total
from ..seeding import EnvGenerators
from ..tasks import INBOUND, OUTBOUND, TaskBatch, TaskError, TaskGenerator
from ..worlds import FleetView, StepEvents, StepResult, read_only
from .config import GridConfig
from .lifecycle import IDLE, LEG1, LEG2, PARK, PHASES, TIER_COST, TaskLifecycle, any_true
from .queue import TaskQueue
from .routing import EnvDistances
from .yielding import YieldRule

_WAIT = int(Move.WAIT)  # a plain int: comparing arrays with an IntEnum member is slow
_NO_ENVS = np.zeros(0, dtype=np.int64)
_any = any_true
__all__ = ["IDLE", "LEG1", "LEG2", "PARK", "PHASES", "EventError", "GridCore", "StepResult"]


class EventError(ValueError):
    """An event (``insert_task``, ``fail_agv``, ``set_io``) the world cannot take: the message names
    the event, the env and the bad value."""


ENV_STATE = (
    "target",
    "target_io",
    "phase",
    "failed",
    "done",
    "frozen",
    "yielding",
    "io_wait",
    "last_io",
    "last_dir",
    "io_open",
)
"""Per-env state of the task life cycle besides cells, the clock and the task record
(:meth:`GridCore.env_state`)."""


class GridCore(TaskLifecycle, YieldRule):
    """Batched grid world. See the module docstring for the rules; a :class:`~agvsim.worlds.World`."""

    simulated = False
    """Its clock counts steps (:meth:`clock`); physics worlds simulate time."""

    def __init__(
        self, layout: Layout, config: GridConfig | None = None, n_envs: int = 1, autoreset: bool = False
    ):
        config = config or GridConfig()
        config.validate()
        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        self.layout, self.config, self.n_envs, self.autoreset = layout, config, n_envs, autoreset
        n = config.n_agvs
        layout.check_fleet(n)
        self.start_cells = layout.start_cells
        self.tasks = TaskGenerator(layout, config.tasks, n, config.max_steps)  # bad task settings fail here
        self.observer = make_observer(layout, config)  # config.obs: the paper's, or local
        self.spec = self.observer.spec
        # Parking candidates: every cell an AGV may wait on, best tier first (Layout.parking_tier);
        # the tier penalty keeps the worse ones for when the better cells are held or cut off.
        # Layouts whose distance table is small precompute the cost of every candidate from every
        # cell ([P, cells]); larger ones leave it out (None) and search from the AGV instead
        # (lifecycle._choose_parking): one rule, the layout's (Layout.fields.eager).
        self.parking, tier = layout.parking_for(len(self.start_cells))
        self.park_penalty = tier * TIER_COST  # [P]
        self.park_extra = np.full(layout.n_cells, np.inf)  # [cells] the penalty of each candidate
        self.park_extra[self.parking] = self.park_penalty
        self.park_cost = None
        if layout.fields.eager:
            self.park_cost = layout.distances_to(self.parking) + self.park_penalty[:, None]  # [P, cells]
        self.io_cells = layout.io_cells
        self.io_dist = layout.distances_to(self.io_cells).astype(np.float64)  # [n_io, cells]
        # Moves from each I/O point to every cell, and how far an AGV leaving it must get before
        # a waiting AGV is sent in: as far as the nearest quiet cell (the end of its approach).
        self.io_out = layout.distances_from(self.io_cells)  # [n_io, cells]
        quiet = np.flatnonzero((layout.parking_tier >= 0) & (layout.parking_tier <= 1))
        self.io_clear = self.io_out[:, quiet].min(axis=1) if len(quiet) else np.ones(len(self.io_cells))
        self.pick_cells = layout.pick_cells
        self._is_io = np.zeros(layout.n_cells, dtype=bool)
        self._is_io[self.io_cells] = True
        self.next_flat = layout.next_cell.reshape(-1)
        self.routes = EnvDistances(layout, n_envs)  # per-env fields once an AGV has failed there
        self.step_time = config.cell_size / config.speed
        # The seed rule (agvsim.seeding): each env draws from its own generator; `rng` only seeds
        # batches for callers that start batch after batch without choosing seeds (training).
        self.env_rng = EnvGenerators(n_envs)
        self.rng = np.random.default_rng()
        self.queue = TaskQueue(n_envs)
        shape = (n_envs, n)
        self.pos = np.zeros(shape, dtype=np.int64)
        self.target = np.zeros(shape, dtype=np.int64)
        self.target_io = np.full(shape, -1, dtype=np.int64)
        self.phase = np.zeros(shape, dtype=np.int8)
        self.failed = np.zeros(shape, dtype=bool)
        self.done = np.zeros(shape, dtype=bool)
        self.frozen = np.zeros(shape, dtype=bool)  # AGVs that never move: failed | done (finished="park")
        self._yield = config.finished == "yield"
        self.yielding = np.zeros(shape, dtype=bool)
        """Finished AGVs driving out of a working AGV's way (``finished="yield"``, :mod:`.yielding`)."""
        self.io_wait = np.zeros(shape, dtype=bool)
        """AGVs on an I/O leg waiting for a point of its role (none open and reachable, or the free
        ones are serving others): they wait at a parking cell, see :mod:`agvsim.grid.lifecycle`."""
        self.io_wait_steps = np.zeros(shape)  # steps each AGV spent waiting for a point
        self.last_io = np.full(shape, -1, dtype=np.int64)  # point of the AGV's last arrival, if any
        self.ended = np.ones(n_envs, dtype=bool)  # no running episode (before reset, after the end)
        self.last_dir = np.zeros(shape, dtype=np.int64)
        self.task = {
            "kind": np.zeros(shape, dtype=np.int8),
            "shelf": np.zeros(shape, dtype=np.int64),
            "io": np.full(shape, -1, dtype=np.int64),
            "release": np.zeros(shape, dtype=np.int64),
            "task_id": np.full(shape, -1, dtype=np.int64),
        }
        self._task_start = np.zeros((2, *shape))  # duty_steps and turns when the task began
        self._quarter_turns = QUARTER_TURNS.reshape(-1)
        self.t = np.zeros(n_envs, dtype=np.int64)
        self.io_open = np.zeros((n_envs, len(self.io_cells)), dtype=bool)
        self._counter_block = np.zeros((len(COUNTERS), *shape))  # rows in COUNTERS order
        self.counters = dict(zip(COUNTERS, self._counter_block, strict=True))  # named views
        self._increment = np.zeros((len(COUNTERS), *shape))
        self.returns = np.zeros((len(TERMS), *shape))  # summed reward terms, TERMS order
        self._io_changed = False
        self._closed_io = False
        self._io_waiting = False  # some AGV may be waiting for a point (io_wait.any(), kept lazily)
        self._env_col = np.arange(n_envs)[:, None]
        self._cell_offset = self._env_col * layout.n_cells
        self._agent_id = np.arange(n_envs * n).reshape(shape)  # flat id of each AGV
        # Which AGV stands on each cell of each env (-1: nobody), kept up to date by step/reset.
        self.occupant = np.full(n_envs * layout.n_cells, -1, dtype=np.int64)
        self._claim = np.zeros(n_envs * layout.n_cells, dtype=np.int64)  # scratch for _resolve
        self._agent_row = np.arange(n)[None, :]
        self.ready = np.ones(shape, dtype=bool)
        """``[E, N]`` AGVs whose entry of the next actions :meth:`step` uses: all, on the grid."""
        self.last_events: StepEvents | None = None
        """The latest step's events (None after a reset, before the first step)."""
        self._acting: np.ndarray | None = None
        """``[E, N]`` the AGVs that take part in this step, or None (every AGV, as on the grid).
        Worlds whose AGVs move out of step (asynchronous physics) set it before stepping: the
        others neither act nor are counted, and the step's facts come from :meth:`_move`."""

    # ================================================================== public API
    @property
    def n_agvs(self) -> int:
        return self.config.n_agvs

    def reset(
        self,
        seed: int | None = None,
        envs: np.ndarray | None = None,
        replicate: bool = False,
        first_episode: int = 0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Start new episodes in the envs of boolean mask ``envs`` (all by default).

        The seed rule (:mod:`agvsim.seeding`): with a ``seed``, env ``e`` starts episode
        ``first_episode + e`` of that seed. Every random draw that shapes it (start cells,
        tasks and lifelong top-ups, random assignment) comes from the env's own generator,
        seeded by ``episode_seed(seed, first_episode + e)``, so an episode is the same whatever
        the batch size, the world and the command; the same seed and actions give the same
        episode, bit for bit. Without a seed each env goes on drawing from its own generator
        (an auto-reset env's next episode). With ``replicate`` every env in ``envs`` starts
        the episode of the first one (start cells, tasks, assignment and its generator), e.g.
        to train on one fixed task set, as the paper's experiment groups do: ``reset(seed,
        replicate=True)`` gives every env episode 0 of ``seed``. Returns observations and
        masks of all envs.
        """
        if envs is None:
            envs = np.ones(self.n_envs, dtype=bool)
        else:
            envs = np.asarray(envs)
            if envs.dtype != bool or envs.shape != (self.n_envs,):
                raise ValueError(
                    f"reset envs must be a boolean mask of shape ({self.n_envs},), got {envs.dtype} {envs.shape}"
                )
        idx = np.flatnonzero(envs)
        k = len(idx)
        if k:
            draw = idx[:1] if replicate else idx  # the envs whose episode is drawn here
            if seed is not None:
                self.env_rng.seed(draw.tolist(), seed, first_episode)
            n = self.n_agvs
            keys = self.env_rng.random(draw, len(self.start_cells))
            self.occupant.reshape(self.n_envs, -1)[envs] = -1
            self.pos[envs] = self.start_cells[np.argsort(keys, axis=1)[:, :n]]  # one row: every env
            self.occupant[(self.pos + self._cell_offset)[envs]] = self._agent_id[envs]
            self.target[envs] = self.pos[envs]
            self.target_io[envs] = -1
            self.phase[envs] = IDLE
            self.failed[envs] = False
            self.done[envs] = False
            self.frozen[envs] = False
            self.yielding[envs] = False
            self.io_wait[envs] = False
            self.io_wait_steps[envs] = 0
            self.last_io[envs] = -1
            self.ended[envs] = False
            self.routes.clear(envs)
            self.last_dir[envs] = 0
            self.task["task_id"][envs] = -1
            self.t[envs] = 0
            self.io_open[envs] = self.layout.io_open
            self._closed_io = not self.io_open.all()
            self._counter_block[:, envs] = 0
            self.returns[:, envs] = 0
            self.queue.clear(envs)
            self.queue.add(draw, self._new_tasks(draw, np.zeros(len(draw), dtype=np.int64)))
            drawn = np.zeros(self.n_envs, dtype=bool)
            drawn[draw] = True
            self._assign(drawn)
            if replicate and k > 1:
                self._replicate(idx)
        self.last_events = None
        return self._observe()

    def _replicate(self, envs: np.ndarray) -> None:
        """Copy the whole state of env ``envs[0]`` (and its generator) into the other envs of ``envs``."""
        src, dst = envs[0], envs[1:]
        per_env = [self.pos, self.target, self.target_io, self.phase, self.failed, self.done, self.frozen]
        per_env += [self.yielding, self.io_wait, self.io_wait_steps, self.last_io, self.ended]
        per_env += [self.last_dir, self.t, self.io_open, *self.task.values()]
        per_env += [
            getattr(self.queue, name) for name in ("valid", "kind", "shelf", "io", "release", "task_id")
        ]
        occupant = self.occupant.reshape(self.n_envs, -1)  # a view: writes land in self.occupant
        per_env += [self.queue.created, self.queue.done, occupant]
        for array in per_env:
            array[dst] = array[src]
        for stacked in (self._task_start, self._counter_block, self.returns):
            stacked[:, dst] = stacked[:, src, None]
        occupant[dst] = np.where(
            occupant[dst] >= 0, occupant[dst] - src * self.n_agvs + dst[:, None] * self.n_agvs, -1
        )
        self.env_rng.copy(src, dst.tolist())

    def step(self, actions) -> StepResult:
        """Advance every env by one step with ``actions`` ``[E, N]`` (``Move`` values)."""
        cfg = self.config
        a = self._check_actions(actions)
        if self._io_changed or self._io_waiting:
            self._retarget_io()
        frozen = self.frozen
        if _any(frozen):
            a = np.where(frozen, _WAIT, a)
        on_duty = self.phase != IDLE  # failed and finished AGVs are always IDLE
        done_before = self.done.copy()
        pos, target = self.pos, self.target
        waited = a == _WAIT
        new_pos, moved, static_hit, refused_by_agv = self._move(a, waited)
        acting = self._acting
        if acting is not None:
            on_duty &= acting

        arrived = on_duty & (new_pos == target)
        at_park = self.phase == PARK
        reached = arrived & ~at_park  # end of leg 1 or leg 2
        if self._closed_io:  # an I/O target only counts while it is open
            has_io = self.target_io >= 0
            reached &= ~has_io | self.io_open[self._env_col, np.maximum(self.target_io, 0)]
        if self._io_waiting:  # a parking cell reached while waiting for a point ends no leg
            reached &= ~self.io_wait
            self.io_wait_steps += self.io_wait if acting is None else self.io_wait & acting
        waits, refused, hits = waited & on_duty, refused_by_agv & on_duty, static_hit & on_duty
        refused_any = refused | hits
        terms = reward_terms(
            cfg.reward,
            on_duty,
            reached,
            self._progress_distance(pos, target),
            self._progress_distance(new_pos, target),
            waits,
            refused_any,
        )
        self.returns += terms
        self._count(a, moved, waits, refused, hits, on_duty)
        if _any(moved):
            mover_id = self._agent_id[moved]
            self.occupant[(pos + self._cell_offset)[moved]] = -1
            self.occupant[(new_pos + self._cell_offset)[moved]] = mover_id
        self.pos = new_pos
        self._advance_clock()
        parked = arrived & at_park
        delivered = reached & (self.phase == LEG2)  # what _advance adds to tasks_done
        if _any(reached) or _any(parked):
            self._advance(reached, parked)
        self._assign()
        if self._yield:
            self._yield_arrived()
            self._make_way()
        events = StepEvents(
            task_done=delivered,
            conflict=refused,
            obstacle_hit=hits,
            finished=self.done & ~done_before,
            failed=np.zeros(delivered.shape, dtype=bool),
            refused=refused_any,
        )

        agent_done = self.settled
        terminated = agent_done.all(axis=1)
        truncated = self._out_of_steps() & ~terminated
        ended = terminated | truncated
        final_envs, final = _NO_ENVS, {}
        if _any(ended):
            final_envs = np.flatnonzero(ended)
            final = self.episode_metrics(final_envs)
            self.ended |= ended
            if self.autoreset:
                self.reset(envs=ended)
        self.last_events = events
        obs, mask = self._observe()
        reward, named = total(terms), as_dict(terms)
        return StepResult(
            obs, mask, reward, named, agent_done, terminated, truncated, final_envs, final, events
        )

    def _check_actions(self, actions) -> np.ndarray:
        """``actions`` as an ``int64`` ``[E, N]`` array of Move values, or a one-line ValueError."""
        a = np.asarray(actions)
        if a.dtype.kind not in "iu":
            raise ValueError(f"actions must be integers (Move values), got dtype {a.dtype}")
        a = a.astype(np.int64, copy=False)
        if a.shape != self.pos.shape:
            raise ValueError(f"actions must have shape {self.pos.shape} (envs, agvs), got {a.shape}")
        if a.view(np.uint64).max() >= N_MOVES:  # negatives read as huge unsigned values
            raise ValueError(f"actions must be Move values 0..{N_MOVES - 1}, got {a.min()}..{a.max()}")
        return a

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        """Observations and masks of the current state (fresh arrays)."""
        return self._observe()

    def env_state(self, env: int) -> dict[str, np.ndarray]:
        """Copies of env ``env``'s task life cycle (:data:`ENV_STATE` and the task record, as
        ``task.<field>``): what :meth:`load_env_state` puts into a one-env world, e.g. to roll
        an actor forward from this state without touching this world."""
        state = {name: getattr(self, name)[env].copy() for name in ENV_STATE}
        state |= {f"task.{k}": v[env].copy() for k, v in self.task.items()}
        return state

    def load_env_state(self, state: dict[str, np.ndarray], cells: np.ndarray) -> None:
        """This one-env world takes ``state`` (from :meth:`env_state` of any world of the same
        layout and fleet) with its AGVs standing in ``cells`` (distinct); its clock stays."""
        for name, value in state.items():
            if name.startswith("task."):
                self.task[name[5:]][0] = value
            else:
                getattr(self, name)[0] = value
        self.ended[:] = False
        self._closed_io = not self.io_open.all()
        self._io_waiting = bool(self.io_wait.any())
        self.occupant[:] = -1
        self.pos[0] = cells
        self.occupant[cells] = np.arange(len(cells))

    def _advance_clock(self) -> None:
        """One step has passed (worlds with their own clock count steps of simulated time)."""
        self.t += 1

    def _out_of_steps(self) -> np.ndarray:
        """``[E]`` envs whose episode has used its ``max_steps``."""
        return self.t >= self.config.max_steps

    @property
    def settled(self) -> np.ndarray:
        """``[E, N]`` AGVs whose part of the episode is over: finished or failed (a fresh array).

        The same as ``frozen`` when finished AGVs park for good; with ``finished="yield"`` a
        finished AGV is settled but not frozen: it still moves to make way.
        """
        return (self.done | self.failed) if self._yield else self.frozen.copy()

    @property
    def view(self) -> FleetView:
        """A read-only window on this world for actors (:class:`~agvsim.worlds.FleetView`)."""
        return FleetView(self)

    def clock(self) -> np.ndarray:
        """``[E]`` seconds since each env's episode began: the grid's estimate, steps x ``step_time``."""
        return self.t.astype(np.float64) * self.step_time

    def poses(self) -> np.ndarray | None:
        """Continuous poses: none on the grid (physics worlds give ``[E, N, 3]``)."""
        return None

    def contacts(self) -> np.ndarray | None:
        """Physics contact ticks of the last step: none on the grid."""
        return None

    def task_counts(self) -> tuple[np.ndarray, np.ndarray]:
        """``([E] tasks created this episode, [E] tasks delivered)`` (read-only views)."""
        return read_only(self.queue.created), read_only(self.queue.done)

    def metrics(self, envs=None) -> dict[str, np.ndarray]:
        """:meth:`episode_metrics` of the envs ``envs`` (all by default)."""
        return self.episode_metrics(np.arange(self.n_envs) if envs is None else envs)

    def episode_metrics(self, envs) -> dict[str, np.ndarray]:
        """Route metrics and reward terms so far (fleet totals), one entry per env of ``envs``."""
        envs = np.atleast_1d(envs)
        counters = {k: v[envs] for k, v in self.counters.items()}
        out = episode_summaries(counters, self.returns[:, envs], self.step_time, self.config.turn_time)
        out["steps"] = self.t[envs].astype(np.float64)
        return out

    def agent_metrics(self, env: int) -> dict[str, np.ndarray]:
        """Per-AGV counters of env ``env`` (copies), plus ``io_wait`` (1 while the AGV waits for an
        open I/O point of its role) and ``io_wait_steps`` (steps it has waited so far)."""
        out = {k: v[env].copy() for k, v in self.counters.items()}
        out["io_wait"] = self.io_wait[env].astype(np.float64)
        out["io_wait_steps"] = self.io_wait_steps[env].copy()
        return out

    # ------------------------------------------------------------------ events
    def insert_task(
        self, env: int, shelf: int, kind: int = OUTBOUND, io: int = -1, release: int | None = None
    ):
        """Add a task to env ``env``'s queue while running; an idle AGV takes it from its release on.

        ``io=-1`` sends the I/O leg to the nearest open point of the role; ``release`` (default:
        the env's current step) must not be earlier than the current step. Finished AGVs of the
        env become available again.
        """
        self._check_env("insert_task", env)
        if not 0 <= shelf < self.layout.n_shelves:
            raise TaskError(f"insert_task: shelf {shelf} is out of range 0..{self.layout.n_shelves - 1}")
        if kind not in (OUTBOUND, INBOUND):
            raise TaskError(f"insert_task: kind must be OUTBOUND (0) or INBOUND (1), got {kind}")
        want_output = kind == OUTBOUND
        role = "output" if want_output else "input"
        if io != -1:
            self._check_index("insert_task", env, "io", io, len(self.io_cells))
            if self.layout.io_is_output[io] != want_output:
                raise TaskError(f"insert_task: io {io} is not an {role} point")
        elif not (self.layout.io_is_output == want_output).any():
            raise TaskError(f"insert_task: layout '{self.layout.name}' has no {role} point")
        self._check_running("insert_task", env)
        now = int(self.t[env])
        if release is None:
            rel = now
        else:
            self._check_index("insert_task", env, "release", release, None)
            rel = int(release)
            if rel > np.iinfo(np.int64).max:
                raise TaskError(f"insert_task: release {rel} is too large (at most {np.iinfo(np.int64).max})")
            if rel < now:
                raise EventError(f"insert_task: release {rel} is before the current step {now} (env {env})")
        one = lambda v, dt: np.array([[v]], dtype=dt)  # noqa: E731
        batch = TaskBatch(
            one(kind, np.int8), one(shelf, np.int64), one(io, np.int64), one(rel, np.int64), one(True, bool)
        )
        self.queue.add(np.array([env]), batch)
        self._wake(env)

    def fail_agv(self, env: int, agv: int) -> None:
        """AGV ``agv`` breaks down for the rest of the episode (module docstring); failing it twice is a no-op."""
        self._check_env("fail_agv", env)
        self._check_index("fail_agv", env, "agv", agv, self.n_agvs)
        self._check_running("fail_agv", env)
        if self.failed[env, agv]:
            return
        if self.phase[env, agv] in (LEG1, LEG2):
            self._give_back(np.array([env]), np.array([agv]))
        self.failed[env, agv] = True
        self.frozen[env, agv] = True
        self.done[env, agv] = False
        self.yielding[env, agv] = False
        if self.last_events is not None:  # the step it follows reports it (StepEvents)
            self.last_events.failed[env, agv] = True
            self.last_events.finished[env, agv] = False
        self.phase[env, agv] = IDLE
        self.target[env, agv] = self.pos[env, agv]
        self.target_io[env, agv] = -1
        self.last_io[env, agv] = -1
        self.task["task_id"][env, agv] = -1
        self.routes.block(env, self.pos[env, self.failed[env]])
        self._reroute(env)

    def set_io(self, env: int, io: int, open: bool) -> None:
        """Open or close I/O point ``io`` of env ``env`` (module docstring)."""
        self._check_env("set_io", env)
        self._check_index("set_io", env, "io", io, len(self.io_cells))
        self._check_running("set_io", env)
        self.io_open[env, io] = bool(open)
        self._closed_io = not self.io_open.all()
        self._retarget_io()  # at once, so observe() already shows the new targets
        self._io_changed = True  # and again before the next step (events may follow)

    def task_accounting(self, env: int) -> dict[str, int]:
        """Tasks of env ``env`` by state; ``created == queued + in_progress + done`` always holds.

        ``blocked`` counts the queued tasks that no working AGV can reach (part of ``queued``).
        """
        in_progress = int(np.isin(self.phase[env], (LEG1, LEG2)).sum())
        return {
            "created": int(self.queue.created[env]),
            "queued": int(self.queue.valid[env].sum()),
            "in_progress": in_progress,
            "done": int(self.queue.done[env]),
            "blocked": len(self.blocked_tasks(env)),
        }

    # ================================================================== internals
    def _wake(self, env: int) -> None:
        """Work came (back) into env ``env``: as the lifecycle says, and its AGVs that finished in
        the latest step are no longer reported finished (StepEvents)."""
        super()._wake(env)
        if self.last_events is not None and not self.config.lifelong:
            self.last_events.finished[env] = False

    def _check_env(self, event: str, env) -> None:
        self._check_index(event, None, "env", env, self.n_envs)

    def _check_index(self, event: str, env, name: str, value, n: int | None) -> None:
        """Raise :class:`EventError` unless ``value`` is an integer in ``0..n-1`` (``n=None``: ``>= 0``)."""
        where = "" if env is None else f" (env {env})"
        if not isinstance(value, (int, np.integer)) or isinstance(value, (bool, np.bool_)):
            raise EventError(f"{event}: {name} must be an integer, got {value!r}{where}")
        if n is None:
            if value < 0:
                raise EventError(f"{event}: {name} {value} is negative{where}")
        elif not 0 <= value < n:
            raise EventError(f"{event}: {name} {value} is out of range 0..{n - 1}{where}")

    def _check_running(self, event: str, env: int) -> None:
        if self.ended[env]:
            raise EventError(
                f"{event}: env {env} has no running episode at step {int(self.t[env])} "
                "(it has ended, or was never reset); reset it first"
            )

    def _new_tasks(self, envs: np.ndarray, t0: np.ndarray) -> TaskBatch:
        """A batch of tasks for each env of index array ``envs``, drawn from its own generator."""
        batch = self.tasks.sample(len(envs), self.env_rng.rows(envs.tolist()))
        return replace(batch, release=batch.release + t0[:, None])

    def _progress_distance(self, cell: np.ndarray, target: np.ndarray) -> np.ndarray:
        if self.config.progress == "path":
            return self.path_distance(self._env_col, target, cell).astype(np.float32)
        return self.observer.distances(cell, target)

    def _move(self, a: np.ndarray, waited: np.ndarray):
        """Carry out the moves: ``(new_pos, moved, static_hit, refused_by_agv)``, all ``[E, N]``.

        On the grid a move follows the move table and the conflict rule. Worlds that execute
        moves differently (physics) override this and keep everything else.
        """
        dest, moving, static_hit = self._plan(a, waited)
        refused_by_agv = self._resolve(self.pos, dest, moving)
        moved = moving & ~refused_by_agv
        return np.where(moved, dest, self.pos), moved, static_hit, refused_by_agv

    def _plan(self, a: np.ndarray, waited: np.ndarray):
        """Where the move table sends each AGV: ``(dest, moving, static_hit)``, before other AGVs count."""
        dest = self.next_flat[self.pos * N_MOVES + a]
        moving = dest != self.pos
        return dest, moving, moving != ~waited  # asked to move, but the table kept it in place

    def _resolve(self, pos: np.ndarray, dest: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """Moves refused because of other AGVs (rules 2-4 of the module docstring)."""
        gpos, gdest = (pos + self._cell_offset).reshape(-1), (dest + self._cell_offset).reshape(-1)
        mv = moving.reshape(-1)
        movers = mv.nonzero()[0]
        j = self.occupant[gdest]  # the AGV standing where each AGV wants to go (-1: nobody)
        # Duplicate destinations: write each mover's id into its destination; a cell claimed
        # twice keeps one id, so at least one claimant reads back someone else's.
        self._claim[gdest[movers]] = movers
        clash = self._claim[gdest[movers]] != movers
        blocked_ahead = mv & (j >= 0)
        if not (_any(clash) or _any(blocked_ahead)):
            return np.zeros(pos.shape, dtype=bool)
        mv = mv.copy()
        ahead = np.maximum(j, 0)
        swap = blocked_ahead & mv[ahead] & (gdest[ahead] == gpos)
        losers = np.zeros_like(mv)
        if _any(clash):  # rule 4: of the claimants of one cell, the highest priority moves
            n = self.n_agvs
            rank = ((self._agent_row - self.t[:, None]) % n).reshape(-1)
            order = movers[np.lexsort((rank[movers], gdest[movers]))]
            same_cell = gdest[order[1:]] == gdest[order[:-1]]
            losers[order[1:][same_cell]] = True
        refused = swap | losers
        mv &= ~refused
        while True:  # rule 2, repeated: refused AGVs stay, which can refuse the AGVs behind them
            into_stayer = blocked_ahead & mv & ~mv[ahead]
            if not _any(into_stayer):
                return refused.reshape(pos.shape)
            refused |= into_stayer
            mv &= ~into_stayer

    def _count(self, a, moved, waits, refused, hits, on_duty) -> None:
        """Add this step to the per-AGV counters (one stacked add; rows in ``COUNTERS`` order)."""
        inc = self._increment
        np.multiply(self._quarter_turns[self.last_dir * N_MOVES + a], moved, out=inc[2])  # turns
        np.multiply(moved, self.config.cell_size, out=inc[0])  # path_length
        inc[1], inc[3], inc[4], inc[7] = (
            waits,
            refused,
            hits,
            on_duty,
        )  # waits, conflicts, obstacle_hits, duty_steps
        self._counter_block += inc  # rows 5, 6 (tasks_done, delivery_time) change on arrival only
        self.last_dir = np.where(moved, a, self.last_dir)

    def _time_on_task(self, e: np.ndarray, i: np.ndarray) -> np.ndarray:
        """Estimated seconds since AGVs ``(e, i)`` took their task: steps plus turning."""
        steps = self.counters["duty_steps"][e, i] - self._task_start[0][e, i]
        turns = self.counters["turns"][e, i] - self._task_start[1][e, i]
        return steps * self.step_time + turns * self.config.turn_time

    def _sensed_blocked(self) -> np.ndarray | None:
        """Extra "blocked" flags per AGV and direction ``[E, N, 4]`` from sensors (none on the grid)."""
        return None

    def _observe(self, pos: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Observations and masks with the AGVs on ``pos`` (default: their cells, ``self.pos``)."""
        occupied = (self.occupant >= 0).reshape(self.n_envs, -1)
        pos = self.pos if pos is None else pos
        obs, mask = self.observer.observe(
            pos, self.target, occupied, self._sensed_blocked(), heading=self.last_dir, phase=self.phase
        )
        frozen = self.frozen
        if _any(frozen):
            mask[frozen] = (1, 0, 0, 0, 0)
        if not self.config.action_masks:
            mask[~frozen] = 1
        return obs, mask
