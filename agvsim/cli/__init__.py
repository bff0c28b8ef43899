"""The ``agvsim`` command line: ``agvsim GROUP COMMAND [flags]`` or ``agvsim COMMAND [flags]``.

Each command is a plain function whose typed, documented arguments ``tyro`` turns into flags;
they live in :mod:`~agvsim.cli.world` (layouts, rollouts, world benchmarks),
:mod:`~agvsim.cli.learning` (training) and :mod:`~agvsim.cli.video` (rendering); this module
only dispatches. Errors users can fix (bad layouts, files, settings)
are printed as one line naming the problem, with exit status 2, never as a traceback.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

import tyro

from ..layout import LayoutError
from ..render.egl import RenderUnavailable
from ..tasks import TaskError
from .learning import bench_train, evaluate, experiment_paper, train
from .video import bench_render, render
from .world import bench_grid, bench_physics, layout_save, layout_show, rollout

COMMANDS: dict[str, dict[str, Callable] | Callable] = {
    "layout": {"show": layout_show, "save": layout_save},
    "train": train,
    "evaluate": evaluate,
    "experiment": {"paper": experiment_paper},
    "rollout": rollout,
    "render": render,
    "bench": {"grid": bench_grid, "train": bench_train, "physics": bench_physics, "render": bench_render},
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


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    entry = COMMANDS.get(argv[0])
    prog = f"agvsim {argv[0]}"
    rest = argv[1:]
    if isinstance(entry, dict):
        if not rest or rest[0] not in entry:
            print(_usage(), file=sys.stderr)
            return 2
        prog, entry, rest = f"{prog} {rest[0]}", entry[rest[0]], rest[1:]
    if entry is None:
        print(f"agvsim: unknown command '{argv[0]}'\n\n{_usage()}", file=sys.stderr)
        return 2
    try:
        if entry in RAW_ARGS:
            entry(rest)
        else:
            tyro.cli(entry, args=rest, prog=prog)
    # CheckpointError is a ValueError; RenderUnavailable names the system packages to install.
    except (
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


if __name__ == "__main__":
    raise SystemExit(main())
