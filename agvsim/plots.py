"""Figures as PNG files: matplotlib without a display, written atomically.

The reports of ``compare``, ``validate`` and ``experiment`` draw their figures with matplotlib
on machines with no display (servers, CI, a container), so pyplot must run on the Agg backend,
chosen before it is first imported; and a report that is being rewritten must never be left
with half a PNG, so each image is drawn into memory and written with
:func:`agvsim.atomic.write_atomic`. Both are here once.
"""

from __future__ import annotations

import io
from pathlib import Path

from .atomic import write_atomic


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display needed), imported on first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, path: str | Path, dpi: int = 100) -> Path:
    """Write matplotlib figure ``fig`` to ``path`` as a PNG of ``dpi`` dots per inch, atomically
    (the figure stays open: the caller closes it); returns the path written."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return write_atomic(path, lambda f: f.write(buffer.getvalue()))


__all__ = ["pyplot", "save_png"]
