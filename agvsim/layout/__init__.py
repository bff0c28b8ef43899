"""Warehouse layouts: procedural (the paper's), hand-drawn ASCII, files and MovingAI maps."""

from .cells import Cell, IOPoint, Rect
from .errors import LayoutError
from .family import FAMILIES, LayoutFamily, resolve_layout
from .files import (
    layout_from_dict,
    layout_from_record,
    layout_record,
    layout_sha256,
    load_layout,
    load_movingai,
    save_layout,
)
from .layout import UNREACHABLE, Layout
from .warehouse import PRESETS, WarehouseConfig, preset

__all__ = [
    "FAMILIES",
    "PRESETS",
    "UNREACHABLE",
    "Cell",
    "IOPoint",
    "Layout",
    "LayoutError",
    "LayoutFamily",
    "Rect",
    "WarehouseConfig",
    "layout_from_dict",
    "layout_from_record",
    "layout_record",
    "layout_sha256",
    "load_layout",
    "load_movingai",
    "preset",
    "resolve_layout",
    "save_layout",
]
