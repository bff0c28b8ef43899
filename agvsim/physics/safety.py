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

    def __init__(self, cfg: PhysicsConfig, n_agvs: int, stop_gap: float):
        self._two_brake = 2.0 * cfg.controller.brake_fraction * cfg.agv.max_accel
        self._period = cfg.agv.rangefinder_period
        self.stop_gap = stop_gap
        self.stopped = np.zeros(n_agvs, dtype=bool)
        """``[n]`` AGVs the layer holds at a standstill now (their move wants to drive on)."""

    def reset(self) -> None:
        self.stopped[:] = False

    def speed_limit(self, ranges: np.ndarray, v_cmd: np.ndarray) -> np.ndarray:
        """``[n]`` speed caps in m/s from ``ranges`` ``[n, 4]`` (front, back, left, right; -1: no hit)
        and the last speed commands ``v_cmd`` ``[n]`` (their sign is the direction of travel)."""
        ahead = np.where(v_cmd >= 0, ranges[:, _FRONT], ranges[:, _BACK])
        ahead = np.where(ahead < 0, np.inf, ahead)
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
