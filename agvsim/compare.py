"""``agvsim compare``: learned policies against the classical planners, on the same worlds and tasks.

Every actor (``shortest-path``, the planner actors of :mod:`agvsim.execution`, trained
checkpoints) runs through the one episode runner on the same seeded episodes (episode ``k`` of
``seed`` is the same episode for every actor) in two modes:

- **episode mode** (one task per AGV, the paper's setting, with a longer step budget so that
  success means something): route metrics of the worlds (path length, waits, turns, delivery
  time, conflicts), success rate (every task delivered), makespan (the step of the last
  delivery) and sum of costs (each AGV's delivery step, summed) against the lower bound (sum of
  single-agent shortest paths from the start through the pick cell to the nearest output point);
  makespan, sum of costs and its bound over successful episodes only, and their ratio over the
  tasks delivered in every episode (so that a fleet that cannot finish still has one: with 30
  or more AGVs on the paper warehouse, AGVs that finished early park where, together, they cut
  later AGVs off, and no episode succeeds unless ``finished="yield"`` makes them make way);
- **lifelong mode**: throughput (tasks per 1000 steps) and the longest stretch without a
  delivery; with tasks always waiting in lifelong mode, a stretch of ``deadlock_window`` steps
  or more counts as a deadlock.

Both report the actor's planning (or inference) time per fleet step, measured around ``act``.
A sweep over fleet sizes in lifelong mode on a large warehouse gives the throughput-against-
fleet-size figure of lifelong MAPF papers. :func:`write_compare` writes ``results.csv``,
``results.md`` and the figures to ``renders/compare/``.
"""

from __future__ import annotations

import csv
import io
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .atomic import write_text_atomic
from .episode import Hook, run_episodes
from .grid import GridConfig
from .grid.lifecycle import LEG1
from .layout import Layout, resolve_layout
from .metrics import METRICS, Metric, nan_mean, throughput
from .planners import lower_bound
from .planners.solvers import fits
from .plots import pyplot, save_png
from .worlds import deliveries, make_world

LARGE = "warehouse-10x10"
"""The larger generated warehouse: 10 x 10 groups of 2 x 3 shelves (31 x 41 cells, 600 shelves)."""
PLANNERS = ("shortest-path", "pibt", "prioritised", "cbs")
OUT = Path("renders/compare")

COMPARE_METRICS: dict[str, Metric] = {
    m.name: m
    for m in (
        Metric("makespan", "makespan (steps)", ".1f", "step of the last delivery (successful episodes)"),
        Metric("sum_of_costs", "sum of costs (steps)", ".1f", "delivery steps summed over AGVs"),
        Metric("lower_bound", "lower bound (steps)", ".1f", "sum of single-agent shortest paths"),
        Metric("soc_ratio", "cost / lower bound", ".2f", "delivered tasks: delivery steps over their bounds"),
        Metric("longest_gap", "longest gap (steps)", ".0f", "lifelong: most steps without a delivery"),
        Metric("deadlock", "deadlock", ".0f", "1 when the longest gap reached the deadlock window"),
        Metric("plan_ms", "planning ms/step", ".2f", "wall-clock ms of the actor per fleet step"),
        Metric("lifelong_plan_ms", "lifelong planning ms/step", ".2f", "the same in lifelong mode"),
    )
}
EPISODE_COLUMNS = (
    "success",
    "tasks_done",
    "path_length",
    "waits",
    "turns",
    "delivery_time",
    "makespan",
    "sum_of_costs",
    "lower_bound",
    "soc_ratio",
    "conflicts",
    "plan_ms",
)
LIFELONG_COLUMNS = ("throughput", "longest_gap", "deadlock", "lifelong_plan_ms")
COLUMNS = (*EPISODE_COLUMNS, *LIFELONG_COLUMNS)
"""Metric columns of ``results.csv`` (after layout, n_agvs, actor)."""


def compare_metric(name: str) -> Metric:
    """The metric ``name`` from the project's registry, else from :data:`COMPARE_METRICS`."""
    return METRICS.get(name) or COMPARE_METRICS.get(name) or Metric(name, name.replace("_", " "))


