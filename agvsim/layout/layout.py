"""The validated warehouse layout: cell grid, shelves and pick cells, I/O points, move tables.

A :class:`Layout` is immutable data that both worlds (grid and physics) and every planner read.
It is built from ASCII rows (procedural warehouses, files and MovingAI maps all become rows
first), so there is exactly one validator. Everything that steps need per cell is precomputed
here as flat arrays over ``row * width + col``:

- ``next_cell[cell, move]``: where a move leads when no other AGV is in the way; a move into a
  static obstacle, off the grid or against a one-way lane leads back to ``cell`` itself;
- ``coords[cell]``: ``(row, col)`` as floats, for Euclidean features;
- ``fields.lookup(target_slot[to], cell)``: BFS distance (int32 moves, respecting one-way lanes)
  from ``cell`` to a passable cell ``to``, for planners, parking, assignment and the optional
  path-based progress reward. Fields are computed per target on first use and cached
  (:mod:`agvsim.layout.fields`): small layouts compute them all at once, warehouse-scale ones
  only those asked for. :meth:`Layout.distances_without` gives fields with some cells blocked,
  which the worlds use once an AGV has failed there;
- ``pick_cells[shelf]``: every free neighbour of a shelf (the usual ``pick_cell`` first), so a
  shelf can still be served when one of them is blocked;
- ``parking_tier[cell]``: where an AGV may wait without blocking a pick cell or an I/O point
  (see :attr:`Layout.parking_tier`).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property

import numpy as np

from ..moves import DELTAS, DIRECTIONS, N_MOVES, Move
from .cells import CHAR_TO_CELL, CHAR_TO_IO, CHARS, IO_CHARS, Cell, IOPoint, where
from .errors import LayoutError
from .fields import DTYPE, UNREACHABLE, DistanceFields, bfs, bfs_batched, blocked_table, neighbours
from .limits import check_size
from .warehouse import WarehouseConfig, preset, warehouse_rows

__all__ = ["UNREACHABLE", "Layout"]

PATH_DIST_BYTES = 4 << 30
"""Largest all-pairs table :attr:`Layout.path_dist` builds (4 GiB); larger layouts use fields."""

DETOUR_CELLS = 1024
"""Cells one detour search of :attr:`Layout.parking_tier` may visit (see there)."""

_FLOW_OK = {  # which moves a flow character allows, per axis
    ">": {Move.EAST},
    "<": {Move.WEST},
    "^": {Move.NORTH},
    "v": {Move.SOUTH},
}


class Layout:
    """A validated warehouse grid. Build with :meth:`from_rows`, :meth:`from_config` or :meth:`preset`."""

    def __init__(
        self,
        rows: Sequence[str],
        name: str = "custom",
        h_flow: Sequence[str] | None = None,
        v_flow: Sequence[str] | None = None,
    ):
        self.name = name
        self.rows = tuple(rows)
        check_size(len(self.rows), max(map(len, self.rows), default=0), f"layout '{name}': its rows")
        self.kind, io = _parse_rows(self.rows)
        self.height, self.width = self.kind.shape
        self.io_points: tuple[IOPoint, ...] = tuple(io)
        self.h_flow = tuple(h_flow) if h_flow is not None else None
        self.v_flow = tuple(v_flow) if v_flow is not None else None
        self.next_cell = self._move_table()
        self._validate()
        for array in (self.kind, self.next_cell):
            array.setflags(write=False)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_rows(cls, rows: Sequence[str], name: str = "custom", **flows) -> Layout:
        """A layout drawn in ASCII (see :mod:`agvsim.layout.cells` for the characters)."""
        return cls(rows, name=name, **flows)

    @classmethod
    def from_config(cls, cfg: WarehouseConfig) -> Layout:
        """A procedural warehouse of shelf groups."""
        rows, h_flow, v_flow = warehouse_rows(cfg)
        return cls(rows, name=cfg.name, h_flow=h_flow, v_flow=v_flow)

    @classmethod
    def preset(cls, name: str) -> Layout:
        """A built-in warehouse: ``paper`` (the paper's 180 shelves), ``small``, ..."""
        return cls.from_config(preset(name))

    # ------------------------------------------------------------------ basic facts
    @property
    def n_cells(self) -> int:
        return self.height * self.width

    @property
    def one_way(self) -> bool:
        return self.h_flow is not None or self.v_flow is not None

    def cell(self, row: int, col: int) -> int:
        """Flat index of ``(row, col)``."""
        return row * self.width + col

    def rc(self, cell):
        """``(row, col)`` of flat index/indices ``cell``."""
        return np.divmod(cell, self.width)

    @cached_property
    def passable(self) -> np.ndarray:
        """``[n_cells]`` bool: cells an AGV may stand on."""
        return (self.kind.reshape(-1) < Cell.SHELF).copy()

    @cached_property
    def free_cells(self) -> np.ndarray:
        """Flat indices of passable cells, row-major."""
        return np.flatnonzero(self.passable)

    @cached_property
    def start_cells(self) -> np.ndarray:
        """Flat indices of the cells an AGV may start on: passable and not an I/O point, row-major."""
        return self.free_cells[self.kind.reshape(-1)[self.free_cells] != Cell.IO]

    def check_fleet(self, n_agvs: int, name: str = "n_agvs") -> None:
        """Refuse a fleet larger than :attr:`start_cells` in one :class:`LayoutError` line naming
        ``name`` (a field or a flag), so that a command can check every fleet before building any."""
        if n_agvs > len(self.start_cells):
            raise LayoutError(
                f"{name}={n_agvs} exceeds the {len(self.start_cells)} free non-I/O cells of layout '{self.name}'"
            )

    @cached_property
    def coords(self) -> np.ndarray:
        """``[n_cells, 2]`` float64 ``(row, col)`` of every cell."""
        r, c = np.divmod(np.arange(self.n_cells), self.width)
        return np.stack([r, c], axis=1).astype(np.float64)

    @cached_property
    def shelf_cells(self) -> np.ndarray:
        """Flat indices of shelves, row-major; a shelf's id is its position in this array."""
        return np.flatnonzero(self.kind.reshape(-1) == Cell.SHELF)

    @property
    def n_shelves(self) -> int:
        return len(self.shelf_cells)

    @cached_property
    def pick_cell(self) -> np.ndarray:
        """``[n_shelves]`` the aisle cell an AGV usually picks each shelf from: ``pick_cells[:, 0]``.

        The first passable neighbour in the order north, south, west, east: in a two-deep group
        the north row is picked from the aisle above and the south row from the aisle below.
        """
        picks = self.pick_cells[:, 0].copy()
        picks.setflags(write=False)
        return picks

    @cached_property
    def pick_cells(self) -> np.ndarray:
        """``[n_shelves, 4]`` every passable neighbour of each shelf (north, south, west, east order), -1 padded.

        Column 0 is :attr:`pick_cell`. A world uses another column only when the usual cell is
        blocked (an AGV failed on it) or cannot be reached, so one broken-down AGV never makes a
        shelf with a second free side undeliverable.
        """
        picks = self._neighbour_cells(self.shelf_cells)
        picks.setflags(write=False)
        return picks

    @cached_property
    def io_cells(self) -> np.ndarray:
        """Flat cell of each I/O point, in ``io_points`` order."""
        return np.array([self.cell(p.row, p.col) for p in self.io_points], dtype=np.int64)

    @cached_property
    def io_is_output(self) -> np.ndarray:
        return np.array([p.role == "output" for p in self.io_points], dtype=bool)

    @cached_property
    def io_open(self) -> np.ndarray:
        """Initial open state of each I/O point."""
        return np.array([p.open for p in self.io_points], dtype=bool)

    @cached_property
    def chargers(self) -> np.ndarray:
        return np.flatnonzero(self.kind.reshape(-1) == Cell.CHARGER)

    @cached_property
    def parking_tier(self) -> np.ndarray:
        """``[n_cells]`` int8: how well each cell suits an AGV waiting for work (lower is better).

        - ``0`` *parking*: quiet cells (below) chosen so that the warehouse stays connected with
          an AGV standing on every one of them at once: parked or finished AGVs never cut a pick
          cell, an I/O point or an aisle off. Row-major greedy: a quiet cell is kept when the free
          space without it and the cells kept so far is still (strongly) connected. In the paper's
          warehouse 12 of the 38 aisle crossings; none with one-way lanes, where every crossing
          carries a lane that nothing else replaces.
        - ``1``: the other *quiet* cells: aisle cells and charging stations that are no shelf's
          pick cell (touch no shelf) and touch no I/O point.
        - ``2``: other aisle cells and chargers that touch no I/O point (pick cells included).
        - ``3``: cells next to an I/O point.
        - ``-1``: never: I/O points themselves and obstacles.

        The grid world considers every tier, best first: an AGV parks on a worse cell only once
        every better one is held (or cut off by failed AGVs). :meth:`parking_for` gives the fewest
        tiers a fleet needs, for planners that hand out parking cells up front.
        """
        flat = self.kind.reshape(-1)
        tier = np.full(self.n_cells, -1, dtype=np.int8)
        standing = (flat == Cell.FREE) | (flat == Cell.CHARGER)
        is_pick = np.zeros(self.n_cells, dtype=bool)
        is_pick[self.pick_cells[self.pick_cells >= 0]] = True
        near_io = np.zeros(self.n_cells, dtype=bool)
        near = self._neighbour_cells(self.io_cells)
        near_io[near[near >= 0]] = True
        quiet = standing & ~near_io & ~is_pick
        tier[standing] = 3
        tier[standing & ~near_io] = 2
        tier[quiet] = 1
        tier[self._never_cutting(np.flatnonzero(quiet))] = 0
        tier.setflags(write=False)
        return tier

    @cached_property
    def parking_cells(self) -> np.ndarray:
        """Cells where an AGV waits for work: tier 0 of :attr:`parking_tier`, row-major."""
        return np.flatnonzero(self.parking_tier == 0)

    def parking_for(self, n_agvs: int) -> tuple[np.ndarray, np.ndarray]:
        """``(cells, tier)`` a fleet of ``n_agvs`` parks on: the fewest tiers that hold them all.

        Tier 0 alone when it has at least ``n_agvs`` cells, else tiers 0-1, and so on up to
        tier 3 (every non-I/O passable cell). Cells are ordered by tier, then row-major.
        """
        tier = self.parking_tier
        for top in (0, 1, 2, 3):
            cells = np.flatnonzero((tier >= 0) & (tier <= top))
            if len(cells) >= n_agvs:
                break
        cells = cells[np.argsort(tier[cells], kind="stable")]
        return cells, tier[cells].astype(np.int64)

    @cached_property
    def target_slot(self) -> np.ndarray:
        """``[n_cells]`` slot of each passable cell as a target (-1 for obstacles): its key in
        :attr:`fields` and its row of :attr:`path_dist`."""
        slot = np.full(self.n_cells, -1, dtype=np.int64)
        slot[self.free_cells] = np.arange(len(self.free_cells))
        return slot

    @cached_property
    def fields(self) -> DistanceFields:
        """The distance fields to every free cell, computed on first use and cached (the worlds' source).

        ``fields.lookup(target_slot[to], cell)`` is the int32 number of moves from ``cell`` to
        ``to``. Layouts whose whole table is small (:data:`~agvsim.layout.fields.EAGER_TABLE_BYTES`,
        the paper's warehouse among them) compute every field at once; larger ones compute a
        field the first time it is asked for and keep at most about a gigabyte of them.
        """
        return DistanceFields(self.next_cell, self.free_cells)

    @property
    def path_dist(self) -> np.ndarray:
        """``[n_free, n_cells]`` int32 shortest-path moves from each cell to each free cell (all pairs).

        Row ``target_slot[t]`` is the distance field to cell ``t``. Built on first use in one
        batched BFS and kept; this is the whole table, so only for layouts where it fits
        (:data:`PATH_DIST_BYTES`): the worlds read :attr:`fields`, which computes only the
        targets in use, and planners :meth:`distance`.
        """
        size = len(self.free_cells) * self.n_cells * np.dtype(DTYPE).itemsize
        if size > PATH_DIST_BYTES:
            raise LayoutError(
                f"layout '{self.name}' is too large for the all-pairs path_dist table "
                f"({size / 2**30:.1f} GiB for {len(self.free_cells)} x {self.n_cells} cells); "
                "use Layout.distance or Layout.fields, which compute the fields in use"
            )
        return self.fields.fill_all()

    def distance(self, target_cell: int) -> np.ndarray:
        """``[height, width]`` int32 BFS distance field to one passable cell (read-only; cached)."""
        slot = self.target_slot[target_cell]
        if slot < 0:
            r, c = divmod(int(target_cell), self.width)
            raise LayoutError(f"distance target {where(r, c)} is not a passable cell")
        field = self.fields.fields([slot])[0].reshape(self.height, self.width)
        field.setflags(write=False)
        return field

    def distances_to(self, targets) -> np.ndarray:
        """``[len(targets), n_cells]`` int32 moves from every cell to each passable cell of ``targets``."""
        slots = self.target_slot[np.asarray(targets, dtype=np.int64)]
        if (slots < 0).any():
            r, c = divmod(int(np.asarray(targets).reshape(-1)[np.argmin(slots)]), self.width)
            raise LayoutError(f"distance target {where(r, c)} is not a passable cell")
        return self.fields.fields(slots)

    def distances_from(self, sources) -> np.ndarray:
        """``[len(sources), n_cells]`` int32 moves from each cell of ``sources`` to every cell (forward BFS)."""
        return bfs_batched(neighbours(self.next_cell, reverse=False), sources)

    def distances_without(self, blocked, targets=None) -> np.ndarray:
        """BFS distance fields like :attr:`path_dist` with the cells ``blocked`` impassable.

        Rows are ``targets`` (default: every free cell, so the result indexes like ``path_dist``
        through ``target_slot``). A move into a blocked cell leads nowhere, so every field routes
        around them, and a blocked cell is ``UNREACHABLE`` from everywhere else. One batched BFS.
        """
        table = neighbours(blocked_table(self.next_cell, blocked), reverse=True)
        targets = self.free_cells if targets is None else np.asarray(targets, dtype=np.int64)
        return bfs_batched(table, targets)

    # ------------------------------------------------------------------ views
    def ascii(self, flows: bool = False) -> str:
        """The grid as text, one character per cell; with ``flows`` also the one-way lanes."""
        text = "\n".join(self.rows)
        if flows and self.one_way:
            text += "\n\nhorizontal flow:\n" + "\n".join(self.h_flow or ())
            text += "\n\nvertical flow:\n" + "\n".join(self.v_flow or ())
        return text

    def to_dict(self) -> dict:
        """Plain data (JSON/TOML-ready) that :func:`agvsim.layout.files.layout_from_dict` reads back."""
        data: dict = {"name": self.name, "rows": list(self.rows)}
        if self.h_flow is not None:
            data["h_flow"] = list(self.h_flow)
        if self.v_flow is not None:
            data["v_flow"] = list(self.v_flow)
        return data

    def summary(self) -> dict:
        """Counts for ``agvsim layout show --format json`` and logs."""
        return {
            "name": self.name,
            "height": self.height,
            "width": self.width,
            "shelves": self.n_shelves,
            "free_cells": int(len(self.free_cells)),
            "io_points": [vars(p) for p in self.io_points],
            "chargers": int(len(self.chargers)),
            "parking_cells": int(len(self.parking_cells)),
            "one_way": self.one_way,
        }

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Layout) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash((self.name, self.rows, self.h_flow, self.v_flow))

    def __repr__(self) -> str:
        return f"Layout({self.name!r}, {self.height}x{self.width}, {self.n_shelves} shelves)"

    # ------------------------------------------------------------------ internals
    def _neighbour_cells(self, cells: np.ndarray) -> np.ndarray:
        """``[len(cells), 4]`` passable 4-neighbours of each cell (north, south, west, east first), -1 padded.

        One-way lanes are ignored: an AGV picks from or stands beside a cell whatever the lanes.
        """
        r, c = np.divmod(np.asarray(cells, dtype=np.int64), self.width)
        near = np.full((len(r), len(DIRECTIONS)), -1, dtype=np.int64)
        for k, move in enumerate(DIRECTIONS):
            nr, nc = r + DELTAS[move][0], c + DELTAS[move][1]
            inside = (nr >= 0) & (nr < self.height) & (nc >= 0) & (nc < self.width)
            cell = np.where(inside, nr * self.width + nc, 0)
            near[:, k] = np.where(inside & self.passable[cell], cell, -1)
        order = np.argsort(near < 0, axis=1, kind="stable")  # present ones first, in move order
        return np.take_along_axis(near, order, axis=1)

    def _never_cutting(self, candidates: np.ndarray) -> list[int]:
        """Greedy subset of ``candidates`` (in order) that all together leave the free space strongly connected.

        The free space (less the cells kept so far) is strongly connected; it stays so without
        cell ``x`` exactly when every cell that moves into ``x`` still reaches every cell ``x``
        moves to, for then any path through ``x`` has a detour (with two-way moves: its
        neighbours stay connected, which the 8 cells around ``x`` often show at once). So each
        candidate costs a search around it rather than a pass over the layout; a search gives up
        after :data:`DETOUR_CELLS` cells and the candidate is not kept (on layouts of at most
        that many cells the search is exhaustive, the exact global test).
        """
        k4 = len(DIRECTIONS)
        succ = memoryview(np.ascontiguousarray(neighbours(self.next_cell, reverse=False)).reshape(-1))
        pred = memoryview(neighbours(self.next_cell, reverse=True).reshape(-1))
        blocked = bytearray((~self.passable).tobytes())
        h, w = self.height, self.width
        ring = ((-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1))  # clockwise from north

        def around(x: int, table) -> list[int]:
            return [y for y in table[x * k4 : x * k4 + k4] if y != x and not blocked[y]]

        def ring_joins(x: int) -> bool:
            """Two-way moves: the open edge neighbours of ``x`` are joined through the 8 cells around it."""
            r, c = divmod(x, w)
            open_ = [0 <= r + dr < h and 0 <= c + dc < w and not blocked[x + dr * w + dc] for dr, dc in ring]
            if all(open_):
                return True
            start = open_.index(False)
            joined, in_run, has_edge = 0, False, False  # runs of open cells round the ring with an edge cell
            for j in range(1, 9):  # ends on the closed start cell, which closes the last run
                i = (start + j) % 8
                if open_[i]:
                    has_edge = (has_edge and in_run) or i % 2 == 0
                    in_run = True
                elif in_run:
                    joined += has_edge
                    in_run = has_edge = False
            return joined == 1

        def reaches(start: int, goals: set[int]) -> bool:
            """One-way moves: ``start`` still reaches every cell of ``goals``."""
            goals = goals - {start}
            seen, frontier = {start}, [start]
            while frontier and goals:
                nxt = []
                for x in frontier:
                    for y in succ[x * k4 : x * k4 + k4]:
                        if y not in seen and not blocked[y]:
                            seen.add(y)
                            goals.discard(y)
                            nxt.append(y)
                if len(seen) > DETOUR_CELLS:
                    return False
                frontier = nxt
            return not goals

        def joined(starts: list[int]) -> bool:
            """Two-way moves: the cells ``starts`` are still connected to each other.

            One BFS wave per start, grown level by level; waves that meet merge. Connected once
            one group remains; cut off as soon as some group's waves all die out, which a dead
            end proves after exploring only itself.
            """
            parent = list(range(len(starts)))

            def root(i: int) -> int:
                while parent[i] != i:
                    i = parent[i]
                return i

            owner = {x: i for i, x in enumerate(starts)}
            fronts = [[x] for x in starts]
            groups = len(starts)
            while groups > 1:
                for i, front in enumerate(fronts):
                    nxt = []
                    for x in front:
                        for y in succ[x * k4 : x * k4 + k4]:
                            if blocked[y]:
                                continue
                            j = owner.get(y)
                            if j is None:
                                owner[y] = i
                                nxt.append(y)
                            elif root(j) != root(i):
                                parent[root(j)] = root(i)
                                groups -= 1
                    fronts[i] = nxt
                if groups > 1 and (
                    len({root(i) for i, front in enumerate(fronts) if front}) < groups
                    or len(owner) > DETOUR_CELLS
                ):
                    return False
            return True

        kept = []
        for cell in candidates.tolist():
            blocked[cell] = True
            after = around(cell, succ)
            if not after:
                ok = False
            elif self.one_way:
                ok = all(reaches(p, set(after)) for p in around(cell, pred))
            else:
                ok = ring_joins(cell) or joined(after)
            if ok:
                kept.append(cell)
            else:
                blocked[cell] = False
        return kept

    def _flow_allows(self) -> np.ndarray:
        """``[n_cells, N_MOVES]`` bool: moves the one-way lanes permit from each cell."""
        allow = np.ones((self.n_cells, N_MOVES), dtype=bool)
        for flow, axis_moves, label in (
            (self.h_flow, (Move.WEST, Move.EAST), "h_flow"),
            (self.v_flow, (Move.NORTH, Move.SOUTH), "v_flow"),
        ):
            if flow is None:
                continue
            if len(flow) != self.height:
                raise LayoutError(f"{label} has {len(flow)} rows, expected {self.height}")
            for r, line in enumerate(flow):
                if not isinstance(line, str) or len(line) != self.width:
                    raise LayoutError(
                        f"{label}[{r}] must be a string of {self.width} characters, got {line!r}"
                    )
            chars = np.frombuffer("".join(flow).encode("latin-1", errors="replace"), dtype=np.uint8)
            known = chars == ord(".")
            for ch, ok in _FLOW_OK.items():
                if ok <= set(axis_moves):
                    here = chars == ord(ch)
                    known |= here
                    for m in axis_moves:
                        allow[here, m] = m in ok
            if not known.all():
                r, c = divmod(int(np.argmin(known)), self.width)
                raise LayoutError(f"{label}[{r}] col {c}: unknown flow character {flow[r][c]!r}")
        return allow

    def _move_table(self) -> np.ndarray:
        h, w = self.height, self.width
        table = np.empty((self.n_cells, N_MOVES), dtype=np.int64)
        table[:] = np.arange(self.n_cells)[:, None]  # every move stays, unless allowed below
        passable = self.kind < Cell.SHELF
        allow = None if not self.one_way else self._flow_allows().reshape(h, w, N_MOVES)
        for m in DIRECTIONS:
            dr, dc = int(DELTAS[m][0]), int(DELTAS[m][1])
            ok = np.zeros((h, w), dtype=bool)  # the move from (r, c) to (r + dr, c + dc) is allowed
            src = (slice(max(0, -dr), h - max(0, dr)), slice(max(0, -dc), w - max(0, dc)))
            dst = (slice(max(0, dr), h - max(0, -dr)), slice(max(0, dc), w - max(0, -dc)))
            ok[src] = passable[src] & passable[dst]
            if allow is not None:
                ok &= allow[:, :, m]
            table[np.flatnonzero(ok), m] += dr * w + dc
        return table

    def _validate(self) -> None:
        if len(self.free_cells) == 0:
            raise LayoutError(f"layout '{self.name}' has no free cell")
        if self.n_shelves == 0:
            raise LayoutError(f"layout '{self.name}' has no shelf")
        if not self.io_points:
            raise LayoutError(f"layout '{self.name}' has no I/O point")
        open_side = np.pad(self.kind < Cell.SHELF, 1)
        open_side = open_side[:-2, 1:-1] | open_side[2:, 1:-1] | open_side[1:-1, :-2] | open_side[1:-1, 2:]
        lonely = np.flatnonzero((self.kind == Cell.SHELF) & ~open_side)
        if len(lonely):
            r, c = divmod(int(lonely[0]), self.width)
            raise LayoutError(f"shelf at {where(r, c)} has no free neighbouring cell to pick from")
        # Strong connectivity: every passable cell reaches the first one and is reached from it
        # (with two-way moves the two are the same search).
        root = int(self.free_cells[0])
        from_root = bfs(neighbours(self.next_cell, reverse=False), [root])[0]
        to_root = bfs(neighbours(self.next_cell, reverse=True), [root])[0] if self.one_way else from_root
        for label, dist in (("cannot reach", to_root), ("cannot be reached from", from_root)):
            bad = self.free_cells[dist[self.free_cells] >= UNREACHABLE]
            if len(bad):
                r, c = divmod(int(bad[0]), self.width)
                rr, rc_ = divmod(root, self.width)
                raise LayoutError(
                    f"free space of layout '{self.name}' is disconnected: {self._describe(int(bad[0]))} "
                    f"at {where(r, c)} {label} {where(rr, rc_)}"
                    + (" (check the one-way lanes)" if self.one_way else "")
                )

    def _describe(self, cell: int) -> str:
        if self.kind.reshape(-1)[cell] == Cell.IO:
            return "I/O point"
        picks = np.flatnonzero(self.pick_cell == cell)
        if len(picks):
            r, c = divmod(int(self.shelf_cells[picks[0]]), self.width)
            return f"pick cell of the shelf at {where(r, c)}"
        return "cell"


