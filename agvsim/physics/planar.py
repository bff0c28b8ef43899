"""The planar AGV's drive: the controller's wheel speeds as chassis velocities.

The grid-action controller (:mod:`agvsim.physics.controller`) speaks in wheel speeds, the
differential drive's own commands. The planar model (``PhysicsConfig.agv_model = "planar"``,
:func:`~agvsim.physics.agv.build_planar_agv_spec`) has no wheels: it moves on slide x, slide y
and yaw joints under velocity servos. :func:`planar_writer` is the one translation between the
two, so the controller, its limits (speed, acceleration, turn rate) and the fidelity layer's
wheel noise and latency drive both models unchanged: the wheel speeds ``(left, right)`` give the
body-frame forward speed ``v = r (left + right) / 2`` and yaw rate ``w = r (right - left) / b``,
and the servos get ``v`` along the current heading and ``w`` about the vertical. The command
holds for one control tick, like a wheel command; the heading turns by at most
``max_yaw_rate`` times the tick meanwhile, which the controller's cross-track term absorbs.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from .config import AGVConfig
from .index import ModelIndex


def wheels_to_body(wheels: np.ndarray, agv: AGVConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(v [n], w [n])``: forward speed (m/s) and yaw rate (rad/s) of ``[n, 2]`` wheel speeds."""
    r = agv.wheel_radius
    return (wheels[:, 0] + wheels[:, 1]) * (0.5 * r), (wheels[:, 1] - wheels[:, 0]) * (r / agv.track_width)


def planar_writer(data: mujoco.MjData, index: ModelIndex, agv: AGVConfig) -> Callable[[np.ndarray], None]:
    """A function writing ``[n, 2]`` wheel speeds as the servo commands of every planar AGV."""
    n = index.n_agvs
    servos = index.motor  # [n, 3]: x, y, yaw
    contiguous = np.array_equal(servos.reshape(-1), np.arange(servos.size))
    ctrl = data.ctrl[: servos.size].reshape(n, 3) if contiguous else None
    heading = index.pose_qpos[:, 2]

    def write(wheels: np.ndarray) -> None:
        v, w = wheels_to_body(wheels, agv)
        yaw = data.qpos[heading]
        command = np.column_stack([v * np.cos(yaw), v * np.sin(yaw), w])
        if ctrl is not None:
            ctrl[:] = command
        else:
            data.ctrl[servos] = command

    return write
