"""The one place where grid cells become metres and moves become headings.

World frame of the physics warehouse (right-handed, z up):

- ``x`` grows east (with the grid column), ``y`` grows north (against the grid row);
- the warehouse occupies ``[0, W * cell_size] x [0, H * cell_size]`` on the floor ``z = 0``;
- the centre of cell ``(row, col)`` is ``x = (col + 0.5) * cell_size``,
  ``y = (H - 1 - row + 0.5) * cell_size``, so row 0 (the grid's north edge) is at the top of the
  top-down camera image, exactly as the layout's ASCII is printed;
- a heading (yaw) is counter-clockwise from east: 0 = east (+x), pi/2 = north (+y), pi = west,
  -pi/2 = south. These are :data:`agvsim.moves.HEADINGS`, so a move and its physics heading can
  never disagree.

Every other module of :mod:`agvsim.physics` converts through these functions; none of them
repeats the arithmetic.
"""

from __future__ import annotations

import numpy as np

from ..layout import Layout
from ..moves import HEADINGS, Move

DEFAULT_CELL_SIZE = 1.0
"""Edge length of one grid cell in metres (the paper's AGVs move one cell per second at 1 m/s)."""


def cell_to_xy(layout: Layout, cells, cell_size: float = DEFAULT_CELL_SIZE) -> np.ndarray:
    """World ``(x, y)`` of cell centres.

    Args:
        layout: The warehouse.
        cells: Flat cell indices (``row * width + col``), any shape.
        cell_size: Metres per cell.

    Returns:
        ``float64`` array of shape ``cells.shape + (2,)``.
    """
    row, col = np.divmod(np.asarray(cells, dtype=np.int64), layout.width)
    x = (col + 0.5) * cell_size
    y = (layout.height - 1 - row + 0.5) * cell_size
    return np.stack([x, y], axis=-1)


def rc_to_xy(layout: Layout, row, col, cell_size: float = DEFAULT_CELL_SIZE) -> np.ndarray:
    """World ``(x, y)`` of the centre of ``(row, col)`` (arrays broadcast)."""
    return cell_to_xy(layout, np.asarray(row) * layout.width + np.asarray(col), cell_size)


def xy_to_rc(layout: Layout, xy, cell_size: float = DEFAULT_CELL_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """``(row, col)`` of the cell containing each point (may lie outside the grid)."""
    xy = np.asarray(xy, dtype=np.float64)
    col = np.floor(xy[..., 0] / cell_size).astype(np.int64)
    row = layout.height - 1 - np.floor(xy[..., 1] / cell_size).astype(np.int64)
    return row, col


def xy_to_cell(layout: Layout, xy, cell_size: float = DEFAULT_CELL_SIZE) -> np.ndarray:
    """Flat index of the cell containing each point, ``-1`` for points off the grid.

    Args:
        layout: The warehouse.
        xy: World positions, shape ``[..., 2]`` (extra trailing coordinates such as ``z`` are
            not allowed: pass ``pos[..., :2]``).
        cell_size: Metres per cell.
    """
    row, col = xy_to_rc(layout, xy, cell_size)
    inside = (row >= 0) & (row < layout.height) & (col >= 0) & (col < layout.width)
    return np.where(inside, row * layout.width + col, -1)


def move_heading(move) -> np.ndarray:
    """Yaw (radians, CCW from east) of each move's direction; ``NaN`` for :attr:`Move.WAIT`."""
    return HEADINGS[np.asarray(move, dtype=np.int64)]


def heading_to_move(yaw) -> np.ndarray:
    """The compass move closest to each yaw (never ``WAIT``)."""
    quarter = np.round(np.asarray(yaw, dtype=np.float64) / (np.pi / 2)).astype(np.int64) % 4
    return np.array([Move.EAST, Move.NORTH, Move.WEST, Move.SOUTH], dtype=np.int64)[quarter]


def wrap_angle(angle):
    """Angles wrapped into ``[-pi, pi)``."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def yaw_quat(yaw) -> np.ndarray:
    """MuJoCo ``(w, x, y, z)`` quaternions of rotations by ``yaw`` about +z, shape ``[..., 4]``."""
    half = 0.5 * np.asarray(yaw, dtype=np.float64)
    zero = np.zeros_like(half)
    return np.stack([np.cos(half), zero, zero, np.sin(half)], axis=-1)


def quat_yaw(quat) -> np.ndarray:
    """Yaw of MuJoCo ``(w, x, y, z)`` quaternions (the heading of the body's +x axis)."""
    q = np.asarray(quat, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
