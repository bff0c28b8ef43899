"""Procedural warehouses: groups of shelves separated by one-lane aisles, as in the paper.

The paper's warehouse has 180 shelves in 12 rows of 15, packed in groups of 6 with one-lane
aisles between the groups and I/O points at the four corners. Those numbers fit exactly 30
groups of 2 x 3 shelves in 6 group-rows x 5 group-columns; with a one-cell aisle between
groups and one all round the grid is 21 columns x 19 rows. ``WarehouseConfig``
generalises that recipe; :func:`warehouse_rows` turns it into the ASCII rows that
:class:`~agvsim.layout.Layout` is built from, so procedural and hand-drawn layouts share one
constructor and one validator.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..typed import check, field_error, read, setting
from .cells import CHARS, IO_CHARS, Cell, IOPoint, Rect, where
from .errors import LayoutError
from .limits import check_size


@dataclass(frozen=True)
class WarehouseConfig:
    """A grid warehouse of shelf groups; every field is checked by :meth:`validate`."""

    name: str = "custom"
    """Name shown in views, logs and checkpoints."""
    group_rows: int = setting(6, ge=1)
    """Number of shelf groups stacked north to south."""
    group_cols: int = setting(5, ge=1)
    """Number of shelf groups side by side west to east."""
    group_depth: int = setting(2, ge=1)
    """Shelf rows in one group (2 keeps every shelf next to an aisle)."""
    group_width: int = setting(3, ge=1)
    """Shelves in one row of a group."""
    aisle_width: int = setting(1, ge=1)
    """Lanes between neighbouring groups."""
    border: int = setting(1, ge=0)
    """Lanes of aisle around the whole block of groups."""
    io_points: tuple[IOPoint, ...] | None = None
    """I/O work centres; ``None`` puts an open output point in each of the four corners."""
    chargers: tuple[tuple[int, int], ...] = ()
    """``(row, col)`` of charging stations (passable; AGVs may park there)."""
    pillars: tuple[tuple[int, int], ...] = ()
    """``(row, col)`` of building pillars (static obstacles)."""
    conveyors: tuple[Rect, ...] = ()
    """Conveyor belts as blocks of cells (static obstacles)."""
    one_way: bool = False
    """Make every aisle lane one-way: the outer ring runs clockwise, inner lanes alternate."""

    @property
    def height(self) -> int:
        return 2 * self.border + self.group_rows * self.group_depth + (self.group_rows - 1) * self.aisle_width

    @property
    def width(self) -> int:
        return 2 * self.border + self.group_cols * self.group_width + (self.group_cols - 1) * self.aisle_width

    def validate(self) -> None:
        """Raise :class:`LayoutError` naming the first field that cannot make a warehouse."""
        check(self, error=LayoutError)
        check_size(
            self.height,
            self.width,
            f"fields group_rows={self.group_rows}, group_cols={self.group_cols} (with group_depth, "
            "group_width, aisle_width, border)",
        )
        if self.one_way and self.border < 1:
            raise field_error(
                "border", self.border, "at least 1 with one_way: the outer ring carries the loop", LayoutError
            )


def config_from_dict(data: dict, source: str = "warehouse") -> WarehouseConfig:
    """Build a config from plain data (TOML/JSON), naming unknown or mistyped fields (:mod:`agvsim.typed`)."""
    return read(WarehouseConfig, data, source, error=LayoutError)


def _lanes(n: int, border: int, block: int, aisle: int, blocks: int) -> list[int]:
    """Indices (rows or columns) that cross no shelf group: the aisle lanes."""
    lanes = list(range(border))
    for g in range(blocks - 1):
        start = border + (g + 1) * block + g * aisle
        lanes += range(start, start + aisle)
    lanes += range(n - border, n)
    return lanes


def warehouse_rows(cfg: WarehouseConfig) -> tuple[list[str], list[str] | None, list[str] | None]:
    """ASCII rows of the warehouse, plus horizontal/vertical flow rows when one-way.

    Returns ``(rows, h_flow, v_flow)``; the flows are ``None`` for two-way aisles.
    """
    cfg.validate()
    h, w = cfg.height, cfg.width
    grid = [[CHARS[Cell.FREE]] * w for _ in range(h)]
    for gr in range(cfg.group_rows):
        for gc in range(cfg.group_cols):
            r0 = cfg.border + gr * (cfg.group_depth + cfg.aisle_width)
            c0 = cfg.border + gc * (cfg.group_width + cfg.aisle_width)
            for r in range(r0, r0 + cfg.group_depth):
                for c in range(c0, c0 + cfg.group_width):
                    grid[r][c] = CHARS[Cell.SHELF]

    def put(kind: str, index: int, row: int, col: int, char: str, over_shelf_ok: bool = False) -> None:
        if not (0 <= row < h and 0 <= col < w):
            raise LayoutError(f"{kind}[{index}] at {where(row, col)} is outside the {h}x{w} grid")
        if grid[row][col] == CHARS[Cell.SHELF] and not over_shelf_ok:
            raise LayoutError(f"{kind}[{index}] at {where(row, col)} lies inside a shelf")
        if grid[row][col] != CHARS[Cell.FREE] and grid[row][col] != CHARS[Cell.SHELF]:
            raise LayoutError(f"{kind}[{index}] at {where(row, col)} overlaps another feature")
        grid[row][col] = char

    io_points = cfg.io_points
    if io_points is None:
        io_points = tuple(IOPoint(r, c) for r, c in ((0, 0), (0, w - 1), (h - 1, 0), (h - 1, w - 1)))
    for i, p in enumerate(io_points):
        if p.role not in ("input", "output"):
            raise LayoutError(f"io_points[{i}].role must be 'input' or 'output', got {p.role!r}")
        put("io_points", i, p.row, p.col, IO_CHARS[(p.role, bool(p.open))])
    for i, (r, c) in enumerate(cfg.chargers):
        put("chargers", i, r, c, CHARS[Cell.CHARGER])
    for i, (r, c) in enumerate(cfg.pillars):
        put("pillars", i, r, c, CHARS[Cell.PILLAR])
    for i, rect in enumerate(cfg.conveyors):
        if rect.rows < 1 or rect.cols < 1:
            raise LayoutError(f"conveyors[{i}] must be at least 1x1, got {rect.rows}x{rect.cols}")
        for r in range(rect.row, rect.row + rect.rows):
            for c in range(rect.col, rect.col + rect.cols):
                put("conveyors", i, r, c, CHARS[Cell.CONVEYOR])
    rows = ["".join(line) for line in grid]
    if not cfg.one_way:
        return rows, None, None

    lane_rows = _lanes(h, cfg.border, cfg.group_depth, cfg.aisle_width, cfg.group_rows)
    lane_cols = _lanes(w, cfg.border, cfg.group_width, cfg.aisle_width, cfg.group_cols)
    # Outer ring clockwise (top east, right south, bottom west, left north); inner lanes
    # alternate, so every inner lane leads from the ring back to the ring.
    h_dir = {r: ">" if k % 2 == 0 else "<" for k, r in enumerate(lane_rows)}
    v_dir = {c: "^" if k % 2 == 0 else "v" for k, c in enumerate(lane_cols)}
    h_dir[lane_rows[0]], h_dir[lane_rows[-1]] = ">", "<"
    v_dir[lane_cols[0]], v_dir[lane_cols[-1]] = "^", "v"
    h_flow = ["".join(h_dir.get(r, ".") for _ in range(w)) for r in range(h)]
    v_flow = ["".join(v_dir.get(c, ".") for c in range(w)) for _ in range(h)]
    return rows, h_flow, v_flow


PRESETS: dict[str, WarehouseConfig] = {
    "paper": WarehouseConfig(name="paper"),
    "paper-oneway": WarehouseConfig(name="paper-oneway", one_way=True),
    "small": WarehouseConfig(name="small", group_rows=2, group_cols=2),
    "depot": WarehouseConfig(
        name="depot",
        group_rows=4,
        group_cols=4,
        border=2,
        io_points=(IOPoint(0, 0, "input"), IOPoint(0, 18), IOPoint(14, 0), IOPoint(14, 18)),
        chargers=((1, 8), (1, 9), (1, 10)),
        pillars=((4, 5), (10, 13)),
        conveyors=(Rect(14, 7, 1, 5),),
    ),
    "warehouse-10x10": WarehouseConfig(name="warehouse-10x10", group_rows=10, group_cols=10),
}
"""Built-in warehouses: the paper's, its one-way variant, a small one, a depot with extras and a
larger one (10 x 10 groups of 2 x 3 shelves, 31 x 41 cells, 600 shelves) for fleets of 20 and more."""


def preset(name: str) -> WarehouseConfig:
    """The named built-in warehouse config."""
    try:
        return PRESETS[name]
    except KeyError:
        raise LayoutError(f"unknown preset '{name}'; choose one of: {', '.join(PRESETS)}") from None
