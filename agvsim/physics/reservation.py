"""Decentralised cell reservation: an AGV enters a cell only once it holds the cell's token.

Fleet traffic managers keep AGVs apart by zones: each cell has one token, an AGV asks for the
token of the cell its move enters and waits (holding its own cell) until it gets it, and it gives
a token back once its footprint has left that cell. Two AGVs therefore never occupy one cell's
footprint at once, whatever their timing; what it cannot prevent is AGVs waiting for each
other's cells in a cycle. :meth:`ReservationTable.cycle_yielders` finds such cycles (every AGV
waits for one token, so the waits form a functional graph) and names one AGV per cycle to give
up its move; what it does next is its policy's choice (the world shows it the held cells).

:class:`ReservationTable` is array code over all AGVs: one ``holder`` array over cells. Requests
in the same tick for one free cell go to the lowest AGV index (deterministic). The footprint is
the circle that holds the chassis in any orientation (``AGVConfig.footprint_radius``), so a cell
is released once that circle no longer overlaps the cell's square.

:class:`Headway` applies the same tokens within one lock-step macro-step: the grid's rule lets an
AGV follow into a cell whose AGV leaves it in the same step, and a follower that drove at once
would rear-end a leader still turning in place or pulling away; it holds still until the leader's
footprint has left the cell, so lock-step physics carries out the grid's moves without contact.
"""

from __future__ import annotations

import numpy as np

from ..layout import Layout
from .frames import cell_to_xy


class ReservationTable:
    """Cell tokens of one warehouse.

    Args:
        layout: The warehouse.
        n_agvs: Number of AGVs.
        cell_size: Edge of a cell, metres.
        footprint_radius: Radius of the circle around an AGV's centre that holds its chassis.
    """

    def __init__(self, layout: Layout, n_agvs: int, cell_size: float, footprint_radius: float):
        self.n = n_agvs
        self.holder = np.full(layout.n_cells, -1, dtype=np.int64)
        """``[cells]`` the AGV holding each cell's token (-1: free)."""
        self._centre = cell_to_xy(layout, np.arange(layout.n_cells), cell_size)  # [cells, 2]
        self._half = 0.5 * cell_size
        self._r2 = footprint_radius**2
        self._agv = np.arange(n_agvs)

    def clear(self) -> None:
        """Nobody holds a token."""
        self.holder[:] = -1

    def reset(self, cells: np.ndarray) -> None:
        """Every AGV holds the token of the cell it starts on, and nothing else."""
        self.clear()
        self.holder[np.asarray(cells, dtype=np.int64)] = self._agv

    def request(self, wanting: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """``[n]`` bool: the AGVs of mask ``wanting`` that now hold the token of their ``cells`` ``[n]``.

        A free token goes to its lowest-index requester; a held one stays with its holder.
        """
        agv = np.flatnonzero(wanting)
        granted = np.zeros(self.n, dtype=bool)
        if not len(agv):
            return granted
        cell = np.asarray(cells, dtype=np.int64)[agv]
        holder = self.holder[cell]
        granted[agv[holder == agv]] = True
        free = holder < 0
        if free.any():
            wanted, first = np.unique(cell[free], return_index=True)  # first: lowest index (agv sorted)
            winners = agv[free][first]
            self.holder[wanted] = winners
            granted[winners] = True
        return granted

    def release(self, xy: np.ndarray, keep: np.ndarray) -> None:
        """Give back every token whose cell the holder's footprint has left, except ``keep[holder]``.

        Args:
            xy: ``[n, 2]`` AGV centres, metres.
            keep: ``[n]`` a cell each AGV keeps regardless (the target of its move).
        """
        cells = np.flatnonzero(self.holder >= 0)
        agv = self.holder[cells]
        d = np.maximum(np.abs(xy[agv] - self._centre[cells]) - self._half, 0.0)
        left = (d * d).sum(axis=1) > self._r2
        self.holder[cells[left & (cells != keep[agv])]] = -1

    def waits_for(self, wanting: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """``[n]`` the AGV whose token each AGV of mask ``wanting`` waits for (-1: none, or not waiting)."""
        holder = self.holder[np.asarray(cells, dtype=np.int64)]
        return np.where(wanting & (holder != self._agv), holder, -1)

    def cycle_yielders(self, wanting: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """``[n]`` bool: the highest-index AGV of every cycle of token waits (a deadlock no timing
        resolves: each AGV of it holds the cell the previous one wants).

        Every AGV waits for at most one other, so the waits form a functional graph and an AGV is
        on a cycle exactly when following the waits from it comes back to it within ``n`` hops.
        """
        nxt = self.waits_for(wanting, cells)
        out = np.zeros(self.n, dtype=bool)
        waiting = nxt >= 0
        if not (waiting & (nxt[np.maximum(nxt, 0)] >= 0)).any():
            return out  # nobody waits for an AGV that waits itself: no cycle
        on_cycle = np.zeros(self.n, dtype=bool)
        cur = nxt.copy()
        for _ in range(self.n):
            on_cycle |= cur == self._agv
            cur = np.where(cur >= 0, nxt[np.maximum(cur, 0)], -1)
        if not on_cycle.any():
            return out
        # Label each cycle by its highest member: propagate the maximum around it n times.
        label = np.where(on_cycle, self._agv, -1)
        for _ in range(self.n):
            label = np.where(on_cycle, np.maximum(label, label[np.maximum(nxt, 0)]), -1)
        out[on_cycle & (label == self._agv)] = True
        return out

    def held(self, agv: int) -> np.ndarray:
        """Cells whose token AGV ``agv`` holds, ascending."""
        return np.flatnonzero(self.holder == agv)


class Headway:
    """Holds lock-step followers until their leaders have left (module docstring).

    Args:
        table: The warehouse's tokens (reset here: every AGV holds the cell it starts on).
        cells: ``[n]`` cells the moves start from.
        targets: ``[n]`` cells the moves end on (the grid's referee has made them distinct).
    """

    def __init__(self, table: ReservationTable, cells: np.ndarray, targets: np.ndarray):
        self.table, self.targets = table, np.asarray(targets, dtype=np.int64)
        cells = np.asarray(cells, dtype=np.int64)
        table.reset(cells)
        self.waiting = (self.targets != cells) & np.isin(self.targets, cells)
        """``[n]`` followers still waiting for their target cell's token."""
        self.released = False
        """A follower got its token in the last :meth:`caps`."""

    @classmethod
    def needed(cls, table: ReservationTable, cells: np.ndarray, targets: np.ndarray) -> Headway | None:
        """A headway for these moves, or None when no move enters a cell an AGV starts on."""
        headway = cls(table, cells, targets)
        return headway if headway.waiting.any() else None

    def caps(self, xy: np.ndarray) -> np.ndarray:
        """``[n]`` speed caps for the next tick given the AGV centres ``xy`` ``[n, 2]``: 0 for a
        follower whose leader's footprint still overlaps its target cell, else no cap."""
        self.table.release(xy, self.targets)
        self.released = False
        if self.waiting.any():
            granted = self.table.request(self.waiting, self.targets)
            self.released = bool(granted.any())
            self.waiting &= ~granted
        return np.where(self.waiting, 0.0, np.inf)
