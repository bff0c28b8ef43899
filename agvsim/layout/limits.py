"""How large a layout may be: a stated cell limit, checked before any row or array is built.

Building a layout takes about 160 bytes of memory per cell at its peak (the parsed grid, the
move table, parking tiers, the ASCII view), so a warehouse file asking for 100000 x 100000
groups would grow past any machine's memory before failing. :data:`MAX_CELLS` keeps a layout
under about 0.7 GB; every way in (warehouse fields, ASCII rows, MovingAI maps) checks its size
with :func:`check_size` before it builds anything.
"""

from __future__ import annotations

from .errors import LayoutError

MAX_CELLS = 2**22
"""Most cells a layout may have (4,194,304: 2048 x 2048; about 0.7 GB while it is built)."""
BYTES_PER_CELL = 160
"""Peak memory of building a layout, per cell (measured on a 903 x 993 warehouse)."""


def check_size(height: int, width: int, what: str) -> None:
    """Refuse a ``height`` x ``width`` grid above :data:`MAX_CELLS` in one line that starts with
    ``what`` (the fields or lines that set the size)."""
    cells = height * width
    if cells > MAX_CELLS:
        raise LayoutError(
            f"{what} make a {height} x {width} grid: {cells:,} cells (about "
            f"{cells * BYTES_PER_CELL / 1e9:,.0f} GB to build), more than the limit of {MAX_CELLS:,} cells"
        )
