"""Layout families: seeded samplers of procedural warehouses, for training on many layouts.

A policy that must run on warehouses it has never seen is trained on many and judged on others.
A :class:`LayoutFamily` is a set of :class:`~agvsim.layout.warehouse.WarehouseConfig` s given by
parameter ranges (group rows and columns, shelf-group depth and width, aisle width, border,
one-way or not, where the I/O points sit); :meth:`LayoutFamily.sample` draws one from a seed, the
same one for the same seed on every machine.

Two families are named (:data:`FAMILIES`):

- ``train``: shelf rows of 2 to 4 shelves, I/O points at the corners, the middle of each side or
  down the west edge; what a curriculum trains on.
- ``heldout``: shelf rows of 5 or 6 shelves and I/O points spread along the north and south edges.
  No ``heldout`` warehouse is a ``train`` one (their shelf-row lengths do not overlap, and neither
  do their I/O placements), so a policy judged on it has never seen its layouts.

A layout name ``family:NAME:SEED`` (e.g. ``family:heldout:3``) is warehouse ``SEED`` of family
``NAME``; :func:`resolve_layout` turns it into the layout wherever a command takes ``--layout``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace

import numpy as np

from .cells import IOPoint
from .errors import LayoutError
from .files import resolve_layout as _resolve_preset_or_file
from .layout import Layout
from .warehouse import WarehouseConfig

PREFIX = "family:"
"""Layout names that start with this are family draws: ``family:NAME:SEED``."""

IO_PLACEMENTS = ("corners", "sides", "west", "north-south")
"""Where a drawn warehouse's output points go: the four corners (the paper's), the middle of each
side, spread down the west edge, or spread along the north and south edges."""

Range = tuple[int, int]


@dataclass(frozen=True)
class LayoutFamily:
    """Warehouses with every parameter drawn uniformly from an inclusive range."""

    name: str
    group_rows: Range
    group_cols: Range
    group_depth: Range
    group_width: Range
    aisle_width: Range
    border: Range = (1, 2)
    one_way: float = 0.5
    """Chance that a drawn warehouse has one-way aisles."""
    io: tuple[str, ...] = ("corners",)
    """I/O placements to choose from (:data:`IO_PLACEMENTS`)."""
    io_points: Range = (4, 4)
    """How many output points the ``west`` and ``north-south`` placements spread."""

    def sample(self, seed, n_agvs: int | None = None, cells_per_agv: float = 0.0) -> WarehouseConfig:
        """Warehouse ``seed`` of the family (an int or a sequence of ints); with ``n_agvs``, the first
        draw of ``seed``'s stream with at least ``max(n_agvs, cells_per_agv * n_agvs)`` start cells."""
        rng = np.random.default_rng(np.random.SeedSequence(_entropy(seed)))
        for _ in range(1000):
            cfg = self._draw(rng, seed)
            if n_agvs is None:
                return cfg
            free = len(Layout.from_config(cfg).start_cells)
            if free >= max(n_agvs, cells_per_agv * n_agvs):
                return cfg
        raise LayoutError(
            f"layout family '{self.name}': no warehouse of 1000 draws has room for {n_agvs} AGVs "
            f"at {cells_per_agv:g} cells each"
        )

    def layout(self, seed, n_agvs: int | None = None, cells_per_agv: float = 0.0) -> Layout:
        """The :class:`Layout` of :meth:`sample`."""
        return Layout.from_config(self.sample(seed, n_agvs, cells_per_agv))

    def _draw(self, rng: np.random.Generator, seed) -> WarehouseConfig:
        def pick(bounds: Range) -> int:
            return int(rng.integers(bounds[0], bounds[1] + 1))

        cfg = WarehouseConfig(
            name=f"{PREFIX}{self.name}:{_show_seed(seed)}",
            group_rows=pick(self.group_rows),
            group_cols=pick(self.group_cols),
            group_depth=pick(self.group_depth),
            group_width=pick(self.group_width),
            aisle_width=pick(self.aisle_width),
            border=pick(self.border),
            one_way=bool(rng.random() < self.one_way),
        )
        placement = self.io[int(rng.integers(len(self.io)))]
        return replace(cfg, io_points=io_points(cfg, placement, pick(self.io_points)))


def io_points(cfg: WarehouseConfig, placement: str, count: int = 4) -> tuple[IOPoint, ...] | None:
    """Output points of ``placement`` (:data:`IO_PLACEMENTS`) on warehouse ``cfg``'s border lanes."""
    h, w = cfg.height, cfg.width
    if placement == "corners":
        return None  # the warehouse's default: one in each corner
    if placement == "sides":
        return (IOPoint(0, w // 2), IOPoint(h // 2, w - 1), IOPoint(h - 1, w // 2), IOPoint(h // 2, 0))
    if placement == "west":
        return tuple(IOPoint(round((h - 1) * (i + 0.5) / count), 0) for i in range(count))
    if placement == "north-south":
        half = max(count // 2, 1)
        cols = [round((w - 1) * (i + 0.5) / half) for i in range(half)]
        return tuple(IOPoint(row, c) for row in (0, h - 1) for c in cols)
    raise LayoutError(f"I/O placement {placement!r}: expected one of {', '.join(IO_PLACEMENTS)}")


FAMILIES: dict[str, LayoutFamily] = {
    "train": LayoutFamily(
        name="train",
        group_rows=(3, 8),
        group_cols=(3, 8),
        group_depth=(1, 2),
        group_width=(2, 4),
        aisle_width=(1, 2),
        io=("corners", "sides", "west"),
    ),
    "heldout": LayoutFamily(
        name="heldout",
        group_rows=(4, 8),
        group_cols=(3, 6),
        group_depth=(2, 2),
        group_width=(5, 6),
        aisle_width=(1, 2),
        io=("north-south",),
    ),
}
"""The named families (module docstring): ``train`` for curricula, ``heldout`` never trained on."""


def family(name: str) -> LayoutFamily:
    """The named layout family (one-line :class:`LayoutError` for an unknown name)."""
    try:
        return FAMILIES[name]
    except KeyError:
        raise LayoutError(f"unknown layout family {name!r}: expected one of {', '.join(FAMILIES)}") from None


def family_layout(name: str) -> Layout:
    """The layout of a name ``family:NAME:SEED``."""
    parts = name[len(PREFIX) :].split(":")
    if len(parts) != 2 or not parts[1].isdigit():
        raise LayoutError(f"layout {name!r}: expected family:NAME:SEED with SEED an integer >= 0")
    return family(parts[0]).layout(int(parts[1]))


def resolve_layout(layout: Layout | str | os.PathLike) -> Layout:
    """A preset name, a layout file, a family draw ``family:NAME:SEED`` or a ready layout, as a layout."""
    if isinstance(layout, str) and layout.startswith(PREFIX):
        return family_layout(layout)
    return _resolve_preset_or_file(layout)


def _entropy(seed) -> list[int]:
    return [int(s) for s in seed] if isinstance(seed, list | tuple) else [int(seed)]


def _show_seed(seed) -> str:
    return ".".join(str(s) for s in _entropy(seed))
