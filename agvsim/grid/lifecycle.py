"""The task life cycle of every AGV, as array code over all envs: legs, parking, assignment.

An AGV goes ``LEG1`` (outbound: to the shelf's pick cell; inbound: to the input point) ->
``LEG2`` (outbound: to an output point; inbound: to the shelf) -> ``PARK`` (to the nearest free
parking cell) -> ``IDLE``. Released tasks go to idle AGVs at random (the paper) or nearest-first;
without ``lifelong`` an AGV that is idle with no task left that it could take is finished.

Where AGVs go, with failed AGVs and closed points:

- **Pick cell**: the shelf's usual one (:attr:`~agvsim.layout.Layout.pick_cell`); if a failed AGV
  holds it or cuts it off, the nearest other free side of the shelf
  (:attr:`~agvsim.layout.Layout.pick_cells`). An AGV that can reach no pick cell of its shelf
  gives the task back to the queue and parks.
- **I/O point**: a task's fixed point while it is open and reachable, else the nearest open,
  reachable point of the right role, chosen when the leg starts; when a point closes (or a failed
  AGV cuts it off), AGVs heading there turn to the nearest usable one. With none, the AGV
  *waits for a point* (``io_wait``): it keeps its task and phase, drives to a parking cell (so it
  blocks no aisle and no I/O cell) and earns no ``r_d`` there. Once a point of its role is open,
  reachable and free (no other AGV heading there or still in its approach), the nearest waiting
  AGV heads there, one per point at a time, so a fleet that waited does not jam the reopened
  point's one-lane approach.
- **Parking**: the nearest parking cell nobody holds, in the order of
  :attr:`~agvsim.layout.Layout.parking_tier`: cells that never cut anything off, then other quiet
  cells, then pick cells, then cells next to an I/O point, each only once every better cell is
  held or cut off; never an I/O cell. An AGV that would finish on an I/O cell parks first.
- **Finished AGVs** park for good (``frozen``), or with ``GridConfig.finished="yield"`` stay
  movable agents that make way (:mod:`agvsim.grid.yielding`): done, not frozen, never given a task.
- **Assignment**: in an env with a failed AGV a task only goes to an AGV that can reach a pick
  cell of its shelf; a task no working AGV can reach stays queued and counts as *blocked*.

Every distance here comes from :meth:`TaskLifecycle.path_distance`, which routes around the failed
AGVs of each env (:mod:`agvsim.grid.routing`). :class:`TaskLifecycle` is a mixin of
:class:`~agvsim.grid.core.GridCore` (whose arrays it reads and writes); the only Python loops run
over the few AGVs that need a parking cell or a task in the same step, one per env per round, and
over the tasks given back by a failure, never over all AGVs or envs.
"""

from __future__ import annotations

import numpy as np

from ..tasks import INBOUND, OUTBOUND
from .routing import UNREACHABLE, reachable

IDLE, LEG1, LEG2, PARK = 0, 1, 2, 3
PHASES = ("idle", "leg1", "leg2", "park")
_BIG = np.float64(1e18)
TIER_COST = 1e6
"""Parking cost added per parking tier: a worse tier is used only when every better cell is held."""
any_true = np.count_nonzero  # truthy like ndarray.any(), but a third of the cost on small arrays
_any = any_true


