"""Random back-off: an execution rule that breaks the stand-offs asynchronous execution brings.

In asynchronous physics (and the asynchronous grid) a grid-trained policy's deadlocks are not
boxed-in AGVs: measured on the asynchronous grid, at 40 of 42 deadlocks of the 5-AGV generalist
(267 of 294 with 10 AGVs) the stuck AGV's mask allowed a move, and the policy chose ``WAIT``
at every decision, because the cell it wants is held by an AGV that, facing it, waits too. The
dense reward pays for progress towards the target, so a move away looks worse than waiting, and
neither side ever gives way. Fleets break such symmetric stand-offs the way networks break
collisions: after waiting ``patience`` decisions in a row while a move was possible, an AGV takes
one of its allowed moves at random, and the count starts again. :class:`BackOff` wraps any actor
(a checkpoint, ``shortest-path``, a planner) with that rule; its draws come from generators
spawned from the episode's own (the seed rule), so a run replays exactly.
"""

from __future__ import annotations

import numpy as np

from .episode import Actor, FleetView
from .grid.lifecycle import IDLE
from .moves import Move

_WAIT = int(Move.WAIT)


class BackOff:
    """``actor``, except that an AGV on duty that has chosen ``WAIT`` at ``patience`` decisions in
    a row while its mask allowed a move takes a random allowed move instead (module docstring)."""

    def __init__(self, actor: Actor, patience: int = 4):
        if not isinstance(patience, int) or patience < 1:
            raise ValueError(f"back-off patience must be an integer >= 1 (decisions), got {patience!r}")
        self.actor, self.patience = actor, patience
        self.name = f"{actor.name}, random back-off after {patience} waits"
        self.backoffs = 0
        """Moves the rule has replaced since the last reset."""

    def reset(self, view: FleetView, rngs: list[np.random.Generator]) -> None:
        self._draw = [rng.spawn(1)[0] for rng in rngs]
        self.actor.reset(view, rngs)
        self._waited = np.zeros((view.n_envs, view.n_agvs), dtype=np.int64)
        self.backoffs = 0

    def act(self, obs: np.ndarray, mask: np.ndarray, view: FleetView) -> np.ndarray:
        actions = np.array(self.actor.act(obs, mask, view), dtype=np.int64)
        deciding = view.ready & (view.phase != IDLE) & ~view.frozen
        waiting = deciding & (actions == _WAIT) & (mask[..., 1:] > 0).any(axis=-1)
        self._waited = np.where(deciding, np.where(waiting, self._waited + 1, 0), self._waited)
        for e, i in zip(*np.nonzero(self._waited >= self.patience), strict=True):
            allowed = np.flatnonzero(mask[e, i, 1:]) + 1
            actions[e, i] = allowed[self._draw[e].integers(len(allowed))]
            self._waited[e, i] = 0
            self.backoffs += 1
        return actions


__all__ = ["BackOff"]
