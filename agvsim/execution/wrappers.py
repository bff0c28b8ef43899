"""Execution rules around any actor, composed in one order for every command.

``rollout``, ``evaluate`` and every rung of ``validate`` wrap the actor they resolved in the same
layers: the collision shield (:mod:`agvsim.execution.shield`) over the actor's own moves, random
back-off (:mod:`agvsim.backoff`) over those, and execution through the action-dependency graphs
of rolled-out plans (:mod:`agvsim.execution.rolled`) outermost, since it replays whatever the
inner layers choose. A layer whose option is None is left out, so ``wrapped(actor, ...)`` with no
option is the actor itself.
"""

from __future__ import annotations

from ..backoff import BackOff
from ..grid import GridConfig
from .rolled import with_execution
from .shield import with_shield

__all__ = ["wrapped"]


def wrapped(
    actor,
    config: GridConfig,
    world: str,
    *,
    shield: str | None = None,
    backoff: int | None = None,
    execution: str | None = None,
    window: int | None = None,
):
    """``actor`` behind ``shield``, then ``backoff``, then under ``execution`` (each None: left
    out) for the registered world ``world`` and grid ``config``; the one-line ValueErrors of
    :func:`~agvsim.execution.shield.with_shield` and :func:`~agvsim.execution.rolled.with_execution`
    for a bad shield, execution or window."""
    actor = with_shield(actor, shield, world)
    if backoff is not None:
        actor = BackOff(actor, backoff)
    return with_execution(actor, execution, config, window)
