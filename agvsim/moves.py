"""The five moves of an AGV and the one table that every module reads them from.

The paper names the moves "straight, backward, left, right and wait". On the grid they are
absolute compass directions (an AGV does not need to face its direction of travel to move
there); in physics the controller turns the AGV in place before it drives. Keeping the
deltas, names and turn costs here means the grid world, the physics controllers and the
tests can never disagree about what move 3 is.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np


class Move(IntEnum):
    """One AGV move per step. Values are the action indices of every env."""

    WAIT = 0
    NORTH = 1  # row - 1
    SOUTH = 2  # row + 1
    WEST = 3  # col - 1
    EAST = 4  # col + 1


N_MOVES = len(Move)

#: (d_row, d_col) of each move, indexed by ``Move``.
DELTAS = np.array([(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)], dtype=np.int64)

#: Heading of each move in radians, counter-clockwise from east, with rows growing south.
#: ``WAIT`` has no heading (NaN); the physics layer keeps the current heading for it.
HEADINGS = np.array([np.nan, np.pi / 2, -np.pi / 2, np.pi, 0.0])

#: Quarter turns needed to go from one move's direction to another's (a reversal is two).
#: Rows: previous direction of travel, columns: new one. ``WAIT`` rows/columns cost nothing.
QUARTER_TURNS = np.zeros((N_MOVES, N_MOVES), dtype=np.int64)
for _a in Move:
    for _b in Move:
        if _a is Move.WAIT or _b is Move.WAIT or _a is _b:
            continue
        opposite = (DELTAS[_a] + DELTAS[_b] == 0).all()
        QUARTER_TURNS[_a, _b] = 2 if opposite else 1
QUARTER_TURNS.setflags(write=False)
DELTAS.setflags(write=False)
HEADINGS.setflags(write=False)

#: The four moves that change cell, in ``Move`` order (used for per-direction features).
DIRECTIONS = (Move.NORTH, Move.SOUTH, Move.WEST, Move.EAST)
