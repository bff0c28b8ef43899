"""Held-out figures of the fleet-scale policy beside PIBT and shortest-path (README "Fleet-scale policy").

Lifelong throughput (tasks per 1000 steps) and refused moves per AGV-step on ``warehouse-10x10``
and a ``heldout``-family warehouse at several fleet sizes, and episode mode on ``paper``: the
checkpoint greedy without and with ``--shield pibt``, PIBT and shortest-path, on task sets of a
seed fixed before looking (777; training and ``--keep best`` use other seeds). A lifelong
checkpoint is moved to episode mode here, every actor is scored with the paper's reward, which the CLI's flags cannot do (``--lifelong`` only
turns it on)::

    .venv/bin/python training/fleet_heldout.py assets/checkpoints/fleet-local-lstm.pt --part lifelong
    .venv/bin/python training/fleet_heldout.py assets/checkpoints/fleet-local-lstm.pt --part episode

Each prints one Markdown table and writes it as JSON beside ``--out`` (if given).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from agvsim.results import ACTORS, HELDOUT, SEED, actor_runs, summary_row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--part", choices=("lifelong", "episode"), required=True)
    parser.add_argument("--n-agvs", type=int, nargs="+", default=None)
    parser.add_argument("--layouts", nargs="+", default=["warehouse-10x10", HELDOUT])
    parser.add_argument("--steps", type=int, default=500, help="lifelong steps per episode")
    parser.add_argument("--episodes", type=int, default=None)
    parser.add_argument("--actors", nargs="+", choices=ACTORS, default=list(ACTORS))
    parser.add_argument("--out", default=None, help="JSON file to write")
    parser.add_argument("--md", default=None, help="Markdown table (with the shares of PIBT) to write")
    args = parser.parse_args()
    if args.part == "lifelong":
        cases = [
            (lay, n, args.steps, True) for lay in args.layouts for n in (args.n_agvs or [10, 50, 100, 200])
        ]
        episodes = args.episodes or 2
    else:
        cases = [("paper", n, 50, False) for n in (args.n_agvs or [5, 10])]
        episodes = args.episodes or 100
    table = []
    print(
        "| layout | AGVs | actor | tasks per 1000 steps | tasks | reward | success | refused per AGV-step | s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for layout, n, steps, lifelong in cases:
        for actor in args.actors:
            start = time.perf_counter()
            runs = actor_runs(args.checkpoint, actor, episodes, SEED, layout, n, steps, lifelong)
            row = summary_row(runs, n, steps)
            row |= {"layout": layout, "n_agvs": n, "actor": actor, "steps": steps, "episodes": episodes}
            row["wall_s"] = time.perf_counter() - start
            table.append(row)
            print(
                f"| {layout} | {n} | {actor} | {row['tasks_per_1000']:.1f} | {row['tasks']:.2f} | {row['reward']:.0f}"
                f" | {row['success']:.2f} | {row['refused_per_agv_step']:.4f} | {row['wall_s']:.0f} |",
                flush=True,
            )
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(table, fh, indent=1)
    if args.md:
        with open(args.md, "w", encoding="utf-8") as fh:
            fh.write(share_markdown(table, args.part, " ".join(sys.argv[1:]), episodes))


def share_markdown(table: list[dict], part: str, argv: str, episodes: int) -> str:
    """The rows of ``table`` with each actor's share of PIBT's figure in its case."""
    pibt = {(r["layout"], r["n_agvs"]): r for r in table if r["actor"] == "pibt"}

    def share(row, key):
        base = pibt.get((row["layout"], row["n_agvs"]), {}).get(key)
        return f"{100 * row[key] / base:.0f} %" if base else "—"

    what = "lifelong episodes of 500 steps" if part == "lifelong" else "task sets (50 steps, one task per AGV)"
    lines = [
        f"*Figures of `.venv/bin/python training/fleet_heldout.py {argv}`: {episodes} {what} of seed "
        f"{SEED}, fixed before any figure was looked at; greedy; `learned+shield` behind the PIBT "
        "shield at the checkpoint's own patience; every actor scored with the paper's reward.*",
        "",
    ]
    if part == "lifelong":
        lines += ["| layout | AGVs | actor | tasks per 1000 steps | of PIBT | refused per AGV-step |"]
        lines += ["|---|---|---|---|---|---|"]
        lines += [
            f"| `{r['layout']}` | {r['n_agvs']} | {r['actor']} | {r['tasks_per_1000']:.0f} | "
            f"{share(r, 'tasks_per_1000')} | {r['refused_per_agv_step']:.4f} |"
            for r in table
        ]
    else:
        lines += [
            "| AGVs | actor | tasks done | of PIBT | sum of rewards | of PIBT | success | refused per AGV-step |"
        ]
        lines += ["|---|---|---|---|---|---|---|---|"]
        lines += [
            f"| {r['n_agvs']} | {r['actor']} | {r['tasks']:.2f} | {share(r, 'tasks')} | {r['reward']:.0f} | "
            f"{share(r, 'reward')} | {r['success']:.2f} | {r['refused_per_agv_step']:.4f} |"
            for r in table
        ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