@dataclass(frozen=True)
class CompareConfig:
    """What ``agvsim compare`` runs; the defaults take a few minutes on 2 cores."""

    layouts: tuple[str, ...] = ("paper", LARGE)
    fleets: tuple[int, ...] = (5, 10, 50)
    planners: tuple[str, ...] = PLANNERS
    checkpoints: tuple[str, ...] = ()
    """Trained checkpoints; each runs on its own layout and fleet size, where the planners run too,
    but a ``local``-observation one (any layout and fleet) runs in every case and in the sweep,
    greedy and behind the PIBT collision shield."""
    episodes: int = 5
    max_steps: int = 300
    """Step budget of an episode-mode episode (the paper's 50 is too short for 50 AGVs to finish)."""
    lifelong_steps: int = 2000
    sweep_layout: str = LARGE
    sweep_fleets: tuple[int, ...] = (10, 25, 50, 100, 150, 200)
    sweep_planners: tuple[str, ...] = ("shortest-path", "pibt", "prioritised")
    sweep_steps: int = 1000
    sweep_prioritised_max_agvs: int = 100
    """Prioritised planning is swept up to this fleet size (its replans grow with the fleet)."""
    deadlock_window: int = 250
    seed: int = 0
    finished: str = "park"
    """Episode mode: what finished AGVs are (:attr:`~agvsim.grid.GridConfig.finished`)."""


@dataclass
class Case:
    """One compared row: an actor on a layout with a fleet size, and what it measured."""

    layout: str
    n_agvs: int
    actor: str
    values: dict[str, float] = field(default_factory=dict)


# ---------------------------------------------------------------------- measuring
class Timed:
    """An actor wrapped to time ``act``: ``ms_per_step`` is wall-clock ms per fleet step of running envs."""

    def __init__(self, actor, max_steps: int):
        self.actor, self.name, self.max_steps = actor, actor.name, max_steps
        self.seconds, self.env_steps = 0.0, 0

    def reset(self, view, rngs) -> None:
        self.actor.reset(view, rngs)

    def act(self, obs, mask, view):
        begin = time.perf_counter()
        out = self.actor.act(obs, mask, view)
        self.seconds += time.perf_counter() - begin
        self.env_steps += int((~(view.frozen | view.done).all(axis=1) & (view.t < self.max_steps)).sum())
        return out

    @property
    def ms_per_step(self) -> float:
        return 1000.0 * self.seconds / self.env_steps if self.env_steps else math.nan


class Deliveries(Hook):
    """Records each AGV's first delivery step, each env's longest gap between deliveries, and the
    lower bound of each AGV's first task (start -> pick cell -> nearest output point)."""

    def on_reset(self, world, episodes):
        layout = world.layout
        self.first = np.full(world.pos.shape, -1, dtype=np.int64)
        self.last = np.zeros(world.n_envs, dtype=np.int64)
        self.gap = np.zeros(world.n_envs, dtype=np.int64)
        outputs = layout.io_cells[layout.io_is_output]
        to_out = layout.distances_to(outputs) if len(outputs) else None
        self.bound = np.zeros(world.pos.shape)  # per AGV: the lower bound of its first task (0: none)
        for e, i in zip(*np.nonzero(world.phase == LEG1), strict=True):
            if to_out is not None:
                pick = int(world.target[e, i])
                out = int(outputs[to_out[:, pick].argmin()])
                self.bound[e, i] = lower_bound(layout, [world.pos[e, i]], [[pick, out]])

    def on_step(self, world, actions, result, running):
        new = deliveries(result, running)
        if new.any():
            t = np.broadcast_to(world.t[:, None], new.shape)
            first = new & (self.first < 0)
            self.first[first] = t[first]
            envs = new.any(axis=1)
            self.gap[envs] = np.maximum(self.gap[envs], world.t[envs] - self.last[envs])
            self.last[envs] = world.t[envs]

    def on_end(self, world, env, episode, metrics):
        self.gap[env] = max(self.gap[env], int(world.t[env]) - self.last[env])


