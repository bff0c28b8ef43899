"""Per-env queues of tasks waiting for an AGV, as fixed-width arrays over all envs.

A task leaves the queue when it is assigned (the AGV then carries its data) and comes back when
its AGV fails, so at every moment each task is queued, in progress or done exactly once; the
queue keeps the counters that prove it (``created`` and ``done``).
"""

from __future__ import annotations

import numpy as np

from ..tasks import TaskBatch

FIELDS = ("kind", "shelf", "io", "release", "task_id")


class TaskQueue:
    """Queued tasks of ``n_envs`` envs in arrays ``[n_envs, capacity]``; ``valid`` marks the slots in use."""

    def __init__(self, n_envs: int, capacity: int = 8):
        self.n_envs = n_envs
        self.valid = np.zeros((n_envs, capacity), dtype=bool)
        self.kind = np.zeros((n_envs, capacity), dtype=np.int8)
        self.shelf = np.zeros((n_envs, capacity), dtype=np.int64)
        self.io = np.full((n_envs, capacity), -1, dtype=np.int64)
        self.release = np.zeros((n_envs, capacity), dtype=np.int64)
        self.task_id = np.full((n_envs, capacity), -1, dtype=np.int64)
        self.created = np.zeros(n_envs, dtype=np.int64)
        self.done = np.zeros(n_envs, dtype=np.int64)

    @property
    def capacity(self) -> int:
        return self.valid.shape[1]

    def clear(self, envs: np.ndarray) -> None:
        """Empty the queues of the envs in boolean mask ``envs`` and zero their counters."""
        self.valid[envs] = False
        self.created[envs] = 0
        self.done[envs] = 0

    def queued(self) -> np.ndarray:
        """``[n_envs]`` tasks waiting (released or not)."""
        return self.valid.sum(axis=1)

    def add(self, envs: np.ndarray, batch: TaskBatch) -> None:
        """Append ``batch`` (one row per env in ``envs``, an index array) to those queues."""
        if len(envs) == 0:
            return
        need = batch.valid.sum(axis=1)
        free = (~self.valid[envs]).sum(axis=1)
        if (need > free).any():
            self._grow(int((need - free).max()))
        # Free slots in order; the k-th valid task of a row goes to the k-th free slot.
        free_mask = ~self.valid[envs]
        order = np.argsort(~free_mask, axis=1, kind="stable")  # free slots first
        rank = np.cumsum(batch.valid, axis=1) - 1
        rows, cols = np.nonzero(batch.valid)
        slot = order[rows, rank[rows, cols]]
        env = envs[rows]
        self.valid[env, slot] = True
        self.kind[env, slot] = batch.kind[rows, cols]
        self.shelf[env, slot] = batch.shelf[rows, cols]
        self.io[env, slot] = batch.io[rows, cols]
        self.release[env, slot] = batch.release[rows, cols]
        ids = self.created[envs][rows] + rank[rows, cols]
        self.task_id[env, slot] = ids
        self.created[envs] += need

    def push_back(self, env: int, kind: int, shelf: int, io: int, release: int, task_id: int) -> None:
        """Return an unfinished task (its AGV failed) with its original id."""
        free = np.flatnonzero(~self.valid[env])
        if len(free) == 0:
            self._grow(1)
            free = np.flatnonzero(~self.valid[env])
        s = free[0]
        self.valid[env, s] = True
        self.kind[env, s], self.shelf[env, s], self.io[env, s] = kind, shelf, io
        self.release[env, s], self.task_id[env, s] = release, task_id

    def available(self, t: np.ndarray) -> np.ndarray:
        """``[n_envs, capacity]`` tasks released by each env's time ``t``."""
        return self.valid & (self.release <= t[:, None])

    def release_order(self, avail: np.ndarray) -> np.ndarray:
        """Slots sorted by (release, task id), unavailable slots last; ``[n_envs, capacity]``."""
        big = np.iinfo(np.int64).max // 4
        key = np.where(avail, self.release * (self.created.max() + 1) + self.task_id, big)
        return np.argsort(key, axis=1, kind="stable")

    def take(self, env: np.ndarray, slot: np.ndarray) -> dict[str, np.ndarray]:
        """Remove tasks at ``(env, slot)`` pairs and return their fields."""
        out = {name: getattr(self, name)[env, slot].copy() for name in FIELDS}
        self.valid[env, slot] = False
        return out

    def _grow(self, extra: int) -> None:
        extra = max(extra, self.capacity)
        for name in ("valid", *FIELDS):
            old = getattr(self, name)
            fill = -1 if name in ("io", "task_id") else 0
            pad = np.full((self.n_envs, extra), fill, dtype=old.dtype)
            setattr(self, name, np.concatenate([old, pad], axis=1))
