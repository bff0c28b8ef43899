"""The ``agvsim`` command line: ``agvsim GROUP COMMAND [flags]`` or ``agvsim COMMAND [flags]``.

Each command is a plain function whose typed, documented arguments ``tyro`` turns into flags;
this module only dispatches and prints. Errors users can fix (bad layouts, files, settings)
are printed as one line naming the problem, with exit status 2, never as a traceback.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Literal

import tyro
from rich.console import Console
from rich.table import Table

from .layout import LayoutError, resolve_layout, save_layout
from .render.egl import RenderUnavailable
from .tasks import TaskError

console = Console()


# ---------------------------------------------------------------------- commands
def layout_show(
    preset: str = "paper",
    file: Path | None = None,
    format: Literal["ascii", "json"] = "ascii",
    flows: bool = False,
) -> None:
    """Print a layout: a preset or a file (.toml, .json, MovingAI .map).

    Args:
        preset: Built-in layout (paper, paper-oneway, small, depot).
        file: Layout file; overrides --preset.
        format: ascii (one character per cell) or json (rows and a summary).
        flows: With ascii, also print the one-way lanes.
    """
    layout = resolve_layout(file if file is not None else preset)
    if format == "json":
        print(json.dumps({**layout.to_dict(), "summary": layout.summary()}, indent=2))
    else:
        print(layout.ascii(flows=flows))


def layout_save(out: Path, preset: str = "paper", file: Path | None = None) -> None:
    """Write a layout to a .toml or .json file (atomically), e.g. to edit a preset by hand.

    Args:
        out: Destination file (.toml or .json).
        preset: Built-in layout to save.
        file: Layout file to convert instead of a preset.
    """
    layout = resolve_layout(file if file is not None else preset)
    save_layout(layout, out)
    console.print(f"wrote {out}")


def bench_grid(layout: str = "paper", seconds: float = 2.0, json_out: bool = False, seed: int = 0) -> None:
    """Agent-steps per second of the grid world with random masked moves.

    Args:
        layout: Preset name or layout file.
        seconds: Measuring time per case.
        json_out: Print JSON for machines instead of a table.
        seed: Seed of the world and the moves.
    """
    from .bench import bench_grid as run
    from .bench import machine

    rows = run(resolve_layout(layout), seconds=seconds, seed=seed)
    if json_out:
        print(
            json.dumps({"bench": "grid", "layout": layout, "machine": machine(), "results": rows}, indent=2)
        )
        return
    table = Table(title=f"agvsim bench grid ({layout}, random masked moves)")
    for col in ("n_envs", "n_agvs", "agent-steps/s", "env-steps/s", "µs/step"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(
            str(r["n_envs"]),
            str(r["n_agvs"]),
            f"{r['agent_steps_per_s']:,.0f}",
            f"{r['env_steps_per_s']:,.0f}",
            f"{r['us_per_step']:.1f}",
        )
    console.print(table)


def rollout(
    layout: str = "paper",
    n_agvs: int = 10,
    seed: int = 0,
    episodes: int = 1,
    policy: Literal["random", "shortest-path"] = "random",
    max_steps: int = 50,
    lifelong: bool = False,
) -> None:
    """Run seeded episodes of a baseline policy and print their route metrics.

    Args:
        layout: Preset name or layout file.
        n_agvs: AGVs in the warehouse.
        seed: Seed of tasks, start cells and moves.
        episodes: Episodes to run (in one batch).
        policy: random masked moves, or the shortest-path planner.
        max_steps: Steps per episode (the paper: 50).
        lifelong: AGVs keep taking new tasks.
    """
    from .grid import GridConfig
    from .rollout import rollout as run

    cfg = GridConfig(n_agvs=n_agvs, max_steps=max_steps, lifelong=lifelong)
    lay = resolve_layout(layout)
    results = run(lay, cfg, policy=policy, episodes=episodes, seed=seed)
    print_metrics(results, title=f"{policy} policy, {n_agvs} AGVs, layout {lay.name}, seed {seed}")


METRIC_COLUMNS = (
    ("reward", "sum of rewards"),
    ("r_d", "  r_d target"),
    ("r_g", "  r_g progress"),
    ("r_w", "  r_w wait"),
    ("r_t", "  r_t step"),
    ("r_o", "  r_o obstacle"),
    ("path_length", "path length (m)"),
    ("waits", "waits"),
    ("turns", "turns (quarter)"),
    ("conflicts", "conflicts"),
    ("obstacle_hits", "obstacle hits"),
    ("tasks_done", "tasks done"),
    ("delivery_time", "delivery time (s)"),
    ("route_time", "route time (s)"),
)


def print_metrics(results: list[dict[str, float]], title: str) -> None:
    """A metric per row, an episode per column, plus the mean over episodes."""
    table = Table(title=title)
    table.add_column("metric")
    for i in range(len(results)):
        table.add_column(f"ep {i}", justify="right")
    if len(results) > 1:
        table.add_column("mean", justify="right", style="bold")
    for key, label in METRIC_COLUMNS:
        values = [r[key] for r in results]
        cells = [f"{v:.1f}" for v in values]
        if len(results) > 1:
            finite = [v for v in values if v == v]
            cells.append(f"{sum(finite) / len(finite):.1f}" if finite else "nan")
        table.add_row(label, *cells)
    console.print(table)


# ---------------------------------------------------------------------- training
TRAIN_HELP = """usage: agvsim train [--config FILE.toml] [--resume] [--quiet] [TrainConfig flags]

