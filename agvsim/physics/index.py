"""Id arrays of a compiled warehouse model, looked up once by name.

Per-step code never searches names: it indexes ``data`` arrays with the arrays below, which are
built from :mod:`agvsim.physics.names` when the model is loaded. Everything is ``[n_agvs, ...]``
and ordered by AGV index, so controllers gather the state of all AGVs with one ``np.take``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from . import names as N

#: Contact kinds reported per AGV, in column order of every contact count array.
CONTACT_KINDS = (*N.STATIC_KINDS, "agv")
AGV_KIND = len(N.STATIC_KINDS)
"""Column of AGV-AGV contacts in contact count arrays (static kinds come first)."""


def _ids(model: mujoco.MjModel, objtype, names: list[str]) -> np.ndarray:
    ids = np.array([mujoco.mj_name2id(model, objtype, name) for name in names], dtype=np.int64)
    if (ids < 0).any():
        missing = [n for n, i in zip(names, ids, strict=True) if i < 0]
        raise ValueError(f"model has no {objtype.name[6:].lower()} named {missing[0]!r}")
    return ids


def _history_values(model: mujoco.MjModel, sensors: np.ndarray) -> np.ndarray:
    """``sensors.shape + (nsample,)`` history addresses of the samples of scalar sensors.

    A sensor's history block is ``[user slot, cursor, nsample times, nsample values]``; the
    samples are read as a set (their ring order does not matter for sums). A test checks this
    layout against a step-by-step integration, so a MuJoCo change cannot go unnoticed.
    """
    nsample = model.sensor_history[sensors, 0]
    if (nsample != nsample.flat[0]).any() or nsample.flat[0] < 1:
        raise ValueError("motor torque and wheel speed sensors need one common positive nsample")
    adr = model.sensor_historyadr[sensors]
    n = int(nsample.flat[0])
    return adr[..., None] + 2 + n + np.arange(n)


def _stride(adr: np.ndarray, total: int, per_agv: int) -> int:
    """The per-AGV stride if ``adr`` tiles ``[0, total)`` evenly with AGV blocks, else 0."""
    n = len(adr)
    if n and total == n * per_agv and np.array_equal(adr, np.arange(n) * per_agv):
        return per_agv
    return 0


@dataclass(frozen=True, eq=False)
class ModelIndex:
    """Where each AGV's state, actuators and sensors live in ``mjData`` arrays."""

    n_agvs: int
    agv_model: str
    """``wheeled`` (a freejoint and two wheel hinges per AGV) or ``planar`` (slide x, slide y, yaw:
    :data:`~agvsim.physics.names.PLANAR_JOINTS`), read from the model's joints."""
    chassis_body: np.ndarray
    """``[n]`` body id of each chassis."""
    pose_qpos: np.ndarray
    """``[n, 7]`` qpos addresses of each freejoint: x, y, z, qw, qx, qy, qz (planar: ``[n, 3]``,
    x, y, yaw)."""
    planar_qvel: np.ndarray
    """``[n, 3]`` qvel addresses of world vx, vy and the yaw rate (local wz of a level body)."""
    free_dof: np.ndarray
    """``[n, 6]`` dof addresses of each freejoint (planar: ``[n, 3]``, its three joints)."""
    wheel_qvel: np.ndarray
    """``[n, 2]`` dof addresses of the left and right wheel hinges (planar: ``[n, 0]``, none)."""
    motor: np.ndarray
    """``[n, 2]`` actuator ids of the left and right wheel motors (planar: ``[n, 3]``, the x, y
    and yaw servos of :data:`~agvsim.physics.names.PLANAR_SERVOS`)."""
    bumper: np.ndarray
    """``[n]`` sensordata address of each bumper touch sensor."""
    rangefinder: np.ndarray
    """``[n, 4]`` sensordata addresses of the front, back, left, right rangefinders."""
    dof_agv: np.ndarray
    """``[nv]`` AGV owning each dof, -1 for none."""
    actuator_agv: np.ndarray
    """``[nu]`` AGV owning each actuator."""
    geom_agv: np.ndarray
    """``[ngeom]`` AGV owning each geom, -1 for the world."""
    geom_kind: np.ndarray
    """``[ngeom]`` column in :data:`CONTACT_KINDS` of each static collision geom, -1 otherwise."""
    torque_history: np.ndarray
    """``[n, 2, nsample]`` ``mjData.history`` addresses of the recorded motor torques (planar:
    ``[n, 3, nsample]``, the servos' forces)."""
    speed_history: np.ndarray
    """``[n, 2, nsample]`` ``mjData.history`` addresses of the recorded wheel speeds (planar:
    ``[n, 3, nsample]``, the servos' velocities)."""
    qpos_stride: int
    """``nq / n`` when qpos is exactly the AGVs' joints, AGV after AGV (0 otherwise)."""
    qvel_stride: int
    """``nv / n`` when qvel is exactly the AGVs' dofs, AGV after AGV (0 otherwise)."""

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> ModelIndex:
        """Index every AGV found in ``model`` (bodies named ``agv<i>/chassis``, i = 0, 1, ...)."""
        n = 0
        while mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, N.agv_name(n, N.CHASSIS)) >= 0:
            n += 1
        obj = mujoco.mjtObj

        def per_agv(objtype, part):
            return _ids(model, objtype, [N.agv_name(i, part) for i in range(n)])

        chassis = per_agv(obj.mjOBJ_BODY, N.CHASSIS)
        planar = n > 0 and mujoco.mj_name2id(model, obj.mjOBJ_JOINT, N.agv_name(0, N.FREEJOINT)) < 0
        if planar:
            joints = np.stack([per_agv(obj.mjOBJ_JOINT, j) for j in N.PLANAR_JOINTS], axis=1)
            qadr, dadr = model.jnt_qposadr[joints[:, 0]], model.jnt_dofadr[joints[:, 0]]
            pose_qpos, free_dof = qadr[:, None] + np.arange(3), dadr[:, None] + np.arange(3)
            planar_qvel, wheels, per_joints = free_dof, np.zeros((n, 0), dtype=np.int64), 3
        else:
            root = per_agv(obj.mjOBJ_JOINT, N.FREEJOINT)
            qadr, dadr = model.jnt_qposadr[root], model.jnt_dofadr[root]
            pose_qpos, free_dof = qadr[:, None] + np.arange(7), dadr[:, None] + np.arange(6)
            planar_qvel, per_joints = dadr[:, None] + np.array([0, 1, 5]), None
            wheels = np.stack([model.jnt_dofadr[per_agv(obj.mjOBJ_JOINT, w)] for w in N.WHEELS], axis=1)
        drives = N.PLANAR_SERVOS if planar else N.MOTORS
        motors = np.stack([per_agv(obj.mjOBJ_ACTUATOR, m) for m in drives], axis=1)
        bumper = model.sensor_adr[per_agv(obj.mjOBJ_SENSOR, N.BUMPER)]
        ranges = np.stack(
            [
                model.sensor_adr[per_agv(obj.mjOBJ_SENSOR, N.RANGEFINDER.format(d))]
                for d in N.RANGE_DIRECTIONS
            ],
            axis=1,
        )
        torque = np.stack([per_agv(obj.mjOBJ_SENSOR, N.MOTOR_TORQUE.format(m)) for m in drives], axis=1)
        speeds = [N.SERVO_SPEED.format(m) for m in drives] if planar else map(N.ENCODER_VEL.format, N.WHEELS)
        speed = np.stack([per_agv(obj.mjOBJ_SENSOR, name) for name in speeds], axis=1)
        body_agv = np.array([N.agv_index_of(model.body(b).name) for b in range(model.nbody)], dtype=np.int64)
        geom_kind = np.full(model.ngeom, -1, dtype=np.int64)
        for g in range(model.ngeom):
            kind = N.static_kind_of(model.geom(g).name)
            if kind is not None and kind[1] == "col" and kind[0] in N.STATIC_KINDS:
                geom_kind[g] = N.STATIC_KINDS.index(kind[0])
        index = cls(
            n_agvs=n,
            agv_model="planar" if planar else "wheeled",
            chassis_body=chassis,
            pose_qpos=pose_qpos,
            planar_qvel=planar_qvel,
            free_dof=free_dof,
            wheel_qvel=wheels,
            motor=motors,
            bumper=bumper,
            rangefinder=ranges,
            dof_agv=body_agv[model.dof_bodyid],
            actuator_agv=body_agv[model.jnt_bodyid[model.actuator_trnid[:, 0]]],
            geom_agv=body_agv[model.geom_bodyid],
            geom_kind=geom_kind,
            torque_history=_history_values(model, torque),
            speed_history=_history_values(model, speed),
            qpos_stride=_stride(qadr, model.nq, per_joints or 7 + 2),
            qvel_stride=_stride(dadr, model.nv, per_joints or 6 + 2),
        )
        for value in vars(index).values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
        return index

    def agv_label(self, agv: int) -> str:
        """How messages name an AGV: ``agv3`` (its name prefix without the slash)."""
        return N.agv_prefix(agv).rstrip("/")
