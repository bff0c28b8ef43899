"""Stepping with divergence checks, AGV poses, and per-AGV contact summaries.

MuJoCo does not raise when a simulation blows up: it bumps a ``data.warning`` counter, resets
the state and carries on (only ``data.warning`` counters record it). :func:`step_checked` turns that into a
:class:`PhysicsError` that names the AGV whose degrees of freedom went bad and the simulated time,
following dm_control's ``PhysicsError`` pattern. It checks the counters once per call: they only
ever grow, and ``warning.lastinfo`` keeps the offending dof, so ``nstep`` steps in one C call
lose nothing but the exact step, which is recovered from how far the reset clock has run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ..layout import Layout
from .frames import cell_to_xy, yaw_quat
from .index import AGV_KIND, CONTACT_KINDS, ModelIndex

_W = mujoco.mjtWarning
#: Warnings that mean the state is garbage, and what their ``lastinfo`` indexes.
WATCHED = (
    (_W.mjWARN_BADQACC, "qacc", "dof"),
    (_W.mjWARN_BADQVEL, "qvel", "dof"),
    (_W.mjWARN_BADQPOS, "qpos", "qpos"),
    (_W.mjWARN_BADCTRL, "ctrl", "actuator"),
)


class PhysicsError(RuntimeError):
    """The simulation diverged. ``agv`` is the AGV index (or ``None``), ``time`` the sim time."""

    def __init__(self, message: str, agv: int | None = None, time: float = float("nan"), what: str = ""):
        super().__init__(message)
        self.agv = agv
        self.time = time
        self.what = what


_WATCHED_IDS = np.array([int(w) for w, _, _ in WATCHED])


def _warning_counts(data: mujoco.MjData) -> np.ndarray:
    return data.warning.number[_WATCHED_IDS]


def step_checked(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    nstep: int = 1,
    index: ModelIndex | None = None,
) -> None:
    """``mj_step`` ``nstep`` times, then raise :class:`PhysicsError` if anything went bad.

    Args:
        model, data: The simulation.
        nstep: Physics steps to take in one C call.
        index: Model index used to name the AGV in the error (built from names if omitted).

    Raises:
        PhysicsError: a bad-qacc/qvel/qpos/ctrl warning fired or ``qacc`` is not finite. The
            message names the AGV (``agv3``), the sim time of the divergence, and what went bad.
    """
    before = _warning_counts(data)
    t0 = data.time
    mujoco.mj_step(model, data, nstep)
    after = _warning_counts(data)
    if (after == before).all() and np.isfinite(data.qacc).all():
        return
    _raise_divergence(model, data, nstep, index, t0, before, after)


class CheckedStepper:
    """:func:`step_checked` for a hot loop: keeps live views of the warning counters and ``qacc``.

    The per-call check costs about a microsecond: the whole counter array is compared as bytes
    (only when it changed are the watched counters looked at, so a warning that is not watched,
    e.g. a full contact buffer, never raises), and ``qacc`` is tested through its dot product
    with itself, NaN or infinite if any entry is (MuJoCo's own checks keep entries below 1e10,
    whose squares cannot overflow).

    Args:
        model, data: The simulation.
        index: Model index for error messages.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, index: ModelIndex):
        self.model, self.data, self.index = model, data, index
        self._counts = data.warning.number  # live views into mjData
        self._qacc = data.qacc
        self._before = self._counts[_WATCHED_IDS].copy()
        self._seen = self._counts.tobytes()
        self.each = None
        """Called after every single physics step when set (the driver's contact watch), so what
        is read there is read in every state the simulation passes through, not once per call."""

    def step(self, nstep: int) -> None:
        """Advance ``nstep`` physics steps (one at a time when :attr:`each` is set: MuJoCo's own
        ``nstep`` loop takes the very same steps); raise :class:`PhysicsError` on divergence."""
        t0 = self.data.time
        if self.each is None:
            mujoco.mj_step(self.model, self.data, nstep)
        else:
            model, data, each = self.model, self.data, self.each
            for _ in range(nstep):
                mujoco.mj_step(model, data)
                each()
        qacc = self._qacc
        if self._counts.tobytes() != self._seen:
            self._seen = self._counts.tobytes()
            after = self._counts[_WATCHED_IDS]
            if (after != self._before).any():
                before, self._before = self._before, after
                _raise_divergence(self.model, self.data, nstep, self.index, t0, before, after)
        if not math.isfinite(qacc.dot(qacc)):
            _raise_divergence(self.model, self.data, nstep, self.index, t0, self._before, self._before)


