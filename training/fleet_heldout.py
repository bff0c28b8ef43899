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
import dataclasses
import json
import time

from agvsim.actors import make_actor
from agvsim.execution.shield import with_shield
from agvsim.layout.family import resolve_layout
from agvsim.metrics import nan_mean
from agvsim.reward import RewardConfig
from agvsim.rl.evaluate import evaluate_actor, evaluate_policy
from agvsim.runspec import resolve_run

SEED = 777
"""Seed of the held-out task sets, fixed before any figure was looked at."""
HELDOUT = "family:heldout:7"
"""The held-out family's warehouse (34 x 42 cells), fixed before looking."""
ACTORS = ("learned", "learned+shield", "pibt", "shortest-path")


def _runs(checkpoint: str, actor: str, layout: str, n_agvs: int, steps: int, lifelong: bool, episodes: int):
    """Greedy metrics of ``episodes`` episodes of one actor on one case."""
    spec = resolve_run(checkpoint=checkpoint, layout=layout, n_agvs=n_agvs, max_steps=steps)
    # every actor is scored with the paper's reward (sign of straight-line progress), whatever shaping trained it
    grid = dataclasses.replace(spec.config, lifelong=lifelong, progress="euclidean", reward=RewardConfig())
    lay = resolve_layout(layout)
    if actor.startswith("learned"):
        cfg = dataclasses.replace(spec.actor.cfg, grid=grid)
        wrap = (lambda act: with_shield(act, "pibt", "grid")) if actor.endswith("shield") else None
        runs = evaluate_policy(cfg, spec.actor.net, episodes, SEED, layout=lay, modes=("greedy",), wrap=wrap)
        return runs["greedy"]
    return evaluate_actor(make_actor(actor, lay, grid), lay, grid, episodes, SEED)


def _row(runs, n_agvs: int, steps: int) -> dict[str, float]:
    def mean(key):
        return float(nan_mean([run[key] for run in runs]))

    refused = mean("conflicts") + mean("obstacle_hits")
    return {
        "tasks": mean("tasks_done"),
        "tasks_per_1000": mean("tasks_done") * 1000 / steps,
        "reward": mean("reward"),
        "success": mean("success"),
        "refused_per_agv_step": refused / (n_agvs * steps),
    }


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
            row = _row(_runs(args.checkpoint, actor, layout, n, steps, lifelong, episodes), n, steps)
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


if __name__ == "__main__":
    main()
