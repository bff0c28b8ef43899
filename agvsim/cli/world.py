"""Commands about layouts and worlds: ``layout show/save``, ``rollout``, ``bench grid``, ``bench physics``."""

from __future__ import annotations

from pathlib import Path

from ..layout import resolve_layout, save_layout
from ..metrics import ROLLOUT_METRICS, format_metric, label, nan_mean
from ..physics.config import AGVModel
from ..reward import TERMS
from ..worlds import WorldName
from .args import LAYOUT, MAX_STEPS, N_AGVS, Switch, one_actor, positive
from .output import console, print_bench, print_json, table


def layout_show(layout: str = "paper", json: bool = False, flows: bool = False) -> None:
    """Print a layout: a preset or a file (.toml, .json, MovingAI .map).

    Args:
        layout: Preset name (paper, paper-oneway, small, depot) or layout file.
        json: Print the rows and a summary as JSON instead of one character per cell.
        flows: Also print the one-way lanes (not with --json, whose rows hold them).
    """
    lay = resolve_layout(layout)
    if json:
        print_json({**lay.to_dict(), "summary": lay.summary()})
    else:
        print(lay.ascii(flows=flows))


def layout_save(out: Path, layout: str = "paper") -> None:
    """Write a layout to a .toml or .json file (atomically), e.g. to edit a preset by hand.

    Args:
        out: Destination file (.toml or .json).
        layout: Preset name or layout file to save (a file is converted).
    """
    from ..atomic import check_writable

    save_layout(resolve_layout(layout), check_writable(out, "--out"))
    print(f"wrote {out}")


def bench_grid(layout: str = "paper", wall_seconds: float = 2.0, seed: int = 0, json: bool = False) -> None:
    """Agent-steps per second of the grid world with random masked moves.

    Args:
        layout: Preset name or layout file.
        wall_seconds: Measuring (wall-clock) time per case.
        seed: Seed of the world and the moves.
        json: Print JSON (with the machine) instead of a table.
    """
    from ..bench import bench_grid as run

    positive(wall_seconds=wall_seconds)
    rows = run(resolve_layout(layout), wall_seconds=wall_seconds, seed=seed)
    columns = {
        "layout": lambda r: r["layout"],
        "n_envs": lambda r: str(r["n_envs"]),
        "n_agvs": lambda r: str(r["n_agvs"]),
        "agent-steps/s": lambda r: f"{r['agent_steps_per_s']:,.0f}",
        "env-steps/s": lambda r: f"{r['env_steps_per_s']:,.0f}",
        "µs/step": lambda r: f"{r['us_per_step']:.1f}",
    }
    print_bench("grid", f"agvsim bench grid ({layout}, random masked moves)", rows, columns, json)


def rollout(
    layout: str = LAYOUT,
    n_agvs: int = N_AGVS,
    seed: int = 0,
    episodes: int = 1,
    policy: str | None = None,
    checkpoint: Path | None = None,
    world: WorldName = "grid",
    max_steps: int = MAX_STEPS,
    lifelong: Switch = False,
    shield: str | None = None,
    execution: str | None = None,
    execution_window: int | None = None,
    json: bool = False,
) -> None:
    """Run seeded episodes of an actor (a policy name or a checkpoint) and print their route metrics.

    Episode k is episode k of --seed in every command and world, whatever --episodes is.

    Args:
        layout: Preset name or layout file (a checkpoint brings its own: leave it out).
        n_agvs: AGVs in the warehouse (a checkpoint brings its own: leave it out).
        seed: Seed of tasks, start cells and moves.
        episodes: Episodes to run (the grid world runs them in one batch, physics in turn).
        policy: An actor name: random (masked moves, the default), shortest-path, or a planner.
        checkpoint: A trained policy (runs/NAME/checkpoint.pt), acting greedily, instead of --policy.
        world: A registered world (agvsim.worlds): grid, async-grid (AGVs out of step) or physics (MuJoCo; slower).
        max_steps: Steps per episode (the paper: 50; a checkpoint brings its own).
        lifelong: AGVs keep taking new tasks (a checkpoint brings its own mode).
        shield: pibt: a collision shield over the checkpoint's moves (agvsim.execution.shield):
            PIBT with priority inheritance over each AGV's move probabilities; no conflicts.
        execution: adg: execute the actor through the action-dependency graphs of short plans
            rolled out in the grid (agvsim.execution.rolled); deadlock-free out of step.
        execution_window: Steps rolled out per plan with --execution adg (default 8; >= 1).
        json: Print every episode's metrics and their mean as JSON instead of a table.
    """
    from ..rollout import play
    from ..runspec import resolve_run

    positive(n_agvs=n_agvs, episodes=episodes, max_steps=max_steps)
    name = one_actor(policy, checkpoint)
    spec = resolve_run(
        policy=name, checkpoint=checkpoint, layout=layout, n_agvs=n_agvs, max_steps=max_steps,
        lifelong=lifelong, world=world, seed=seed,
    )  # fmt: skip
    if shield is not None or execution is not None or execution_window is not None:
        from dataclasses import replace

        from ..execution.wrappers import wrapped

        actor = wrapped(
            spec.actor, spec.config, world, shield=shield, execution=execution, window=execution_window
        )
        spec = replace(spec, actor=actor)
    actor, lay, cfg = spec.actor, spec.layout, spec.config
    results = play(spec, episodes)
    spent = actor.makespan(0).summary() if execution is not None else None  # the last episode's plans
    if json:
        about = {"layout": lay.name, "policy": actor.name, "checkpoint": checkpoint, "world": world}
        about |= {"shield": shield} if shield is not None else {}
        about |= {"execution": execution, "adg_makespan_env0": spent} if execution is not None else {}
        about |= {"n_agvs": cfg.n_agvs, "seed": seed, "max_steps": cfg.max_steps, "lifelong": cfg.lifelong}
        stats = mean_min_max(results)
        print_json({**about, "mean": {k: v[0] for k, v in stats.items()}, "episodes": results})
        return
    title = f"{actor.name}, {cfg.n_agvs} AGVs, layout {lay.name}, {world} world, seed {seed}"
    print_metrics(results, title=title)
    if spent is not None:
        print(f"ADG plans of env 0's last episode: {spent}")