def measure_episodes(layout: Layout, config: GridConfig, actor, episodes: int, seed: int) -> dict[str, float]:
    """Episode-mode metrics of ``actor`` (means over ``episodes`` seeded episodes, see the module docstring)."""
    timed, record = Timed(actor, config.max_steps), Deliveries()
    world = make_world("grid", layout, config, episodes)
    metrics = run_episodes(world, timed, episodes, seed=seed, hooks=[record]).metrics
    out = {k: nan_mean([m[k] for m in metrics]) for k in EPISODE_COLUMNS if k in metrics[0]}
    ok = [k for k, m in enumerate(metrics) if m["success"] == 1]
    out["makespan"] = nan_mean([float(record.first[k].max()) for k in ok])
    out["sum_of_costs"] = nan_mean([float(record.first[k].sum()) for k in ok])
    out["lower_bound"] = nan_mean([float(record.bound[k].sum()) for k in ok])
    ratios = []  # every episode: the delivered tasks' costs against their own bounds
    for k in range(episodes):
        delivered = (record.first[k] >= 0) & (record.bound[k] > 0)
        if delivered.any():
            ratios.append(float(record.first[k][delivered].sum() / record.bound[k][delivered].sum()))
    out["soc_ratio"] = nan_mean(ratios)
    out["plan_ms"] = timed.ms_per_step
    return out


def measure_lifelong(
    layout: Layout, config: GridConfig, actor, steps: int, seed: int, deadlock_window: int
) -> dict[str, float]:
    """Lifelong throughput of ``actor`` over one seeded episode of ``steps`` steps."""
    config = replace(config, lifelong=True, max_steps=steps)
    timed, record = Timed(actor, steps), Deliveries()
    world = make_world("grid", layout, config, 1)
    m = run_episodes(world, timed, 1, seed=seed, hooks=[record]).metrics[0]
    gap = int(record.gap[0])
    return {
        "throughput": throughput(m),
        "longest_gap": float(gap),
        "deadlock": float(gap >= deadlock_window),
        "lifelong_plan_ms": timed.ms_per_step,
    }


# ---------------------------------------------------------------------- the comparison
ActorSpec = tuple[str, Callable[[Layout, GridConfig], object], dict]
"""Row name, actor maker, and the grid settings its world needs on top of the case's (a
``local``-observation checkpoint: its observation; planners: none)."""


def _planner(name: str) -> ActorSpec:
    from .actors import make_actor

    return name, lambda layout, config: make_actor(name, layout, config), {}


def _fleet_free_specs(path, actor, grid: GridConfig) -> list[ActorSpec]:
    """A ``local``-observation checkpoint runs in every case: greedy, and behind ``--shield pibt``."""
    from .execution.shield import with_shield

    label, obs = checkpoint_label(path, actor), {"obs": grid.obs, "obs_window": grid.obs_window}
    return [
        (label, lambda layout, config, a=actor: a, obs),
        (f"{label} + shield", lambda layout, config, a=actor: with_shield(a, "pibt", "grid"), obs),
    ]


def checkpoint_label(path, actor) -> str:
    """A short row name for a checkpoint: its run's folder and method, e.g. ``paper-5agv-lstm (lstm)``."""
    path = Path(path)
    method = getattr(getattr(actor, "cfg", None), "method", "trained")
    name = path.parent.name if path.name == "checkpoint.pt" else path.stem  # a run's, or a shipped file's
    return f"{name or path.stem} ({method})"


