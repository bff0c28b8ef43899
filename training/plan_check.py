"""Issue checks for the classical planners: 50-agent plans against the lower bound, planner speed, and
plans for 200 and 400 agents on the 63 x 161 MovingAI-style warehouse.

Run from the repository root after `make install`:
    .venv/bin/python training/plan_check.py [--instances 20] [--time-limit 5] [--kind both] [--skip-speed]
        [--solver lns]
    .venv/bin/python training/plan_check.py --scale [--solvers lacam,lns] [--time-limit 5] [--write-scen DIR]

Part 1 draws seeded 50-agent instances on the paper warehouse, of two kinds: the project's task
model (pick cell, nearest output point, parking cell; `task_instance`) and the one-shot MAPF
benchmark kind (random distinct starts and goals; `random_instance`). Each is solved by a solver
of the registry (`SOLVERS`; default `lns`: prioritised planning or LaCAM for a first plan, then
LNS) within the time limit,
checked by the independent validator, and its sum of costs divided by the lower bound (sum of
single-agent shortest paths). Part 2 times one PIBT step for 200 AGVs on two large generated
warehouses and prioritised planning for 10 AGVs with one task each on the paper warehouse.

`--scale` measures issue 19's table instead: random instances (distinct random starts and goals,
`random_instance`) of 200 and 400 agents on the 63 x 161 warehouse (`mapf_warehouse`), on the
held-out seeds `SCALE_SEEDS` (written down before any result was seen; the solvers were developed
on seeds 0-2), each solver seeded with the instance's seed: solved share (every plan checked by
the independent validator), sum of costs over the lower bound and seconds to the first plan,
against the targets (at most 1.10x with 200 agents and 1.25x with 400, every instance solved,
a first plan within twice LaCAM3's time). `--write-scen DIR` also writes the map and one MovingAI
`.scen` file per seed, so that `agvsim plan` reproduces each row (the command is printed);
`--markdown FILE` writes the table that docs/planners-scale.md includes.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from agvsim.layout import Layout, WarehouseConfig
from agvsim.layout.mapf import mapf_warehouse, warehouse_map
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


SCALE_SEEDS = (1901, 1902, 1903)
"""Held-out seeds of the scale table, fixed before any result was seen (development used 0-2)."""

SCALE_TARGETS = {200: 1.10, 400: 1.25}
"""Issue 19: sum of costs over the lower bound, at most, within 5 s."""

LACAM3 = {200: ((1.04, 1.06), (0.4, 0.7)), 400: ((1.12, 1.23), (1.3, 2.0))}
"""LaCAM3 on the same kind of instances and machine, as issue 19 reports it: ratio range, first-plan seconds."""


def scale(solvers: list[str], time_limit: float, write_scen: Path | None, markdown: Path | None) -> None:
    load = os.getloadavg()[0]
    rows = []
    layout = mapf_warehouse()
    graph = plan_graph(layout)
    if write_scen is not None:
        write_scen.mkdir(parents=True, exist_ok=True)
        (write_scen / f"{layout.name}.map").write_text(warehouse_map())
    for n in SCALE_TARGETS:
        instances = {seed: random_instance(layout, n, np.random.default_rng(seed)) for seed in SCALE_SEEDS}
        for seed, (starts, goals) in instances.items():
            if write_scen is not None:
                (write_scen / f"random-{n}-{seed}.scen").write_text(scen_text(layout, graph, starts, goals))
        for solver in solvers:
            ratios, firsts = [], []
            for seed, (starts, goals) in instances.items():
                bound = lower_bound(layout, starts, goals)  # computes every goal's distance field first
                result = SOLVERS[solver].solve(layout, starts, goals, time_limit=time_limit, seed=seed)
                if not result.solved:
                    print(f"{n} agents, seed {seed}, {solver}: FAILED ({result.reason})", flush=True)
                    continue
                check = assert_valid(layout, starts, result.paths, goals=goals)
                ratio = check.sum_of_costs / bound
                first = result.stats.get("first_seconds", result.seconds)
                ratios.append(ratio)
                firsts.append(first)
                print(
                    f"{n} agents, seed {seed}, {solver}: sum of costs {check.sum_of_costs} / lower bound {bound} = "
                    f"{ratio:.3f}, first plan at {first:.2f} s"
                    + (f" ({result.stats['first_cost'] / bound:.3f})" if "first_cost" in result.stats else "")
                    + f", {result.seconds:.2f} s in all",
                    flush=True,
                )
                if write_scen is not None:
                    print(
                        f"    agvsim plan --solver {solver} --layout {write_scen / (layout.name + '.map')} "
                        f"--scen {write_scen / f'random-{n}-{seed}.scen'} --wall-seconds {time_limit:g} "
                        f"--seed {seed} --json"
                    )
            (lo, hi), (first_lo, first_hi) = LACAM3[n]
            r, f = np.array(ratios), np.array(firsts)
            met = len(r) == len(SCALE_SEEDS) and r.max() <= SCALE_TARGETS[n] and f.max() <= 2 * first_hi
            print(
                f"== {n} agents, {solver}, {time_limit:g} s: solved {len(r)}/{len(SCALE_SEEDS)}"
                + (
                    f", ratio mean {r.mean():.3f} max {r.max():.3f}, first plan mean {f.mean():.2f} s max {f.max():.2f} s"
                    if len(r)
                    else ""
                )
                + f"; target <= {SCALE_TARGETS[n]:.2f}x, first plan <= {2 * first_hi:.1f} s "
                f"(LaCAM3 {lo:.2f}-{hi:.2f}x): {'met' if met else 'NOT met'}\n",
                flush=True,
            )
            rows.append(
                f"| {n} | {solver} | {len(r)}/{len(SCALE_SEEDS)} | "
                + (
                    f"{r.mean():.2f} ({r.max():.2f}) | {f.mean():.2f} ({f.max():.2f}) | "
                    if len(r)
                    else "— | — | "
                )
                + f"{SCALE_TARGETS[n]:.2f}, {2 * first_hi:.1f} s | {lo:.2f}-{hi:.2f}, {first_lo:.1f}-{first_hi:.1f} s | "
                f"{'yes' if met else '**no**'} |"
            )
    if markdown is not None:
        loads = f"{load:.1f} at the start, {os.getloadavg()[0]:.1f} at the end"
        markdown.parent.mkdir(parents=True, exist_ok=True)
        markdown.write_text(
            f"*Regenerate with `python training/plan_check.py --scale --solvers {','.join(solvers)} "
            f"--time-limit {time_limit:g} --markdown {markdown}`: random instances on the 63 x 161 warehouse, "
            f"held-out seeds {', '.join(map(str, SCALE_SEEDS))}, {time_limit:g} s each, on a 2-core machine "
            f"shared with other work (load average {loads}); anytime solvers' ratios and every time depend "
            "on it. Ratio: sum of costs over the lower bound (every plan checked by the independent "
            "validator). LaCAM3: as issue 19 reports it (built from source, same kind of instances).*\n\n"
            "| agents | solver | solved | sum of costs / lower bound, mean (max) | first plan, s, mean (max) "
            "| target: ratio, first plan | LaCAM3: ratio, first plan | target met |\n"
            "|---|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n"
        )


def scen_text(layout: Layout, graph, starts: list[int], goals: list[list[int]]) -> str:
    """A MovingAI ``.scen`` file of single-goal agents (x = column, y = row; bucket 0)."""
    w, h = layout.width, layout.height
    lines = ["version 1"]
    for s, (g,) in zip(starts, goals, strict=True):
        lines.append(
            f"0\t{layout.name}.map\t{w}\t{h}\t{s % w}\t{s // w}\t{g % w}\t{g // w}\t{graph.dist(g)[s]}"
        )
    return "\n".join(lines) + "\n"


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
    parser.add_argument("--scale", action="store_true", help="measure the 200/400-agent table instead")
    parser.add_argument("--solvers", default="lacam,lns", help="comma-separated solvers of the scale table")
    parser.add_argument("--write-scen", type=Path, help="folder for the scale table's map and .scen files")
    parser.add_argument(
        "--markdown", type=Path, help="write the scale table here (renders/planners-scale/scale.md)"
    )
    args = parser.parse_args()
    if args.scale:
        names = args.solvers.split(",")
        unknown = [name for name in names if name not in SOLVERS]
        if unknown:
            parser.error(f"--solvers: unknown solver {unknown[0]!r}; expected some of {', '.join(SOLVERS)}")
        scale(names, args.time_limit, args.write_scen, args.markdown)
        return
    if not args.skip_speed:
        speed()
    kinds = ["task", "random"] if args.kind == "both" else [args.kind]
    quality(Layout.preset("paper"), args.instances, args.time_limit, kinds, args.solver)


if __name__ == "__main__":
    main()