Train PPO-LSTM (the paper's method) or plain PPO in the grid world. Settings come from the
defaults, then the TOML file given with --config, then the flags (every TrainConfig field,
e.g. --name, --method mlp, --grid.n-agvs 10, --ppo.lr 3e-4; see the list below). The run goes to
runs/<name>/ (config.toml, metrics.csv, progress.json, tb/, checkpoint.pt). --resume continues
runs/<name>/ from its checkpoint, bit for bit as if it had never stopped.
"""


def train(argv: list[str]) -> None:
    """Train the paper's PPO-LSTM (or plain PPO) and write runs/<name>/."""
    from .rl import TrainConfig, Trainer, load_config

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
    from .rl.evaluate import ROUTE_METRICS, evaluate_policy, load_policy, summarise_runs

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
    from .rl.experiment import ExperimentConfig, run_experiment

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
    from .bench import bench_train as run
    from .bench import machine

    rows = run(fleets, iterations, n_envs, method, threads, epochs)
    if json_out:
        print(json.dumps({"bench": "train", "machine": machine(), "results": rows}, indent=2))
        return
    table = Table(
        title=f"agvsim bench train ({method}, {n_envs} envs, {rows[0]['epochs']} epochs, {threads} thread(s))"
    )
    for col in ("n_agvs", "agent-steps/s", "env-steps/s", "s/iteration"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(
            str(r["n_agvs"]),
            f"{r['agent_steps_per_s']:,.0f}",
            f"{r['env_steps_per_s']:,.0f}",
            f"{r['s_per_iteration']:.2f}",
        )
    console.print(table)


def bench_physics(
    agvs: tuple[int, ...] = (1, 5, 10, 50), seconds: float = 10.0, repeats: int = 3, json_out: bool = False
) -> None:
    """Real-time factor and macro-steps per second of the physics warehouse (paper preset).

    Args:
        agvs: Fleet sizes; the AGVs shuttle east and west so every AGV is always driving.
        seconds: Simulated seconds per measurement.
        repeats: Keep the fastest of this many timings.
        json_out: Print JSON instead of a table.
    """
    from dataclasses import asdict

    from .bench import machine
    from .physics.bench import benchmark_realtime

    rows = [asdict(benchmark_realtime(n, seconds=seconds, repeats=repeats)) for n in agvs]
    if json_out:
        print(json.dumps({"bench": "physics", "machine": machine(), "results": rows}, indent=2))
        return
    table = Table(title="agvsim bench physics (paper warehouse, every AGV driving)")
    for col in (
        "AGVs",
        "bare mj_step x real time",
        "with controller x real time",
        "macro-steps/s",
        "controller overhead",
    ):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(
            str(r["n_agvs"]),
            f"{r['bare_rtf']:.1f}",
            f"{r['controller_rtf']:.1f}",
            f"{r['macro_steps_per_s']:.1f}",
            f"{100 * r['overhead']:.0f}%",
        )
    console.print(table)


# ---------------------------------------------------------------------- rendering
def render(
    world: Literal["physics", "grid", "side-by-side"] = "physics",
    layout: str = "paper",
    n_agvs: int = 5,
    checkpoint: Path | None = None,
    policy: Literal["random", "shortest-path"] = "random",
    camera: Literal["top", "perspective", "follow"] = "top",
    follow_agv: int = 0,
    width: int = 640,
    height: int = 480,
    fps: float = 20,
    steps: int | None = None,
    seconds: float | None = None,
    tasks: int | None = None,
    max_steps: int = 50,
    lifelong: bool = False,
    seed: int = 0,
    out: Path | None = None,
    gif: bool = False,
    shadows: bool = False,
    quiet: bool = False,
) -> None:
    """Render a rollout to MP4 (and GIF): physics through EGL off-screen, or the grid as a raster.

    Args:
        world: physics (MuJoCo, EGL), grid (top-down raster, no OpenGL) or side-by-side (both, same seed).
        layout: Preset name or layout file (ignored with --checkpoint: the run's layout is used).
        n_agvs: AGVs (ignored with --checkpoint).
        checkpoint: A trained policy (agvsim train); without one, --policy moves the AGVs.
        policy: random masked moves, or the shortest-path planner.
        camera: top (whole warehouse), perspective, or follow (one AGV, see --follow-agv).
        follow_agv: The AGV the follow camera tracks.
        width: Frame width in pixels (a multiple of 16).
        height: Frame height in pixels (a multiple of 16).
        fps: Frames per second of the video (physics: one frame every 1/fps simulated seconds).
        steps: Stop after this many env steps.
        seconds: Stop after this many seconds of video (physics).
        tasks: Stop once this many tasks are done (use with --lifelong).
        max_steps: Steps per episode.
        lifelong: AGVs keep taking new tasks.
        seed: Seed of tasks, start cells and moves.
        out: Output file (.mp4 or .gif); default renders/<world>-rollout.mp4.
        gif: Also write a GIF beside the MP4.
        shadows: Render shadows (slower).
        quiet: No progress bar.
    """
    from .grid import GridConfig

    if width % 16 or height % 16:
        raise ValueError(f"--width and --height must be multiples of 16, got {width}x{height}")
    config = (
        None if checkpoint is not None else GridConfig(n_agvs=n_agvs, max_steps=max_steps, lifelong=lifelong)
    )
    lay = None if checkpoint is not None else layout
    out = out or Path("renders") / f"{world}-rollout.mp4"
    if world == "grid":
        from .render.rollout import render_grid_rollout

        result = render_grid_rollout(
            lay, config, policy=policy, steps=steps, seed=seed, out=out, fps=fps, gif=gif,
            progress=not quiet, checkpoint=checkpoint, width=width, height=height,
        )  # fmt: skip
    else:
        from .render.egl import ensure_egl

        ensure_egl()  # before mujoco is imported
        from .render.physics_rollout import render_physics_rollout

        result = render_physics_rollout(
            lay, config, policy=policy, steps=steps, seed=seed, out=out, fps=fps, width=width, height=height,
            camera=camera, gif=gif, progress=not quiet, checkpoint=checkpoint, side_by_side=world == "side-by-side",
            seconds=seconds, tasks=tasks, follow_agv=follow_agv, shadows=shadows,
        )  # fmt: skip
    summary = {k: v for k, v in result.items() if not isinstance(v, dict)}
    console.print(summary)


def bench_render(
    width: int = 640, height: int = 480, seconds: float = 5.0, n_agvs: int = 10, json_out: bool = False
) -> None:
    """Frames per second of finished video (render + encode): physics top camera (EGL) and grid raster.

    Args:
        width: Frame width.
        height: Frame height.
        seconds: Wall time per measurement.
        n_agvs: AGVs in the paper warehouse.
        json_out: Print JSON instead of a table.
    """
    from .render.egl import ensure_egl

    ensure_egl()
    from .bench import machine
    from .render.physics_rollout import bench_render as run

    result = run(width=width, height=height, seconds=seconds, n_agvs=n_agvs)
    if json_out:
        print(json.dumps({"bench": "render", "machine": machine(), "results": result}, indent=2, default=str))
        return
    console.print(result)


# ---------------------------------------------------------------------- dispatch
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
