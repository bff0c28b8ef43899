"""Which observation a grid config asks for: the paper's (:mod:`agvsim.observation`) or the
fleet-scale window (:mod:`agvsim.observation_local`).

The choice sits above both observers, so each stays one idea and neither imports the other's
chooser; the grid world and the policy floor ask here.
"""

from __future__ import annotations

from .layout import Layout
from .observation import ObservationSpec, Observer
from .observation_local import LocalObserver, LocalSpec


def spec_for(config) -> ObservationSpec | LocalSpec:
    """The observation layout of a grid config (``obs``, ``obs_window``, fleet, ``max_neighbours``)."""
    if config.obs == "local":
        return LocalSpec(config.obs_window)
    return ObservationSpec.for_fleet(config.n_agvs, config.max_neighbours)


def make_observer(layout: Layout, config) -> Observer | LocalObserver:
    """The observer ``config.obs`` names for ``layout`` (``config`` a :class:`~agvsim.grid.GridConfig`)."""
    if config.obs == "local":
        return LocalObserver(layout, config.obs_window)
    return Observer(layout, config.n_agvs, config.max_neighbours)
