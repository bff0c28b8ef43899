"""The task life cycle of every AGV, as array code over all envs: legs, parking, assignment.

An AGV goes ``LEG1`` (outbound: to the shelf's pick cell; inbound: to the input point) ->
``LEG2`` (outbound: to an output point; inbound: to the shelf) -> ``PARK`` (to the nearest free
parking cell) -> ``IDLE``. Released tasks go to idle AGVs at random (the paper) or nearest-first;
I/O legs without a fixed point go to the nearest open point of the right role, and turn when it
closes. Without ``lifelong`` an AGV that is idle with no task left in its queue is finished.

:class:`TaskLifecycle` is a mixin of :class:`~agvsim.grid.core.GridCore` (whose arrays it reads
and writes); the only Python loops run over the few AGVs that need a parking cell or a task in the
same step, one per env per round, never over all AGVs or envs.
"""

from __future__ import annotations

import numpy as np

from ..tasks import INBOUND, OUTBOUND

IDLE, LEG1, LEG2, PARK = 0, 1, 2, 3
PHASES = ("idle", "leg1", "leg2", "park")
_BIG = np.float64(1e18)
any_true = np.count_nonzero  # truthy like ndarray.any(), but a third of the cost on small arrays
_any = any_true


class TaskLifecycle:
    """Phase changes, parking, I/O choice and task assignment (see the module docstring)."""

    def _advance(self, reached: np.ndarray, parked: np.ndarray) -> None:
        """Phase changes of AGVs that arrived: park -> idle, leg 2 -> park, leg 1 -> leg 2."""
        if parked.any():
            self.phase[parked] = IDLE
            self.target_io[parked] = -1
            self.task["task_id"][parked] = -1
        finished = reached & (self.phase == LEG2)
        started = reached & (self.phase == LEG1)
        if finished.any():
            self.counters["tasks_done"] += finished
            e, i = np.nonzero(finished)
            self.counters["delivery_time"][e, i] += self._time_on_task(e, i)
            self.queue.done += finished.sum(axis=1)
            self.phase[finished] = PARK
            self.target_io[finished] = -1
            self._choose_parking(finished)
        if started.any():
            e, i = np.nonzero(started)
            self.phase[e, i] = LEG2
            self._set_leg_target(e, i)

    def _choose_parking(self, pending: np.ndarray) -> None:
        """Send each pending AGV to the nearest parking cell nobody holds, one AGV per env per round."""
        env_col = self._env_col
        resting = self.frozen | (self.phase == IDLE)
        held = np.zeros((self.n_envs, self.layout.n_cells), dtype=bool)
        held[np.broadcast_to(env_col, self.pos.shape)[resting], self.pos[resting]] = True
        heading = (self.phase == PARK) & ~pending
        held[np.broadcast_to(env_col, self.pos.shape)[heading], self.target[heading]] = True
        taken = held[:, self.parking]  # [E, P]
        pending = pending.copy()
        while pending.any():
            envs = np.flatnonzero(pending.any(axis=1))
            agv = pending[envs].argmax(axis=1)
            cost = np.where(taken[envs], _BIG, self.park_dist[:, self.pos[envs, agv]].T)
            choice = cost.argmin(axis=1)
            none_free = cost[np.arange(len(envs)), choice] >= _BIG
            self.target[envs, agv] = np.where(none_free, self.pos[envs, agv], self.parking[choice])
            taken[envs, choice] |= ~none_free
            pending[envs, agv] = False

    def _nearest_io(self, e: np.ndarray, cell: np.ndarray, want_output: np.ndarray) -> np.ndarray:
        """Index of the nearest open I/O point of the wanted role (nearest of the role if all are closed)."""
        role_ok = self.layout.io_is_output[None, :] == want_output[:, None]
        cost = self.io_dist[:, cell].T + np.where(self.io_open[e], 0.0, 1e9)
        return np.where(role_ok, cost, _BIG).argmin(axis=1)

    def _set_leg_target(self, e: np.ndarray, i: np.ndarray) -> None:
        """Target of the current leg of AGVs ``(e, i)`` from their task and phase."""
        kind, shelf, io = self.task["kind"][e, i], self.task["shelf"][e, i], self.task["io"][e, i]
        outbound = kind == OUTBOUND
        io_leg = outbound == (self.phase[e, i] == LEG2)
        usable = (io >= 0) & self.io_open[e, np.maximum(io, 0)]
        choice = np.where(usable, io, self._nearest_io(e, self.pos[e, i], outbound))
        self.target[e, i] = np.where(io_leg, self.io_cells[choice], self.layout.pick_cell[shelf])
        self.target_io[e, i] = np.where(io_leg, choice, -1)

    def _retarget_closed_io(self) -> None:
        self._io_changed = False
        e, i = np.nonzero(self.target_io >= 0)
        if len(e):
            closed = ~self.io_open[e, self.target_io[e, i]]
            if closed.any():
                self._set_leg_target(e[closed], i[closed])

    def _assign(self, envs: np.ndarray | None = None) -> None:
        """Give released tasks to idle AGVs (random or nearest-first), then mark finished AGVs.

        Only the envs of boolean mask ``envs`` (all by default) take part, so resetting one env
        never hands out tasks in another.
        """
        idle = (self.phase == IDLE) & ~self.frozen
        if envs is not None:
            idle &= envs[:, None]
        if not _any(idle):
            return
        if self.config.lifelong:  # keep the stream flowing: top up queues running low
            low = np.flatnonzero((self.queue.queued() < self.n_agvs) & idle.any(axis=1))
            if len(low):
                self.queue.add(low, self._new_tasks(len(low), self.t[low]))
        avail = self.queue.available(self.t)
        count = np.minimum(idle.sum(axis=1), avail.sum(axis=1))
        if _any(count):
            slots = self.queue.release_order(avail)
            if self.config.tasks.assignment == "random":
                key = np.where(idle, self.rng.random(idle.shape), 2.0)
                agv_order = np.argsort(key, axis=1, kind="stable")
                e, k = np.nonzero(np.arange(self.n_agvs)[None, :] < count[:, None])
                agv = agv_order[e, k]
            else:
                e, agv, k = self._nearest_agvs(idle, slots, count)
            self._start(e, agv, self.queue.take(e, slots[e, k]))
            idle &= self.phase == IDLE
        if not self.config.lifelong:
            self.done |= idle & (self.queue.queued() == 0)[:, None]
            self.frozen |= self.done

    def _nearest_agvs(self, idle, slots, count):
        """Greedy: tasks in release order, each to the nearest idle AGV (by path to its first waypoint)."""
        idle = idle.copy()
        es, agvs, ks = [], [], []
        for k in range(int(count.max())):
            e = np.flatnonzero(count > k)
            s = slots[e, k]
            kind, io = self.queue.kind[e, s], self.queue.io[e, s]
            pick = self.layout.pick_cell[self.queue.shelf[e, s]]
            cost = self.path_dist[self.layout.target_slot[pick][:, None], self.pos[e]].astype(np.float64)
            inbound = kind == INBOUND
            if inbound.any():  # first waypoint is an input point: cost to the nearest usable one
                ib = np.flatnonzero(inbound)
                to_io = self.io_dist[:, self.pos[e[ib]]].transpose(1, 2, 0)  # [k, N, n_io]
                ok = ~self.layout.io_is_output[None, None, :] & self.io_open[e[ib]][:, None, :]
                fixed = io[ib] >= 0
                ok = np.where(
                    fixed[:, None, None], np.arange(len(self.io_cells)) == io[ib][:, None, None], ok
                )
                cost[ib] = np.where(ok, to_io, _BIG).min(axis=2)
            agv = np.where(idle[e], cost, np.inf).argmin(axis=1)
            idle[e, agv] = False
            es.append(e)
            agvs.append(agv)
            ks.append(np.full(len(e), k))
        return np.concatenate(es), np.concatenate(agvs), np.concatenate(ks)

    def _start(self, e: np.ndarray, i: np.ndarray, fields: dict[str, np.ndarray]) -> None:
        for name, value in fields.items():
            self.task[name][e, i] = value
        self._task_start[0][e, i] = self.counters["duty_steps"][e, i]
        self._task_start[1][e, i] = self.counters["turns"][e, i]
        self.phase[e, i] = LEG1
        self._set_leg_target(e, i)
