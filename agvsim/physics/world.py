"""The physics warehouse: the grid world's rules, with every move driven by MuJoCo.

:class:`PhysicsCore` *is* a :class:`~agvsim.grid.GridCore` (tasks, phases, assignment, events,
observation, masks, reward, metrics: one implementation), with two things replaced:

- **moves** (:meth:`PhysicsCore._move`): the same traffic rule decides which moves may go (so the
  fleet never plans a collision), then the grid-action controllers drive the AGVs there in
  MuJoCo until every AGV has settled or the macro-step times out. The rule lets an AGV follow
  into a cell whose AGV leaves it in the same step; with ``headway`` (the default) the follower
  holds still until that AGV's footprint has left the cell
  (:class:`~agvsim.physics.reservation.Headway`), so it does not rear-end a leader that turns in
  place or pulls away, and the grid's moves are carried out as the grid decided them. Where each AGV *is* afterwards
  comes from its continuous pose (the cell its centre is in), not from the plan. Contacts read
  from MuJoCo during the macro-step refuse the move for the reward: a contact with another AGV
  counts as a conflict and one with a shelf, pillar, conveyor or wall as an obstacle hit, so
  either earns ``r_o``.
- **sensing** (:meth:`PhysicsCore._sensed_blocked`): the four rangefinders, turned from the
  chassis frame into north/south/west/east, mark a direction blocked when something is closer
  than ``sense_range`` of a cell, which feeds ``info_o`` and the masks on top of the occupancy
  taken from the poses.

One warehouse per core (``n_envs = 1``). With ``traffic_control=False`` the rule is skipped and
every move into a free cell is driven as commanded, so AGVs can collide for real.
"""

from __future__ import annotations

import numpy as np

from ..grid import GridConfig, GridCore
from ..grid.lifecycle import LEG2
from ..layout import Layout
from ..metrics import PHYSICS_METRICS
from ..moves import N_MOVES, Move
from .config import PhysicsConfig
from .driver import MacroReport, PhysicsDriver
from .index import CONTACT_KINDS

PHYSICAL_METRICS = PHYSICS_METRICS
"""Episode metrics the physics world adds to the grid world's (one list, :mod:`agvsim.metrics`'s)."""

# Chassis directions (front, back, left, right) as world moves, for a chassis facing east (yaw 0);
# each quarter turn counter-clockwise rotates them north -> west -> south -> east.
_CCW = {Move.EAST: Move.NORTH, Move.NORTH: Move.WEST, Move.WEST: Move.SOUTH, Move.SOUTH: Move.EAST}
_FACING_EAST = (Move.EAST, Move.WEST, Move.NORTH, Move.SOUTH)


def _sensor_directions() -> np.ndarray:
    """``[4 quarter turns, 4 sensors]`` world move each rangefinder looks along."""
    table = np.zeros((4, 4), dtype=np.int64)
    dirs = list(_FACING_EAST)
    for quarter in range(4):
        table[quarter] = dirs
        dirs = [_CCW[d] for d in dirs]
    return table