def _raise_divergence(model, data, nstep, index, t0, before, after) -> None:
    index = index if index is not None else ModelIndex.from_model(model)
    what, element, slot = "qacc", -1, "dof"
    for (warning, name, kind), b, a in zip(WATCHED, before.tolist(), after.tolist(), strict=True):
        if a > b:
            what, element, slot = name, data.warning[int(warning)].lastinfo, kind
            break
    else:
        bad = np.flatnonzero(~np.isfinite(data.qacc))
        element = int(bad[0]) if len(bad) else -1
    agv = -1
    if slot == "dof" and 0 <= element < model.nv:
        agv = int(index.dof_agv[element])
    elif slot == "qpos" and 0 <= element < model.nq:
        joint = int(np.searchsorted(model.jnt_qposadr, element, side="right") - 1)
        agv = int(index.dof_agv[model.jnt_dofadr[joint]])
    elif slot == "actuator" and 0 <= element < model.nu:
        agv = int(index.actuator_agv[element])
    t_end = t0 + nstep * model.opt.timestep
    reset = what != "ctrl" and (after != before).any() and data.time < t_end - 0.5 * model.opt.timestep
    if reset:  # the auto-reset restarted the clock from 0 at the bad step; it has run data.time since
        t_bad = t_end - data.time
    elif what == "ctrl":  # MuJoCo zeroes a bad ctrl on the first step that sees it
        t_bad = t0
    else:
        t_bad = data.time
    who = index.agv_label(agv) if agv >= 0 else "no AGV (world)"
    raise PhysicsError(
        f"physics diverged at t = {t_bad:.3f} s: bad {what} (MuJoCo {slot} {element}) on {who}"
        + ("; MuJoCo reset the state" if reset else ""),
        agv=agv if agv >= 0 else None,
        time=t_bad,
        what=what,
    )


# ------------------------------------------------------------------------------- poses


def set_poses(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    layout: Layout,
    cells,
    headings=None,
    index: ModelIndex | None = None,
    cell_size: float = 1.0,
) -> None:
    """Place every AGV on the centre of a cell with a heading and zero all velocities.

    Args:
        model, data: The simulation (``mj_forward`` is run afterwards).
        layout: The warehouse the model was built from.
        cells: ``[n_agvs]`` flat cells.
        headings: ``[n_agvs]`` yaw in radians (default 0, east).
        index: Model index (built from names if omitted).
        cell_size: Metres per cell (``PhysicsConfig.cell_size``).
    """
    index = index if index is not None else ModelIndex.from_model(model)
    n = index.n_agvs
    xy = cell_to_xy(layout, np.asarray(cells).reshape(n), cell_size)
    yaw = np.zeros(n) if headings is None else np.broadcast_to(np.asarray(headings, dtype=np.float64), (n,))
    if index.agv_model == "planar":  # qpos is the world pose (agv.place_planar)
        data.qpos[index.pose_qpos] = np.column_stack([xy, yaw])
    else:
        z = model.qpos0[index.pose_qpos[:, 2]]
        data.qpos[index.pose_qpos] = np.column_stack([xy, z, yaw_quat(yaw)])
    data.qvel[:] = 0.0
    data.qacc_warmstart[:] = 0.0
    data.ctrl[:] = 0.0
    mujoco.mj_forward(model, data)


def planar_state(data: mujoco.MjData, index: ModelIndex):
    """``(xy [n, 2], yaw [n], forward speed [n], yaw rate [n])`` of every AGV."""
    x, y, yaw, speed, yaw_rate = planar_arrays(data, index)
    return np.column_stack([x, y]), yaw, speed, yaw_rate


def planar_arrays(data: mujoco.MjData, index: ModelIndex):
    """:func:`planar_state` as five ``[n]`` arrays ``(x, y, yaw, speed, yaw_rate)``.

    The forward speed projects the world velocity on the chassis x axis (``cos yaw, sin yaw``
    scaled by the cosine of the pitch, which is 1 to within 1e-6 for a level AGV).
    """
    xy, yaw, speed, yaw_rate = PlanarReader(data, index).read()
    return xy[0], xy[1], yaw, speed, yaw_rate


