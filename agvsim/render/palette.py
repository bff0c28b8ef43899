"""The one set of colours every rendering of a warehouse uses: cells, AGV states, overlays.

The grid raster and the physics overlays read their colours from here, so an AGV heading to
a shelf is the same blue in a grid video, a MuJoCo video and a side-by-side of both. Colours
are RGB tuples of floats in ``0..1`` (what MuJoCo's ``rgba`` wants); :func:`rgb8` turns them
into ``uint8`` for rasters and PIL.

AGV states (:func:`agv_states`) fold the task phase and the task kind into what a viewer
cares about: is the AGV driving to a shelf, to an I/O point, to its parking cell, standing
idle, or broken down.
"""

from __future__ import annotations

import numpy as np

from ..layout import Cell, Layout

RGB = tuple[float, float, float]

# ---------------------------------------------------------------------- cells
FLOOR: RGB = (0.925, 0.925, 0.905)
"""Aisle floor (passable)."""
GRID_LINE: RGB = (0.855, 0.855, 0.835)
"""Thin lines between floor cells."""
SHELF: RGB = (0.545, 0.400, 0.275)
"""Storage shelves (static obstacles)."""
SHELF_EDGE: RGB = (0.400, 0.285, 0.190)
"""Outline of a shelf, so neighbouring shelves read as separate racks."""
PILLAR: RGB = (0.420, 0.420, 0.440)
"""Building pillars."""
CONVEYOR: RGB = (0.330, 0.440, 0.540)
"""Conveyor belts."""
WALL: RGB = (0.200, 0.200, 0.220)
"""Walls."""
CHARGER: RGB = (0.720, 0.880, 0.680)
"""Charging stations (passable; AGVs may park there)."""
OUTPUT_POINT: RGB = (0.980, 0.800, 0.360)
"""Open output points (outbound deliveries end here)."""
INPUT_POINT: RGB = (0.580, 0.780, 0.960)
"""Open input points (inbound loads start here)."""
CLOSED_IO: RGB = (0.700, 0.700, 0.700)
"""I/O points that are closed right now."""

CELL_COLORS: dict[Cell, RGB] = {
    Cell.FREE: FLOOR,
    Cell.CHARGER: CHARGER,
    Cell.IO: OUTPUT_POINT,  # refined per point by io_color
    Cell.SHELF: SHELF,
    Cell.PILLAR: PILLAR,
    Cell.CONVEYOR: CONVEYOR,
    Cell.WALL: WALL,
}
"""Colour of each cell type (I/O cells: see :func:`io_color`)."""

# ---------------------------------------------------------------------- AGV states
TO_SHELF, TO_IO, PARKING, IDLE, FAILED = range(5)
STATE_NAMES = ("to_shelf", "to_io", "parking", "idle", "failed")
"""Name of each AGV state index returned by :func:`agv_states`."""
STATE_LABELS = ("to shelf", "to I/O", "parking", "idle", "failed")
"""Human-readable names, for legends."""
STATE_COLORS: tuple[RGB, ...] = (
    (0.122, 0.467, 0.706),  # to_shelf: blue
    (0.945, 0.420, 0.050),  # to_io: orange (I/O points are amber)
    (0.173, 0.627, 0.173),  # parking: green
    (0.580, 0.580, 0.600),  # idle: grey
    (0.560, 0.180, 0.700),  # failed: purple (red is kept for conflicts)
)
"""Colour of each AGV state, indexed like :data:`STATE_NAMES`."""

# ---------------------------------------------------------------------- overlays
CONFLICT: RGB = (0.890, 0.100, 0.110)
"""Outline of an AGV whose move another AGV refused this step (grid) / that is in contact (physics)."""
AGV_EDGE: RGB = (0.150, 0.150, 0.170)
"""Thin outline of an AGV body."""
TEXT: RGB = (0.960, 0.960, 0.960)
"""Status text."""
BAR: RGB = (0.160, 0.170, 0.190)
"""Background of the status and legend bars."""
BACKGROUND: RGB = (0.160, 0.170, 0.190)
"""Padding around the warehouse and between side-by-side panels."""
TRAIL_FADE = (0.15, 0.85)
"""Weight of the AGV colour (blended with the floor) at the oldest and newest trail segment."""


def rgb8(color: RGB | np.ndarray) -> np.ndarray | tuple[int, int, int]:
    """``uint8`` version of one colour (a tuple of ints) or of an array of colours (an array)."""
    out = np.clip(np.rint(np.asarray(color, dtype=np.float64) * 255), 0, 255).astype(np.uint8)
    return tuple(int(v) for v in out) if out.ndim == 1 else out


STATE_COLORS_8 = rgb8(np.array(STATE_COLORS))
"""``[5, 3]`` uint8 state colours."""


def agv_states(phase, kind, failed, done) -> np.ndarray:
    """State index (``TO_SHELF`` .. ``FAILED``) of every AGV, same shape as the inputs.

    Args:
        phase: task phase (``grid.core`` ``IDLE=0, LEG1=1, LEG2=2, PARK=3``).
        kind: task kind (0 outbound: leg 1 to the shelf, leg 2 to the output point;
            1 inbound: leg 1 to the input point, leg 2 to the shelf).
        failed: broken-down AGVs (always shown as failed, whatever their phase).
        done: AGVs finished for the episode (shown as idle).
    """
    phase = np.asarray(phase)
    kind = np.asarray(kind)
    inbound = kind == 1
    leg1, leg2 = phase == 1, phase == 2
    state = np.full(phase.shape, IDLE, dtype=np.int64)
    state[(leg1 & ~inbound) | (leg2 & inbound)] = TO_SHELF
    state[(leg2 & ~inbound) | (leg1 & inbound)] = TO_IO
    state[phase == 3] = PARKING
    state[np.asarray(done, dtype=bool)] = IDLE
    state[np.asarray(failed, dtype=bool)] = FAILED
    return state


def io_color(role: str, is_open: bool) -> RGB:
    """Colour of an I/O point by role and open state."""
    if not is_open:
        return CLOSED_IO
    return OUTPUT_POINT if role == "output" else INPUT_POINT


def cell_color_map(layout: Layout, io_open: np.ndarray | None = None) -> np.ndarray:
    """``[height, width, 3]`` uint8 colour of every cell (I/O points by role and ``io_open``)."""
    table = rgb8(np.array([CELL_COLORS[Cell(k)] for k in range(len(Cell))]))
    out = table[layout.kind]
    is_open = layout.io_open if io_open is None else np.asarray(io_open, dtype=bool)
    for p, open_ in zip(layout.io_points, is_open, strict=True):
        out[p.row, p.col] = rgb8(io_color(p.role, bool(open_)))
    return out