def mean_min_max(
    results: list[dict[str, float]], names=ROLLOUT_METRICS
) -> dict[str, tuple[float, float, float]]:
    """(mean, min, max) over episodes of every metric of ``names``, ignoring NaN (delivery time
    is NaN in an episode that finished no task, success in lifelong mode); NaN when every episode is."""
    out = {}
    for key in names:
        finite = [r[key] for r in results if r[key] == r[key]]
        nan = float("nan")
        mean = nan_mean(finite, summation="sequential")
        out[key] = (mean, min(finite), max(finite)) if finite else (nan, nan, nan)
    return out


def _table_width(columns: list[list[str]]) -> int:
    """Characters a rich table with these columns (header first) needs: cells, padding, borders."""
    return 1 + sum(max(map(len, column)) + 3 for column in columns)


def _row_label(name: str) -> str:
    return ("  " if name in TERMS else "") + label(name)  # reward terms indented under the sum


def print_metrics(results: list[dict[str, float]], title: str, names=ROLLOUT_METRICS) -> None:
    """A metric per row (labels and formats from :mod:`agvsim.metrics`). One episode: its values.
    Several: mean, min and max over the episodes, then a column per episode if they all fit the
    console (``--json`` has every episode)."""
    labels = ["metric", *(_row_label(k) for k in names)]
    caption = None
    if len(results) == 1:
        columns = [labels, ["value", *(format_metric(k, results[0][k]) for k in names)]]
    else:
        stats = mean_min_max(results, names)
        columns = [labels] + [
            [name, *(format_metric(k, stats[k][i]) for k in names)]
            for i, name in enumerate(("mean", "min", "max"))
        ]
        episodes = [[f"ep {e}", *(format_metric(k, r[k]) for k in names)] for e, r in enumerate(results)]
        if _table_width(columns + episodes) <= console.width:
            columns += episodes
        else:
            caption = f"{len(results)} episodes; --json lists each"
    rows = list(zip(*(column[1:] for column in columns), strict=True))
    out = table(title, [column[0] for column in columns], rows)
    out.caption = caption
    console.print(out)


def bench_physics(
    n_agvs: tuple[int, ...] = (1, 5, 10, 50),
    sim_seconds: float = 10.0,
    repeats: int = 3,
    json: bool = False,
    layout: str = "paper",
    agv_model: tuple[AGVModel, ...] = ("wheeled",),
) -> None:
    """Real-time factor and macro-steps per second of the physics warehouse (paper preset).

    Args:
        n_agvs: Fleet sizes to measure; the AGVs shuttle east and west so every AGV is always driving.
        sim_seconds: Simulated seconds per measurement.
        repeats: Keep the fastest of this many timings.
        json: Print JSON (with the machine) instead of a table.
        layout: Preset name or layout file (warehouse-10x10 has room for 200 shuttling AGVs).
        agv_model: AGV models to measure side by side, each fleet size in turn: wheeled (the
            reference) and planar (slide and yaw joints, no wheel contacts, its own 10 ms step).
    """
    from dataclasses import asdict

    from ..physics.bench import benchmark_realtime
    from ..physics.config import model_config

    positive(n_agvs=n_agvs, sim_seconds=sim_seconds, repeats=repeats)
    lay = resolve_layout(layout)
    rows = [
        asdict(benchmark_realtime(n, seconds=sim_seconds, layout=lay, cfg=model_config(m), repeats=repeats))
        for n in n_agvs
        for m in agv_model
    ]
    columns = {
        "AGVs": lambda r: str(r["n_agvs"]),
        **({"model": lambda r: r["agv_model"]} if agv_model != ("wheeled",) else {}),
        "bare mj_step x real time": lambda r: f"{r['bare_rtf']:.1f}",
        "with controller x real time": lambda r: f"{r['controller_rtf']:.1f}",
        "macro-steps/s": lambda r: f"{r['macro_steps_per_s']:.1f}",
        "controller overhead": lambda r: f"{100 * r['overhead']:.0f}%",
    }
    title = f"agvsim bench physics ({lay.name} warehouse, every AGV driving)"
    print_bench("physics", title, rows, columns, json)
