"""Cover a boolean cell mask with few axis-aligned rectangles (for merged collision boxes).

The idea is dm_control's ``covering.make_walls``: take maximal horizontal runs of set cells in each
row, then merge a run with the identical runs directly below it. Every set cell is covered by
exactly one rectangle (no overlaps, so contact forces are never double counted), and the paper's
2 x 3 shelf groups come out as one box each: 180 shelves, 30 boxes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CellRect:
    """A block of grid cells: top-left ``(row, col)`` and size in cells."""

    row: int
    """Top (northmost) row."""
    col: int
    """Left (westmost) column."""
    rows: int
    """Height in cells (growing south)."""
    cols: int
    """Width in cells (growing east)."""

    @property
    def area(self) -> int:
        return self.rows * self.cols


def _row_runs(line: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` of each run of True in a 1-D bool array."""
    padded = np.concatenate([[False], line, [False]])
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def cover_rectangles(mask: np.ndarray) -> list[CellRect]:
    """Rectangles that exactly tile the True cells of a 2-D mask, in row-major order of corners.

    Args:
        mask: ``[H, W]`` bool (row 0 north).

    Returns:
        Non-overlapping rectangles whose union is the mask.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"cover_rectangles needs a 2-D mask, got shape {mask.shape}")
    open_runs: dict[tuple[int, int], int] = {}  # (start, stop) -> first row of the growing rect
    out: list[CellRect] = []
    for r in range(mask.shape[0] + 1):
        runs = set(_row_runs(mask[r])) if r < mask.shape[0] else set()
        for span in [s for s in open_runs if s not in runs]:
            top = open_runs.pop(span)
            out.append(CellRect(top, span[0], r - top, span[1] - span[0]))
        for span in runs:
            open_runs.setdefault(span, r)
    out.sort(key=lambda rect: (rect.row, rect.col))
    return out
