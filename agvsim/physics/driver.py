"""Macro-steps: run physics under the grid-action controller until every AGV has settled.

:class:`PhysicsDriver` owns a model, its data and a :class:`GridActionController`. One
:meth:`~PhysicsDriver.macro_step` takes one move per AGV and steps physics (checked for
divergence) in blocks of ``control_decimation`` steps, updating the controller between blocks,
until every AGV is settled on its target or the timeout passes. Poses are never snapped: the
next macro-step starts from wherever the AGVs physically are.

The per-block work is a fixed number of array operations whatever the number of AGVs. Contacts
are watched after *every* physics step, not once per control tick (a touch that begins and ends
between two ticks is a contact too): the bumper touch sensors, whose zones enclose each chassis
box, tell in one read whether any chassis touches anything, and only then are that step's
contacts classified (:func:`~agvsim.physics.sim.contact_pairs`). A control tick counts as in
contact of a kind when any of its steps was, so contact *times* in the report are multiples of
the control period.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..layout import Layout
from .config import PhysicsConfig
from .controller import GridActionController
from .fidelity import Fidelity
from .frames import xy_to_cell
from .gaps import box_gaps
from .index import CONTACT_KINDS, ModelIndex
from .model import build_model, default_start_cells
from .planar import planar_writer
from .reservation import Headway, ReservationTable
from .sim import CheckedStepper, PlanarReader, contact_pairs, planar_arrays, planar_state, set_poses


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
    """``[n, len(CONTACT_KINDS)]`` control ticks with at least one contact of each kind in any of
    their physics steps."""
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
    min_box_gap: float = np.inf
    """Smallest gap between two AGV chassis boxes, box to box (:func:`~agvsim.physics.gaps.box_gaps`;
    negative: overlapping), metres, over the control ticks; inf for one AGV."""

    @property
    def collided(self) -> np.ndarray:
        """``[n]`` bool: any contact with an obstacle or another AGV."""
        return self.contact_ticks.sum(axis=1) > 0

    def contacts_by_kind(self) -> dict[str, np.ndarray]:
        """``{kind: [n] ticks}`` for logs and metrics."""
        return {kind: self.contact_ticks[:, k] for k, kind in enumerate(CONTACT_KINDS)}


@dataclass
class TickRun:
    """Running totals of a stretch of control ticks (:meth:`PhysicsDriver.begin`)."""

    t_start: float
    """Simulated time the run began."""
    state: tuple[np.ndarray, ...]
    """``(x, y, yaw, speed, yaw_rate)`` of every AGV after the latest tick."""
    contact_ticks: np.ndarray
    """``[n, kinds]`` ticks with a contact of each kind so far."""
    touching: np.ndarray
    """``[n, kinds]`` bool: contacts of each kind in the latest tick."""
    pairs: set[tuple[int, int]]
    """AGV pairs that touched."""
    distance: np.ndarray
    """``[n]`` metres driven."""
    work: np.ndarray
    """``[n]`` sum of ``|torque * wheel speed|`` over physics steps (times the timestep: joules)."""
    min_gap2: float
    """Smallest squared centre distance of two AGVs."""
    min_box_gap: float = np.inf
    """Smallest box-to-box gap of two AGVs."""
    xy: np.ndarray | None = None
    """``[2, n]`` rows x, y of :attr:`state` (its first two arrays are views of these rows)."""


def _strided_view(array: np.ndarray, at: np.ndarray) -> np.ndarray | None:
    """A live view of ``array[at]`` when ``at`` is evenly spaced (None otherwise)."""
    at = np.asarray(at).reshape(-1)
    step = int(at[1] - at[0]) if len(at) > 1 else 1
    if len(at) == 0 or step <= 0 or (np.diff(at) != step).any():
        return None
    return array[int(at[0]) : int(at[-1]) + 1 : step]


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
        self._planar = PlanarReader(self.data, self.index)
        self._history = self.data.history  # live view
        # One gather per tick reads the torque and wheel speed samples, [2, n, 2, nsample].
        self._work_at = np.stack([self.index.torque_history, self.index.speed_history])
        self._bumpers = _strided_view(self.data.sensordata, self.index.bumper)
        self._motor = self.index.motor.reshape(-1)
        if self.index.agv_model == "planar":  # wheel speeds become chassis servo commands
            self._write_ctrl = planar_writer(self.data, self.index, self.cfg.agv)
        elif np.array_equal(self._motor, np.arange(len(self._motor))):
            # Motors come first and in AGV order (the builder attaches AGVs one by one): write
            # the commands through a view instead of scattering them every tick.
            ctrl = self.data.ctrl[: len(self._motor)].reshape(n_agvs, 2)
            self._write_ctrl = lambda wheels: ctrl.__setitem__(slice(None), wheels)
        else:
            motor = self._motor
            self._write_ctrl = lambda wheels: self.data.ctrl.__setitem__(motor, wheels.reshape(-1))
        # Noise, latency and per-AGV variation (PhysicsConfig.fidelity; a no-op when all off).
        self.fidelity = Fidelity(self.cfg, self.model, self.index)
        self._write_ctrl = self.fidelity.wrap_writer(self._write_ctrl)
        self._not_self = np.where(np.eye(n_agvs, dtype=bool), np.inf, 0.0)
        self._touched = np.zeros((n_agvs, len(CONTACT_KINDS)), dtype=bool)  # in the tick under way
        self._touched_pairs: set[tuple[int, int]] = set()
        self._stepper.each = self._watch_contacts
        self._tokens = ReservationTable(layout, n_agvs, self.cfg.cell_size, self.cfg.agv.footprint_radius)
        self.reset(cells, start_headings)

    def _watch_contacts(self) -> None:
        """After every physics step: the contacts of each kind (and AGV pairs) of that step, added
        to the tick under way; one bumper read when nothing touches."""
        bumpers = self._bumpers if self._bumpers is not None else self.data.sensordata[self.index.bumper]
        if np.count_nonzero(bumpers):
            summary = contact_pairs(self.model, self.data, self.index)
            self._touched |= summary.flags
            if len(summary.agv_pairs):
                self._touched_pairs.update(map(tuple, summary.agv_pairs.tolist()))

    def _min_gap2(self, xy: np.ndarray, yaw: np.ndarray | None = None, run: TickRun | None = None) -> float:
        """Smallest squared centre distance between two AGVs (inf for fewer than two); with ``yaw``
        and ``run``, also lowers ``run.min_box_gap`` to the least box-to-box gap.

        ``xy`` is ``[2, n]``; both coordinates are differenced in one operation, then squared and
        summed exactly as ``dx * dx + dy * dy``. A box gap is never below the circle gap (centre
        distance less two footprint radii), so the boxes are measured only for the pairs whose
        circle gap is below the least box gap so far: none on most ticks.
        """
        if self.n_agvs < 2:
            return np.inf
        diff = xy[:, :, None] - xy[:, None, :]
        diff *= diff
        d2 = diff[0] + diff[1] + self._not_self
        least = float(np.minimum.reduce(d2.reshape(-1)))
        if run is not None:
            reach = 2.0 * self.cfg.agv.footprint_radius
            if np.sqrt(least) - reach < run.min_box_gap:
                run.min_box_gap = min(run.min_box_gap, self._box_gap(d2, xy, yaw, run.min_box_gap, reach))
        return least

    def _box_gap(self, d2: np.ndarray, xy: np.ndarray, yaw: np.ndarray, best: float, reach: float) -> float:
        """The least box-to-box gap among the pairs whose circle gap is below ``best`` (and the
        closest pair by centres, which bounds it when ``best`` is inf)."""
        i, j = np.unravel_index(np.argmin(d2), d2.shape)
        half = (0.5 * self.cfg.agv.chassis_length, 0.5 * self.cfg.agv.chassis_width)
        pts = xy.T
        best = min(best, float(box_gaps(pts[[i]], yaw[[i]], pts[[j]], yaw[[j]], half)[0]))
        a, b = np.nonzero(np.triu(d2 < (best + reach) ** 2, 1))
        if len(a) == 0:
            return best
        return min(best, float(box_gaps(pts[a], yaw[a], pts[b], yaw[b], half).min()))

    @property
    def n_agvs(self) -> int:
        return self.index.n_agvs

    def reset(self, cells=None, headings=None, noise_key: tuple[int, ...] | None = None) -> None:
        """Put the AGVs on ``cells`` (default: the model's start poses) at rest.

        ``noise_key`` (e.g. ``(seed, episode)``) reseeds the fidelity noise and variation.
        """
        mujoco.mj_resetData(self.model, self.data)
        self.fidelity.reset(self.data, noise_key)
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

    def believed_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """``(xy [n, 2], yaw [n])`` the AGVs believe they have (:meth:`poses` without pose noise)."""
        x, y, yaw, _, _ = planar_arrays(self.data, self.index)
        x, y, yaw = self.fidelity.believe(x, y, yaw)
        return np.column_stack([x, y]), yaw

    def believed_cells(self) -> np.ndarray:
        """``[n]`` cell each AGV believes its centre is in (-1 off the grid)."""
        return xy_to_cell(self.layout, self.believed_poses()[0], self.cfg.cell_size)

    def rangefinders(self) -> np.ndarray:
        """``[n, 4]`` latest front, back, left, right ranges in metres.

        Readings are clipped to ``AGVConfig.rangefinder_cutoff`` (an open aisle reads the
        cutoff); -1 means the ray hit nothing at all. They are refreshed every
        ``AGVConfig.rangefinder_period`` seconds of simulated time.
        """
        return self.fidelity.ranges(self.data.sensordata[self.index.rangefinder])

    def macro_step(
        self, moves, timeout_s: float | None = None, current_cells=None, headway: bool = False
    ) -> MacroReport:
        """Execute one move per AGV and run physics until all settle or ``timeout_s`` passes.

        Args:
            moves: ``[n]`` :class:`~agvsim.moves.Move` values (already checked by the caller).
            timeout_s: Simulated-time limit (default ``cfg.controller.timeout_s``).
            current_cells: Cells the moves start from (default: the previous targets).
            headway: An AGV moving into a cell another one starts on holds still until that
                one's footprint has left it (:class:`~agvsim.physics.reservation.Headway`), and
                the timeout counts again from each follower's start, so a chain of followers
                has the time it needs (a cycle of them, which can never start, times out as
                any step); the moves of a step without followers run as without it.

        Raises:
            PhysicsError: the simulation diverged (names the AGV and time).
        """
        ctl = self.controller
        tick = self.cfg.control_dt
        timeout = self.cfg.controller.timeout_s if timeout_s is None else timeout_s
        starts = ctl.target_cell.copy() if current_cells is None else np.asarray(current_cells)
        targets = ctl.command(moves, current_cells)
        run = self.begin()
        hold = Headway.needed(self._tokens, starts, targets) if headway else None
        timed_out = True
        limit = max(1, int(np.ceil(timeout / tick - 1e-9)))
        tick_no, end = 0, limit
        while tick_no < end:
            if hold is not None:
                ctl.speed_limit = hold.caps(run.xy.T)
                if hold.released:  # a follower starts now: it has the whole timeout from here
                    end = max(end, tick_no + limit)
            wheels, settled = self.control(run)
            if settled.all():
                timed_out = False
                break
            self.advance(run, wheels)
            tick_no += 1
        else:
            x, y, yaw, speed, yaw_rate = run.state
            bx, by, byaw = self.fidelity.believe(x, y, yaw)
            settled = ctl.settled(np.column_stack([bx, by]), byaw, speed, yaw_rate)
            timed_out = not settled.all()
        if hold is not None:
            ctl.speed_limit = None
        return self.report(run, settled, timed_out, targets)

    # ------------------------------------------------------------------ control ticks
    # The pieces of a macro-step, for worlds that decide per tick when to stop (asynchronous
    # execution): begin() a run, then per tick control() and advance(), then report().
    def begin(self) -> TickRun:
        """Start accumulating a stretch of control ticks from the state now."""
        xy, yaw, speed, yaw_rate = self._planar.read()
        n = self.n_agvs
        run = TickRun(
            t_start=self.data.time,
            state=(xy[0], xy[1], yaw, speed, yaw_rate),
            contact_ticks=np.zeros((n, len(CONTACT_KINDS)), dtype=np.int64),
            touching=np.zeros((n, len(CONTACT_KINDS)), dtype=bool),
            pairs=set(),
            distance=np.zeros(n),
            work=np.zeros(n),
            min_gap2=np.inf,
            xy=xy,
        )
        run.min_gap2 = self._min_gap2(xy, yaw, run)
        return run

    def control(self, run: TickRun) -> tuple[np.ndarray, np.ndarray]:
        """One controller update on the run's state: ``([n, 2] wheel speeds, settled [n])``."""
        x, y, yaw, speed, yaw_rate = run.state
        return self.controller.tick(*self.fidelity.believe(x, y, yaw), speed, yaw_rate)

    def advance(self, run: TickRun, wheels: np.ndarray) -> None:
        """Send ``wheels``, step physics for one control period and add it to ``run``."""
        self._write_ctrl(wheels)
        touched = self._touched
        touched[:] = False
        self._stepper.step(self.cfg.control_decimation)  # contacts watched after every step
        samples = self._history.take(self._work_at)
        run.work += np.abs(samples[0] * samples[1]).sum(axis=(1, 2))
        pxy = run.xy if run.xy is not None else np.stack(run.state[:2])
        xy, yaw, speed, yaw_rate = self._planar.read()
        run.state, run.xy = (xy[0], xy[1], yaw, speed, yaw_rate), xy
        step = xy - pxy
        step *= step
        run.distance += np.sqrt(step[0] + step[1])
        if self.n_agvs > 1:
            run.min_gap2 = min(run.min_gap2, self._min_gap2(xy, yaw, run))
        if touched.any():
            run.contact_ticks += touched
            run.touching = touched.copy()
            run.pairs.update(self._touched_pairs)
            self._touched_pairs.clear()
        elif run.touching.any():
            run.touching[:] = False

    def report(self, run: TickRun, settled: np.ndarray, timed_out: bool, targets: np.ndarray) -> MacroReport:
        """The :class:`MacroReport` of ``run``."""
        x, y = run.state[0], run.state[1]
        min_gap = float(np.sqrt(run.min_gap2)) - 2.0 * self.cfg.agv.footprint_radius
        return MacroReport(
            settled=settled,
            time_s=self.data.time - run.t_start,
            timed_out=timed_out,
            target_cells=targets,
            cells=xy_to_cell(self.layout, np.column_stack([x, y]), self.cfg.cell_size),
            contact_ticks=run.contact_ticks,
            contact_time=run.contact_ticks * self.cfg.control_dt,
            agv_pairs=tuple(sorted(run.pairs)),
            distance=run.distance,
            energy=run.work * self.cfg.timestep,
            min_clearance=min_gap,
            min_box_gap=run.min_box_gap,
        )
