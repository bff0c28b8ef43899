"""Routing around blocked cells: distance fields per env around the cells of stopped AGVs, in one place.

A failed AGV is an obstacle for the rest of its episode, so every distance the world routes by
(pick-cell and I/O choice, parking, nearest-AGV assignment, the path progress reward) must go
around it in that env; the ``shortest-path`` baseline also routes around AGVs parked on their
target, and the planner actors plan around frozen ones (failed, and finished unless
``GridConfig.finished="yield"``: then finished AGVs are agents that make way). All of them get their
fields here:

- :func:`blocked_fields`: the :class:`~agvsim.layout.fields.DistanceFields` of the move table with
  the blocked cells' incoming moves leading nowhere (a field is computed the first time a lookup
  asks for it, or all at once on small layouts);
- :class:`BlockedCache`: values built per blocked set, kept for the few sets in use (the same
  set of stopped AGVs recurs step after step, and across envs);
- :class:`EnvDistances`: per env, the fields around that env's blocked cells. Envs share the
  layout's static :attr:`~agvsim.layout.Layout.fields` until something blocks them, so lookups
  in envs without a blocked cell cost one Python ``if``.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import Generic, TypeVar

import numpy as np

from ..layout import UNREACHABLE, Layout
from ..layout.fields import DistanceFields, blocked_table, nearest, neighbours

__all__ = ["UNREACHABLE", "BlockedCache", "EnvDistances", "blocked_fields", "blocked_key"]

T = TypeVar("T")

CACHED_SETS = 16
"""Blocked sets a :class:`BlockedCache` keeps (least recently used dropped first)."""


def blocked_key(cells) -> bytes:
    """The cache key of a set of blocked cells (order and repeats do not matter)."""
    return np.unique(np.asarray(cells, dtype=np.int64)).tobytes()


def blocked_fields(layout: Layout, cells, eager: bool | None = None) -> DistanceFields:
    """Distance fields of ``layout`` around the blocked ``cells`` (``UNREACHABLE`` where they cut a
    target off; a blocked cell is reachable from nowhere else). ``eager`` as in
    :class:`~agvsim.layout.fields.DistanceFields` (``None``: all at once on small layouts)."""
    return DistanceFields(blocked_table(layout.next_cell, cells), layout.free_cells, eager=eager)


class BlockedCache(Generic[T]):
    """``build(cells)`` per blocked set, kept for the :data:`CACHED_SETS` sets used last.

    Args:
        build: makes the value of one set of blocked cells (sorted, distinct int64 cells).
        capacity: sets kept.
    """

    def __init__(self, build: Callable[[np.ndarray], T], capacity: int = CACHED_SETS):
        self.build, self.capacity = build, capacity
        self._values: OrderedDict[bytes, T] = OrderedDict()

    def get(self, cells) -> T:
        """The value for the set of ``cells`` (built on first use)."""
        key = blocked_key(cells)
        value = self._values.get(key)
        if value is None:
            value = self._values[key] = self.build(np.frombuffer(key, dtype=np.int64))
            if len(self._values) > self.capacity:
                self._values.popitem(last=False)
        else:
            self._values.move_to_end(key)
        return value

    def clear(self) -> None:
        self._values.clear()


class EnvDistances:
    """Per-env distance fields around each env's blocked cells (see the module docstring).

    Args:
        layout: the warehouse.
        n_envs: envs of the batch.
        eager: how each blocked set computes its fields (:func:`blocked_fields`); ``False`` for
            callers that change the blocked set often and ask for few targets.
    """

    def __init__(self, layout: Layout, n_envs: int, eager: bool | None = None):
        self.layout = layout
        self.static = layout.fields
        self.row = np.full(n_envs, -1, dtype=np.int64)
        """``>= 0`` where the env has its own fields; -1: the env reads the static fields."""
        self.active = False
        """Some env has its own fields (the only thing the fast path checks)."""
        self.sets: BlockedCache[DistanceFields] = BlockedCache(
            lambda cells: blocked_fields(layout, cells, eager)
        )
        """The fields of the blocked sets in use, shared by the envs that block the same cells."""
        self._own: dict[int, DistanceFields] = {}
        self._forward: dict[int, np.ndarray] = {}  # env -> forward neighbour table around its failures
        self._static_forward: np.ndarray | None = None

    def block(self, env: int, cells: np.ndarray) -> None:
        """From now on env ``env`` routes around ``cells`` (every cell it blocks, e.g. its failed AGVs')."""
        fields = self.sets.get(cells)
        if self._own.get(env) is not fields:
            self._own[env] = fields
            self._forward.pop(env, None)
        self.row[env] = env
        self.active = True

    def fields(self, env: int) -> DistanceFields:
        """The fields env ``env`` routes by now (its own, or the layout's static ones)."""
        return self._own[env] if self.row[env] >= 0 else self.static

    def clear(self, envs: np.ndarray) -> None:
        """Envs of boolean mask ``envs`` start a new episode: back to the static fields."""
        if not self.active:
            return
        for env in np.flatnonzero(envs & (self.row >= 0)).tolist():
            self.row[env] = -1
            self._own.pop(env, None)
            self._forward.pop(env, None)
        self.active = bool((self.row >= 0).any())

    def has_own(self, envs: np.ndarray) -> np.ndarray:
        """Boolean per entry of ``envs``: the env routes around failed AGVs."""
        return self.row[envs] >= 0

    def lookup(self, e: np.ndarray, slot: np.ndarray, cell: np.ndarray) -> np.ndarray:
        """int32 distances from ``cell`` to the target of ``slot`` in envs ``e`` (broadcast together)."""
        out = self.static.lookup(slot, cell)
        if not self.active:
            return out
        e, slot, cell = np.broadcast_arrays(e, slot, cell)
        own = self.row[e] >= 0
        if not own.any():
            return out
        out = np.array(np.broadcast_to(out, e.shape))  # e may be wider than slot and cell
        for env in np.unique(e[own]).tolist():
            here = e == env
            out[here] = self._own[env].lookup(slot[here], cell[here])
        return out

    def nearest(self, env: int, source: int, extra: np.ndarray, skip: np.ndarray | None = None):
        """``(cell, cost)``: the cell cheapest to reach from ``source`` in env ``env`` plus ``extra``.

        :func:`agvsim.layout.fields.nearest` over the env's moves (around its failed AGVs): one
        BFS that stops once nothing nearer can be found, for choices (parking) over more
        candidates than it pays to keep fields for.
        """
        if self.row[env] >= 0:
            table = self._forward.get(env)
            if table is None:
                table = self._forward[env] = neighbours(self._own[env].next_cell, reverse=False)
        else:
            if self._static_forward is None:
                self._static_forward = neighbours(self.layout.next_cell, reverse=False)
            table = self._static_forward
        return nearest(table, source, extra, skip)


def reachable(dist: np.ndarray) -> np.ndarray:
    """Distances that lead somewhere (``UNREACHABLE`` marks a target cut off by failed AGVs)."""
    return dist < UNREACHABLE
