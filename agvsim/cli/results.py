"""``agvsim results``: rerun every headline figure and table the docs quote, from fixed seeds."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from .output import print_json

Part = Literal["learned", "planners", "validation", "training", "compare"]


def results(
    only: tuple[Part, ...] = (),
    quick: bool = False,
    out: Path | None = None,
    quiet: bool = False,
    json: bool = False,
) -> None:
    """Regenerate the headline results under renders/: results/*.md, validate/ and compare/.

    Parts: learned (shipped checkpoints against PIBT and shortest-path), planners (every one-shot
    solver on seeded instances), validation (the fidelity ladder of the shipped generalists and
    shortest-path), training (the 60 runs of experiment paper, reformatted from
    renders/paper/results.csv, not retrained) and compare (agvsim compare with every shipped
    checkpoint). Seeds are fixed; each file's first line is the command that regenerates it. The
    full run takes about an hour on 2 cores (the validation ladders most of it).

    Args:
        only: Parts to run (default: all): learned planners validation training compare.
        quick: Every part reduced to seconds, to test the command (not the headline figures);
            written to runs/results-quick unless --out is given.
        out: Folder to write into (default: renders, or runs/results-quick with --quick).
        quiet: No progress lines.
        json: Print the files written as JSON instead of one line each.
    """
    from ..atomic import check_writable
    from ..progress import log
    from ..results import PARTS, run_results

    out = out if out is not None else Path("runs/results-quick" if quick else "renders")
    check_writable(out, "--out", folder=True)
    parts = tuple(only) or PARTS
    paths = run_results(parts, quick, out, log=(lambda line: None) if quiet else log)
    if json:
        print_json({"parts": list(parts), "quick": quick, "files": [str(p) for p in paths]})
        return
    for path in paths:
        print(f"wrote {path}")
