"""Commands about layouts and worlds: ``layout show/save``, ``rollout``, ``bench grid``, ``bench physics``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

from rich.table import Table

from ..layout import resolve_layout, save_layout
from .output import console, print_bench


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
    from ..bench import bench_grid as run

    rows = run(resolve_layout(layout), seconds=seconds, seed=seed)
    columns = {
        "n_envs": lambda r: str(r["n_envs"]),
        "n_agvs": lambda r: str(r["n_agvs"]),
        "agent-steps/s": lambda r: f"{r['agent_steps_per_s']:,.0f}",
        "env-steps/s": lambda r: f"{r['env_steps_per_s']:,.0f}",
        "µs/step": lambda r: f"{r['us_per_step']:.1f}",
    }
    print_bench("grid", f"agvsim bench grid ({layout}, random masked moves)", rows, columns, json_out)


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
    from ..grid import GridConfig
    from ..rollout import rollout as run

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

    from ..physics.bench import benchmark_realtime

    rows = [asdict(benchmark_realtime(n, seconds=seconds, repeats=repeats)) for n in agvs]
    columns = {
        "AGVs": lambda r: str(r["n_agvs"]),
        "bare mj_step x real time": lambda r: f"{r['bare_rtf']:.1f}",
        "with controller x real time": lambda r: f"{r['controller_rtf']:.1f}",
        "macro-steps/s": lambda r: f"{r['macro_steps_per_s']:.1f}",
        "controller overhead": lambda r: f"{100 * r['overhead']:.0f}%",
    }
    title = "agvsim bench physics (paper warehouse, every AGV driving)"
    print_bench("physics", title, rows, columns, json_out)
