"""What chooses moves, what an actor may see of the fleet, and the one episode runner.

Every command that runs episodes (rollout, evaluate, experiment, render, compare, validate) runs
an :class:`Actor` through :func:`run_episodes`, in the grid world or in physics. An actor maps
observations, masks and a read-only :class:`FleetView` to one move per AGV; learned actors read
only ``obs`` and ``mask``, planners read the view (cells, targets, phases, time, failures).

Seed rule (:mod:`agvsim.seeding`): episode ``k`` of a batch seeded with ``seed`` is a function of
``(seed, k)`` alone, in every world and batch size: the runner gives env ``k`` the world seed
:func:`episode_seed` ``(seed, k)`` and hands the actor one generator per env seeded from the same
pair (:func:`actor_rngs`), so an actor that draws random numbers must draw env ``k``'s from
``rngs[k]`` only.

The runner plays ``episodes`` episodes of any :class:`~agvsim.worlds.World` (a registered one,
built by name with :func:`~agvsim.worlds.make_world`), using nothing but that protocol, in batches
of the world's ``n_envs``: a batched world (the grid, many envs at once, no auto-reset) plays
episode ``k`` in env ``k``; a world of one env (physics) plays them in turn. An episode ends when the world ends it
(every AGV finished, or ``max_steps``) or at the first :class:`Stop` condition it meets; a stop
the world cannot honour raises :class:`StopError` before anything runs. :class:`Hook` s see
every reset, step and episode end (videos, traces) and read what happened in a step from its
:class:`~agvsim.worlds.StepResult` events; ``trace=True`` records an :class:`EpisodeTrace` per
episode.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .seeding import RowGenerators, actor_rngs, episode_seed
from .worlds import EVENTS, FleetView, World, make_world, simulated_seconds, step_world

__all__ = [
    "EVENTS",
    "Actor",
    "EpisodeTrace",
    "Episodes",
    "FleetView",
    "Hook",
    "RowGenerators",
    "Stop",
    "StopError",
    "actor_rngs",
    "episode_seed",
    "episode_success",
    "make_world",
    "run_episodes",
    "tasks_per_episode",
]


@runtime_checkable
class Actor(Protocol):
    """Anything that chooses the fleet's moves: random, shortest-path, a planner, a trained policy.

    ``reset`` starts a batch of episodes (one per env, all starting together) and gives the actor
    one generator per env (see the module docstring); ``act`` returns ``[n_envs, n_agvs]`` moves
    (``agvsim.moves.Move`` values), given observations ``[n_envs, n_agvs, dim]`` and int8 masks
    ``[n_envs, n_agvs, 5]``. An actor keeps whatever per-episode state it needs (a window of past
    observations, a plan) and must not write to the view.
    """

    name: str

    def reset(self, view: FleetView, rngs: list[np.random.Generator]) -> None: ...

    def act(self, obs: np.ndarray, mask: np.ndarray, view: FleetView) -> np.ndarray: ...


# ---------------------------------------------------------------------- stops
class StopError(ValueError):
    """A stop condition the world cannot honour (one line naming the condition and why)."""


@dataclass(frozen=True)
class Stop:
    """When an episode ends early; the world's own end (every AGV finished, ``max_steps``) always holds.

    ``steps`` ends it after that many steps, ``tasks`` once that many tasks are done in it, and
    ``sim_seconds`` once that much simulated time has passed (worlds with a clock: physics).
    A video's length becomes one of these where it is filmed (a grid frame per step; physics
    frames by simulated time).
    """

    steps: int | None = None
    tasks: int | None = None
    sim_seconds: float | None = None

    def check(self, world) -> None:
        """Raise :class:`StopError` for a condition ``world`` can never meet."""
        if self.steps is not None and not (_is_int(self.steps) and self.steps >= 0):
            raise StopError(f"stop steps={self.steps!r}: expected an integer >= 0")
        if self.tasks is not None:
            if not (_is_int(self.tasks) and self.tasks >= 1):
                raise StopError(f"stop tasks={self.tasks!r}: expected an integer >= 1")
            if not world.config.lifelong:
                most = tasks_per_episode(world)
                if self.tasks > most:
                    raise StopError(
                        f"stop tasks={self.tasks}: an episode of this world has {most} task(s) and "
                        "ends when they are done; use lifelong mode to deliver more"
                    )
        if self.sim_seconds is not None:
            if not (isinstance(self.sim_seconds, int | float) and self.sim_seconds >= 0):
                raise StopError(f"stop sim_seconds={self.sim_seconds!r}: expected a number >= 0")
            if not world.simulated:
                raise StopError(
                    f"stop sim_seconds={self.sim_seconds}: the grid world has no clock (it counts "
                    "steps); stop it by steps or tasks, or run the physics world"
                )

    def reached(self, world) -> np.ndarray:
        """``[n_envs]`` envs that meet a condition now."""
        hit = np.zeros(world.n_envs, dtype=bool)
        if self.steps is not None:
            hit |= world.t >= self.steps
        if self.tasks is not None:
            hit |= world.task_counts()[1] >= self.tasks
        if self.sim_seconds is not None:
            hit |= simulated_seconds(world) >= self.sim_seconds - 1e-9
        return hit


def _is_int(value) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def tasks_per_episode(world) -> int:
    """Tasks an episode of ``world`` starts with (its order log's, or ``n_tasks``/one per AGV)."""
    gen = world.tasks
    return int(gen.csv_batch.valid.sum()) if gen.csv_batch is not None else int(gen.n)


# ---------------------------------------------------------------------- hooks and traces
class Hook:
    """Called by :func:`run_episodes` in this order, for every batch: ``on_reset`` once, then
    ``on_step`` after every step, and ``on_end`` for each episode in the step it ends (env order).
    Subclass and override what you need; the world must not be changed except through its
    events (``insert_task``, ``fail_agv``, ``set_io``)."""

    def on_reset(self, world, episodes: np.ndarray) -> None:
        """A batch started: env ``e`` plays episode ``episodes[e]``."""

    def on_step(self, world, actions: np.ndarray, result, running: np.ndarray) -> None:
        """The world stepped with ``actions`` and returned ``result`` (its ``events`` say what
        happened, e.g. :func:`~agvsim.worlds.deliveries`); ``running`` marks the envs whose
        episode goes on being recorded (those ending in this step included)."""

    def on_end(self, world, env: int, episode: int, metrics: dict[str, float]) -> None:
        """Episode ``episode`` (in env ``env``) ended with ``metrics``."""


@dataclass
class EpisodeTrace:
    """What happened in one episode, step by step (``T`` steps, ``N`` AGVs)."""

    cells: np.ndarray
    """``[T + 1, N]`` cell of each AGV after reset and after every step."""
    moves: np.ndarray
    """``[T, N]`` the moves the actor chose."""
    events: list[tuple[int, int, str]]
    """``(step, agv, kind)`` in step order, kinds from :data:`EVENTS` (step 1 is the first step)."""
    poses: np.ndarray | None = None
    """Physics: ``[T + 1, N, 3]`` x, y (m) and yaw (rad) of each AGV."""
    contacts: np.ndarray | None = None
    """Physics: ``[T, N, kinds]`` physics ticks in contact during each step, by
    ``agvsim.physics.index.CONTACT_KINDS``."""
    targets: np.ndarray | None = None
    """``[T + 1, N]`` cell each AGV was heading for (its own cell when idle); with ``phases``,
    ``kinds``, ``failed``, ``done`` and ``io_open``, what a frame of the episode shows, so a saved
    trace can be drawn (:mod:`agvsim.render.trace_replay`) without simulating again."""
    phases: np.ndarray | None = None
    """``[T + 1, N]`` leg of each AGV's task (``agvsim.grid.lifecycle`` IDLE, LEG1, LEG2, PARK)."""
    kinds: np.ndarray | None = None
    """``[T + 1, N]`` kind of each AGV's task (``agvsim.tasks`` INBOUND, OUTBOUND)."""
    failed: np.ndarray | None = None
    """``[T + 1, N]`` AGVs broken down."""
    done: np.ndarray | None = None
    """``[T + 1, N]`` AGVs finished (episode mode)."""
    io_open: np.ndarray | None = None
    """``[T + 1, n_io]`` which I/O points were open."""
    times: np.ndarray | None = None
    """Physics: ``[T + 1]`` simulated seconds since the episode began."""


_STATE = ("target", "phase", "kind", "failed", "done", "io_open")
"""The per-step world state a trace records for drawing: :class:`~agvsim.worlds.FleetView` fields,
recorded as the :class:`EpisodeTrace` fields ``targets``, ``phases``, ``kinds``, ``failed``,
``done`` and ``io_open``."""
_TRACE_FIELD = dict(zip(_STATE, ("targets", "phases", "kinds", "failed", "done", "io_open"), strict=True))


class _Tracer(Hook):
    """The hook behind ``trace=True``: records the world's state and its step events."""

    def __init__(self):
        self.traces: dict[int, EpisodeTrace] = {}

    def on_reset(self, world, episodes):
        self.episodes = episodes
        self.view = world.view
        self.cells, self.moves, self.events = [world.pos.copy()], [], [[] for _ in episodes]
        self.physics = world.simulated  # poses, contacts and simulated times
        self.poses, self.contacts = ([world.poses()], []) if self.physics else (None, None)
        self.state = {name: [getattr(self.view, name).copy()] for name in _STATE}
        self.times = [world.clock()] if self.physics else None

    def on_step(self, world, actions, result, running):
        self.cells.append(world.pos.copy())
        self.moves.append(np.array(actions, dtype=np.int64))
        if self.physics:
            self.poses.append(world.poses())
            self.contacts.append(world.contacts())
            self.times.append(world.clock())
        for name in _STATE:
            self.state[name].append(getattr(self.view, name).copy())
        step = len(self.moves)
        for kind, happened in result.events.items():
            e, i = np.nonzero(happened & running[:, None])
            for env, agv in zip(e.tolist(), i.tolist(), strict=True):
                self.events[env].append((step, agv, kind))

    def on_end(self, world, env, episode, metrics):
        self.traces[episode] = EpisodeTrace(
            cells=np.stack(self.cells)[:, env],
            moves=np.stack(self.moves)[:, env] if self.moves else np.zeros((0, world.n_agvs), np.int64),
            events=self.events[env],
            poses=np.stack(self.poses)[:, env] if self.physics else None,
            contacts=(np.stack(self.contacts)[:, env] if self.contacts else None) if self.physics else None,
            times=np.stack(self.times)[:, env] if self.physics else None,
            **{_TRACE_FIELD[name]: np.stack(states)[:, env] for name, states in self.state.items()},
        )


# ---------------------------------------------------------------------- the runner
@dataclass
class Episodes:
    """What :func:`run_episodes` returns: per-episode metrics, and traces when asked for."""

    metrics: list[dict[str, float]]
    """Episode ``k``'s metrics: the world's ``episode_metrics`` when it ended, plus ``success``."""
    traces: list[EpisodeTrace] | None = None
    """Episode ``k``'s trace (``trace=True``)."""


def run_episodes(
    world: World,
    actor: Actor,
    episodes: int = 1,
    seed: int = 0,
    stop: Stop | None = None,
    hooks: Sequence[Hook] = (),
    trace: bool = False,
    task_seed: int | None = None,
    first_episode: int = 0,
) -> Episodes:
    """Play ``episodes`` seeded episodes of ``world`` with ``actor``; returns their metrics.

    Args:
        world: a :class:`~agvsim.worlds.World` without auto-reset (see
            :func:`~agvsim.worlds.make_world`); it is reset here, batch by batch (``n_envs``
            episodes each).
        actor: what moves the AGVs (:mod:`agvsim.actors` makes one from a name or checkpoint).
        episodes: how many; episode ``k`` is episode ``k`` of ``seed`` (the seed rule).
        seed: seeds the world and the actor's generators.
        stop: conditions that end an episode early (:class:`Stop`); checked before anything runs.
        hooks: :class:`Hook` s called on every reset, step and episode end, in order.
        trace: also record an :class:`EpisodeTrace` per episode.
        task_seed: every episode starts the same fixed task set, episode 0 of ``task_seed``
            (what a run with ``fixed_tasks`` trained on), while the actor's generators still
            come from ``(seed, k)``.
        first_episode: play episodes ``first_episode .. first_episode + episodes - 1`` of ``seed``
            (one share of a longer run, e.g. a process's chunk): each gets the world seed, actor
            generator and hook episode number it has in the full run, so the shares' metrics,
            in order, are the full run's. ``metrics[j]`` is episode ``first_episode + j``.

    ``success`` is 1 when every task of the episode was delivered (episode mode) and NaN in
    lifelong mode, where tasks never run out.
    """
    if not _is_int(episodes) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if not _is_int(first_episode) or first_episode < 0:
        raise ValueError(f"first_episode must be an integer >= 0, got {first_episode!r}")
    if getattr(world, "autoreset", False):
        raise ValueError("run_episodes needs a world without autoreset (it resets each batch itself)")
    stop = stop or Stop()
    stop.check(world)
    tracer = _Tracer() if trace else None
    hooks = [*hooks, *([tracer] if tracer is not None else [])]
    view = world.view
    n_envs = world.n_envs
    end = first_episode + episodes
    metrics: dict[int, dict[str, float]] = {}  # by episode number
    for first in range(first_episode, end, n_envs):
        ks = np.arange(first, first + n_envs)
        if task_seed is None:
            obs, mask = world.reset(seed=seed, first_episode=first)
        else:
            obs, mask = world.reset(seed=task_seed, replicate=True)
        actor.reset(view, actor_rngs(seed, ks.tolist()))
        for hook in hooks:
            hook.on_reset(world, ks)
        running = ks < end  # a last batch's spare envs play along, unrecorded
        running = _end(world, running, stop.reached(world), ks, metrics, hooks)
        while running.any():
            actions = actor.act(obs, mask, view)
            result = step_world(world, actions, actor)
            obs, mask = result.obs, result.mask
            for hook in hooks:
                hook.on_step(world, actions, result, running)
            over = result.terminated | result.truncated | stop.reached(world)
            running = _end(world, running, over, ks, metrics, hooks)
    played = range(first_episode, end)
    traces = None if tracer is None else [tracer.traces[k] for k in played]
    return Episodes([metrics[k] for k in played], traces)


def _end(world, running, over, ks, metrics, hooks) -> np.ndarray:
    """Record the metrics of running envs that are ``over``; the envs still running."""
    ending = np.flatnonzero(running & over)
    if len(ending):
        values = world.episode_metrics(ending)
        success = episode_success(world, ending)
        for j, env in enumerate(ending.tolist()):
            m = {name: float(v[j]) for name, v in values.items()}
            m["success"] = float(success[j])
            metrics[int(ks[env])] = m
            for hook in hooks:
                hook.on_end(world, env, int(ks[env]), m)
    return running & ~over


def episode_success(world, envs: np.ndarray) -> np.ndarray:
    """1 where every task created in the episode was delivered; NaN in lifelong mode."""
    if world.config.lifelong:
        return np.full(len(envs), math.nan)
    created, delivered = world.task_counts()
    return (delivered[envs] == created[envs]).astype(np.float64)
