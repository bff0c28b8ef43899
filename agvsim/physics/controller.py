"""The grid-action layer: one of the five moves becomes wheel speeds, for all AGVs at once.

:class:`GridActionController` keeps, per AGV, a target cell centre and a target heading.
:meth:`~GridActionController.command` sets them from grid moves: a move targets the
neighbouring cell and faces its direction (:func:`~agvsim.physics.frames.move_heading`); ``WAIT``
keeps the current cell and heading. The caller (an env or planner) has already decided that
the move is allowed: the controller only drives.

The control law runs every ``PhysicsConfig.control_decimation`` physics steps on arrays over
AGVs (no Python loop over AGVs):

- **TURN** (after a move command): rotate in place toward the target heading with a
  trapezoidal yaw-rate profile, ``|w| = min(w_max, sqrt(2 b alpha |e|), k_turn |e|)``, rate
  limited by ``alpha``; hand over to DRIVE once the heading error is below ``turn_done_deg``
  and the yaw rate is small.
- **DRIVE**: follow the straight segment into the target cell. The along-track distance to go
  ``d`` (less what the previous command covers in one tick, to make up for the sampling delay)
  sets ``v = sign(d) min(v_max, sqrt(2 b a |d|), k_dist |d|)``, rate limited by ``a``: the
  speed ramps up at ``a``, cruises at most at 1.0 m/s and brakes along the curve, with
  ``b = brake_fraction`` leaving headroom for tracking lag. The heading command is the segment
  heading minus ``atan(k_cross * cross_track * v / v_max)`` (the bend follows the direction of
  travel and fades out at standstill), tracked by a P-controller. ``WAIT`` AGVs are in DRIVE
  with ``d ~ 0``: they hold their cell. An AGV pushed so far off its path that the target lies
  well to its side turns toward the target (forwards or backwards) and drives there; once
  within ``pos_tol`` it turns to the final heading.
- **settled**: within ``pos_tol`` and ``yaw_tol_deg`` of the target and nearly stopped
  (``settle_speed``, ``settle_yaw_rate``).
- **speed limit** (optional, :attr:`GridActionController.speed_limit`): a per-AGV cap on
  ``|v|`` applied before the acceleration limit, so an AGV told to slow down or stop (by a safety
  layer, or while it waits for a cell) brakes at ``max_accel`` and resumes once the cap lifts.
  Without one (None) the law is exactly the one above.

Lock-step worlds command every AGV at once; asynchronous ones pass ``which`` to
:meth:`~GridActionController.command` to give new moves to the AGVs whose move ended while the
others go on with theirs.

``(v, w)`` become wheel speeds with the track width and wheel radius:
``left = (v - w b / 2) / r``, ``right = (v + w b / 2) / r``.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from ..layout import Layout
from ..moves import DELTAS, Move
from .config import PhysicsConfig
from .frames import cell_to_xy, move_heading, wrap_angle


class Phase(IntEnum):
    """Controller phase of one AGV (``GridActionController.phase``)."""

    TURN = 0
    DRIVE = 1


_TWO_PI = 2.0 * np.pi
_PATH_STATE = ("target_cell", "_tx", "_ty", "target_yaw", "_fc", "_fs", "_path_yaw", "_pc", "_ps", "turning")
_SIDES = np.array([-1.0, 1.0])  # left wheel, right wheel


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Wrap into ``[-pi, pi)`` (:func:`~agvsim.physics.frames.wrap_angle` without the checks)."""
    return np.remainder(angle + np.pi, _TWO_PI) - np.pi


