"""Fixtures of the grid tests: one way to build a world and to put its AGVs where a test wants them."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pytest

from agvsim.grid import GridConfig, GridCore
from agvsim.grid.core import IDLE
from agvsim.layout import Layout


def _layout(layout: str | Layout | Sequence[str]) -> Layout:
    if isinstance(layout, Layout):
        return layout
    if isinstance(layout, str):
        return Layout.preset(layout)
    return Layout.from_rows(list(layout))


@pytest.fixture
def make_core() -> Callable[..., GridCore]:
    """``make_core(layout, n_envs=1, autoreset=False, seed=0, **config)``: a grid world, reset.

    ``layout`` is a preset name, a :class:`Layout` or its rows; ``config`` are
    :class:`GridConfig` fields. The world is reset with ``seed`` (``None``: not reset).
    """

    def make(layout, n_envs: int = 1, autoreset: bool = False, seed: int | None = 0, **config) -> GridCore:
        core = GridCore(_layout(layout), GridConfig(**config), n_envs=n_envs, autoreset=autoreset)
        if seed is not None:
            core.reset(seed=seed)
        return core

    return make


def place_agvs(core: GridCore, env: int, cells) -> None:
    """Put the AGVs of ``env`` on ``cells`` ((row, col) per AGV), keeping ``occupant`` consistent."""
    layout = core.layout
    flat = np.array([layout.cell(r, c) for r, c in cells], dtype=np.int64)
    assert len(flat) == core.n_agvs and len(set(flat.tolist())) == len(flat)
    assert layout.passable[flat].all()
    occupant = core.occupant.reshape(core.n_envs, -1)  # a view
    occupant[env] = -1
    core.pos[env] = flat
    occupant[env, flat] = env * core.n_agvs + np.arange(core.n_agvs)
    idle = core.phase[env] == IDLE
    core.target[env, idle] = flat[idle]  # an idle AGV's target is its own cell


@pytest.fixture
def place() -> Callable[[GridCore, int, object], None]:
    """:func:`place_agvs`: move a world's AGVs by hand for a scripted test."""
    return place_agvs
