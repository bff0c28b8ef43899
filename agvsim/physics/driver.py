"""Macro-steps: run physics under the grid-action controller until every AGV has settled.

:class:`PhysicsDriver` owns a model, its data and a :class:`GridActionController`. One
:meth:`~PhysicsDriver.macro_step` takes one move per AGV and steps physics (checked for
divergence) in blocks of ``control_decimation`` steps, updating the controller between blocks,
until every AGV is settled on its target or the timeout passes. Poses are never snapped: the
next macro-step starts from wherever the AGVs physically are.

The per-block work is a fixed number of array operations whatever the number of AGVs. Contacts
are sampled once per control tick (the bumper touch sensors tell cheaply whether any chassis
touches anything; only then are contacts classified), so contact *times* in the report are
multiples of the control period.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..layout import Layout
from .config import PhysicsConfig
from .controller import GridActionController
from .frames import xy_to_cell
from .index import CONTACT_KINDS, ModelIndex
from .model import build_model, default_start_cells
from .sim import CheckedStepper, contact_pairs, planar_arrays, planar_state, set_poses


@dataclass(frozen=True)
class MacroReport:
    """What happened during one macro-step (arrays are per AGV)."""

    settled: np.ndarray
    """``[n]`` bool: on the target cell and heading, stopped, when the macro-step ended."""
    time_s: float
    """Simulated seconds the macro-step took."""
    timed_out: bool
    """The timeout ended the macro-step before every AGV settled."""
    target_cells: np.ndarray
    """``[n]`` cells the moves aimed at."""
    cells: np.ndarray
    """``[n]`` cells the AGV centres are in at the end (-1 off the grid)."""
    contact_ticks: np.ndarray
    """``[n, len(CONTACT_KINDS)]`` control ticks with at least one contact of each kind."""
    contact_time: np.ndarray
    """``[n, len(CONTACT_KINDS)]`` seconds in contact with each kind (ticks x control period)."""
    agv_pairs: tuple[tuple[int, int], ...]
    """Distinct AGV pairs that touched during the macro-step."""
    distance: np.ndarray
    """``[n]`` metres driven (path length of the chassis centre)."""
    energy: np.ndarray
    """``[n]`` joules of motor work, ``sum |torque * wheel speed| dt`` over both wheels and every
    physics step (from the sensors' history buffers, not sampled per tick)."""
    min_clearance: float
    """Smallest centre distance between two AGVs minus two footprint radii, metres (inf for one AGV)."""

    @property
    def collided(self) -> np.ndarray:
        """``[n]`` bool: any contact with an obstacle or another AGV."""
        return self.contact_ticks.sum(axis=1) > 0

    def contacts_by_kind(self) -> dict[str, np.ndarray]:
        """``{kind: [n] ticks}`` for logs and metrics."""
        return {kind: self.contact_ticks[:, k] for k, kind in enumerate(CONTACT_KINDS)}


class PhysicsDriver:
    """A warehouse simulation driven by grid moves.

    Args:
        layout: The warehouse.
        n_agvs: Number of AGVs.
        cfg: Physics config.
        start_cells: Start cells (default :func:`~agvsim.physics.model.default_start_cells`).
        start_headings: Start yaws (default 0, east).
        model: A prebuilt model of this layout and fleet (built if omitted).
    """

    def __init__(
        self,
        layout: Layout,
        n_agvs: int,
        cfg: PhysicsConfig | None = None,
        start_cells=None,
        start_headings=None,
        model: mujoco.MjModel | None = None,
    ):
        self.layout, self.cfg = layout, cfg or PhysicsConfig()
        cells = default_start_cells(layout, n_agvs) if start_cells is None else np.asarray(start_cells)
        self.model = model or build_model(
            layout, n_agvs, self.cfg, start_cells=cells, start_headings=start_headings
        )
        self.data = mujoco.MjData(self.model)
        self.index = ModelIndex.from_model(self.model)
        if self.index.n_agvs != n_agvs:
            raise ValueError(f"model has {self.index.n_agvs} AGVs, expected {n_agvs}")
        self.controller = GridActionController(layout, self.cfg, n_agvs)
        self._stepper = CheckedStepper(self.model, self.data, self.index)
        self._motor = self.index.motor.reshape(-1)
        if np.array_equal(self._motor, np.arange(len(self._motor))):
            # Motors come first and in AGV order (the builder attaches AGVs one by one): write
            # the commands through a view instead of scattering them every tick.
            ctrl = self.data.ctrl[: len(self._motor)].reshape(n_agvs, 2)
            self._write_ctrl = lambda wheels: ctrl.__setitem__(slice(None), wheels)
        else:
            motor = self._motor
            self._write_ctrl = lambda wheels: self.data.ctrl.__setitem__(motor, wheels.reshape(-1))
        self._not_self = np.where(np.eye(n_agvs, dtype=bool), np.inf, 0.0)
        self.reset(cells, start_headings)

    def _min_gap2(self, x: np.ndarray, y: np.ndarray) -> float:
        """Smallest squared centre distance between two AGVs (inf for fewer than two)."""
        if self.n_agvs < 2:
            return np.inf
        dx, dy = np.subtract.outer(x, x), np.subtract.outer(y, y)
        return float((dx * dx + dy * dy + self._not_self).min())

    @property
    def n_agvs(self) -> int:
        return self.index.n_agvs

    def reset(self, cells=None, headings=None) -> None:
        """Put the AGVs on ``cells`` (default: the model's start poses) at rest."""
        mujoco.mj_resetData(self.model, self.data)
        if cells is None:
            mujoco.mj_forward(self.model, self.data)
            cells = self.cells()
            xy, yaw, _, _ = planar_state(self.data, self.index)
            headings = yaw if headings is None else headings
        else:
            set_poses(self.model, self.data, self.layout, cells, headings, self.index, self.cfg.cell_size)
        self.controller.reset(cells, headings)

    def poses(self) -> tuple[np.ndarray, np.ndarray]:
        """``(xy [n, 2], yaw [n])`` of every AGV now."""
        xy, yaw, _, _ = planar_state(self.data, self.index)
        return xy, yaw

    def cells(self) -> np.ndarray:
        """``[n]`` cell of each AGV's centre (from the continuous pose; -1 off the grid)."""
        return xy_to_cell(self.layout, self.poses()[0], self.cfg.cell_size)

    def rangefinders(self) -> np.ndarray:
        """``[n, 4]`` latest front, back, left, right ranges in metres.

        Readings are clipped to ``AGVConfig.rangefinder_cutoff`` (an open aisle reads the
        cutoff); -1 means the ray hit nothing at all. They are refreshed every
        ``AGVConfig.rangefinder_period`` seconds of simulated time.
        """
        return self.data.sensordata[self.index.rangefinder].copy()

    def macro_step(self, moves, timeout_s: float | None = None, current_cells=None) -> MacroReport:
        """Execute one move per AGV and run physics until all settle or ``timeout_s`` passes.

        Args:
            moves: ``[n]`` :class:`~agvsim.moves.Move` values (already checked by the caller).
            timeout_s: Simulated-time limit (default ``cfg.controller.timeout_s``).
            current_cells: Cells the moves start from (default: the previous targets).

        Raises:
            PhysicsError: the simulation diverged (names the AGV and time).
        """
        d, ix, ctl = self.data, self.index, self.controller
        n, k, dec = self.n_agvs, len(CONTACT_KINDS), self.cfg.control_decimation
        tick = self.cfg.control_dt
        timeout = self.cfg.controller.timeout_s if timeout_s is None else timeout_s
        targets = ctl.command(moves, current_cells)
        t_start = d.time
        contact_ticks = np.zeros((n, k), dtype=np.int64)
        pairs: set[tuple[int, int]] = set()
        distance, work = np.zeros(n), np.zeros(n)
        torque_h, speed_h = ix.torque_history, ix.speed_history
        x, y, yaw, speed, yaw_rate = planar_arrays(d, ix)
        min_gap2 = self._min_gap2(x, y)
        timed_out = True
        for _ in range(max(1, int(np.ceil(timeout / tick - 1e-9)))):
            wheels, settled = ctl.tick(x, y, yaw, speed, yaw_rate)
            if settled.all():
                timed_out = False
                break
            self._write_ctrl(wheels)
            self._stepper.step(dec)
            history = d.history
            work += np.abs(history[torque_h] * history[speed_h]).sum(axis=(1, 2))
            px, py = x, y
            x, y, yaw, speed, yaw_rate = planar_arrays(d, ix)
            dx, dy = x - px, y - py
            distance += np.sqrt(dx * dx + dy * dy)
            if n > 1:
                min_gap2 = min(min_gap2, self._min_gap2(x, y))
            if d.sensordata[ix.bumper].any():
                summary = contact_pairs(self.model, d, ix)
                contact_ticks += summary.flags
                pairs.update(map(tuple, summary.agv_pairs.tolist()))
        else:
            settled = ctl.settled(np.column_stack([x, y]), yaw, speed, yaw_rate)
            timed_out = not settled.all()
        energy = work * self.cfg.timestep
        min_gap = float(np.sqrt(min_gap2)) - 2.0 * self.cfg.agv.footprint_radius
        return MacroReport(
            settled=settled,
            time_s=d.time - t_start,
            timed_out=timed_out,
            target_cells=targets,
            cells=xy_to_cell(self.layout, np.column_stack([x, y]), self.cfg.cell_size),
            contact_ticks=contact_ticks,
            contact_time=contact_ticks * tick,
            agv_pairs=tuple(sorted(pairs)),
            distance=distance,
            energy=energy,
            min_clearance=min_gap,
        )
