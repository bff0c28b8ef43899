"""The local safety layer of every AGV: slow down and stop for what the rangefinder ahead sees.

Real AGVs carry a protective field in their direction of travel: when something enters it they
brake, and they drive on once it is clear. :class:`SafetyLayer` turns the rangefinder that looks
along the direction of travel (front while the AGV drives forwards, back while it reverses) into
a per-AGV speed cap for :attr:`~agvsim.physics.controller.GridActionController.speed_limit`:

    ``cap = sqrt(2 b a max(0, (range - stop_gap) / 2 - |v| period))``

the braking curve (``b = brake_fraction``, ``a = max_accel``) that brings the AGV to rest within
half of what separates it from the obstacle: the obstacle may be another AGV doing the same
toward it (head-on), so each one brakes for its half and both stop at least ``stop_gap`` apart,
however fast they were going. ``|v| period`` allows for the reading being up to one rangefinder
period old (for both AGVs). A ray that hits nothing (-1) caps nothing.

The cap hardly binds on a normal move: a shelf, pillar, wall or standing AGV beyond the target
cell is at least 0.3 m ahead of an AGV on its cell centre (the chassis is 0.6 m long in a 1 m
cell), more than the default ``stop_gap``, so it only slows the last centimetres. It binds when something stands or drives in the cell
the AGV is entering. The layer only caps speed: the AGV may still turn in place, and it resumes
as soon as the reading clears. It knows nothing of the other AGVs' plans (that is what cell
reservation adds, :mod:`agvsim.physics.reservation`).

A single ray straight ahead misses an AGV that drives into a junction from the side until the
two touch. :meth:`SafetyLayer.field_limit` adds the protective *field* of a laser scanner: the
corridor the chassis sweeps ahead (its width plus ``field_margin`` each side), in which any other
AGV's footprint circle counts as an obstacle at the distance from the front face to that circle,
through the same braking curve. Two AGVs converging on one cell from the side then both brake,
each for its half, and stop apart; whichever gives up first (``AsyncConfig.give_up_s``) lets
the other through.
"""

from __future__ import annotations

import numpy as np

from .config import PhysicsConfig

_FRONT, _BACK = 0, 1  # columns of PhysicsDriver.rangefinders()


class SafetyLayer:
    """Speed caps from the travel-direction rangefinders of ``n_agvs`` AGVs, and stop events.

    Args:
        cfg: Physics config (braking limits, rangefinder period).
        n_agvs: Number of AGVs.
        stop_gap: Distance in metres between the sensor face and an obstacle at which the AGV stands.
    """

    def __init__(self, cfg: PhysicsConfig, n_agvs: int, stop_gap: float, field_margin: float = 0.05):
        self._two_brake = 2.0 * cfg.controller.brake_fraction * cfg.agv.max_accel
        self._period = cfg.agv.rangefinder_period
        self.stop_gap = stop_gap
        agv = cfg.agv
        self._front = 0.5 * agv.chassis_length
        self._radius = agv.footprint_radius
        self._lane = 0.5 * agv.chassis_width + field_margin + agv.footprint_radius  # centre offsets
        # [share, i, j]: whom AGV i brakes for, at each share of AGV j's stopping distance: every
        # other AGV where it is (share 0); j's prediction only when i > j (i yields to j).
        yields = np.tri(n_agvs, k=-1, dtype=bool)
        self._sees = np.stack([~np.eye(n_agvs, dtype=bool), yields, yields])
        self._shares = np.array([0.0, 0.5, 1.0])[:, None]
        self._radius2 = self._radius**2
        self.stopped = np.zeros(n_agvs, dtype=bool)
        """``[n]`` AGVs the layer holds at a standstill now (their move wants to drive on)."""

    def reset(self) -> None:
        self.stopped[:] = False

    def speed_limit(self, ranges: np.ndarray, v_cmd: np.ndarray) -> np.ndarray:
        """``[n]`` speed caps in m/s from ``ranges`` ``[n, 4]`` (front, back, left, right; -1: no hit)
        and the last speed commands ``v_cmd`` ``[n]`` (their sign is the direction of travel)."""
        ahead = np.where(v_cmd >= 0, ranges[:, _FRONT], ranges[:, _BACK])
        ahead = np.where(ahead < 0, np.inf, ahead)
        return self._braking(ahead, v_cmd)

    def field_limit(self, x: np.ndarray, y: np.ndarray, yaw: np.ndarray, v_cmd: np.ndarray) -> np.ndarray:
        """``[n]`` speed caps from the other AGVs in each AGV's protective field (module docstring),
        from the poses ``x, y, yaw`` ``[n]`` and the speed commands ``v_cmd`` (their sign is the
        direction of travel).

        Another AGV counts where it is and where it would stand if it braked now (its stopping
        distance ahead), so one that drives toward the corridor from the side is seen before it
        enters it. Of two AGVs that see each other, the lower index has the right of way: it
        brakes only for the other's footprint where it is, the other also for its prediction.
        """
        sign = np.where(v_cmd >= 0, 1.0, -1.0)
        fx, fy = np.cos(yaw) * sign, np.sin(yaw) * sign  # [n] direction of travel
        stopping = v_cmd * v_cmd / self._two_brake + np.abs(v_cmd) * self._period
        # All three shares at once, [share, i, j]: AGV j (predicted) seen from AGV i.
        px, py = x + fx * stopping * self._shares, y + fy * stopping * self._shares  # [share, j]
        dx, dy = px[:, None, :] - x[:, None], py[:, None, :] - y[:, None]
        fx, fy = fx[:, None], fy[:, None]
        along = dx * fx + dy * fy
        side = np.abs(dx * fy - dy * fx)
        inside = (side < self._lane) & (along > 0) & self._sees
        # From the front face to the circle's nearest point inside the corridor.
        overlap = np.maximum(side - self._lane + self._radius, 0.0)
        reach = np.sqrt(np.maximum(self._radius2 - overlap * overlap, 0.0))
        free = np.where(inside, along - self._front - reach, np.inf).min(axis=(0, 2))
        return self._braking(np.maximum(free, 0.0), v_cmd)

    def _braking(self, ahead: np.ndarray, v_cmd: np.ndarray) -> np.ndarray:
        """The braking-curve cap for an obstacle ``ahead`` metres in front of the sensor face."""
        gap = 0.5 * (ahead - self.stop_gap) - np.abs(v_cmd) * self._period
        return np.sqrt(np.maximum(gap, 0.0) * self._two_brake)

    def update(self, cap: np.ndarray, driving: np.ndarray) -> np.ndarray:
        """``[n]`` AGVs the layer brings to a stop in this tick: ``cap`` is 0 while they want to drive.

        ``driving``: AGVs whose move still has a straight segment ahead (not waiting, not turning,
        not arrived). A stop lasts until the cap lifts or the AGV stops wanting to drive.
        """
        stop = driving & (cap <= 0.0)
        new = stop & ~self.stopped
        self.stopped = stop
        return new