def _parse_rows(rows: tuple[str, ...]) -> tuple[np.ndarray, list[IOPoint]]:
    if not rows:
        raise LayoutError("layout has no rows")
    for r, line in enumerate(rows):
        if not isinstance(line, str):
            raise LayoutError(f"rows[{r}] must be a string, got {type(line).__name__}")
    width = len(rows[0])
    if width == 0:
        raise LayoutError("rows[0] is empty")
    for r, line in enumerate(rows):
        if len(line) != width:
            raise LayoutError(f"rows[{r}] has {len(line)} characters, expected {width} like rows[0]")
    # One byte per character (anything outside latin-1 becomes '?', which is no cell either).
    codes = np.frombuffer("".join(rows).encode("latin-1", errors="replace"), dtype=np.uint8)
    kind = _CODE_TO_KIND[codes].reshape(len(rows), width)
    bad = np.flatnonzero(kind.reshape(-1) == _BAD)
    if len(bad):
        r, c = divmod(int(bad[0]), width)
        legend = "".join(CHARS.values()) + "".join(IO_CHARS.values())
        raise LayoutError(f"rows[{r}] col {c}: unknown cell character {rows[r][c]!r} (use one of {legend!r})")
    io = []
    for cell in np.flatnonzero(kind.reshape(-1) == Cell.IO).tolist():
        r, c = divmod(cell, width)
        role, is_open = CHAR_TO_IO[rows[r][c]]
        io.append(IOPoint(r, c, role, is_open))
    return kind, io


_BAD = 255
_CODE_TO_KIND = np.full(256, _BAD, dtype=np.uint8)  # cell type of each character code
for _char, _kind in CHAR_TO_CELL.items():
    _CODE_TO_KIND[ord(_char)] = _kind
for _char in CHAR_TO_IO:
    _CODE_TO_KIND[ord(_char)] = Cell.IO
