"""The noise rungs of the fidelity ladder: sensor, pose and actuator noise, latency, per-AGV variation.

:class:`Fidelity` holds the mechanics for one model, as array code over every AGV; the driver
calls it at four places, so every execution mode that goes through those gets the same noise:

- :meth:`Fidelity.reset` at every episode start: reseeds the generators and draws each AGV's
  mass, payload, wheel friction and motor limit, written into the compiled model in place;
- :meth:`Fidelity.ranges` on every rangefinder read: Gaussian noise and dropout;
- :meth:`Fidelity.believe` wherever a pose feeds the controller or an observation: the pose the
  AGV believes, the true one plus an error redrawn whenever the AGV enters another cell (a
  localisation fix per floor code) and held in between;
- :meth:`Fidelity.command` wherever wheel commands are written: relative noise, then a ring
  buffer of ``latency_ticks`` control ticks.

Seeding: each channel (ranges, pose, wheels, variation) has its own generator, spawned from
``(FidelityConfig.seed, episode key)``, so turning one channel on never changes another's draws
and a rung replays identically for the same seeds. With every field zero nothing is drawn and
nothing in the model or the data changes: the physics is exactly the ideal model's.
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np

from . import names as N
from .config import FidelityConfig, PhysicsConfig
from .index import ModelIndex

_CHANNELS = ("ranges", "pose", "wheels", "variation")
_SPAWN_KEY = 2  # world generators use (seed, k), actors (seed, k, 1): noise gets its own stream

SENSOR_NOISE = FidelityConfig(range_std=0.02, range_dropout=0.01, pose_std=0.02, heading_std_deg=1.0)
"""Rung 3: 2 cm rangefinder noise with 1% dropout, and a believed pose off by 2 cm and 1 degree
(typical of a ToF ranger and of a floor-code or reflector localisation)."""
ACTUATOR_NOISE = replace(SENSOR_NOISE, wheel_std=0.05, latency_ticks=2)
"""Rung 4: rung 3 plus 5% wheel speed noise and 40 ms (2 ticks at 50 Hz) of command latency."""
VARIATION = replace(ACTUATOR_NOISE, mass_spread=0.1, payload_max=30.0, friction_spread=0.2, motor_spread=0.1)
"""Rung 5: rung 4 plus AGVs that differ: mass +-10%, a payload of 0-30 kg, wheel friction +-20%,
motor torque limit +-10%."""

RUNGS: dict[str, FidelityConfig] = {
    "sensor-noise": SENSOR_NOISE,
    "actuator-noise": ACTUATOR_NOISE,
    "variation": VARIATION,
}
"""The noise rungs by name, each including the one before (``PhysicsConfig(fidelity=RUNGS[name])``)."""


class Fidelity:
    """Noise and variation of one model's AGVs (see the module docstring).

    Args:
        cfg: Physics config; ``cfg.fidelity`` says what is on.
        model: The compiled model (variation writes its chassis masses, wheel-floor friction and
            motor force ranges in place).
        index: The model's index.
    """

    def __init__(self, cfg: PhysicsConfig, model: mujoco.MjModel, index: ModelIndex):
        self.cfg, self.fid, self.model, self.index = cfg, cfg.fidelity, model, index
        n = index.n_agvs
        self.n = n
        self._tick = cfg.control_dt
        self._cutoff = cfg.agv.rangefinder_cutoff
        self._heading_std = np.deg2rad(self.fid.heading_std_deg)
        self._pose_std = np.array([self.fid.pose_std, self.fid.pose_std, self._heading_std])
        self.pose_error = np.zeros((n, 3))
        """``[n, 3]`` believed minus true x, y (m) and yaw (rad)."""
        self._pose_cell = np.zeros((n, 2), dtype=np.int64)  # the (column, row) each error was drawn in
        self._buffer = np.zeros((self.fid.latency_ticks, n, 2))
        self._slot = 0
        self._rng: dict[str, np.random.Generator] = {}
        if self.fid.variation:
            body = index.chassis_body
            self._bodies = body
            self._mass0 = model.body_mass[body].copy()
            self._inertia0 = model.body_inertia[body].copy()
            # The planar model has no tyres (no wheel-floor pairs): its friction draw changes nothing.
            wheels = N.WHEELS if index.agv_model == "wheeled" else ()
            self._pairs = np.array(
                [
                    [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_PAIR, N.agv_name(i, w)) for w in wheels]
                    for i in range(n)
                ],
                dtype=np.int64,
            ).reshape(n, len(wheels))
            self._friction0 = model.pair_friction[self._pairs].copy()
            self._force0 = model.actuator_forcerange[index.motor].copy()
        self.factors: dict[str, np.ndarray] = {}
        """This episode's draws per AGV: ``mass`` and ``friction``/``motor`` factors, ``payload`` kg."""

    @property
    def on(self) -> bool:
        """Anything differs from the ideal model."""
        f = self.fid
        return f.sensing or f.pose or f.actuation or f.variation

    # ------------------------------------------------------------------ episodes
    def reset(self, data: mujoco.MjData, key: tuple[int, ...] | None = None) -> None:
        """Start an episode: reseed from ``key`` (e.g. ``(seed, episode)``) and draw the variation.

        Without a key the generators go on from where they are (the first reset seeds them from
        ``FidelityConfig.seed`` alone). Call after ``mj_resetData`` and before poses are set:
        variation recomputes the model's constants with ``mj_setConst``, which uses ``data``.
        """
        if not self.on:
            return
        if key is not None or not self._rng:
            seq = np.random.SeedSequence([self.fid.seed, _SPAWN_KEY, *(int(k) for k in key or ())])
            self._rng = dict(
                zip(_CHANNELS, map(np.random.default_rng, seq.spawn(len(_CHANNELS))), strict=True)
            )
        self._buffer[:] = 0.0
        self._slot = 0
        self._pose_cell[:] = np.iinfo(np.int64).min  # the first read draws every AGV's error
        if self.fid.variation:
            self._vary(data)

    def _vary(self, data: mujoco.MjData) -> None:
        f, rng, m = self.fid, self._rng["variation"], self.model

        def factor(spread: float) -> np.ndarray:
            return rng.uniform(1.0 - spread, 1.0 + spread, self.n)

        self.factors = {
            "mass": factor(f.mass_spread),
            "payload": rng.uniform(0.0, f.payload_max, self.n),
            "friction": factor(f.friction_spread),
            "motor": factor(f.motor_spread),
        }
        mass = self._mass0 * self.factors["mass"] + self.factors["payload"]
        m.body_mass[self._bodies] = mass
        m.body_inertia[self._bodies] = self._inertia0 * (mass / self._mass0)[:, None]  # payload spread alike
        friction = self._friction0.copy()
        friction[..., :2] *= self.factors["friction"][:, None, None]  # sliding, both tangent directions
        m.pair_friction[self._pairs] = friction
        m.actuator_forcerange[self.index.motor] = self._force0 * self.factors["motor"][:, None, None]
        mujoco.mj_setConst(m, data)

    # ------------------------------------------------------------------ sensing
    def ranges(self, ranges: np.ndarray) -> np.ndarray:
        """``[n, 4]`` readings as the AGVs get them (a new array; -1 still means nothing seen)."""
        out = np.array(ranges, dtype=np.float64)
        f = self.fid
        if not f.sensing:
            return out
        rng = self._rng["ranges"]
        hit = out >= 0
        if f.range_std > 0:
            noisy = np.clip(out + rng.standard_normal(out.shape) * f.range_std, 0.0, self._cutoff)
            out = np.where(hit, noisy, out)
        if f.range_dropout > 0:
            out[rng.random(out.shape) < f.range_dropout] = -1.0
        return out

    def believe(self, x: np.ndarray, y: np.ndarray, yaw: np.ndarray):
        """``(x, y, yaw)`` the AGVs believe they have (the inputs themselves when pose noise is off).

        An AGV whose centre is in another cell than at its last read gets a new error, so any
        number of reads within one cell see the same, consistent estimate.
        """
        if not self.fid.pose:
            return x, y, yaw
        size = self.cfg.cell_size
        cell = np.column_stack([np.floor(x / size), np.floor(y / size)]).astype(np.int64)
        moved = (cell != self._pose_cell).any(axis=1)
        if moved.any():
            k = int(moved.sum())
            self.pose_error[moved] = self._rng["pose"].standard_normal((k, 3)) * self._pose_std
            self._pose_cell[moved] = cell[moved]
        e = self.pose_error
        return x + e[:, 0], y + e[:, 1], yaw + e[:, 2]

    # ------------------------------------------------------------------ actuation
    def command(self, wheels: np.ndarray) -> np.ndarray:
        """``[n, 2]`` wheel speeds the motors get for the controller's ``wheels`` this tick."""
        f = self.fid
        if f.wheel_std > 0:
            wheels = wheels * (1.0 + f.wheel_std * self._rng["wheels"].standard_normal(wheels.shape))
        if f.latency_ticks:
            out = self._buffer[self._slot].copy()
            self._buffer[self._slot] = wheels
            self._slot = (self._slot + 1) % f.latency_ticks
            return out
        return wheels

    def wrap_writer(self, write):
        """``write`` (a function taking ``[n, 2]`` wheel speeds) with :meth:`command` in front,
        or ``write`` itself when actuation is ideal."""
        if not self.fid.actuation:
            return write
        return lambda wheels: write(self.command(wheels))
