"""The ``agvsim`` command line: ``agvsim GROUP COMMAND [flags]`` or ``agvsim COMMAND [flags]``.

Each command is a plain function whose typed, documented arguments tyro turns into flags; they
live in ``world`` (layouts, rollouts, world benchmarks), ``learning`` (training) and ``video``
(rendering); ``args`` parses them and ``output`` prints results. This module only dispatches.
Errors users can fix (bad flags and values, layouts, files, settings) are printed as one line
naming the problem, with exit status 2, never as a traceback; a closed pipe (``agvsim ... |
head``) ends the command quietly, and Ctrl-C with one line.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

from ..layout import LayoutError
from ..render.egl import RenderUnavailable
from ..tasks import TaskError
from .args import HelpShown, UsageError, check_seed, parse
from .learning import bench_train, evaluate, experiment_paper, train
from .lorr import lorr_run
from .planning import bench_plan, best, compare, plan
from .results import results
from .signals import Terminated, terminate_as_interrupt
from .validation import calibrate, validate
from .video import bench_render, render
from .world import bench_grid, bench_physics, layout_save, layout_show, rollout

COMMANDS: dict[str, dict[str, Callable] | Callable] = {
    "layout": {"show": layout_show, "save": layout_save},
    "train": train,
    "evaluate": evaluate,
    "experiment": {"paper": experiment_paper},
    "rollout": rollout,
    "render": render,
    "plan": plan,
    "best": best,
    "compare": compare,
    "validate": validate,
    "calibrate": calibrate,
    "results": results,
    "lorr": {"run": lorr_run},
    "bench": {
        "grid": bench_grid,
        "train": bench_train,
        "physics": bench_physics,
        "render": bench_render,
        "plan": bench_plan,
    },
}
RAW_ARGS = {train, experiment_paper}
"""Commands that parse their own flags (a config file first, then tyro over a dataclass)."""


def _usage() -> str:
    lines = ["usage: agvsim COMMAND [flags]   (agvsim COMMAND --help for its flags)", "", "commands:"]
    for name, entry in COMMANDS.items():
        if callable(entry):
            lines.append(f"  {name:<16} {entry.__doc__.splitlines()[0]}")
        else:
            for sub, fn in entry.items():
                lines.append(f"  {name + ' ' + sub:<16} {fn.__doc__.splitlines()[0]}")
    return "\n".join(lines)


def _dispatch(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    entry = COMMANDS.get(argv[0])
    prog = f"agvsim {argv[0]}"
    rest = argv[1:]
    if isinstance(entry, dict):
        if not rest or rest[0] not in entry:
            said = f"unknown subcommand '{rest[0]}'" if rest else "missing subcommand"
            print(f"agvsim {argv[0]}: {said} (one of: {', '.join(entry)})\n\n{_usage()}", file=sys.stderr)
            return 2
        prog, entry, rest = f"{prog} {rest[0]}", entry[rest[0]], rest[1:]
    if entry is None:
        print(f"agvsim: unknown command '{argv[0]}'\n\n{_usage()}", file=sys.stderr)
        return 2
    try:
        if entry in RAW_ARGS:
            entry(rest)
        else:
            flags = parse(entry, rest, prog)
            check_seed(flags)
            entry(**flags)
    except HelpShown:
        return 0
    # UsageError and CheckpointError are ValueErrors; RenderUnavailable names the system packages to install.
    except (
        UsageError,
        LayoutError,
        TaskError,
        ValueError,
        FileNotFoundError,
        RenderUnavailable,
        FloatingPointError,
    ) as err:
        print(f"agvsim: error: {err}", file=sys.stderr)
        return 2
    return 0


def _silence_stdout() -> None:
    """Point stdout at /dev/null: the reader has gone, and Python's final flush must not complain."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout is no file (a test's capture): nothing to silence
        pass


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns its exit status (0 done, 1 output pipe closed, 2 usage error, 130
    Ctrl-C, 128 + the signal for SIGTERM or SIGHUP, which clean up as Ctrl-C does)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        with terminate_as_interrupt():
            status = _dispatch(argv)
            sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's last flush
        return status
    except BrokenPipeError:  # agvsim ... | head: the reader has what it wanted
        _silence_stdout()
        return 1
    except Terminated as stop:
        print(f"agvsim: terminated ({stop})", file=sys.stderr)
        return 128 + stop.signum
    except KeyboardInterrupt:
        print("agvsim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
