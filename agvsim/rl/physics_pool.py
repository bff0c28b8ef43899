"""Training episodes in asynchronous physics, one per env, stepped in parallel processes.

A physics world simulates one warehouse (:class:`~agvsim.physics.asynchronous.AsyncPhysicsCore`)
and is hundreds of times slower than the grid, so ``agvsim train --world physics`` runs each
iteration's ``n_envs`` episodes as jobs on a pool of ``workers`` processes that lives as long as
the run. Each process builds its world and network once, loads the weights the job carries and
plays its episode with :func:`agvsim.rl.decisions.collect_decisions`; the rollouts are joined in
env order. Env ``e`` plays episode ``e`` of the iteration's batch seed and samples its moves from
its own generator (seeded from the job), so the result does not depend on the number of processes.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import torch

from ..layout import Layout
from ..seeding import next_seed
from ..tasks import TaskGenerator
from .decisions import collect_decisions, join
from .policy import build_policy, observation_spec
from .ppo import Rollout

_CACHE: dict = {}  # per worker process: the world and network of the run it serves


class PhysicsPool:
    """The ``physics`` training world: ``n_envs`` asynchronous physics episodes per rollout."""

    def __init__(self, layout: Layout, cfg):
        self.layout, self.cfg = layout, cfg
        self.n_envs, self.n_agvs = cfg.n_envs, cfg.grid.n_agvs
        layout.check_fleet(cfg.grid.n_agvs, "grid.n_agvs")  # what the grid checks, here before any process
        TaskGenerator(layout, cfg.grid.tasks, cfg.grid.n_agvs)  # bad task settings or files fail here
        self.spec = observation_spec(cfg.grid)
        self.rng = np.random.default_rng()
        """Draws each rollout's batch seed (restored by a resumed run, as the grid's is)."""
        self._pool = None
        self._sigterm = None
        if cfg.workers > 1 and cfg.n_envs > 1:
            context = multiprocessing.get_context("spawn")
            self._pool = ProcessPoolExecutor(
                max_workers=min(cfg.workers, cfg.n_envs),
                mp_context=context,
                initializer=die_with_parent,
                initargs=(os.getpid(),),
            )
            self._sigterm = _exit_on_sigterm()

    def collect(
        self, net, window_len: int, rng: np.random.Generator, task_seed: int | None = None
    ) -> Rollout:
        """One episode in each env with the weights of ``net``, sampled moves drawn from ``rng``."""
        seed = next_seed(self.rng) if task_seed is None else None
        draws = next_seed(rng)
        state = {k: v.detach().clone() for k, v in net.state_dict().items()}
        jobs = [
            {
                "layout": self.layout,
                "cfg": self.cfg,
                "state": state,
                "window": window_len,
                "seed": seed,
                "task_seed": task_seed,
                "episode": e,
                "draws": (draws, e),
            }
            for e in range(self.n_envs)
        ]
        if self._pool is None:
            return join([physics_episode(job) for job in jobs])
        return join(list(self._pool.map(physics_episode, jobs)))

    def close(self, wait: bool = True) -> None:
        """Shut the workers down: after their jobs (``wait``), or at once, dropping queued jobs."""
        if self._pool is not None:
            if not wait:  # the jobs under way would hold the interpreter's exit until they end
                for process in list((getattr(self._pool, "_processes", None) or {}).values()):
                    process.terminate()
            self._pool.shutdown(wait=wait, cancel_futures=True)
            self._pool = None
        if self._sigterm is not None:
            signal.signal(signal.SIGTERM, self._sigterm)
            self._sigterm = None


def die_with_parent(parent: int) -> None:
    """Worker initializer: the kernel kills this process when its parent dies, however it dies
    (SIGKILL too), so no worker outlives the run (Linux ``PR_SET_PDEATHSIG``; elsewhere a no-op)."""
    if sys.platform.startswith("linux"):
        import ctypes

        pr_set_pdeathsig = 1
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


def _exit_on_sigterm():
    """Make SIGTERM end the run like Ctrl-C does (unwinding, so the pool is shut down); returns the
    handler it replaced, or None where it replaced nothing (a handler was set, or not the main thread)."""

    def stop(signum, frame):
        raise SystemExit(128 + signum)

    try:
        if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
            return None
        return signal.signal(signal.SIGTERM, stop)
    except ValueError:  # not the main thread
        return None


def physics_episode(job: dict) -> Rollout:
    """Play one training episode in asynchronous physics (top level, so that processes can pickle it)."""
    from ..episode import make_world

    cfg = job["cfg"]
    if _CACHE.get("cfg") != cfg:  # the first job of a run in this process
        torch.set_num_threads(cfg.torch_threads)
        world = make_world("physics", job["layout"], cfg.grid, execution=cfg.execution)
        _CACHE.update(cfg=cfg, world=world, net=build_policy(cfg, world.spec))
    world, net = _CACHE["world"], _CACHE["net"]
    net.load_state_dict(job["state"])
    return collect_decisions(
        world,
        net,
        job["window"],
        np.random.default_rng(job["draws"]),
        task_seed=job["task_seed"],
        seed=job["seed"],
        first_episode=job["episode"],
    )


__all__ = ["PhysicsPool", "physics_episode"]
