"""Training commands: ``train``, ``evaluate``, ``experiment paper``, ``bench train``."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import tyro
from rich.table import Table

from .output import console, print_bench

TRAIN_HELP = """usage: agvsim train [--config FILE.toml] [--resume] [--quiet] [TrainConfig flags]

Train PPO-LSTM (the paper's method) or plain PPO in the grid world. Settings come from the
defaults, then the TOML file given with --config, then the flags (every TrainConfig field,
e.g. --name, --method mlp, --grid.n-agvs 10, --ppo.lr 3e-4; see the list below). The run goes to
runs/<name>/ (config.toml, metrics.csv, progress.json, tb/, checkpoint.pt). --resume continues
runs/<name>/ from its checkpoint, bit for bit as if it had never stopped.
"""


def train(argv: list[str]) -> None:
    """Train the paper's PPO-LSTM (or plain PPO) and write runs/<name>/."""
    from ..rl import TrainConfig, Trainer, load_config

    args = list(argv)
    base, resume, quiet = TrainConfig(), False, False
    if "--config" in args:
        i = args.index("--config")
        if i + 1 >= len(args):
            raise ValueError("--config needs a file")
        base = load_config(args[i + 1])
        del args[i : i + 2]
    for flag in ("--resume", "--quiet"):
        if flag in args:
            args.remove(flag)
            resume, quiet = (True, quiet) if flag == "--resume" else (resume, True)
    if "-h" in args or "--help" in args:
        print(TRAIN_HELP)
    cfg = tyro.cli(TrainConfig, default=base, args=args, prog="agvsim train")
    summary = Trainer(cfg, resume=resume).run(progress=not quiet)
    print_summary(summary)


def print_summary(summary: dict) -> None:
    table = Table(title=f"run {summary['name']}")
    table.add_column("")
    table.add_column("value", justify="right")
    for key, value in summary.items():
        table.add_row(key, f"{value:,.1f}" if isinstance(value, float) else str(value))
    console.print(table)


def evaluate(checkpoint: Path, episodes: int = 10, seed: int = 0, fixed: bool = False) -> None:
    """Evaluate a checkpoint on seeded task sets: greedy and sampled route metrics.

    Args:
        checkpoint: A run's checkpoint.pt.
        episodes: Episodes per mode (greedy, sampled), each a fresh seeded task set.
        seed: Seed of the task sets and of sampling; the same seed gives the same warehouses.
        fixed: Use the run's own fixed task set (its world seed) in every episode.
    """
    from ..rl.evaluate import ROUTE_METRICS, evaluate_policy, load_policy, summarise_runs

    cfg, net = load_policy(checkpoint)
    task_seed = (cfg.seed if cfg.world_seed is None else cfg.world_seed) if fixed else None
    results = evaluate_policy(cfg, net, episodes=episodes, seed=seed, task_seed=task_seed)
    table = Table(
        title=f"{checkpoint}: {cfg.method}, {cfg.grid.n_agvs} AGVs, {episodes} episodes, seed {seed}"
    )
    table.add_column("metric")
    table.add_column("greedy", justify="right")
    table.add_column("sampled", justify="right")
    g, smp = summarise_runs(results["greedy"]), summarise_runs(results["sampled"])
    for key in ROUTE_METRICS:
        table.add_row(key, f"{g[key]:.2f}", f"{smp[key]:.2f}")
    console.print(table)


def experiment_paper(argv: list[str]) -> None:
    """Reproduce the paper: both methods, 5 and 10 AGVs, groups x seeds; figures to renders/."""
    from ..rl.experiment import ExperimentConfig, run_experiment

    cfg = tyro.cli(ExperimentConfig, args=argv, prog="agvsim experiment paper")
    results = run_experiment(cfg)
    console.print(f"{len(results)} runs; figures and tables in {cfg.out_dir}/")
    console.print(Path(cfg.out_dir, "results.md").read_text())


def bench_train(
    fleets: tuple[int, ...] = (5, 10),
    iterations: int = 4,
    n_envs: int = 8,
    method: Literal["lstm", "mlp"] = "lstm",
    threads: int = 1,
    epochs: int | None = None,
    json_out: bool = False,
) -> None:
    """Agent-steps per second of the whole training loop (rollout plus PPO update).

    Args:
        fleets: Fleet sizes to measure.
        iterations: Timed iterations per fleet (after one warm-up), each an episode in every env.
        n_envs: Warehouses per iteration.
        method: lstm (the paper's) or mlp.
        threads: torch threads.
        epochs: PPO epochs per iteration (default: the PPOConfig default).
        json_out: Print JSON instead of a table.
    """
    from ..bench import bench_train as run

    rows = run(fleets, iterations, n_envs, method, threads, epochs)
    columns = {
        "n_agvs": lambda r: str(r["n_agvs"]),
        "agent-steps/s": lambda r: f"{r['agent_steps_per_s']:,.0f}",
        "env-steps/s": lambda r: f"{r['env_steps_per_s']:,.0f}",
        "s/iteration": lambda r: f"{r['s_per_iteration']:.2f}",
    }
    title = f"agvsim bench train ({method}, {n_envs} envs, {rows[0]['epochs']} epochs, {threads} thread(s))"
    print_bench("train", title, rows, columns, json_out)