class PlanarReader:
    """:func:`planar_arrays` for a hot loop: the views into ``qpos`` and ``qvel`` are made once.

    When the AGVs' joints tile ``qpos`` and ``qvel`` (the builder's layout) the views are live
    strided views, so a read is a dozen array operations and no gather.

    Args:
        data: The simulation (the views stay valid for its lifetime).
        index: Its model index.
    """

    def __init__(self, data: mujoco.MjData, index: ModelIndex):
        self.data, self.index = data, index
        self._views = None
        self._planar = index.agv_model == "planar"
        if index.qpos_stride and index.qvel_stride and self._planar:
            pose = data.qpos.reshape(index.n_agvs, index.qpos_stride).T
            vel = data.qvel.reshape(index.n_agvs, index.qvel_stride).T
            self._views = (pose, vel[0:2], vel[2])
        elif index.qpos_stride and index.qvel_stride:
            pose = data.qpos.reshape(index.n_agvs, index.qpos_stride).T
            vel = data.qvel.reshape(index.n_agvs, index.qvel_stride).T
            self._views = (pose, vel[0:2], vel[5])

    def read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(xy [2, n] (rows x, y), yaw [n], speed [n], yaw_rate [n])``, fresh arrays."""
        if self._planar:
            return self._read_planar()
        if self._views is not None:
            pose, vxy, wz = self._views
        else:
            pose = self.data.qpos[self.index.pose_qpos].T  # rows x, y, z, qw, qx, qy, qz
            vel = self.data.qvel[self.index.planar_qvel].T  # rows vx, vy, wz
            vxy, wz = vel[0:2], vel[2]
        # Rows (qy, qz) squared and (qw qz, qx qy): the same products and sums, in the same
        # order, as the rotation matrix entries R00 = 1 - 2 (qy^2 + qz^2), R10 = 2 (qw qz + qx qy).
        sq = pose[5:7] * pose[5:7]
        cross = pose[3:5] * pose[6:4:-1]
        c = 1.0 - 2.0 * (sq[0] + sq[1])  # R00: x axis, world x
        s = 2.0 * (cross[0] + cross[1])  # R10: x axis, world y
        v = vxy[0] * c + vxy[1] * s
        return pose[0:2].copy(), np.arctan2(s, c), v, wz.copy()

    def _read_planar(self):
        """The planar model's read: qpos rows are x, y and the unwrapped heading."""
        if self._views is not None:
            pose, vxy, wz = self._views
        else:
            pose = self.data.qpos[self.index.pose_qpos].T  # rows x, y, yaw
            vel = self.data.qvel[self.index.planar_qvel].T  # rows vx, vy, wz
            vxy, wz = vel[0:2], vel[2]
        yaw = pose[2]
        v = vxy[0] * np.cos(yaw) + vxy[1] * np.sin(yaw)
        return pose[0:2].copy(), np.remainder(yaw + np.pi, 2.0 * np.pi) - np.pi, v, wz.copy()


# ------------------------------------------------------------------------------- contacts


@dataclass(frozen=True)
class ContactSummary:
    """Contacts of each AGV in one physics state, by kind (:data:`CONTACT_KINDS` columns)."""

    counts: np.ndarray
    """``[n_agvs, len(CONTACT_KINDS)]`` int: contact points with shelves, pillars, conveyors,
    walls and other AGVs."""
    agv_pairs: np.ndarray
    """``[k, 2]`` distinct AGV index pairs ``(i < j)`` in contact."""

    @property
    def flags(self) -> np.ndarray:
        """``[n_agvs, kinds]`` bool: any contact of that kind."""
        return self.counts > 0

    @property
    def static(self) -> np.ndarray:
        """``[n_agvs]`` contact points with any static obstacle."""
        return self.counts[:, :AGV_KIND].sum(axis=1)


def contact_pairs(model: mujoco.MjModel, data: mujoco.MjData, index: ModelIndex) -> ContactSummary:
    """Classify ``data.contact[:ncon]`` per AGV with array lookups (no loop over contacts).

    Floor contacts (wheels and casters) and contacts inside one AGV are ignored.
    """
    del model  # the index holds everything needed; kept for a uniform signature
    n, k = index.n_agvs, len(CONTACT_KINDS)
    ncon = data.ncon
    if ncon == 0 or n == 0:
        return ContactSummary(np.zeros((n, k), dtype=np.int64), np.zeros((0, 2), dtype=np.int64))
    geoms = data.contact.geom[:ncon]
    agv = index.geom_agv[geoms]
    kind = index.geom_kind[geoms]
    keys = []
    for side in (0, 1):  # AGV on this side, static obstacle on the other
        hit = (agv[:, side] >= 0) & (kind[:, 1 - side] >= 0)
        keys.append(agv[hit, side] * k + kind[hit, 1 - side])
    both = (agv[:, 0] >= 0) & (agv[:, 1] >= 0) & (agv[:, 0] != agv[:, 1])
    pairs = np.sort(agv[both], axis=1)
    keys.append(pairs.reshape(-1) * k + AGV_KIND)
    counts = np.bincount(np.concatenate(keys), minlength=n * k).reshape(n, k)
    return ContactSummary(counts, np.unique(pairs, axis=0) if len(pairs) else pairs.reshape(0, 2))


__all__ = [
    "CONTACT_KINDS",
    "CheckedStepper",
    "ContactSummary",
    "PhysicsError",
    "PlanarReader",
    "contact_pairs",
    "planar_arrays",
    "planar_state",
    "set_poses",
    "step_checked",
]
