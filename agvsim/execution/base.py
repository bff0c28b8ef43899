"""What every online planner actor shares: per-env state, blocked graphs, goals from the view, moves.

An actor runs a planner over the world's task model, step by step, in episode and lifelong mode.
Each step it reads the fleet view (cells, current targets, failed and finished AGVs, open I/O
points) and returns a move per AGV; the world still referees the moves with its traffic rule, so
a plan that disagrees with the world (a refused move, an event) is simply replanned from where
the AGVs really are. Each actor keeps ``stats`` (:class:`PlanStats`): planning time per step,
replans, fallbacks, and moves the world did not carry out as planned.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..layout import UNREACHABLE, Layout
from ..layout.cells import where
from ..planners.graph import PlanGraph, plan_graph
from ..planners.paths import PlanError
from ..planners.pibt import PIBT
from .graphs import blocked_graphs

__all__ = ["PlanStats", "PlannerActor"]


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

    # ------------------------------------------------------------------ the Actor protocol
    def reset(self, view, rngs: list[np.random.Generator]) -> None:
        self.layout = view.layout
        self.base = plan_graph(view.layout)
        self.stats = PlanStats()
        self._graphs = blocked_graphs(self.base)
        self._envs = [self._env_reset(view, rng) for rng in rngs]

    def act(self, obs: np.ndarray, mask: np.ndarray, view) -> np.ndarray:
        pos, target, frozen = view.pos, view.target, view.frozen
        moves = np.zeros(pos.shape, dtype=np.int64)  # Move.WAIT
        for e in range(view.n_envs):
            if frozen[e].all():
                continue  # every AGV finished or failed: nothing to plan
            begin = time.perf_counter()
            graph = self.graph(pos[e][frozen[e]])
            cells = pos[e].tolist()
            _check_fleet(self.layout, e, pos[e])
            goals = _goals(graph, cells, target[e].tolist(), frozen[e].tolist())
            nxt = self._next_cells(e, view, graph, cells, goals)
            moves[e] = moves_to(self.layout, pos[e], nxt)
            took = time.perf_counter() - begin
            self.stats.steps += 1
            self.stats.seconds += took
            self.stats.max_seconds = max(self.stats.max_seconds, took)
        return moves

    def graph(self, blocked: np.ndarray) -> PlanGraph:
        """The layout's graph with ``blocked`` cells removed (cached for the few sets in use)."""
        return self.base if not len(blocked) else self._graphs.get(blocked)

    # ------------------------------------------------------------------ for subclasses
    def _env_reset(self, view, rng: np.random.Generator):
        raise NotImplementedError

    def _next_cells(self, e: int, view, graph: PlanGraph, cells: list[int], goals: list[int]) -> list[int]:
        raise NotImplementedError

    def _pibt(self, view, rng: np.random.Generator) -> PIBT:
        """A fleet under PIBT for one env (see :meth:`swaps`)."""
        return PIBT(view.layout, view.n_agvs, rng, swap=self.swaps(view))

    def swaps(self, view) -> bool:
        """Whether PIBT uses the swap operation: only where AGVs stay at their goals for good, in
        episode mode with finished AGVs parked (``swap`` overrides; see
        :class:`~agvsim.execution.PIBTActor`)."""
        if self.swap is not None:
            return self.swap
        return not view.lifelong and getattr(view, "finished", "park") == "park"


def _check_fleet(layout: Layout, e: int, cells: np.ndarray) -> None:
    """Refuse, in one :class:`PlanError` naming the AGV and the cell, a fleet with an AGV off the
    graph (outside the grid or on an obstacle): no plan starts there. Two AGVs in one cell, which
    a physical world could once hand over, are planned around instead (PIBT lets them wait as
    one, and the planners that cannot plan them take a PIBT step)."""
    inside = (cells >= 0) & (cells < layout.n_cells)
    if inside.all() and layout.passable[cells].all():
        return
    i = int(np.flatnonzero(~inside | ~layout.passable[np.where(inside, cells, 0)])[0])
    c = int(cells[i])
    if not inside[i]:
        raise PlanError(f"env {e}: AGV {i} is on cell {c}, outside the {layout.height}x{layout.width} grid")
    raise PlanError(f"env {e}: AGV {i} is on cell {c} {where(*divmod(c, layout.width))}, an obstacle")


def _goals(graph: PlanGraph, cells: list[int], targets: list[int], frozen: list[bool]) -> list[int]:
    """The cell each AGV heads for: its target, or its own cell (it waits there and may be pushed
    aside) when it is frozen or cut off from its target."""
    out = []
    for c, g, f in zip(cells, targets, frozen, strict=True):
        out.append(c if f or graph.dist(g)[c] >= UNREACHABLE else g)
    return out


def moves_to(layout: Layout, pos: np.ndarray, nxt) -> np.ndarray:
    """The move that takes each AGV from ``pos`` to ``nxt`` (``WAIT`` to stay, or where none does)."""
    match = layout.next_cell[pos] == np.asarray(nxt, dtype=np.int64)[:, None]  # [N, 5]; column 0 is WAIT
    return match.argmax(axis=1)