class TaskLifecycle:
    """Phase changes, parking, I/O choice and task assignment (see the module docstring)."""

    # ------------------------------------------------------------------ distances
    def path_distance(self, e, target, cell) -> np.ndarray:
        """Moves from ``cell`` to ``target`` in envs ``e`` (all broadcast together), around failed AGVs.

        ``int32``; ``UNREACHABLE`` where failed AGVs cut the target off. Envs without a failed
        AGV read the layout's static fields (:attr:`~agvsim.layout.Layout.fields`).
        """
        return self.routes.lookup(e, self.layout.target_slot[target], cell)

    def _field(self, static_rows, targets, e, cells, offset=0.0) -> np.ndarray:
        """``[k, T]`` float cost from ``cells[k]`` (in env ``e[k]``) to each of ``targets``.

        ``static_rows`` ``[T, n_cells]`` is the fast path (with ``offset`` already added);
        envs with failed AGVs use their own fields plus ``offset``, ``_BIG`` where unreachable.
        """
        out = static_rows[:, cells].T
        if self.routes.active:
            own = self.routes.has_own(e)
            if own.any():
                d = self.path_distance(e[own, None], targets[None, :], cells[own, None])
                out[own] = np.where(reachable(d), d + offset, _BIG)
        return out

    # ------------------------------------------------------------------ phases
    def _advance(self, reached: np.ndarray, parked: np.ndarray) -> None:
        """Phase changes of AGVs that arrived: park -> idle, leg 2 -> park, leg 1 -> leg 2."""
        ended = reached | parked
        self.last_io[ended] = self.target_io[ended]  # the point it just served, until its next arrival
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
        """Send each pending AGV to the cheapest parking cell nobody holds, one AGV per env per round.

        Cost: moves to the cell plus its tier's ``TIER_COST``; ties go to the better tier, then
        the lower cell. Small layouts read the precomputed ``park_cost``; large ones search
        outwards from each AGV (:meth:`~agvsim.grid.routing.EnvDistances.nearest`), same choice.
        """
        env_col = np.broadcast_to(self._env_col, self.pos.shape)
        resting = self.frozen | (self.phase == IDLE)
        held = np.zeros((self.n_envs, self.layout.n_cells), dtype=bool)
        held[env_col[resting], self.pos[resting]] = True
        heading = (self.phase == PARK) & ~pending
        if self._io_waiting:
            heading |= self.io_wait & ~pending
        if self._yield:  # finished AGVs making way hold the cell they head for
            heading |= self.yielding
        held[env_col[heading], self.target[heading]] = True
        if self.park_cost is None:  # large layout: search outwards from each AGV (no [P, cells] table)
            for env, agv in zip(*np.nonzero(pending), strict=True):  # env by env, AGVs in index order
                cell, _ = self.routes.nearest(env, self.pos[env, agv], self.park_extra, held[env])
                if cell < 0:  # every candidate is held or cut off
                    self.target[env, agv] = self.pos[env, agv]
                else:
                    self.target[env, agv] = cell
                    held[env, cell] = True
            return
        taken = held[:, self.parking]  # [E, P]
        pending = pending.copy()
        while pending.any():
            envs = np.flatnonzero(pending.any(axis=1))
            agv = pending[envs].argmax(axis=1)
            cost = self._field(self.park_cost, self.parking, envs, self.pos[envs, agv], self.park_penalty)
            cost = np.where(taken[envs], _BIG, cost)
            choice = cost.argmin(axis=1)
            none_free = cost[np.arange(len(envs)), choice] >= _BIG
            self.target[envs, agv] = np.where(none_free, self.pos[envs, agv], self.parking[choice])
            taken[envs, choice] |= ~none_free
            pending[envs, agv] = False

    def _nearest_io(self, e: np.ndarray, cell: np.ndarray, want_output: np.ndarray):
        """``(index, found)``: the nearest open, reachable I/O point of the wanted role from ``cell``."""
        cost = self._field(self.io_dist, self.io_cells, e, cell)
        usable = (self.layout.io_is_output[None, :] == want_output[:, None]) & self.io_open[e]
        cost = np.where(usable, cost, _BIG)
        choice = cost.argmin(axis=1)
        return choice, cost[np.arange(len(e)), choice] < _BIG

    def _pick_target(self, e: np.ndarray, i: np.ndarray, shelf: np.ndarray) -> np.ndarray:
        """Pick cell of AGVs ``(e, i)`` for ``shelf``: the usual one, else the nearest reachable side; -1: none."""
        pick = self.layout.pick_cell[shelf]
        if not self.routes.active:
            return pick
        own = self.routes.has_own(e)
        if not own.any():
            return pick
        cells = self.pick_cells[shelf[own]]  # [m, 4], -1 padded
        here = self.pos[e[own], i[own]][:, None]
        d = self.path_distance(e[own, None], np.maximum(cells, 0), here).astype(np.int64)
        d = np.where(cells >= 0, d, UNREACHABLE)
        d[:, 0] = np.where(reachable(d[:, 0]), -1, d[:, 0])  # the usual cell whenever it can be reached
        best = d.argmin(axis=1)
        rows = np.arange(len(best))
        pick = pick.copy()
        pick[own] = np.where(reachable(d[rows, best]), cells[rows, best], -1)
        return pick

    def _set_leg_target(self, e: np.ndarray, i: np.ndarray) -> None:
        """Target of the current leg of AGVs ``(e, i)`` from their task and phase (module docstring)."""
        kind, shelf, io = self.task["kind"][e, i], self.task["shelf"][e, i], self.task["io"][e, i]
        outbound = kind == OUTBOUND
        io_leg = outbound == (self.phase[e, i] == LEG2)
        nearest, found = self._nearest_io(e, self.pos[e, i], outbound)
        fixed = np.maximum(io, 0)
        usable = (io >= 0) & self.io_open[e, fixed]
        if self.routes.active and usable.any():  # a fixed point a failed AGV cut off is no use either
            usable &= reachable(self.path_distance(e, self.io_cells[fixed], self.pos[e, i]))
        choice = np.where(usable, io, nearest)
        pick = self._pick_target(e, i, shelf)
        self.target[e, i] = np.where(io_leg, self.io_cells[choice], pick)
        self.target_io[e, i] = np.where(io_leg, choice, -1)
        if self._io_waiting:
            self.io_wait[e, i] = False
        stuck = np.where(io_leg, ~(found | usable), pick < 0)
        if _any(stuck):
            self._cannot_go(e[stuck], i[stuck], io_leg[stuck])

    def _cannot_go(self, e: np.ndarray, i: np.ndarray, io_leg: np.ndarray) -> None:
        """No usable I/O point: wait for one at a parking cell. No reachable shelf: give the task back, park."""
        pending = np.zeros(self.pos.shape, dtype=bool)
        if io_leg.any():
            we, wi = e[io_leg], i[io_leg]
            self.io_wait[we, wi] = True
            self.target_io[we, wi] = -1
            self._io_waiting = True
            pending[we, wi] = True
        if (~io_leg).any():
            self._give_back(e[~io_leg], i[~io_leg])
            self.phase[e[~io_leg], i[~io_leg]] = PARK
            pending[e[~io_leg], i[~io_leg]] = True
        self._choose_parking(pending)

    def _give_back(self, e: np.ndarray, i: np.ndarray) -> None:
        """Return the tasks of AGVs ``(e, i)`` to their queues (original id and release)."""
        t = self.task
        for env, agv in zip(e.tolist(), i.tolist(), strict=True):
            self.queue.push_back(
                env,
                t["kind"][env, agv],
                t["shelf"][env, agv],
                t["io"][env, agv],
                int(t["release"][env, agv]),
                t["task_id"][env, agv],
            )
            self._wake(env)
        t["task_id"][e, i] = -1
        self.target_io[e, i] = -1
        self.io_wait[e, i] = False

    def _wake(self, env: int) -> None:
        """Work came (back) into env ``env``: its finished AGVs are available again (un-finished)."""
        if not self.config.lifelong:
            self.done[env] = False
            self.frozen[env] = self.failed[env]  # finished AGVs making way go on to their cell

    def _retarget_io(self) -> None:
        """AGVs heading to a closed point turn; AGVs waiting for a point go when one is free (below)."""
        self._io_changed = False
        e, i = np.nonzero(self.target_io >= 0)
        if len(e):
            closed = ~self.io_open[e, self.target_io[e, i]]
            if closed.any():
                self._set_leg_target(e[closed], i[closed])
        if self._io_waiting:
            self._resume_waiting()

    def _resume_waiting(self) -> None:
        """Waiting AGVs go to the nearest open, reachable point of their role that serves nobody else.

        A point *serves* an AGV heading to it, and one that arrived there last and is still in its
        approach (no farther from it than the nearest quiet cell, ``io_clear``). Each free
        point takes the nearest waiting AGV, one at a time, so a fleet that waited does not jam a
        reopened point's one-lane approach; a waiting AGV already standing on an open point of its
        role takes it at once.
        """
        e, i = np.nonzero(self.io_wait)
        if not len(e):
            self._io_waiting = False
            return
        n_io = len(self.io_cells)
        env_col = np.broadcast_to(self._env_col, self.pos.shape)
        serving = np.zeros((self.n_envs, n_io + 1), dtype=bool)  # column n_io: "no point"
        active = ~self.failed & ~self.io_wait
        serving[env_col[active], self.target_io[active]] = True
        left = self.last_io[active]
        away = self.io_out[np.maximum(left, 0), self.pos[active]]  # moves from that point to the AGV
        near = (left >= 0) & (away <= self.io_clear[np.maximum(left, 0)])
        serving[env_col[active][near], left[near]] = True
        want_output = self.task["kind"][e, i] == OUTBOUND  # the role of the task's I/O leg
        role_open = (self.layout.io_is_output[None, :] == want_output[:, None]) & self.io_open[e]
        cost = np.where(
            role_open & ~serving[e, :n_io], self._field(self.io_dist, self.io_cells, e, self.pos[e, i]), _BIG
        )
        fixed = self.task["io"][e, i][:, None] == np.arange(n_io)[None, :]  # the task's own point first
        cost = np.where(fixed & (cost < _BIG), -1.0, cost)
        here = role_open & (self.io_cells[None, :] == self.pos[e, i][:, None])
        cost = np.where(here, -2.0, cost)
        choice = cost.argmin(axis=1)
        best = cost[np.arange(len(e)), choice]
        go = best < _BIG
        if not go.any():
            return
        e, i, choice, best = e[go], i[go], choice[go], best[go]
        order = np.lexsort((best, choice, e))  # nearest first within each (env, point)
        e, i, choice, best = e[order], i[order], choice[order], best[order]
        first = np.ones(len(e), dtype=bool)
        first[1:] = (e[1:] != e[:-1]) | (choice[1:] != choice[:-1])
        take = first | (best < -1.5)
        e, i, choice = e[take], i[take], choice[take]
        self.io_wait[e, i] = False
        self.target_io[e, i] = choice
        self.target[e, i] = self.io_cells[choice]

    def _reroute(self, env: int) -> None:
        """After a failure in env ``env``: AGVs whose target is now cut off choose again.

        On a leg: another side of the shelf, another point, or give the task back. Parking,
        waiting or idle (not finished): another parking cell.
        """
        cut = ~self.frozen[env] & ~reachable(self.path_distance(env, self.target[env], self.pos[env]))
        if not cut.any():
            return
        if self._yield:  # a finished AGV cut off from where it was going stays where it is
            stay = cut & self.done[env]
            self.target[env, stay] = self.pos[env, stay]
            self.yielding[env, stay] = False
            cut &= ~stay
            if not cut.any():
                return
        i = np.flatnonzero(cut)
        phase, waiting = self.phase[env, i], self.io_wait[env, i]
        leg = ((phase == LEG1) | (phase == LEG2)) & ~waiting
        if leg.any():
            self._set_leg_target(np.full(int(leg.sum()), env), i[leg])
        if (~leg).any():
            self.phase[env, i[phase == IDLE]] = PARK
            pending = np.zeros(self.pos.shape, dtype=bool)
            pending[env, i[~leg]] = True
            self._choose_parking(pending)

    # ------------------------------------------------------------------ assignment
    def _assign(self, envs: np.ndarray | None = None) -> None:
        """Give released tasks to idle AGVs (random or nearest-first), then mark finished AGVs.

        Only the envs of boolean mask ``envs`` (all by default) take part, so resetting one env
        never hands out tasks in another. In envs with failed AGVs each task, in release order,
        goes to an idle AGV that can reach its shelf; a task none can reach waits.
        """
        idle = (self.phase == IDLE) & ~self.frozen
        if self._yield:  # finished AGVs are not frozen when they make way, but take no task
            idle &= ~self.done
        if envs is not None:
            idle &= envs[:, None]
        if not _any(idle):
            return
        if self.config.lifelong:  # keep the stream flowing: top up queues running low
            low = np.flatnonzero((self.queue.queued() < self.n_agvs) & idle.any(axis=1))
            if len(low):
                self.queue.add(low, self._new_tasks(low, self.t[low]))  # from each env's own generator
        avail = self.queue.available(self.t)
        n_avail = avail.sum(axis=1)
        count = np.minimum(idle.sum(axis=1), n_avail)
        if _any(count):
            slots = self.queue.release_order(avail)
            random = self.config.tasks.assignment == "random"
            parts = []
            if self.routes.active:  # envs with failures match task by task, reachable AGVs only
                own = (self.routes.row >= 0) & (count > 0)
                if own.any():
                    parts.append(self._match(idle, slots, np.where(own, n_avail, 0), random))
                    count = np.where(own, 0, count)
            if _any(count):
                if random:
                    key = np.full(idle.shape, 2.0)  # random keys from each drawing env's own generator
                    draws = np.flatnonzero(count)
                    key[draws] = np.where(idle[draws], self.env_rng.random(draws, self.n_agvs), 2.0)
                    agv_order = np.argsort(key, axis=1, kind="stable")
                    e, k = np.nonzero(np.arange(self.n_agvs)[None, :] < count[:, None])
                    parts.append((e, agv_order[e, k], k))
                else:
                    parts.append(self._match(idle, slots, count, random=False))
            e, agv, k = (np.concatenate(x) for x in zip(*parts, strict=True))
            self._start(e, agv, self.queue.take(e, slots[e, k]))
            idle &= self.phase == IDLE
        if not self.config.lifelong:
            self._finish(idle)

    def _match(self, idle, slots, n_tasks, random: bool):
        """Greedy: the first ``n_tasks[e]`` tasks of each env in release order, each to the cheapest
        idle AGV that can reach it (random key or path to the first waypoint); ``(e, agv, k)``."""
        idle = idle.copy()
        es, agvs, ks = [], [], []
        for k in range(int(n_tasks.max())):
            e = np.flatnonzero((n_tasks > k) & idle.any(axis=1))
            if not len(e):
                break
            cost = np.where(idle[e], self._task_cost(e, slots[e, k], random), np.inf)
            agv = cost.argmin(axis=1)
            ok = np.isfinite(cost[np.arange(len(e)), agv])
            e, agv = e[ok], agv[ok]
            idle[e, agv] = False
            es.append(e)
            agvs.append(agv)
            ks.append(np.full(len(e), k))
        if not es:
            return (np.zeros(0, dtype=np.int64),) * 3
        return np.concatenate(es), np.concatenate(agvs), np.concatenate(ks)

    def _task_cost(self, e: np.ndarray, s: np.ndarray, random: bool) -> np.ndarray:
        """``[len(e), N]`` cost of queued task ``(e, s)`` for each AGV; ``inf`` where it cannot reach the shelf."""
        shelf, kind, io = self.queue.shelf[e, s], self.queue.kind[e, s], self.queue.io[e, s]
        pos = self.pos[e]
        if random:
            cost = self.env_rng.random(e, self.n_agvs)  # each env's own generator
        else:  # path to the first waypoint: the pick cell, or the nearest usable input point
            pick = self.layout.pick_cell[shelf]
            cost = self.path_distance(e[:, None], pick[:, None], pos).astype(np.float64)
            inbound = kind == INBOUND
            if inbound.any():
                ib = np.flatnonzero(inbound)
                to_io = self.path_distance(
                    e[ib, None, None], self.io_cells[None, None, :], pos[ib][..., None]
                )
                ok = ~self.layout.io_is_output[None, None, :] & self.io_open[e[ib]][:, None, :]
                fixed = io[ib] >= 0
                ok = np.where(
                    fixed[:, None, None], np.arange(len(self.io_cells)) == io[ib][:, None, None], ok
                )
                cost[ib] = np.where(ok & reachable(to_io), to_io, _BIG).min(axis=2)
        own = self.routes.has_own(e) if self.routes.active else None
        if own is not None and own.any():
            cells = self.pick_cells[shelf[own]][:, None, :]  # [m, 1, 4]
            d = self.path_distance(e[own, None, None], np.maximum(cells, 0), pos[own][..., None])
            ok = reachable(d) & (cells >= 0)  # [m, N, 4]
            if not random:  # outbound: the pick cell it would use (the usual one when reachable)
                dd = np.where(ok, d, _BIG)
                use = np.where(ok[..., 0], dd[..., 0], dd.min(axis=2))
                cost[own] = np.where(kind[own, None] == INBOUND, cost[own], use)
            cost[own] = np.where(ok.any(axis=2), cost[own], np.inf)
        return cost

    def _finish(self, idle: np.ndarray) -> None:
        """Episode mode: idle AGVs with no task left that they could take are finished (frozen)."""
        fin = idle & (self.queue.queued() == 0)[:, None]
        if self.routes.active:
            rest = idle & (self.routes.row >= 0)[:, None] & ~fin
            if rest.any():
                fin |= rest & ~self._can_take(rest)
        if not _any(fin):
            return
        on_io = fin & self._is_io[self.pos]
        if _any(on_io):  # never finish on an I/O cell: park first
            fin &= ~on_io
            self.phase[on_io] = PARK
            self._choose_parking(on_io)
        self.done |= fin
        if not self._yield:  # parked for good; making way, a finished AGV still moves
            self.frozen |= fin

    def _can_take(self, mask: np.ndarray) -> np.ndarray:
        """``[E, N]``: AGVs of ``mask`` that can reach the shelf of some queued task of their env."""
        e, i = np.nonzero(mask)
        cells = self.pick_cells[self.queue.shelf[e]]  # [k, Q, 4]
        d = self.path_distance(e[:, None, None], np.maximum(cells, 0), self.pos[e, i][:, None, None])
        ok = (reachable(d) & (cells >= 0)).any(axis=2) & self.queue.valid[e]
        out = np.zeros(mask.shape, dtype=bool)
        out[e, i] = ok.any(axis=1)
        return out

    def blocked_tasks(self, env: int) -> np.ndarray:
        """Ids of the queued tasks of env ``env`` that no working AGV can reach (failed AGVs cut them off)."""
        valid = np.flatnonzero(self.queue.valid[env])
        if not (len(valid) and self.routes.active and self.routes.row[env] >= 0):
            return np.zeros(0, dtype=np.int64)
        working = np.flatnonzero(~self.failed[env])
        cells = self.pick_cells[self.queue.shelf[env, valid]]  # [q, 4]
        d = self.path_distance(env, np.maximum(cells, 0)[None], self.pos[env, working][:, None, None])
        reach = (reachable(d) & (cells >= 0)[None]).any(axis=(0, 2))
        return self.queue.task_id[env, valid[~reach]].copy()

    def _start(self, e: np.ndarray, i: np.ndarray, fields: dict[str, np.ndarray]) -> None:
        for name, value in fields.items():
            self.task[name][e, i] = value
        self._task_start[0][e, i] = self.counters["duty_steps"][e, i]
        self._task_start[1][e, i] = self.counters["turns"][e, i]
        self.phase[e, i] = LEG1
        if self._yield:
            self.yielding[e, i] = False
        self._set_leg_target(e, i)
