"""Run independent jobs (training runs) side by side: local processes, or a Ray cluster.

An executor maps a top-level function over a list of arguments and returns the results in
order. ``local`` uses a process pool on this machine; ``ray`` (``pip install agvsim[ray]``)
submits each job as a Ray task, to a running cluster with ``address`` or to a local Ray
started on the spot, so a user with a cluster spreads an experiment over many machines.
"""

from __future__ import annotations

import multiprocessing
import socket
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Protocol


class Executor(Protocol):
    def map(self, fn: Callable[[Any], Any], jobs: Sequence[Any]) -> list[Any]: ...


class LocalExecutor:
    """A pool of ``workers`` processes (spawned, so no state leaks from the parent)."""

    def __init__(self, workers: int = 2):
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = workers

    def map(self, fn, jobs):
        if self.workers == 1 or len(jobs) <= 1:
            return [fn(job) for job in jobs]
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(self.workers, len(jobs)), mp_context=context) as pool:
            return list(pool.map(fn, jobs))


class RayExecutor:
    """One Ray task per job, each asking for ``cpus_per_job`` CPUs."""

    def __init__(self, address: str | None = None, cpus_per_job: float = 1.0, num_cpus: int | None = None):
        try:
            import ray
        except ImportError:
            raise RuntimeError("the ray executor needs Ray: pip install 'agvsim[ray]'") from None
        self.ray = ray
        self.cpus_per_job = cpus_per_job
        self._started = False
        if not ray.is_initialized():
            kwargs = {"address": address} if address else {"num_cpus": num_cpus}
            ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
            self._started = True

    def map(self, fn, jobs):
        remote = self.ray.remote(num_cpus=self.cpus_per_job)(fn)
        return self.ray.get([remote.remote(job) for job in jobs])

    def shutdown(self) -> None:
        if self._started:
            self.ray.shutdown()


def ray_answers(address: str, flag: str = "ray_address", timeout: float = 3.0) -> None:
    """Refuse, in one ValueError line naming ``flag``, a Ray ``address`` (``host:port`` or
    ``ray://host:port``) where nothing accepts a connection within ``timeout`` seconds: ``ray.init``
    would wait far longer and fail with pages of log. ``auto`` (Ray finds its cluster) is left to Ray."""
    if address == "auto":
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"{flag} {address!r}: expected host:port, ray://host:port or auto")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as err:
        reason = err.strerror or str(err) or type(err).__name__
        raise ValueError(f"{flag} {address}: no Ray cluster answers there ({reason})") from None


def make_executor(kind: str, workers: int = 2, ray_address: str | None = None) -> Executor:
    if kind == "local":
        return LocalExecutor(workers)
    if kind == "ray":
        return RayExecutor(ray_address, num_cpus=None if ray_address else workers)
    raise ValueError(f"unknown executor '{kind}' (local or ray)")
