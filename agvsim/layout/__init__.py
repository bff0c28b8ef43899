"""Warehouse layouts: procedural (the paper's), hand-drawn ASCII, files and MovingAI maps."""

from .cells import Cell, IOPoint, Rect
from .errors import LayoutError
from .layout import UNREACHABLE, Layout
from .warehouse import PRESETS, WarehouseConfig, preset

__all__ = [
    "PRESETS",
    "UNREACHABLE",
    "Cell",
    "IOPoint",
    "Layout",
    "LayoutError",
    "Rect",
    "WarehouseConfig",
    "preset",
]
