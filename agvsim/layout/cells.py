"""Cell types of the warehouse grid and their one-character ASCII spelling.

Coordinates are ``(row, col)`` with row 0 at the top (north) and col 0 at the left (west).
Passable cells (aisles, charging stations, I/O points) have values below ``SHELF``; everything
from ``SHELF`` up is a static obstacle, so ``kind < SHELF`` is the passability test everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Literal


class Cell(IntEnum):
    FREE = 0
    CHARGER = 1
    IO = 2
    SHELF = 3
    PILLAR = 4
    CONVEYOR = 5
    WALL = 6


#: ASCII character of each non-I/O cell type.
CHARS = {
    Cell.FREE: ".",
    Cell.CHARGER: "+",
    Cell.SHELF: "S",
    Cell.PILLAR: "P",
    Cell.CONVEYOR: "C",
    Cell.WALL: "#",
}
#: I/O points: upper case open, lower case closed; O output, I input.
IO_CHARS = {
    ("output", True): "O",
    ("output", False): "o",
    ("input", True): "I",
    ("input", False): "i",
}
CHAR_TO_CELL = {c: k for k, c in CHARS.items()}
CHAR_TO_IO = {c: k for k, c in IO_CHARS.items()}

Role = Literal["input", "output"]


@dataclass(frozen=True)
class IOPoint:
    """An input or output work centre: the cell an AGV stands on to load or unload."""

    row: int
    """Grid row of the I/O cell (0 = north edge)."""
    col: int
    """Grid column of the I/O cell (0 = west edge)."""
    role: Role = "output"
    """``output`` receives outbound deliveries; ``input`` hands out inbound loads."""
    open: bool = True
    """Whether the point starts open; points can be opened or closed while running."""


@dataclass(frozen=True)
class Rect:
    """An axis-aligned block of cells (e.g. a conveyor belt): top-left corner and size."""

    row: int
    """Top row of the block."""
    col: int
    """Left column of the block."""
    rows: int = 1
    """Height in cells."""
    cols: int = 1
    """Width in cells."""


def where(row: int, col: int) -> str:
    """How error messages name a cell."""
    return f"(row {row}, col {col})"
