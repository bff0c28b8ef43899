"""Commands about the classical planners: ``plan``, ``best``, ``compare`` and ``bench plan``."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from ..atomic import check_writable
from ..metrics import format_metric
from .args import N_AGVS, UsageError, positive
from .output import console, print_bench, print_json, print_pairs, table


def plan(
    solver: str,
    layout: str,
    scen: Path,
    agents: int | None = None,
    wall_seconds: float = 10.0,
    seed: int = 0,
    json: bool = False,
    out: Path | None = None,
) -> None:
    """Solve one MovingAI instance with a one-shot solver: solved, sum of costs, lower bound, makespan, time.

    Also the sum of costs over the lower bound (``ratio``) and, for anytime solvers (lacam, lns),
    when the first plan was there (``first_seconds``; for the others the plan's own time).

    The instance is the first --agents agents of a .scen file (start and goal of each) on the layout
    it was made for (a MovingAI .map file, a layout file or a preset of the same size). The plan is
    checked by the independent plan checker. With --out the plan is written, one line per agent in
    scenario order: its path as x,y pairs (column, row) separated by spaces, one per time step, the
    waits at its goal left out.

    Args:
        solver: One-shot solver: prioritised, pbs, pibt, lacam, lns or cbs.
        layout: Layout of the instance: a MovingAI .map file, a layout file or a preset.
        scen: MovingAI .scen file with the agents' starts and goals.
        agents: Agents to plan (the first of the file); all of them when not given.
        wall_seconds: Time limit of the solver (wall-clock seconds).
        seed: Seed of the solver's random choices (priority orders, tie-breaking).
        json: Print JSON instead of a table.
        out: File to write the plan to (one line per agent); nothing is written when unsolved.
    """
    from ..atomic import check_writable, write_text_atomic
    from ..layout import resolve_layout
    from ..planners import load_scen, lower_bound, validate_plan
    from ..planners.solvers import solver as find_solver

    positive(agents=agents, wall_seconds=wall_seconds)
    if seed < 0:
        raise UsageError(f"--seed must be >= 0, got {seed}")
    entry = find_solver(solver)
    if out is not None:
        check_writable(out, "--out")
    lay = resolve_layout(layout)
    starts, goals = load_scen(scen).cells(lay, agents)
    bound = lower_bound(lay, starts, goals)
    result = entry.solve(lay, starts, goals, time_limit=wall_seconds, seed=seed)
    valid = validate_plan(lay, starts, result.paths, goals=goals).ok if result.solved else None
    if out is not None and result.solved:
        width = lay.width
        lines = (" ".join(f"{c % width},{c // width}" for c in path) for path in result.paths)
        write_text_atomic(out, "".join(line + "\n" for line in lines))
    report = {
        "solver": entry.name,
        "layout": lay.name,
        "scen": str(scen),
        "agents": len(starts),
        "seed": seed,
        "solved": result.solved,
        "valid": valid,
        "sum_of_costs": result.sum_of_costs if result.solved else None,
        "lower_bound": bound,
        "ratio": round(result.sum_of_costs / bound, 4) if result.solved and bound else None,
        "makespan": result.makespan if result.solved else None,
        "seconds": result.seconds,
        "first_seconds": result.stats.get("first_seconds", result.seconds) if result.solved else None,
        "reason": result.reason,
        "out": str(out) if out is not None and result.solved else None,
    }
    if json:
        print_json({**report, "stats": result.stats})
        return
    title = f"{entry.name}: {len(starts)} agents of {scen} on {lay.name}"
    print_pairs(
        title, {k: "-" if v is None else v for k, v in report.items() if k not in ("solver", "scen")}, False
    )


def best(
    layout: str = "paper",
    n_agvs: int = N_AGVS,
    world_seed: int = 0,
    max_steps: int = 50,
    wall_seconds: float = 30.0,
    json: bool = False,
) -> None:
    """Best known sum of rewards on one fixed task set, over every planner and shortest-path.

    The task set is episode 0 of --world-seed, the one `agvsim train --world-seed S` trains on with
    fixed_tasks. Each actor plays seeded episodes on it for its share of --wall-seconds.

    Args:
        layout: Preset name or layout file.
        n_agvs: AGVs in the warehouse.
        world_seed: Seed of the task set (start cells, tasks, assignment).
        max_steps: Steps per episode (the paper: 50).
        wall_seconds: Wall-clock time of the whole search, shared by the actors.
        json: Print JSON instead of a table.
    """
    from ..grid import GridConfig
    from ..layout import resolve_layout
    from ..planners.best import search_best

    positive(n_agvs=n_agvs, max_steps=max_steps, wall_seconds=wall_seconds)
    if world_seed < 0:
        raise ValueError(f"--world-seed must be >= 0, got {world_seed}")
    lay = resolve_layout(layout)
    found = search_best(lay, GridConfig(n_agvs=n_agvs, max_steps=max_steps), world_seed, wall_seconds)
    if json:
        about = {"layout": lay.name, "n_agvs": n_agvs, "world_seed": world_seed, "max_steps": max_steps}
        print_json({**about, **vars(found)})
        return
    rows = [
        (name, format_metric("reward", score), str(found.episodes[name]))
        for name, score in sorted(found.by_actor.items(), key=lambda kv: -kv[1])
    ]
    title = (
        f"best known score {format_metric('reward', found.score)} ({found.actor}, runner seed {found.seed}, "
        f"episode {found.episode}): {n_agvs} AGVs, layout {lay.name}, world seed {world_seed}"
    )
    console.print(table(title, ("actor", "best sum of rewards", "episodes"), rows))


def compare(
    layout: tuple[str, ...] = ("paper", "warehouse-10x10"),
    n_agvs: tuple[int, ...] = (5, 10, 50),
    policy: tuple[str, ...] = ("shortest-path", "pibt", "prioritised", "cbs"),
    checkpoint: tuple[Path, ...] = (),
    episodes: int = 5,
    max_steps: int = 300,
    lifelong_steps: int = 2000,
    sweep_layout: str = "warehouse-10x10",
    sweep_n_agvs: tuple[int, ...] = (10, 25, 50, 100, 150, 200),
    sweep_steps: int = 1000,
    seed: int = 0,
    finished: Literal["park", "yield"] = "park",
    out: Path = Path("renders/compare"),
    quiet: bool = False,
    json: bool = False,
) -> None:
    """Compare trained checkpoints with the planners; writes results.csv, results.md and figures.

    Episode mode (one task per AGV) and lifelong mode on every layout and fleet size, then lifelong
    throughput against fleet size on a large warehouse. The defaults take about two minutes on 2 cores.

    Args:
        layout: Layouts to compare on: warehouse-10x10 (a generated 31x41 warehouse), presets, files.
        n_agvs: Fleet sizes.
        policy: Planner actors (cbs runs for up to 10 AGVs only).
        checkpoint: Trained policies (runs/NAME/checkpoint.pt); each runs on its own layout and fleet.
        episodes: Seeded episode-mode episodes per case.
        max_steps: Steps per episode-mode episode.
        lifelong_steps: Steps of the lifelong episode of each case.
        sweep_layout: Layout of the throughput figure.
        sweep_n_agvs: Fleet sizes of the throughput figure (lifelong); none to skip.
        sweep_steps: Steps per fleet size of the throughput figure.
        seed: Seed of the episodes.
        finished: Episode mode: finished AGVs park for good (the paper) or yield (make way when a
            working AGV needs their cell; GridConfig.finished).
        out: Folder to write.
        quiet: No progress lines.
        json: Print the results as JSON instead of the paths written.
    """
    from ..compare import CompareConfig, run_compare, write_compare
    from ..progress import log

    positive(n_agvs=n_agvs, episodes=episodes, max_steps=max_steps, lifelong_steps=lifelong_steps)
    positive(sweep_steps=sweep_steps)
    if sweep_n_agvs:
        positive(sweep_n_agvs=sweep_n_agvs)
    if not policy and not checkpoint:
        raise UsageError("--policy needs at least one actor name (or give --checkpoint): nothing to compare")
    check_writable(out, "--out", folder=True)
    cfg = CompareConfig(
        layouts=layout,
        fleets=n_agvs,
        planners=policy,
        checkpoints=tuple(str(c) for c in checkpoint),
        episodes=episodes,
        max_steps=max_steps,
        lifelong_steps=lifelong_steps,
        sweep_layout=sweep_layout,
        sweep_fleets=sweep_n_agvs,
        sweep_planners=tuple(p for p in policy if p != "cbs"),
        sweep_steps=sweep_steps,
        seed=seed,
        finished=finished,
    )
    cases, sweep = run_compare(cfg, log=None if quiet else log)
    paths = write_compare(cfg, cases, sweep, out)
    if json:
        rows = lambda cs: [{"layout": c.layout, "n_agvs": c.n_agvs, "actor": c.actor, **c.values} for c in cs]  # noqa: E731
        print_json({"cases": rows(cases), "sweep": rows(sweep), "files": [str(p) for p in paths]})
        return
    for path in paths:
        print(f"wrote {path}")


def bench_plan(wall_seconds: float = 2.0, seed: int = 0, json: bool = False) -> None:
    """Planning speed: a PIBT step for 200 AGVs, prioritised planning per AGV-task, the actors.

    Args:
        wall_seconds: Measuring (wall-clock) time per case.
        seed: Seed of the instances.
        json: Print JSON (with the machine) instead of a table.
    """
    from ..bench import bench_policy_step  # torch, only here
    from ..planners.bench import bench_plan as run

    positive(wall_seconds=wall_seconds)
    rows = [*run(wall_seconds, seed), *bench_policy_step(wall_seconds, seed)]
    columns = {
        "case": lambda r: r["case"],
        "layout": lambda r: r["layout"],
        "agents": lambda r: str(r["n_agents"]),
        "mean": lambda r: f"{r['ms_mean']:.3f}",
        "median": lambda r: f"{r['ms_median']:.3f}",
        "p99": lambda r: f"{r['ms_p99']:.3f}",
        "ms per": lambda r: r["unit"],
    }
    print_bench("plan", "agvsim bench plan (planning speed, wall-clock)", rows, columns, json)
