"""The layout's plan graph with the cells of stopped AGVs blocked, as the online planners search it.

Frozen AGVs (failed ones, and finished ones unless ``GridConfig.finished="yield"`` makes them
agents that make way) are obstacles: the planners search a :class:`BlockedGraph` without their
cells, whose distance fields come from the one blocked-routing service
(:func:`agvsim.grid.routing.blocked_fields`), and :func:`blocked_graphs` keeps one graph per
blocked set in use (:class:`~agvsim.grid.routing.BlockedCache`).
"""

from __future__ import annotations

from collections import OrderedDict

from ..grid.routing import BlockedCache, blocked_fields
from ..planners.graph import PlanGraph

__all__ = ["BlockedGraph", "blocked_graphs"]


class BlockedGraph(PlanGraph):
    """A :class:`PlanGraph` in which the cells ``blocked`` (failed or finished AGVs) cannot be entered.

    A blocked cell keeps only its wait (its AGV stays), no other cell leads into it, and the
    distance fields route around it (``UNREACHABLE`` where it cuts a goal off). Built from the
    layout's shared graph by editing only the blocked cells and their neighbours.
    """

    def __init__(self, base: PlanGraph, blocked):
        layout = base.layout
        self.layout, self.n_cells, self.capacity = layout, base.n_cells, base.capacity
        blocked = sorted({int(b) for b in blocked})
        stop = set(blocked)
        succ = list(base.succ)
        width = layout.width
        for b in blocked:
            succ[b] = (b,)
            for c in (b - width, b + width, b - 1, b + 1):
                if 0 <= c < self.n_cells and c not in stop and b in succ[c]:
                    succ[c] = tuple(u for u in succ[c] if u not in stop)
        self.succ = succ
        self._fields = blocked_fields(layout, blocked, eager=False)
        self._dist: OrderedDict[int, list[int]] = OrderedDict()

    def dist(self, goal: int) -> list[int]:
        cache = self._dist
        field = cache.get(goal)
        if field is None:
            row = self._fields.fields([self.layout.target_slot[int(goal)]])[0]
            field = cache[goal] = row.tolist()
            if len(cache) > self.capacity:
                cache.popitem(last=False)
        else:
            cache.move_to_end(goal)
        return field


def blocked_graphs(base: PlanGraph) -> BlockedCache[BlockedGraph]:
    """A cache of ``base`` with each blocked set in use removed (``get(cells)``)."""
    return BlockedCache(lambda cells: BlockedGraph(base, cells))
