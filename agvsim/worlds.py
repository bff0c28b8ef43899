"""The world contract: what a world offers the runner, its hooks and validation, and the worlds by name.

Every world (the batched grid, the grid with random move durations, lock-step and asynchronous
physics, or one you add) is used through :class:`World` only: :func:`agvsim.episode.run_episodes`
resets and steps it, hooks read its :class:`StepResult` events and :meth:`World.clock`, actors see
it through a read-only :class:`FleetView`. Worlds are chosen by name from one registry:
:func:`register_world` adds one, :func:`world_names` lists them (the commands' ``--world``
choices, the training config's ``world``, a saved trace's header), :func:`make_world` builds one.
Adding a world is one module plus one :func:`register_world` call (``docs/worlds.md``).

The built-in worlds are registered at the bottom of this module by the dotted path of their
factory, so importing :mod:`agvsim.worlds` imports neither the grid nor MuJoCo, and no world
module has to be imported to list them.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from .layout import Layout

__all__ = [
    "EVENTS",
    "EXECUTIONS",
    "FleetView",
    "StepEvents",
    "StepResult",
    "World",
    "WorldName",
    "WorldEntry",
    "deliveries",
    "make_world",
    "read_only",
    "register_world",
    "simulated_seconds",
    "step_world",
    "world_entry",
    "world_help",
    "world_names",
]

EVENTS = ("task_done", "conflict", "obstacle_hit", "finished", "failed")
"""Kinds of per-AGV events a step reports (:class:`StepEvents`) and an
:class:`~agvsim.episode.EpisodeTrace` records: a delivery, a move refused by another AGV or by a
static obstacle, an AGV finished (episode mode) or broken down."""

EXECUTIONS = ("lockstep", "async", "async-reserve")
"""Values of the ``physics`` world's ``execution`` parameter: ``lockstep`` (every AGV moves
together, refereed by the grid's conflict rule), ``async`` (each AGV decides when its own move
ends, kept apart only by its safety layer and the policy's masks) and ``async-reserve`` (that plus
cell reservation)."""


# ---------------------------------------------------------------------- what a step returns
@dataclass
class StepEvents:
    """What happened to each AGV in one step, ``[n_envs, n_agvs]`` booleans, computed by the world
    from the very increments it adds to its counters, so summed over an episode they are its
    metrics (``task_done`` sums to ``tasks_done``, ``conflict`` to ``conflicts``, ``obstacle_hit``
    to ``obstacle_hits``).

    Breakdowns (``fail_agv``) and new work (``insert_task``, which makes finished AGVs available
    again) are events that hooks fire after a step has returned; they are written into that step's
    events, the world's latest, so a hook that runs after them sees what the step ended with.
    """

    task_done: np.ndarray
    """Delivered a task (the end of its second leg)."""
    conflict: np.ndarray
    """Had its move refused because of another AGV (or, in physics, touched one)."""
    obstacle_hit: np.ndarray
    """Had its move refused by a static obstacle, the edge or a one-way lane (or touched one)."""
    finished: np.ndarray
    """Became finished: parked with nothing left to do (episode mode)."""
    failed: np.ndarray
    """Broke down (by a ``fail_agv`` event after the step)."""
    refused: np.ndarray
    """Had its move refused at all (``conflict | obstacle_hit``): the moves that earn ``r_o``."""

    def items(self) -> Iterator[tuple[str, np.ndarray]]:
        """``(kind, array)`` for every kind of :data:`EVENTS`, in that order."""
        return ((kind, getattr(self, kind)) for kind in EVENTS)


@dataclass
class StepResult:
    """What one step of any world returns (arrays over envs ``E`` and AGVs ``N``)."""

    obs: np.ndarray
    """``[E, N, dim]`` float32 observations after the step (after auto-reset where it happened)."""
    mask: np.ndarray
    """``[E, N, 5]`` int8 action masks for the next step."""
    reward: np.ndarray
    """``[E, N]`` float32 total reward, the sum of ``terms``."""
    terms: dict[str, np.ndarray]
    """The five reward terms, each ``[E, N]``."""
    agent_done: np.ndarray
    """``[E, N]`` AGVs finished (parked with nothing left to do) or failed."""
    terminated: np.ndarray
    """``[E]`` every AGV of the env is finished or failed."""
    truncated: np.ndarray
    """``[E]`` the env reached ``max_steps`` first."""
    final_envs: np.ndarray
    """Indices of the envs whose episode ended this step (and were reset if auto-resetting)."""
    final: dict[str, np.ndarray]
    """Episode summaries of ``final_envs``: each metric an array over those envs."""
    events: StepEvents
    """What happened to each AGV in the step (before any auto-reset)."""


def deliveries(result: StepResult, running: np.ndarray) -> np.ndarray:
    """``[n_envs, n_agvs]`` AGVs that delivered a task in the step of ``result``, in the envs of
    ``running`` only (a hook's ``running`` mask: envs whose episode is still being recorded)."""
    return result.events.task_done & running[:, None]


# ---------------------------------------------------------------------- what an actor sees
def read_only(array: np.ndarray) -> np.ndarray:
    """A view of ``array`` that cannot be written (what the FleetView hands out)."""
    view = array.view()
    view.flags.writeable = False
    return view


class FleetView:
    """A read-only window on a :class:`World` for actors that plan.

    Arrays are views that cannot be written (``[n_envs, n_agvs]`` unless said), so an actor can
    never change the world it acts in; they reflect the world as it is when ``act`` is called.
    """

    def __init__(self, world):
        self._world = world

    @property
    def layout(self) -> Layout:
        return self._world.layout

    @property
    def n_envs(self) -> int:
        return self._world.n_envs

    @property
    def n_agvs(self) -> int:
        return self._world.n_agvs

    @property
    def lifelong(self) -> bool:
        """AGVs keep taking tasks (else each env's episode ends once every AGV is finished)."""
        return self._world.config.lifelong

    @property
    def finished(self) -> str:
        """What finished AGVs are: ``park`` (frozen for good) or ``yield`` (agents that make way)."""
        return self._world.config.finished

    @property
    def pos(self) -> np.ndarray:
        """Cell of every AGV."""
        return read_only(self._world.pos)

    @property
    def target(self) -> np.ndarray:
        """Cell each AGV is heading for now (its own cell when idle)."""
        return read_only(self._world.target)

    @property
    def phase(self) -> np.ndarray:
        """Leg of each AGV's task (``agvsim.grid.lifecycle`` IDLE, LEG1, LEG2, PARK)."""
        return read_only(self._world.phase)

    @property
    def kind(self) -> np.ndarray:
        """Kind of each AGV's task (``agvsim.tasks`` INBOUND, OUTBOUND; stale while idle)."""
        return read_only(self._world.task["kind"])

    @property
    def failed(self) -> np.ndarray:
        """AGVs that broke down (obstacles for the rest of the episode)."""
        return read_only(self._world.failed)

    @property
    def done(self) -> np.ndarray:
        """AGVs finished: parked with nothing left to do (episode mode)."""
        return read_only(self._world.done)

    @property
    def frozen(self) -> np.ndarray:
        """AGVs that do not move any more this episode: failed or finished."""
        return read_only(self._world.frozen)

    @property
    def io_wait(self) -> np.ndarray:
        """AGVs on an I/O leg waiting (at a parking cell) for a point of their role."""
        return read_only(self._world.io_wait)

    @property
    def t(self) -> np.ndarray:
        """``[n_envs]`` steps since each env's episode began."""
        return read_only(self._world.t)

    @property
    def io_open(self) -> np.ndarray:
        """``[n_envs, n_io]`` which I/O points are open."""
        return read_only(self._world.io_open)

    @property
    def ready(self) -> np.ndarray:
        """AGVs whose move the world takes from the next ``act``: every AGV in the grid and in
        lock-step physics; in asynchronous worlds those whose own move has just ended (the
        others' entries are ignored, so an actor that keeps per-AGV history updates only these)."""
        return read_only(self._world.ready)

    @property
    def decisions_left(self) -> np.ndarray | None:
        """``[n_envs, n_agvs]`` decisions each AGV has left in a world that counts them (the
        asynchronous ones: ``max_steps`` each), else None (lock-step worlds count steps)."""
        decisions = getattr(self._world, "decisions", None)
        if decisions is None:
            return None
        left = self._world.config.max_steps - np.asarray(decisions).reshape(self._world.pos.shape)
        return np.maximum(left, 0)  # one-env physics keeps ``[n_agvs]``

    def env_state(self, env: int) -> dict[str, np.ndarray]:
        """Copies of env ``env``'s task life cycle (``GridCore.env_state``), e.g. for an actor that
        rolls itself forward in a model of the world; copies, so the world cannot be changed."""
        return self._world.env_state(env)

    def distances(self, env: int, slot: np.ndarray, cell: np.ndarray) -> np.ndarray:
        """Path distances ``path_dist[slot, cell]`` as env ``env`` routes now (around failed AGVs).

        ``slot`` is ``layout.target_slot[target_cell]``; see :class:`agvsim.grid.routing.EnvDistances`.
        """
        return self._world.routes.lookup(np.asarray(env), np.asarray(slot), np.asarray(cell))


# ---------------------------------------------------------------------- the contract
@runtime_checkable
class World(Protocol):
    """Everything the runner, hooks, collectors and validation may use of a world.

    Per-AGV arrays are ``[n_envs, n_agvs]``, per-env arrays ``[n_envs]``, for every world, batched
    (the grid plays ``n_envs`` episodes at once) or not (physics: one env). The world keeps the
    task rules of :class:`~agvsim.grid.GridCore` (most worlds are one: they replace how moves are
    executed and sensed, and keep everything else).
    """

    layout: Layout
    config: Any
    """Its :class:`~agvsim.grid.GridConfig` (fleet, episode length, lifelong, reward, tasks)."""
    tasks: Any
    """Its :class:`~agvsim.tasks.TaskGenerator` (how many tasks an episode starts with)."""
    step_time: float
    """Seconds one grid step stands for (cell size over speed)."""
    simulated: bool
    """It simulates continuous motion (physics): :meth:`clock` is measured simulated time and
    :meth:`poses` gives poses; False for grid worlds, whose clock counts steps."""

    # state (read-only for everyone but the world; actors get it through the FleetView)
    pos: np.ndarray
    target: np.ndarray
    phase: np.ndarray
    task: dict[str, np.ndarray]
    failed: np.ndarray
    done: np.ndarray
    frozen: np.ndarray
    io_wait: np.ndarray
    io_open: np.ndarray
    ended: np.ndarray
    """``[n_envs]`` envs with no running episode (before reset, after the end)."""
    t: np.ndarray
    """``[n_envs]`` grid steps since the episode began (asynchronous physics: of simulated time)."""
    ready: np.ndarray
    """``[n_envs, n_agvs]`` bool: AGVs whose entry of the next ``step``'s actions is used; all True
    where every AGV moves at once (grid, lock-step physics)."""
    routes: Any
    """Per-env distance fields around failed AGVs (:class:`~agvsim.grid.routing.EnvDistances`)."""

    @property
    def n_envs(self) -> int: ...

    @property
    def n_agvs(self) -> int: ...

    @property
    def view(self) -> FleetView:
        """The read-only window actors get."""

    def reset(
        self, seed: int | None = None, envs=None, replicate: bool = False, first_episode: int = 0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Start episodes (env ``e``: episode ``first_episode + e`` of ``seed``); obs and masks."""

    def step(self, actions) -> StepResult:
        """One step with ``actions`` ``[n_envs, n_agvs]`` (``agvsim.moves.Move`` values)."""

    def clock(self) -> np.ndarray:
        """``[n_envs]`` seconds since each env's episode began: simulated seconds in physics, the
        step count times :attr:`step_time` in grid worlds (the grid's estimate)."""

    def poses(self) -> np.ndarray | None:
        """``[n_envs, n_agvs, 3]`` x, y (m) and yaw (rad) of every AGV, or None (grid worlds)."""

    def contacts(self) -> np.ndarray | None:
        """``[n_envs, n_agvs, kinds]`` physics ticks in contact during the last step by
        ``agvsim.physics.index.CONTACT_KINDS``, or None (grid worlds, or before the first step)."""

    def task_counts(self) -> tuple[np.ndarray, np.ndarray]:
        """``([n_envs] tasks created this episode, [n_envs] tasks delivered)``."""

    def metrics(self, envs=None) -> dict[str, np.ndarray]:
        """Episode metrics so far of the envs ``envs`` (all by default), one entry per env."""

    def episode_metrics(self, envs) -> dict[str, np.ndarray]:
        """The same for the envs of index array ``envs`` (what the runner records)."""

    # events hooks may fire while an episode runs (disruption scenarios)
    def insert_task(self, env: int, shelf: int, kind: int = ..., io: int = -1, release=None): ...

    def fail_agv(self, env: int, agv: int) -> None: ...

    def set_io(self, env: int, io: int, open: bool) -> None: ...

    def task_accounting(self, env: int) -> dict[str, int]: ...


def step_world(world: World, actions, actor=None) -> StepResult:
    """``world.step(actions)``; a world that counts each AGV's decisions (the asynchronous ones,
    with ``decisions``) is told how many ``actor``'s actions spend where the actor says
    (``actor.spent``, ``[n_envs, n_agvs]``: an execution layer whose holds are not the actor's
    decisions, :meth:`agvsim.execution.adg.ADGExecution.spent`); one each otherwise."""
    spent = getattr(actor, "spent", None)
    if spent is None or not hasattr(world, "decisions"):
        return world.step(actions)
    return world.step(actions, spent=spent)


def simulated_seconds(world: World) -> np.ndarray | None:
    """``[n_envs]`` simulated seconds since the episode began where ``world`` simulates time
    (physics), else None: for what only a measured clock can answer (a stop in simulated
    seconds, a recovery time in seconds)."""
    return world.clock() if world.simulated else None


# ---------------------------------------------------------------------- the registry
@dataclass(frozen=True)
class WorldEntry:
    """One registered world: how to build it and what a command may ask of it before building it."""

    name: str
    factory: Callable[..., World] | str
    """Builds the world: ``factory(layout, config, [n_envs=...], [physics=...], **parameters)``
    (``n_envs`` only for batched worlds, ``physics`` only for physical ones), or the dotted path
    ``"package.module:attribute"`` of such a callable, imported when the first world is built."""
    description: str
    """One line for help texts (``--world``)."""
    batched: bool = True
    """Plays many envs at once (``n_envs`` episodes per batch); else one env, episodes in turn."""
    physical: bool = False
    """Simulates bodies (MuJoCo): it takes a ``PhysicsConfig``, its worlds are
    :attr:`World.simulated`, it can be filmed in 3-D and its traces carry poses."""
    out_of_step: bool = False
    """AGVs may move out of step: :attr:`World.ready` can be False for some (learning collects
    one sample per decision, not per step); physics is, with an asynchronous ``execution``."""
    parameters: Mapping[str, tuple | None] = field(default_factory=dict)
    """Keyword parameters the factory takes besides the common ones, each with its accepted values
    (None: any value of the parameter's type); e.g. physics' ``execution``."""

    def build(self, layout: Layout, config, n_envs: int = 1, physics=None, **parameters) -> World:
        """The world, with ``parameters`` checked against :attr:`parameters` (one-line ValueError)."""
        for key, value in parameters.items():
            if key not in self.parameters:
                known = ", ".join(self.parameters) or "none"
                raise ValueError(f"world {self.name!r} takes no parameter {key!r} (it takes: {known})")
            choices = self.parameters[key]
            if choices is not None and isinstance(value, str) and value not in choices:
                raise ValueError(f"{key} must be one of {', '.join(choices)}, got {value!r}")
        common = {}
        if self.batched:
            common["n_envs"] = n_envs
        if self.physical:
            common["physics"] = physics
        elif physics is not None:
            raise ValueError(f"world {self.name!r} simulates no physics: it takes no physics config")
        return self._factory()(layout, config, **common, **parameters)

    def _factory(self) -> Callable[..., World]:
        if callable(self.factory):
            return self.factory
        module, _, attribute = self.factory.partition(":")
        return getattr(importlib.import_module(module), attribute)


_REGISTRY: dict[str, WorldEntry] = {}


def register_world(
    name: str,
    factory: Callable[..., World] | str,
    *,
    description: str,
    batched: bool = True,
    physical: bool = False,
    out_of_step: bool = False,
    parameters: Mapping[str, tuple | None] | None = None,
) -> WorldEntry:
    """Add a world under ``name`` (see :class:`WorldEntry` for the rest); returns its entry.

    Names are what users type (``--world NAME``); registering a name twice is an error, so a
    plugin cannot silently replace a built-in world.
    """
    if not isinstance(name, str) or not name or name != name.strip() or " " in name:
        raise ValueError(f"world name must be a non-empty word, got {name!r}")
    if name in _REGISTRY:
        raise ValueError(f"world {name!r} is already registered")
    entry = WorldEntry(
        name,
        factory,
        description,
        batched=batched,
        physical=physical,
        out_of_step=out_of_step,
        parameters=MappingProxyType(dict(parameters or {})),
    )
    _REGISTRY[name] = entry
    return entry


def world_names() -> tuple[str, ...]:
    """Every registered world's name, in registration order (the built-in ones first)."""
    return tuple(_REGISTRY)


def world_entry(name: str) -> WorldEntry:
    """The entry of world ``name``; a one-line ValueError listing the names otherwise."""
    entry = _REGISTRY.get(name)
    if entry is None:
        raise ValueError(f"unknown world {name!r}: expected one of {', '.join(_REGISTRY)}")
    return entry


def world_help() -> str:
    """``grid (what it is), async-grid (...), ...``: the registered worlds for a help text."""
    return ", ".join(f"{e.name} ({e.description})" for e in _REGISTRY.values())


def make_world(name: str, layout: Layout, config, episodes: int = 1, physics=None, **parameters) -> World:
    """A world for :func:`~agvsim.episode.run_episodes` by registered name.

    Args:
        name: one of :func:`world_names`.
        layout, config: the warehouse and its :class:`~agvsim.grid.GridConfig`.
        episodes: how many envs a batched world gets (one batch of that many episodes); a world
            that is not batched has one env, plays them in turn and ignores it.
        physics: the :class:`~agvsim.physics.config.PhysicsConfig` of a physical world (default:
            its default).
        parameters: the world's own parameters (:attr:`WorldEntry.parameters`), e.g.
            ``execution="async"`` for ``physics`` or ``timing=AsyncGridConfig(...)`` for ``async-grid``.
    """
    return world_entry(name).build(layout, config, episodes, physics, **parameters)


# ---------------------------------------------------------------------- the built-in worlds
register_world(
    "grid",
    "agvsim.grid.core:GridCore",
    description="every AGV moves at once, refereed by the conflict rule",
)
register_world(
    "async-grid",
    "agvsim.grid.asynchronous:AsyncGridCore",
    description="the grid with random move durations: AGVs out of step",
    out_of_step=True,
    parameters={"timing": None},
)
register_world(
    "physics",
    "agvsim.physics.asynchronous:physics_world",
    description="MuJoCo physics, one warehouse; execution lockstep (default), async or async-reserve",
    batched=False,
    physical=True,
    out_of_step=True,
    parameters={"execution": EXECUTIONS},
)

WorldName = Literal[world_names()]  # type: ignore[valid-type]
"""The registered names as a type, for typed settings and CLI flags (which list them in their
help): built here, once the built-in worlds are registered (a world registered later is made by
:func:`make_world` but is not among a command's choices)."""
