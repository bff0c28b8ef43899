"""Termination signals end a command the way Ctrl-C does, so its clean-up runs.

Python turns SIGINT into :class:`KeyboardInterrupt`, which unwinds the stack: every ``with`` and
``finally`` runs, so a video writer drops its temp file and a trainer saves its checkpoint. A
SIGTERM (``kill``, a job scheduler, ``timeout``) or SIGHUP (a closed terminal) would instead end
the process on the spot and leave ``.x.mp4.XXXX.tmp.mp4`` files behind. :func:`terminate_as_interrupt`
makes them raise :class:`Terminated`, a ``KeyboardInterrupt``, so one clean-up path serves all
three. Worker processes forked while it is in force get the signal's default back on their first
signal: a pool that terminates its workers still stops them at once.
"""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Iterator

SIGNALS = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))
"""The catchable signals that end a command besides SIGINT (SIGKILL cannot be caught)."""


class Terminated(KeyboardInterrupt):
    """A termination signal arrived; unwinds like Ctrl-C. ``signum`` is the signal."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """While inside, :data:`SIGNALS` raise :class:`Terminated` in this process (main thread only)."""
    owner = os.getpid()

    def handler(signum, frame):
        if os.getpid() != owner:  # a forked child: die of the signal as it would have
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        raise Terminated(signum)

    try:
        previous = {s: signal.signal(s, handler) for s in SIGNALS}
    except ValueError:  # not the main thread (a test runner's worker): leave signals alone
        yield
        return
    try:
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old)