class PhysicsCore(GridCore):
    """One physics warehouse behind the grid world's interface (see the module docstring)."""

    simulated = True
    """Its clock is MuJoCo's simulated time and its AGVs have poses."""

    def __init__(
        self,
        layout: Layout,
        config: GridConfig | None = None,
        physics: PhysicsConfig | None = None,
        traffic_control: bool = True,
        sense_range: float = 0.6,
        headway: bool = True,
    ):
        super().__init__(layout, config, n_envs=1, autoreset=False)
        self.physics = physics or PhysicsConfig()
        self.traffic_control = traffic_control
        self.headway = headway
        self.sense_range = sense_range * self.physics.cell_size
        self.driver = PhysicsDriver(
            layout, self.n_agvs, self.physics, start_cells=self.start_cells[: self.n_agvs]
        )
        self.last_report: MacroReport | None = None
        self._sensor_dirs = _sensor_directions()
        self._kind = {kind: k for k, kind in enumerate(CONTACT_KINDS)}
        self.physical = {name: np.zeros(self.n_agvs) for name in PHYSICAL_METRICS}
        self._task_began = np.zeros(self.n_agvs)  # simulated time each AGV took its task
        self.deliveries: list[tuple[int, int, float, float]] = []
        """``(agv, task_id, estimated_s, measured_s)`` of every task delivered this episode: the
        grid's estimate (``delivery_time``) beside the simulated seconds from assignment to drop-off."""

    @property
    def model(self):
        return self.driver.model

    @property
    def data(self):
        return self.driver.data

    def reset(self, seed: int | None = None, envs=None, replicate: bool = False, first_episode: int = 0):
        """Start an episode as :meth:`GridCore.reset` does: with a ``seed``, episode ``first_episode``
        of that seed (the same start cells, tasks and assignment as env ``first_episode`` of a grid
        batch with that seed), driven from rest on its start cells."""
        super().reset(seed=seed, envs=envs, replicate=replicate, first_episode=first_episode)
        key = None if seed is None else (seed, first_episode)  # the seed rule, for the fidelity noise
        self.driver.reset(self.pos[0], np.zeros(self.n_agvs), noise_key=key)
        for value in self.physical.values():
            value[:] = 0
        self.physical["min_clearance"][:] = np.inf
        self.physical["min_box_gap"][:] = np.inf
        self._task_began[:] = 0.0  # the tasks taken at reset begin with the clock
        self.deliveries = []
        self.last_report = None
        return self._observe()

    # ------------------------------------------------------------------ the World protocol
    def clock(self) -> np.ndarray:
        """``[1]`` simulated seconds since the episode began (MuJoCo's time, reset with it)."""
        return np.full(self.n_envs, float(self.data.time))

    def poses(self) -> np.ndarray:
        """``[1, N, 3]`` x, y (m) and yaw (rad) of every AGV."""
        xy, yaw = self.driver.poses()
        return np.concatenate([xy, yaw[:, None]], axis=1)[None]

    def contacts(self) -> np.ndarray | None:
        """``[1, N, kinds]`` ticks in contact during the last step (None before the first)."""
        report = self.last_report
        return None if report is None else report.contact_ticks[None].copy()

    # ------------------------------------------------------------------ measured delivery times
    def _start(self, e: np.ndarray, i: np.ndarray, fields) -> None:
        super()._start(e, i, fields)
        self._task_began[i] = self.data.time

    def _advance(self, reached: np.ndarray, parked: np.ndarray) -> None:
        finished = reached & (self.phase == LEG2)
        if finished.any():
            e, i = np.nonzero(finished)
            estimated, now = self._time_on_task(e, i), self.data.time
            ids = self.task["task_id"][e, i]
            for agv, task, est in zip(i.tolist(), ids.tolist(), estimated.tolist(), strict=True):
                self.deliveries.append((agv, task, est, now - float(self._task_began[agv])))
        super()._advance(reached, parked)

    # ------------------------------------------------------------------ moves
    def _move(self, a: np.ndarray, waited: np.ndarray):
        pos = self.pos
        if self.traffic_control:
            _, planned, static_hit, refused = super()._move(a, waited)
        else:
            _, planned, static_hit = self._plan(a, waited)
            refused = np.zeros_like(planned)
        commanded = np.where(planned, a, Move.WAIT)[0]
        report = self.driver.macro_step(commanded, current_cells=pos[0], headway=self.headway)
        self.last_report = report
        believed = report.cells if not self.physics.fidelity.pose else self.driver.believed_cells()
        new_pos = self._grid_cells(believed, pos[0])[None, :]
        held = (believed >= 0) & (new_pos[0] != believed)  # kept out of a shared cell or an obstacle
        moved = new_pos != pos
        touched = report.contact_ticks > 0  # [N, kinds]
        agv_contact = touched[:, self._kind["agv"]]
        static_contact = touched.any(axis=1) & ~agv_contact
        self._tally(report)
        return new_pos, moved, static_hit | static_contact[None], refused | (agv_contact | held)[None]

    def _tally(self, report: MacroReport) -> None:
        p = self.physical
        p["distance_driven"] += report.distance
        p["energy"] += report.energy
        p["sim_time"] += report.time_s
        p["timeouts"] += ~report.settled
        p["min_clearance"] = np.minimum(p["min_clearance"], report.min_clearance)
        p["min_box_gap"] = np.minimum(p["min_box_gap"], report.min_box_gap)
        for kind, k in self._kind.items():
            p[f"contacts_{kind}"] += report.contact_ticks[:, k]

    # ------------------------------------------------------------------ sensing
    def _sensed_blocked(self) -> np.ndarray:
        """``[1, N, 4]`` north/south/west/east blocked by something the rangefinders see."""
        ranges = self.driver.rangefinders()  # [N, 4] front, back, left, right (-1: nothing)
        _, yaw = self.driver.believed_poses()
        quarter = np.round(yaw / (np.pi / 2)).astype(np.int64) % 4
        world = self._sensor_dirs[quarter]  # [N, 4] move index of each sensor
        near = (ranges >= 0) & (ranges < self.sense_range)
        blocked = np.zeros((self.n_agvs, N_MOVES), dtype=bool)
        np.logical_or.at(blocked, (np.arange(self.n_agvs)[:, None], world), near)
        return blocked[None, :, 1:]

    def _observe(self):
        self._occupy(self.pos[0])
        return super()._observe()

    def _grid_cells(self, seen: np.ndarray, last: np.ndarray) -> np.ndarray:
        """``[N]`` the cells the grid puts the AGVs on, given the cells their poses are ``seen`` in
        and the distinct cells they were on (``last``). Bodies pushed into one another can put two
        centres in one cell, and a pose can leave the grid or lie over an obstacle; no world may
        hand an actor either (a planner cannot plan from it). So an AGV seen off the passable
        cells stays on its last cell, and so does every AGV that moved into a cell another one is
        on, until none shares: each round sends back at least one mover, and all of them back is
        ``last``, so it ends. Where nothing of the kind happens, this is ``seen``."""
        passable = self.layout.passable
        inside = (seen >= 0) & (seen < len(passable))
        ok = inside.copy()
        ok[inside] = passable[seen[inside]]
        cells = np.where(ok, seen, last).astype(np.int64)
        while True:
            _, inverse, counts = np.unique(cells, return_inverse=True, return_counts=True)
            back = (counts[inverse] > 1) & (cells != last)
            if not back.any():
                return cells
            cells[back] = last[back]

    def _seen_cells(self) -> np.ndarray:
        """``[N]`` the cell each AGV believes it is in (its current cell where the pose is off the grid)."""
        seen = self.driver.believed_cells()
        return np.where(seen >= 0, seen, self.pos[0])

    def _occupy(self, cells: np.ndarray, claims=None) -> None:
        """Rebuild the occupancy the observation reads from the AGVs' ``cells`` ``[N]`` (cells come
        from poses; should two AGVs ever be pushed into one cell, both still count). ``claims``
        first marks the cells AGVs hold besides their own (asynchronous execution)."""
        occupant = self.occupant.reshape(-1)
        occupant[:] = -1
        if claims is not None:
            claims(occupant)
        occupant[cells] = np.arange(self.n_agvs)

    # ------------------------------------------------------------------ metrics
    def episode_metrics(self, envs=0) -> dict[str, np.ndarray]:
        out = super().episode_metrics(envs)
        for name, value in self.physical.items():
            total = value.min() if name in ("min_clearance", "min_box_gap") else value.sum()
            out[name] = np.array([total if name != "sim_time" else value.max()])
        measured = [d[3] for d in self.deliveries]
        out["delivery_time_measured"] = np.array([np.mean(measured) if measured else np.nan])
        return out