class GridActionController:
    """Targets and the vectorised turn-then-drive control law of ``n_agvs`` AGVs.

    Args:
        layout: The warehouse (for cell geometry).
        cfg: Physics config (AGV limits, controller gains, control period).
        n_agvs: Number of AGVs.
    """

    def __init__(self, layout: Layout, cfg: PhysicsConfig, n_agvs: int):
        self.layout, self.cfg, self.n = layout, cfg, n_agvs
        a, c = cfg.agv, cfg.controller
        self.dt = cfg.control_dt
        # Plain floats: attribute lookups on frozen dataclasses cost more than the maths.
        self._v_max, self._w_max = a.max_speed, a.max_yaw_rate
        self._two_brake = 2.0 * c.brake_fraction * a.max_accel
        self._two_alpha = 2.0 * c.brake_fraction * a.max_yaw_accel
        self._dv, self._dw = a.max_accel * self.dt, a.max_yaw_accel * self.dt
        self._half_track, self._inv_radius = a.track_width / 2, 1.0 / a.wheel_radius
        self._pos_tol2 = c.pos_tol**2
        self._half_tol = 0.5 * c.pos_tol
        self._yaw_tol = np.deg2rad(c.yaw_tol_deg)
        self._turn_done = np.deg2rad(c.turn_done_deg)
        self._settle_v, self._settle_w = c.settle_speed, c.settle_yaw_rate
        self._k_turn, self._k_dist, self._k_heading = c.k_turn, c.k_dist, c.k_heading
        self._k_cross_v = c.k_cross / a.max_speed
        self.target_cell = np.zeros(n_agvs, dtype=np.int64)
        self.speed_limit: np.ndarray | None = None
        """``[n]`` cap on ``|v|`` in m/s (0 stops the AGV; it may still turn in place), or None."""
        self.v_cmd = np.zeros(n_agvs)
        self.w_cmd = np.zeros(n_agvs)
        self.command_targets(self.target_cell, np.zeros(n_agvs), turn=False)

    @property
    def phase(self) -> np.ndarray:
        """``[n]`` :class:`Phase` of each AGV."""
        return np.where(self.turning, Phase.TURN, Phase.DRIVE)

    @property
    def target_xy(self) -> np.ndarray:
        """``[n, 2]`` target cell centres, metres."""
        return np.column_stack([self._tx, self._ty])

    # ------------------------------------------------------------------ targets
    def reset(self, cells, headings=None) -> None:
        """Hold every AGV at ``cells`` facing ``headings`` (default east) with zero commands."""
        yaw = np.zeros(self.n) if headings is None else np.broadcast_to(headings, (self.n,))
        self.command_targets(cells, yaw, turn=False)
        self.v_cmd = np.zeros(self.n)
        self.w_cmd = np.zeros(self.n)

    def command(self, moves, current_cells=None, which=None) -> np.ndarray:
        """Set targets from one grid move per AGV and return the target cells.

        Args:
            moves: ``[n]`` :class:`~agvsim.moves.Move` values.
            current_cells: ``[n]`` flat cells the moves start from (default: the last targets,
                which is where settled AGVs stand).
            which: ``[n]`` bool, the AGVs to command (default all); the others keep their targets
                and their entries of ``moves`` and ``current_cells`` are ignored.
        """
        moves = np.asarray(moves, dtype=np.int64).reshape(self.n)
        if ((moves < 0) | (moves >= len(Move))).any():
            raise ValueError(f"moves must be Move values 0..{len(Move) - 1}, got {moves.tolist()}")
        cells = self.target_cell if current_cells is None else np.asarray(current_cells, dtype=np.int64)
        if which is not None:
            which = np.asarray(which, dtype=bool).reshape(self.n)
            moves = np.where(which, moves, Move.WAIT)
            cells = np.where(which, cells.reshape(self.n), self.target_cell)
        row, col = np.divmod(cells.reshape(self.n), self.layout.width)
        row, col = row + DELTAS[moves, 0], col + DELTAS[moves, 1]
        off = (row < 0) | (row >= self.layout.height) | (col < 0) | (col >= self.layout.width)
        if off.any():
            raise ValueError(f"moves lead AGVs {np.flatnonzero(off).tolist()} off the grid")
        moving = moves != Move.WAIT
        yaw = np.where(moving, move_heading(np.where(moving, moves, Move.EAST)), self.target_yaw)
        self.command_targets(row * self.layout.width + col, yaw, turn=moving, which=which)
        return self.target_cell.copy()

    def command_targets(self, cells, yaws, turn=True, which=None) -> None:
        """Set target cells and headings directly (e.g. a pure turn: same cell, new heading).

        Args:
            cells: ``[n]`` flat target cells.
            yaws: ``[n]`` target headings in radians.
            turn: ``[n]`` bool (or scalar): start with the turn-in-place phase.
            which: ``[n]`` bool, the AGVs to set (default all); the others keep everything.
        """
        kept = None
        if which is not None:
            kept = (np.asarray(which, dtype=bool).reshape(self.n), self._path_state())
        self.target_cell = np.asarray(cells, dtype=np.int64).reshape(self.n).copy()
        xy = cell_to_xy(self.layout, self.target_cell, self.cfg.cell_size)
        self._tx, self._ty = xy[:, 0].copy(), xy[:, 1].copy()
        self.target_yaw = wrap_angle(np.asarray(yaws, dtype=np.float64).reshape(self.n)).copy()
        self._fc, self._fs = np.cos(self.target_yaw), np.sin(self.target_yaw)
        # The path heading starts as the final heading; it only differs after a re-aim.
        self._path_yaw, self._pc, self._ps = self.target_yaw.copy(), self._fc.copy(), self._fs.copy()
        self.turning = np.broadcast_to(np.asarray(turn, dtype=bool), (self.n,)).copy()
        if kept is not None:
            which, old = kept
            for name, value in zip(_PATH_STATE, old, strict=True):
                setattr(self, name, np.where(which, getattr(self, name), value))

    def _path_state(self) -> tuple[np.ndarray, ...]:
        return tuple(getattr(self, name) for name in _PATH_STATE)

    # ------------------------------------------------------------------ control law
    def update(self, xy, yaw, speed, yaw_rate) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One control tick for all AGVs.

        Args:
            xy: ``[n, 2]`` chassis positions, metres.
            yaw: ``[n]`` headings, radians.
            speed: ``[n]`` forward speeds, m/s.
            yaw_rate: ``[n]`` yaw rates, rad/s.

        Returns:
            ``(left, right, settled)``: wheel speed commands in rad/s and the settled mask
            (evaluated on the state passed in, before these commands act).
        """
        xy = np.asarray(xy, dtype=np.float64)
        wheels, settled = self.tick(xy[:, 0], xy[:, 1], yaw, speed, yaw_rate)
        return wheels[:, 0], wheels[:, 1], settled

    def tick(self, x, y, yaw, speed, yaw_rate) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`update` on separate coordinates, returning ``([n, 2] wheel speeds, settled)``.

        This is the per-tick hot path: a fixed number of array operations for any fleet size.
        """
        rx, ry = self._tx - x, self._ty - y
        near = rx * rx + ry * ry < self._pos_tol2
        abs_wr = np.abs(yaw_rate)
        if near.any():
            settled = (
                near
                & (np.abs(_wrap(self.target_yaw - yaw)) < self._yaw_tol)
                & (np.abs(speed) < self._settle_v)
                & (abs_wr < self._settle_w)
            )
            # Arrived: from now on steer to the final heading.
            np.copyto(self._path_yaw, self.target_yaw, where=near)
            np.copyto(self._pc, self._fc, where=near)
            np.copyto(self._ps, self._fs, where=near)
        else:
            settled = near
        d = rx * self._pc + ry * self._ps  # along-track distance to go
        cross = rx * self._ps - ry * self._pc  # > 0: the AGV is left of its path
        abs_cross = np.abs(cross)
        if np.maximum.reduce(abs_cross, initial=0.0) > self._half_tol:
            # Pushed off the path so that the target lies well to the side: turn toward it.
            off = ~near & ~self.turning & (abs_cross > self._half_tol) & (np.abs(d) < 3.0 * abs_cross)
            if off.any():
                d, cross = self._reaim(off, rx, ry, yaw)
        e = _wrap(self._path_yaw - yaw)
        abs_e = np.abs(e)
        turning = self.turning & ((abs_e >= self._turn_done) | (abs_wr >= self._settle_w))
        self.turning = turning

        # Speed: trapezoid on the distance left once the command about to be sent has acted
        # for one tick (this makes up for the sampling delay), then the acceleration limit.
        abs_d = np.maximum(np.abs(d) - np.abs(self.v_cmd) * self.dt, 0.0)
        v = np.copysign(
            np.minimum(np.minimum(np.sqrt(abs_d * self._two_brake), abs_d * self._k_dist), self._v_max), d
        )
        v[turning] = 0.0
        cap = self.speed_limit
        if cap is not None:
            v = np.minimum(np.maximum(v, -cap), cap)
        v = np.minimum(np.maximum(v, self.v_cmd - self._dv), self.v_cmd + self._dv)

        # Yaw rate. TURN: trapezoid on the heading error. DRIVE: P on the heading error to the
        # path heading bent toward the path by the cross-track error; the bend scales with the
        # signed speed, so it follows the direction of travel and fades out at standstill.
        steer = np.arctan(cross * v * self._k_cross_v)
        w = _wrap(e - steer) * self._k_heading
        w_turn = np.copysign(np.minimum(np.sqrt(abs_e * self._two_alpha), abs_e * self._k_turn), e)
        w = np.where(turning, w_turn, w)
        lo = np.maximum(self.w_cmd - self._dw, -self._w_max)
        hi = np.minimum(self.w_cmd + self._dw, self._w_max)
        w = np.minimum(np.maximum(w, lo), hi)

        self.v_cmd, self.w_cmd = v, w
        wheels = (v[:, None] + (w * self._half_track)[:, None] * _SIDES) * self._inv_radius
        return wheels, settled

    def _reaim(self, off, rx, ry, yaw):
        """Point the path of the ``off`` AGVs at their target (backwards if that is closer)."""
        aim = np.arctan2(ry[off], rx[off])
        aim = np.where(np.abs(_wrap(aim - yaw[off])) > np.pi / 2, aim + np.pi, aim)
        aim = _wrap(aim)
        self._path_yaw[off], self._pc[off], self._ps[off] = aim, np.cos(aim), np.sin(aim)
        self.turning = self.turning | off
        self.v_cmd = np.where(off, 0.0, self.v_cmd)
        return rx * self._pc + ry * self._ps, rx * self._ps - ry * self._pc

    def wheel_speeds(self, xy, yaw, speed, yaw_rate) -> tuple[np.ndarray, np.ndarray]:
        """``(left, right)`` wheel speed commands of one control tick (see :meth:`update`)."""
        left, right, _ = self.update(xy, yaw, speed, yaw_rate)
        return left, right

    def settled(self, xy, yaw, speed, yaw_rate) -> np.ndarray:
        """``[n]`` bool: at the target cell and heading, nearly stopped (no state change)."""
        xy = np.asarray(xy, dtype=np.float64)
        rx, ry = self._tx - xy[:, 0], self._ty - xy[:, 1]
        return (
            (rx * rx + ry * ry < self._pos_tol2)
            & (np.abs(_wrap(self.target_yaw - yaw)) < self._yaw_tol)
            & (np.abs(speed) < self._settle_v)
            & (np.abs(yaw_rate) < self._settle_w)
        )

    # ------------------------------------------------------------------ theory
    def nominal_time(self, distance: float = 1.0, turn: float = 0.0) -> float:
        """Minimum time of a turn by ``turn`` radians then a straight ``distance``.

        The bound of the AGV's limits (``max_speed``, ``max_accel``, ``max_yaw_rate``,
        ``max_yaw_accel``) for rest-to-rest motion; the controller cannot beat it.
        """
        a = self.cfg.agv
        return _trapezoid_time(abs(turn), a.max_yaw_rate, a.max_yaw_accel) + _trapezoid_time(
            abs(distance), a.max_speed, a.max_accel
        )


def _trapezoid_time(distance: float, v_max: float, accel: float) -> float:
    """Rest-to-rest time over ``distance`` with speed and acceleration limits."""
    if distance <= 0:
        return 0.0
    if distance <= v_max**2 / accel:  # triangular profile: never reaches v_max
        return 2.0 * np.sqrt(distance / accel)
    return distance / v_max + v_max / accel