def run_compare(
    cfg: CompareConfig, log: Callable[[str], None] | None = None
) -> tuple[list[Case], list[Case]]:
    """Every case of ``cfg``: ``(cases, sweep)``; ``log`` gets one line per measured row."""
    from .actors import resolve_actor

    log = log or (lambda line: None)
    plan: dict[tuple[str, int], tuple[Layout, GridConfig, list[ActorSpec]]] = {}
    sweep_layout = resolve_layout(cfg.sweep_layout)
    for n in cfg.sweep_fleets:  # every fleet is checked before the first case runs
        sweep_layout.check_fleet(n, "--sweep-n-agvs")
    for name in cfg.layouts:
        layout = resolve_layout(name)
        for n in cfg.fleets:
            layout.check_fleet(n, "--n-agvs")
            specs = [_planner(p) for p in cfg.planners if fits(p, n)]
            grid = GridConfig(n_agvs=n, max_steps=cfg.max_steps, finished=cfg.finished)
            plan[(layout.name, n)] = (layout, grid, specs)
    fleet_free: list[ActorSpec] = []
    for path in cfg.checkpoints:
        actor, layout, grid = resolve_actor(checkpoint=path)
        if grid.obs == "local":
            fleet_free += _fleet_free_specs(path, actor, grid)
            continue
        key = (layout.name, grid.n_agvs)
        if key not in plan:
            specs = [_planner(p) for p in cfg.planners if fits(p, grid.n_agvs)]
            plan[key] = (
                layout,
                replace(grid, max_steps=cfg.max_steps, lifelong=False, finished=cfg.finished),
                specs,
            )
        plan[key][2].append((checkpoint_label(path, actor), lambda layout, config, a=actor: a, {}))
    for _, _, specs in plan.values():
        specs += fleet_free
    cases = []
    for (lay_name, n), (layout, case_config, specs) in plan.items():
        for name, make, needs in specs:
            begin = time.perf_counter()
            case = Case(lay_name, n, name)
            config = replace(case_config, **needs) if needs else case_config
            case.values = measure_episodes(layout, config, make(layout, config), cfg.episodes, cfg.seed)
            lifelong = replace(config, lifelong=True, max_steps=cfg.lifelong_steps)
            case.values |= measure_lifelong(
                layout, lifelong, make(layout, lifelong), cfg.lifelong_steps, cfg.seed, cfg.deadlock_window
            )
            cases.append(case)
            log(f"compare {lay_name} {n} AGVs {name}: {time.perf_counter() - begin:.1f} s")
    sweep = []
    layout = sweep_layout
    for n in cfg.sweep_fleets:
        swept = [_planner(name) for name in cfg.sweep_planners]
        for name, make, needs in swept + fleet_free:
            if name in cfg.sweep_planners and (
                not fits(name, n) or name == "prioritised" and n > cfg.sweep_prioritised_max_agvs
            ):
                continue
            begin = time.perf_counter()
            config = GridConfig(n_agvs=n, max_steps=cfg.sweep_steps, lifelong=True, **needs)
            case = Case(layout.name, n, name)
            case.values = measure_lifelong(
                layout,
                config,
                make(layout, config),
                cfg.sweep_steps,
                cfg.seed,
                cfg.deadlock_window,
            )
            sweep.append(case)
            log(f"sweep {layout.name} {n} AGVs {name}: {time.perf_counter() - begin:.1f} s")
    return cases, sweep


