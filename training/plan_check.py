"""Issue checks for the classical planners: 50-agent plans against the lower bound, and planner speed.

Run from the repository root after `make install`:
    .venv/bin/python training/plan_check.py [--instances 20] [--time-limit 5] [--kind both] [--skip-speed]
        [--solver lns]

Part 1 draws seeded 50-agent instances on the paper warehouse, of two kinds: the project's task
model (pick cell, nearest output point, parking cell; `task_instance`) and the one-shot MAPF
benchmark kind (random distinct starts and goals; `random_instance`). Each is solved by a solver
of the registry (`SOLVERS`; default `lns`: prioritised planning or LaCAM for a first plan, then
LNS) within the time limit,
checked by the independent validator, and its sum of costs divided by the lower bound (sum of
single-agent shortest paths). Part 2 times one PIBT step for 200 AGVs on two large generated
warehouses and prioritised planning for 10 AGVs with one task each on the paper warehouse.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from agvsim.layout import Layout, WarehouseConfig
from agvsim.planners import (
    PIBT,
    SOLVERS,
    assert_valid,
    lower_bound,
    plan_graph,
    random_instance,
    task_instance,
)


def quality(
    layout: Layout, n_instances: int, time_limit: float, kinds: list[str], solver: str = "lns"
) -> None:
    draws = {"task": task_instance, "random": random_instance}
    solve = SOLVERS[solver].solve
    for kind, draw in ((k, draws[k]) for k in kinds):
        ratios, failures, firsts = [], 0, []
        for seed in range(n_instances):
            starts, goals = draw(layout, 50, np.random.default_rng(seed))
            bound = lower_bound(layout, starts, goals)
            result = solve(layout, starts, goals, time_limit=time_limit, seed=seed)
            if not result.solved:
                failures += 1
                print(f"{kind} seed {seed}: FAILED ({result.reason})", flush=True)
                continue
            check = assert_valid(layout, starts, result.paths, goals=goals)
            ratio = check.sum_of_costs / bound
            ratios.append(ratio)
            about = f"makespan {check.makespan}"
            if "first_cost" in result.stats:  # lns: the first plan it improved on
                first = result.stats["first_cost"] / bound
                firsts.append(first)
                about = f"first plan {result.stats['first']} {first:.2f}, {about}, "
                about += f"{result.stats['iterations']} LNS iterations"
            print(
                f"{kind} seed {seed:2d}: sum of costs {check.sum_of_costs} / lower bound {bound} = {ratio:.3f} "
                f"({about})",
                flush=True,
            )
        r = np.array(ratios)
        print(
            f"== {kind}: solved {len(r)}/{n_instances}, ratio mean {r.mean():.3f} median {np.median(r):.3f} "
            f"max {r.max():.3f}, at most 1.3x: {(r <= 1.3).sum()}/{n_instances}"
            + (f"; first plans mean {np.mean(firsts):.2f}" if firsts else "")
            + "\n",
            flush=True,
        )


def speed() -> None:
    for config, warm in (
        (
            WarehouseConfig(name="large", group_rows=12, group_cols=16),
            False,
        ),  # cold first: fields stay cached
        (WarehouseConfig(name="large", group_rows=12, group_cols=16), True),
        (WarehouseConfig(name="larger", group_rows=20, group_cols=40), False),
    ):
        big = Layout.from_config(config)
        graph = plan_graph(big)
        if warm:  # every goal's distance field cached: time the PIBT step alone
            for cell in big.free_cells:
                graph.dist(int(cell))
        starts, goals = random_instance(big, 200, np.random.default_rng(0))
        rng = np.random.default_rng(1)
        fleet = PIBT(big, 200, rng=0)
        cells, targets = list(starts), [g[0] for g in goals]
        cells = fleet.step(cells, targets)  # the first step computes 200 fields; not timed
        times = []
        for _ in range(1000):  # lifelong: a new random goal on arrival
            t0 = time.perf_counter()
            cells = fleet.step(cells, targets)
            times.append(time.perf_counter() - t0)
            for i, c in enumerate(cells):
                if c == targets[i]:
                    targets[i] = int(rng.choice(big.free_cells))
        ms = np.array(times) * 1e3
        fields = "all distance fields cached" if warm else "new goals' distance fields computed in the step"
        print(
            f"PIBT, 200 AGVs, {big.height}x{big.width} warehouse ({len(big.free_cells)} free cells), 1000 "
            f"lifelong steps, {fields}: mean {ms.mean():.2f} ms, median {np.median(ms):.2f} ms, "
            f"p99 {np.percentile(ms, 99):.2f} ms per step",
            flush=True,
        )
    paper = Layout.preset("paper")
    per_task = []
    prioritised = SOLVERS["prioritised"].solve
    for seed in range(50):
        starts, goals = task_instance(paper, 10, np.random.default_rng(seed))
        result = prioritised(paper, starts, goals, time_limit=5.0, seed=0)
        if result.solved:
            per_task.append(result.seconds / 10)
    ms = np.array(per_task) * 1e3
    print(
        f"Prioritised planning, 10 AGVs x 1 task (pick, output, park) on the paper warehouse, "
        f"{len(ms)}/50 solved: mean {ms.mean():.3f} ms, median {np.median(ms):.3f} ms per AGV-task"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=20)
    parser.add_argument("--time-limit", type=float, default=5.0)
    parser.add_argument("--skip-speed", action="store_true")
    parser.add_argument("--kind", choices=("task", "random", "both"), default="both")
    parser.add_argument("--solver", choices=tuple(SOLVERS), default="lns")
    args = parser.parse_args()
    if not args.skip_speed:
        speed()
    kinds = ["task", "random"] if args.kind == "both" else [args.kind]
    quality(Layout.preset("paper"), args.instances, args.time_limit, kinds, args.solver)


if __name__ == "__main__":
    main()