# ---------------------------------------------------------------------- writing
def write_compare(
    cfg: CompareConfig, cases: Sequence[Case], sweep: Sequence[Case], out: Path = OUT
) -> list[Path]:
    """Write ``results.csv``, ``sweep.csv``, ``results.md`` and the figures (``cases.png``, and
    ``fleet_size.png`` when there is a sweep) into ``out``; the paths written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [
        _write_csv(out / "results.csv", cases, COLUMNS),
        _write_csv(out / "sweep.csv", sweep, LIFELONG_COLUMNS),
        write_text_atomic(out / "results.md", results_markdown(cfg, cases, sweep)),
    ]
    if sweep:
        paths.append(_plot_sweep(sweep, out / "fleet_size.png"))
    paths.append(_plot_cases(cases, out / "cases.png"))
    return paths


def _write_csv(path: Path, cases: Sequence[Case], columns: Sequence[str]) -> Path:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["layout", "n_agvs", "actor", *columns])
    for c in cases:
        writer.writerow(
            [c.layout, c.n_agvs, c.actor, *(_csv_value(c.values.get(k, math.nan)) for k in columns)]
        )
    return write_text_atomic(path, buffer.getvalue())


def _csv_value(value: float) -> str:
    return "" if math.isnan(value) else repr(float(value))


def _md_table(
    cases: Sequence[Case], columns: Sequence[str], first: Sequence[str] = ("n_agvs", "actor")
) -> str:
    head = [*first, *(compare_metric(k).label for k in columns)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for c in cases:
        cells = [str(getattr(c, k)) for k in first]
        cells += [compare_metric(k).format(c.values.get(k, math.nan)) for k in columns]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def results_markdown(cfg: CompareConfig, cases: Sequence[Case], sweep: Sequence[Case]) -> str:
    """The comparison as markdown: one episode-mode and one lifelong table per layout, then the sweep."""
    parts = [
        "# Learned routing against classical planners\n",
        f"Written by `agvsim compare`. Episode mode: {cfg.episodes} seeded episodes (seed {cfg.seed}), "
        f"one task per AGV, at most {cfg.max_steps} steps"
        + ("" if cfg.finished == "park" else ", finished AGVs making way (`--finished yield`)")
        + "; makespan and sum of costs over successful "
        f"episodes only (nan: none succeeded); path length, waits, turns and conflicts are fleet totals. "
        f"Lifelong: one episode of {cfg.lifelong_steps} steps; a deadlock is a stretch of at least "
        f"{cfg.deadlock_window} steps without a delivery. Planning time: wall-clock ms of the actor per "
        "fleet step on this machine.\n",
        "Learned policies: "
        + (
            ", ".join(f"`{c}`" for c in cfg.checkpoints)
            if cfg.checkpoints
            else "none given (`--checkpoint`)."
        )
        + "\n",
    ]
    for layout in dict.fromkeys(c.layout for c in cases):
        rows = [c for c in cases if c.layout == layout]
        parts.append(f"## {layout}: episode mode\n\n{_md_table(rows, EPISODE_COLUMNS)}\n")
        parts.append(f"## {layout}: lifelong\n\n{_md_table(rows, LIFELONG_COLUMNS)}\n")
    if sweep:
        parts.append(
            f"## Throughput against fleet size ({sweep[0].layout}, lifelong, {cfg.sweep_steps} steps)\n\n"
            f"{_md_table(sweep, LIFELONG_COLUMNS)}\n\n![fleet size](fleet_size.png)\n"
        )
    parts.append("![cases](cases.png)\n")
    return "\n".join(parts)


def _plot_sweep(sweep: Sequence[Case], path: Path) -> Path:
    """Throughput against fleet size, one line per actor."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for actor in dict.fromkeys(c.actor for c in sweep):
        rows = [c for c in sweep if c.actor == actor]
        ax.plot([c.n_agvs for c in rows], [c.values["throughput"] for c in rows], marker="o", label=actor)
    ax.set_xlabel("AGVs")
    ax.set_ylabel(compare_metric("throughput").label)
    ax.set_title(f"lifelong throughput, {sweep[0].layout}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = save_png(fig, path)
    plt.close(fig)
    return out


def _plot_cases(cases: Sequence[Case], path: Path) -> Path:
    """Grouped bars per case (layout, fleet) and actor: success, sum of costs ratio, throughput, ms/step."""
    plt = pyplot()
    panels = ("success", "soc_ratio", "throughput", "plan_ms")
    groups = list(dict.fromkeys((c.layout, c.n_agvs) for c in cases))
    actors = list(dict.fromkeys(c.actor for c in cases))
    fig, axes = plt.subplots(len(panels), 1, figsize=(max(6, 1.2 * len(groups) + 2), 2.4 * len(panels)))
    width = 0.8 / max(len(actors), 1)
    for ax, name in zip(np.atleast_1d(axes), panels, strict=True):
        for k, actor in enumerate(actors):
            values = [
                next(
                    (
                        c.values.get(name, math.nan)
                        for c in cases
                        if (c.layout, c.n_agvs) == g and c.actor == actor
                    ),
                    math.nan,
                )
                for g in groups
            ]
            ax.bar(np.arange(len(groups)) + (k - (len(actors) - 1) / 2) * width, values, width, label=actor)
        ax.set_ylabel(compare_metric(name).label, fontsize=8)
        ax.set_xticks(range(len(groups)), [f"{lay}\n{n} AGVs" for lay, n in groups], fontsize=7)
        if name == "plan_ms":
            ax.set_yscale("log")
        ax.grid(alpha=0.3, axis="y")
    handles, labels = np.atleast_1d(axes)[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=min(len(actors), 4), fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    out = save_png(fig, path)
    plt.close(fig)
    return out
