"""``agvsim validate``: does a grid-trained policy survive continuous dynamics?

The same actor (a checkpoint, ``shortest-path`` or any planner), the same seeded task sets and
the same disruption scenario run on a ladder of worlds, each rung on top of the last:

1. ``grid``: the grid world, the reference every other rung is compared with;
   ``async-grid``: the grid with random move durations, AGVs out of step
   (:mod:`agvsim.grid.asynchronous`): asynchrony without physics, at grid speed;
2. ``lockstep``: physics in macro-steps, every move refereed by the grid's conflict rule;
3. ``async``: asynchronous execution, each AGV asking for its next move when its own move ends,
   no referee, only each AGV's local safety layer (and the policy's masks);
4. ``async-reserve``: the same plus decentralised cell reservation (a token per cell);
5. ``sensor-noise``: plus rangefinder and pose noise;
6. ``actuator-noise``: plus wheel-command noise and control latency;
7. ``variation``: plus per-AGV mass, payload, friction and motor-limit spread.

Every rung runs through the one episode runner (:func:`agvsim.episode.run_episodes`), so an
actor is validated exactly as it is evaluated. Episodes run in parallel processes: each physics
rung's episodes are cut into chunks (:func:`plan_jobs`), one job each, slowest rungs first so the
pool finishes together, and each rung's chunks are merged back in episode order
(:func:`merge_chunks`); episode ``k`` is episode ``k`` of the seed in whichever chunk it is
played, so the report is the same byte for byte whatever the chunks and workers. Per rung the
report gives task completion, throughput (tasks per hour of simulated time), makespan, path
length, waits, turns, delivery time (the grid's estimate beside the time measured), conflicts,
contacts by kind, minimum clearance, safety stops, deadlocks, macro-step timeouts and the
distribution of move durations, each with its difference from the grid world, and a verdict
line against :class:`Thresholds`.

With ``timing`` (a calibrated table, :mod:`agvsim.timing`, written by ``agvsim calibrate``) the
grid rungs take their timing from physics' measured moves: the ``grid`` rung its step and turn
time (so its clock and throughput per hour), ``async-grid`` its tick and move durations. The
report then says how well each grid world's throughput predicts each physics rung's
(:func:`timing_summary`). With ``executor="ray"`` the jobs go to a Ray cluster
(:class:`agvsim.rl.executors.RayExecutor`; ``address``, or a Ray started here), and the merged
report is the same as the process pool's.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from .atomic import check_writable, write_text_atomic
from .episode import Hook, run_episodes, tasks_per_episode
from .grid import GridConfig
from .metrics import nan_mean
from .plots import pyplot, save_png
from .typed import FOLDER_NAME, check, is_folder_name, setting
from .worlds import deliveries, make_world, world_entry

LADDER: dict[str, tuple[str, dict]] = {
    "grid": ("grid", {}),
    "async-grid": ("async-grid", {}),
    "lockstep": ("physics", {"execution": "lockstep"}),
    "async": ("physics", {"execution": "async"}),
    "async-reserve": ("physics", {"execution": "async-reserve"}),
    "sensor-noise": ("physics", {"execution": "async-reserve"}),
    "actuator-noise": ("physics", {"execution": "async-reserve"}),
    "variation": ("physics", {"execution": "async-reserve"}),
    "planar": ("physics", {"execution": "async"}),
}
"""Each rung, lowest first: the registered world it runs in (:mod:`agvsim.worlds`) and that
world's parameters; the noise rungs also take their :mod:`agvsim.physics.fidelity` noise and
``planar`` the planar AGV model (:func:`agvsim.physics.config.model_config`)."""
EXTRA_RUNGS = ("planar",)
"""Rungs run only when ``--rungs`` names them: ``planar`` is ``async`` with the planar AGV model,
the model for fleets at scale, judged against the wheeled one on the same episodes."""
ALL_RUNGS = tuple(LADDER)
"""Every rung, in report order."""
RUNGS = tuple(rung for rung in LADDER if rung not in EXTRA_RUNGS)
"""The fidelity ladder, lowest first (see the module docstring): the default rungs."""
COMPARED = ("async", "planar")
"""The wheeled and the planar rung whose episodes the report compares when both ran."""
BATCHED_RUNGS = tuple(rung for rung, (world, _) in LADDER.items() if world_entry(world).batched)
"""Rungs played in one batched world (one job each, every episode at once)."""
TIMED_RUNGS = ("grid", "async-grid")
"""Rungs a calibrated timing table times (``--timing``): the grid worlds, which model physics."""
NOISE_RUNGS = ("sensor-noise", "actuator-noise", "variation")
"""Rungs that add :mod:`agvsim.physics.fidelity` noise (``agvsim.physics.fidelity.RUNGS``, by the
same names) on top of ``async-reserve``."""


@dataclass(frozen=True)
class Thresholds:
    """When a rung counts as a transfer (the defaults: what a deployment review would ask)."""

    agv_contacts: float = setting(0.0, ge=0)
    """Most AGV-AGV contact ticks per episode."""
    static_contacts: float = setting(0.0, ge=0)
    """Most AGV-shelf (and other static) contact ticks per episode."""
    deadlocks: float = setting(0.0, ge=0)
    """Most deadlocks per episode."""
    completion_points: float = setting(2.0, ge=0)
    """Most percentage points of task completion the rung may lose against the grid world
    (episode mode)."""
    throughput_ratio: float = setting(0.10, ge=0)
    """Lifelong mode: most relative difference of a physics rung's throughput per simulated hour
    from the asynchronous grid's (the grid model that times moves as physics does; calibrated with
    ``--timing``)."""

    def __post_init__(self):
        check(self)


# ---------------------------------------------------------------------- measuring
class Timeline(Hook):
    """Times the episode in the world's own clock: simulated seconds in physics, the grid's
    estimate (steps x step time) in the grid world. Records, per episode, the makespan (the time
    of the last delivery), the episode's length and, in asynchronous physics, the duration of
    every move that drove."""

    def __init__(self):
        self.episodes: dict[int, dict] = {}

    def on_reset(self, world, episodes) -> None:
        self._last = np.full(world.n_envs, np.nan)

    def on_step(self, world, actions, result, running) -> None:
        delivered = deliveries(result, running).any(axis=1)
        self._last = np.where(delivered, world.clock(), self._last)

    def on_end(self, world, env, episode, metrics) -> None:
        moves = getattr(world, "move_durations", None)
        self.episodes[episode] = {
            "makespan_s": float(self._last[env]),
            "episode_s": float(world.clock()[env]),
            "tasks_created": float(world.task_counts()[0][env]),  # inserted tasks count too
            "move_durations": [] if moves is None else [float(m) for m in moves()],
        }


def build_world(
    rung: str, layout, config: GridConfig, episodes: int, seed: int, physics=None, timing: str | None = None
):
    """The world of ``rung`` (:data:`LADDER`; a batched world: ``episodes`` envs at once;
    physics: one env, with ``physics`` or the default config, plus the rung's noise seeded by
    ``seed``). A ``timing`` table (a file) times the grid rungs (:data:`TIMED_RUNGS`)."""
    if rung not in LADDER:
        raise ValueError(f"unknown rung {rung!r}: expected one of {', '.join(ALL_RUNGS)}")
    world, parameters = LADDER[rung]
    if timing is not None and rung in TIMED_RUNGS:
        from .timing import load_table

        config = load_table(timing).grid_config(config)
        if rung == "async-grid":
            from .grid.asynchronous import AsyncGridConfig

            parameters = {**parameters, "timing": AsyncGridConfig(table=timing)}
    if world_entry(world).physical:
        from .physics.config import PhysicsConfig

        physics = physics or PhysicsConfig()
        if rung == "planar":
            from .physics.config import model_config

            physics = model_config("planar", physics)
        if rung in NOISE_RUNGS:
            from dataclasses import replace

            from .physics.fidelity import RUNGS as FIDELITY

            physics = replace(physics, fidelity=replace(FIDELITY[rung], seed=seed))
    return make_world(world, layout, config, episodes, physics=physics, **parameters)


def rung_job(job: dict) -> dict:
    """Play episodes ``first .. first + episodes - 1`` of one rung (a chunk, or all of them);
    top level so that process pools can pickle it."""
    from .actors import resolve_actor
    from .layout import resolve_layout

    config = job["config"]
    act, layout, config = resolve_actor(
        job["policy"], job["checkpoint"], resolve_layout(job["layout"]), config
    )
    act = layered(act, job, config, job["rung"])
    first = job.get("first", 0)
    world = build_world(job["rung"], layout, config, job["episodes"], job["seed"], timing=job.get("timing"))
    timeline = Timeline()
    hooks: list[Hook] = [timeline]
    moves = None
    if job.get("compare") and job["rung"] in COMPARED:
        from .physics.comparison import MoveLog

        moves = MoveLog()
        hooks.append(moves)
    spent = None
    if job.get("execution") is not None:
        from .execution.adg import MakespanHook

        spent = MakespanHook(act)
        hooks.append(spent)
    scenario = None
    if job["scenario"] is not None:
        from .scenarios import ScenarioHook

        scenario = ScenarioHook(job["scenario"])
        hooks.append(scenario)
    metrics = run_episodes(
        world, act, job["episodes"], seed=job["seed"], hooks=hooks, first_episode=first
    ).metrics
    episodes = []
    for k, m in enumerate(metrics, start=first):
        row = dict(m)
        row.update(timeline.episodes[k])
        if scenario is not None:
            row["scenario"] = scenario.reports[k]
        if spent is not None:  # planned against executed makespan of the episode's plans
            row["adg_makespan"] = spent.results[k].as_dict()
        episodes.append(row)
    # Moves end on control ticks (20 ms): a millisecond keeps every duration and the JSON small.
    durations = [round(d, 3) for e in episodes for d in e.pop("move_durations")]
    result = {
        "rung": job["rung"],
        "first": first,
        "tasks": tasks_per_episode(world),
        "episodes": episodes,
        "move_durations": durations,
    }
    if moves is not None:  # the planar-against-wheeled comparison's move kinds and paths
        result["moves"] = [moves.episodes[k] for k in range(first, first + len(episodes))]
    return result


def layered(actor, options, config: GridConfig, rung: str):
    """``actor`` with the execution layers ``options`` ask for (``shield``, ``backoff``,
    ``execution``, ``execution_window``: a :class:`ValidateConfig` or a job dict) in ``rung``'s
    world (:func:`agvsim.execution.wrappers.wrapped`)."""
    from .execution.wrappers import wrapped

    get = options.get if isinstance(options, dict) else lambda name: getattr(options, name)
    return wrapped(
        actor,
        config,
        LADDER[rung][0],
        shield=get("shield"),
        backoff=get("backoff"),
        execution=get("execution"),
        window=get("execution_window"),
    )


_SLOWEST_FIRST = (*ALL_RUNGS[:0:-1], "grid")
"""The order jobs start in: the highest physics rungs (the slowest) first, the batched grid last."""


def chunk_size(episodes: int, workers: int, chunk: int | None = None) -> int:
    """Episodes per physics job: ``chunk``, or ``ceil(episodes / (2 workers))`` so that every
    rung gives each worker about two jobs to balance the pool with."""
    return chunk if chunk is not None else max(1, math.ceil(episodes / (2 * workers)))


def plan_jobs(job: dict, rungs: Sequence[str], chunk: int) -> list[dict]:
    """The jobs of a validation: ``job`` (every rung's common fields, ``episodes`` the total) per
    rung and chunk of ``chunk`` episodes, slowest rungs first. The grid rung stays one job: it
    plays all its episodes in one batched world (and so does ``async-grid``)."""
    jobs = []
    for rung in sorted(rungs, key=_SLOWEST_FIRST.index):
        size = job["episodes"] if rung in BATCHED_RUNGS else chunk
        for first in range(0, job["episodes"], size):
            jobs.append({**job, "rung": rung, "first": first, "episodes": min(size, job["episodes"] - first)})
    return jobs


def merge_chunks(results: Sequence[dict], rungs: Sequence[str]) -> list[dict]:
    """One result per rung of ``rungs`` (in that order) from the :func:`rung_job` results of its
    chunks: episodes and move durations concatenated in episode order, as one job would give."""
    merged = []
    for rung in rungs:
        parts = sorted((r for r in results if r["rung"] == rung), key=lambda r: r["first"])
        merged.append(
            {
                "rung": rung,
                "tasks": parts[0]["tasks"],
                "episodes": [e for p in parts for e in p["episodes"]],
                "move_durations": [d for p in parts for d in p["move_durations"]],
            }
        )
        if "moves" in parts[0]:
            merged[-1]["moves"] = [m for p in parts for m in p["moves"]]
    return merged


# ---------------------------------------------------------------------- summarising
SUMMARY = (
    ("completion", "task completion (%)", ".1f"),
    ("throughput", "throughput (tasks/hour)", ".0f"),
    ("makespan_s", "makespan (s)", ".1f"),
    ("path_length", "path length (m)", ".1f"),
    ("waits", "waits", ".1f"),
    ("turns", "turns", ".1f"),
    ("delivery_time", "delivery time, grid estimate (s)", ".1f"),
    ("delivery_time_measured", "delivery time, measured (s)", ".1f"),
    ("conflicts", "conflicts", ".1f"),
    ("contacts_agv", "AGV-AGV contact ticks", ".1f"),
    ("contacts_static", "AGV-shelf/static contact ticks", ".1f"),
    ("min_clearance", "minimum clearance (m)", ".3f"),
    ("safety_stops", "safety stops", ".1f"),
    ("reservation_waits", "reservation waits", ".1f"),
    ("deadlocks", "deadlocks", ".2f"),
    ("timeouts", "macro-step timeouts", ".1f"),
    ("move_s_median", "move duration, median (s)", ".2f"),
    ("move_s_p95", "move duration, 95th percentile (s)", ".2f"),
    ("tasks_lost", "scenario: tasks lost (all episodes)", ".0f"),
    ("tasks_reassigned", "scenario: tasks reassigned", ".1f"),
    ("recovery_steps", "scenario: steps to recover throughput", ".1f"),
    ("not_recovered", "scenario: disruptions never recovered from", ".0f"),
)
"""Report rows: key, label, format."""


def rung_summary(result: dict) -> dict[str, float]:
    """Means over a rung's episodes of every :data:`SUMMARY` row (NaN where the world has no such figure)."""
    eps = result["episodes"]

    def mean(key) -> float:
        return nan_mean(e[key] for e in eps if key in e)

    static = [k for k in (eps[0] if eps else {}) if k.startswith("contacts_") and k != "contacts_agv"]
    out = {
        "completion": 100.0 * float(np.mean([e["tasks_done"] / max(e["tasks_created"], 1) for e in eps]))
        if eps
        else math.nan,
        "throughput": float(
            np.mean([3600.0 * e["tasks_done"] / e["episode_s"] for e in eps if e["episode_s"] > 0])
        )
        if eps
        else math.nan,
        "makespan_s": mean("makespan_s"),
        "contacts_static": float(np.mean([sum(e[k] for k in static) for e in eps])) if static else math.nan,
    }
    for key in ("path_length", "waits", "turns", "delivery_time", "delivery_time_measured", "conflicts"):
        out[key] = mean(key)
    for key in (
        "contacts_agv",
        "min_clearance",
        "safety_stops",
        "reservation_waits",
        "deadlocks",
        "timeouts",
    ):
        out[key] = mean(key)
    reports = [e["scenario"] for e in eps if "scenario" in e]
    recoveries = [r["recovery_steps"] for rep in reports for r in rep["recovery"]]
    out["tasks_lost"] = float(sum(rep["tasks_lost"] for rep in reports)) if reports else math.nan
    out["tasks_reassigned"] = (
        float(np.mean([rep["tasks_reassigned"] for rep in reports])) if reports else math.nan
    )
    done = [r for r in recoveries if r is not None]
    out["recovery_steps"] = float(np.mean(done)) if done else math.nan
    out["not_recovered"] = float(len(recoveries) - len(done)) if reports else math.nan
    moves = result["move_durations"]
    out["move_s_median"] = float(np.median(moves)) if moves else math.nan
    out["move_s_p95"] = float(np.percentile(moves, 95)) if moves else math.nan
    return out


def verdict(
    summary: dict[str, float],
    grid: dict[str, float],
    thresholds: Thresholds,
    timed: dict[str, float] | None = None,
) -> tuple[bool, str]:
    """``(transfers, why)`` of one rung against the grid world's summary. In lifelong mode
    (``timed``: the asynchronous grid's summary, for a physics rung; ``{}`` where there is none to
    compare with) tasks never run out, so completion is not judged; throughput per simulated hour
    is, against ``timed``."""
    fails = []
    if summary["contacts_agv"] > thresholds.agv_contacts:
        fails.append(f"{summary['contacts_agv']:.1f} AGV-AGV contact ticks")
    if summary["contacts_static"] > thresholds.static_contacts:
        fails.append(f"{summary['contacts_static']:.1f} AGV-shelf contact ticks")
    if summary["deadlocks"] > thresholds.deadlocks:
        fails.append(f"{summary['deadlocks']:.2f} deadlocks")
    if summary["tasks_lost"] > 0:
        fails.append(f"{summary['tasks_lost']:.0f} tasks lost")
    if summary.get("completion") == 0:  # nothing done proves nothing, however the grid did
        fails.append("no task completed")
    if summary.get("not_recovered", 0) > grid.get("not_recovered", 0):
        fails.append(f"{summary['not_recovered']:.0f} disruptions never recovered from")
    if timed is None:
        lost = grid["completion"] - summary["completion"]
        if lost > thresholds.completion_points + 1e-9:  # 92 - 90 is 2.0000000000000057 in floats
            fails.append(f"completion {lost:.1f} points below the grid")
    elif timed:
        off = summary["throughput"] / timed["throughput"] - 1 if timed["throughput"] > 0 else math.inf
        if abs(off) > thresholds.throughput_ratio + 1e-9:
            fails.append(f"throughput {100 * off:+.0f} % against the asynchronous grid")
    return (not fails, "transfers" if not fails else "fails: " + ", ".join(fails))


# ---------------------------------------------------------------------- the command
@dataclass(frozen=True)
class ValidateConfig:
    """One validation: an actor, its task sets, the rungs and where the report goes."""

    policy: str | None = None
    checkpoint: str | None = None
    layout: str | None = None
    """The warehouse of a ``policy`` (None: ``paper``); a checkpoint plays on its own, but a
    ``local``-observation one moves to the layout given."""
    n_agvs: int | None = setting(None, ge=1)
    """AGVs of a ``policy`` (None: 5); as ``layout`` for a checkpoint."""
    episodes: int = setting(5, ge=1)
    seed: int = setting(0, ge=0)
    scenario: str | None = None
    rungs: tuple[str, ...] = RUNGS
    name: str | None = setting(None, test=is_folder_name, says=FOLDER_NAME)
    """Report folder name (default: the checkpoint's file stem or the policy); stays inside ``out_dir``."""
    out_dir: str = "renders/validate"
    workers: int = setting(2, ge=1)
    chunk: int | None = setting(None, ge=1)
    """Episodes per physics job (None: :func:`chunk_size`'s default for ``workers``)."""
    video: bool = True
    video_rung: str = "async-reserve"
    backoff: int | None = setting(None, ge=1)
    """Wrap the actor in random back-off after this many waits (:mod:`agvsim.backoff`), every rung."""
    shield: str | None = None
    """Put a learned actor behind this collision shield (``pibt``, :mod:`agvsim.execution.shield`), every rung."""
    execution: str | None = None
    """Execute the actor through ADGs of rolled-out plans (``adg``, :mod:`agvsim.execution.rolled`), every rung."""
    execution_window: int | None = None
    """Steps rolled out per plan with ``execution`` (None: :data:`agvsim.execution.rolled.WINDOW`)."""
    timing: str | None = None
    """A calibrated timing table (``agvsim calibrate``) for the grid rungs (:data:`TIMED_RUNGS`)."""
    executor: Literal["local", "ray"] = "local"
    """Where the jobs run: ``local`` (a pool of ``workers`` processes) or ``ray``."""
    address: str | None = None
    """The Ray cluster (``host:port``, ``ray://host:port`` or ``auto``) with ``executor="ray"``;
    None starts a Ray of ``workers`` CPUs here."""
    lifelong: bool = False
    """AGVs keep taking new tasks (a ``policy``, or a ``local``-observation checkpoint, which moves
    to it; a paper-observation checkpoint plays its own mode): rungs are judged on throughput per
    simulated hour against the asynchronous grid (:attr:`Thresholds.throughput_ratio`), not on
    completion."""
    thresholds: Thresholds = field(default_factory=Thresholds)

    def __post_init__(self):
        check(self)


def _thresholds(thresholds: Thresholds, lifelong: bool) -> dict[str, float]:
    """The thresholds a report records: an episode-mode report leaves out the throughput ratio,
    which only lifelong verdicts use (so its report is what it was before there was one)."""
    out = asdict(thresholds)
    if not lifelong:
        del out["throughput_ratio"]
    return out


def _timed(rung: str, summaries: dict[str, dict[str, float]]) -> dict[str, float]:
    """What a lifelong rung's throughput is judged against: the asynchronous grid's summary for a
    physics rung (empty where the asynchronous grid was not played, and for the grid rungs)."""
    if rung in BATCHED_RUNGS or "async-grid" not in summaries:
        return {}
    return summaries["async-grid"]


def timing_summary(summaries: dict[str, dict[str, float]], table: str) -> dict:
    """How well the timed grid rungs' throughput predicts each physics rung's: per grid rung run,
    its throughput and, per physics rung, the relative error ``grid / physics - 1``."""
    from .timing import load_table

    physics = [rung for rung in summaries if rung not in BATCHED_RUNGS]
    out: dict = {"table": table, "agv_model": load_table(table).agv_model, "predictions": {}}
    for rung in TIMED_RUNGS:
        if rung in summaries:
            predicted = summaries[rung]["throughput"]
            out["predictions"][rung] = {
                "throughput": predicted,
                "error": {
                    p: predicted / summaries[p]["throughput"] - 1.0
                    for p in physics
                    if summaries[p]["throughput"] > 0
                },
            }
    return out


def timing_markdown(timing: dict) -> list[str]:
    """Report lines of :func:`timing_summary`."""
    lines = [
        f"## Calibrated timing ({timing['table']}, {timing['agv_model']} AGV model)",
        "",
        "Throughput each grid world predicts against each physics rung's (tasks/hour; error: grid / physics - 1).",
        "",
    ]
    for rung, row in timing["predictions"].items():
        errors = ", ".join(f"{p} {100 * e:+.1f} %" for p, e in row["error"].items()) or "no physics rung"
        lines.append(f"- **{rung}**: {row['throughput']:.0f} tasks/hour; {errors}")
    return lines


def validation_executor(cfg: ValidateConfig):
    """The executor of ``cfg``'s jobs; with Ray, an ``address`` that does not answer is one
    ValueError line (before any report folder exists)."""
    from .rl.executors import make_executor, ray_answers

    if cfg.executor == "local":
        if cfg.address is not None:
            raise ValueError("--address needs --executor ray")
        return make_executor("local", cfg.workers)
    if cfg.address is not None:
        ray_answers(cfg.address, "--address")
    try:
        return make_executor("ray", cfg.workers, cfg.address)
    except (ConnectionError, RuntimeError, ValueError) as err:
        from .typed import one_line

        where = f"--address {cfg.address}" if cfg.address else "--executor ray"
        raise ValueError(f"{where}: cannot start or join a Ray cluster: {one_line(str(err))}") from None


def run_validation(cfg: ValidateConfig) -> dict:
    """Play every rung, summarise, judge and write the report; returns everything in the JSON."""
    from .actors import resolve_actor

    for rung in cfg.rungs:
        if rung not in ALL_RUNGS:
            raise ValueError(f"--rungs: unknown rung {rung!r}: expected some of {', '.join(ALL_RUNGS)}")
    if cfg.scenario is not None:
        from .scenarios import load

        load(cfg.scenario)  # a bad file fails here, before any process starts
    if cfg.execution is not None or cfg.execution_window is not None:
        from .execution.rolled import check_execution

        check_execution(cfg.execution, cfg.execution_window)  # before the report folder exists
    if cfg.timing is not None:
        from .timing import load_table

        load_table(cfg.timing)  # a bad table fails here, before any process starts
    rungs = ("grid", *[r for r in ALL_RUNGS if r in cfg.rungs and r != "grid"])
    out = check_writable(Path(cfg.out_dir) / report_name(cfg), "--out-dir", folder=True)
    actor, layout, config = resolve_actor(  # a checkpoint is read here, once per process
        cfg.policy,
        cfg.checkpoint,
        None if cfg.checkpoint else cfg.layout or "paper",
        None if cfg.checkpoint else GridConfig(n_agvs=cfg.n_agvs or 5, lifelong=cfg.lifelong),
    )
    if cfg.checkpoint and config.obs == "local":  # a fleet-scale policy moves where it is asked
        from .runspec import move_checkpoint

        layout, config = move_checkpoint(layout, config, cfg.layout, n_agvs=cfg.n_agvs, lifelong=cfg.lifelong)
    elif cfg.lifelong and not config.lifelong:
        raise ValueError(
            f"--lifelong: {cfg.checkpoint} has the paper observation and plays its own episode mode "
            "(a local-observation checkpoint or a --policy plays lifelong)"
        )
    if cfg.shield is not None:  # an unknown shield, a --policy or back-off beside it: refused here
        if cfg.backoff is not None:
            raise ValueError("--shield with --backoff: choose one (back-off's random moves undo the shield)")
        from .execution.shield import with_shield

        with_shield(actor, cfg.shield, "grid")
    common = {
        "policy": cfg.policy,
        "checkpoint": cfg.checkpoint,
        "layout": layout if cfg.checkpoint else cfg.layout or "paper",
        "config": config,
        "episodes": cfg.episodes,
        "seed": cfg.seed,
        "scenario": cfg.scenario,
        "backoff": cfg.backoff,
        "shield": cfg.shield,
    }
    if cfg.execution is not None:  # only then: today's jobs and reports stay as they were
        common |= {"execution": cfg.execution, "execution_window": cfg.execution_window}
    if cfg.timing is not None:  # absolute: a Ray worker's working directory is its own
        common["timing"] = str(Path(cfg.timing).resolve())
    if all(rung in rungs for rung in COMPARED):
        common["compare"] = True
    jobs = plan_jobs(common, rungs, chunk_size(cfg.episodes, cfg.workers, cfg.chunk))
    executor = validation_executor(cfg)
    try:
        results = merge_chunks(executor.map(rung_job, jobs), rungs)
    finally:
        getattr(executor, "shutdown", lambda: None)()
    summaries = {r["rung"]: rung_summary(r) for r in results}
    grid = summaries["grid"]
    verdicts = {
        rung: verdict(s, grid, cfg.thresholds, _timed(rung, summaries) if config.lifelong else None)
        for rung, s in summaries.items()
        if rung != "grid"
    }
    report = {
        "actor": (cfg.checkpoint or cfg.policy)
        + ("" if cfg.backoff is None else f" with random back-off after {cfg.backoff} waits")
        + ("" if cfg.shield is None else f" behind the {cfg.shield} collision shield")
        + ("" if cfg.execution is None else f", {cfg.execution} execution"),
        "layout": layout.name,
        "n_agvs": config.n_agvs,
        "episodes": cfg.episodes,
        "seed": cfg.seed,
        "scenario": cfg.scenario,
        **({"lifelong": True} if config.lifelong else {}),  # episode-mode reports stay as they were
        "thresholds": _thresholds(cfg.thresholds, config.lifelong),
        "rungs": {
            r["rung"]: {
                "summary": summaries[r["rung"]],
                "difference": {k: summaries[r["rung"]][k] - grid[k] for k in grid},
                "verdict": verdicts.get(r["rung"], (True, "reference"))[1],
                "transfers": verdicts.get(r["rung"], (True, ""))[0],
                "episodes": r["episodes"],
                "move_durations": r["move_durations"],
            }
            for r in results
        },
    }
    if cfg.timing is not None:
        report["timing"] = timing_summary(summaries, cfg.timing)
    if "compare" in common:
        from .physics.comparison import compare_models

        by_rung = {r["rung"]: r for r in results}
        report["planar_vs_wheeled"] = compare_models(*(by_rung[rung] for rung in COMPARED))
    out.mkdir(parents=True, exist_ok=True)
    _plot(report, out / "move_durations.png")
    physics = [rung for rung in rungs if rung not in BATCHED_RUNGS]
    if cfg.video and physics:
        report["video"] = film(cfg, layout, config, _filmed_rung(cfg, physics), out / "episode.mp4", actor)
    write_text_atomic(out / "report.json", json.dumps(report, sort_keys=True, default=_plain) + "\n")
    write_text_atomic(out / "report.md", markdown(report))
    report["out"] = str(out)
    return report


def report_name(cfg: ValidateConfig) -> str:
    """The report's folder under ``cfg.out_dir``: ``cfg.name``, or the checkpoint's file stem or the policy."""
    return cfg.name or (Path(cfg.checkpoint).stem if cfg.checkpoint else cfg.policy or "random")


def _filmed_rung(cfg: ValidateConfig, rungs: Sequence[str]) -> str:
    """``cfg.video_rung`` when it was run, else the highest of the physics ``rungs`` that were."""
    return cfg.video_rung if cfg.video_rung in rungs else rungs[-1]


def film(cfg: ValidateConfig, layout, config: GridConfig, rung: str, path: Path, actor=None) -> dict:
    """Film episode 0 of ``rung``: the grid raster of the world's cells beside the physics, as the
    actor drives it (the same seed as the report, so the same start cells, tasks and noise)."""
    from .actors import resolve_actor
    from .render.physics_film import render_physics_rollout

    world = build_world(rung, layout, config, 1, cfg.seed)
    if actor is None:  # the actor the report resolved, else a fresh one of the same
        own = cfg.checkpoint is not None  # a checkpoint brings its own layout and config
        actor = resolve_actor(cfg.policy, cfg.checkpoint, None if own else layout, None if own else config)[0]
    done = render_physics_rollout(
        layout,
        config,
        policy=cfg.policy,
        checkpoint=cfg.checkpoint,
        seed=cfg.seed,
        out=path,
        fps=10,
        width=480,
        height=368,
        side_by_side=True,
        speed=8.0,
        progress=False,
        world=world,
        actor=layered(actor, cfg, config, rung),
    )
    return {"rung": rung, "path": path.name, "frames": done["frames"], "sim_time": done["sim_time"]}


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot write {type(value).__name__} as JSON")


def markdown(report: dict) -> str:
    """The report as markdown: the table (rows: figures; columns: rungs, with the difference from
    the grid world) and a verdict line per rung."""
    rungs = list(report["rungs"])
    lines = [
        f"# Validation of {report['actor']}",
        "",
        f"{report['episodes']} seeded episodes (seed {report['seed']}), {report['n_agvs']} AGVs, layout "
        f"'{report['layout']}'"
        + (f", scenario `{report['scenario']}`" if report["scenario"] else "")
        + (
            ", lifelong mode (throughput judged against the asynchronous grid)"
            if report.get("lifelong")
            else ""
        )
        + ". Each physics rung adds to the one before; brackets: difference from the grid world.",
        "",
        "| figure | " + " | ".join(rungs) + " |",
        "|---|" + "---|" * len(rungs),
    ]
    for key, label, fmt in SUMMARY:
        if all(
            report["rungs"][rung]["summary"][key] != report["rungs"][rung]["summary"][key] for rung in rungs
        ):
            continue  # no world here measures it (scenario rows without a scenario)
        cells = []
        for rung in rungs:
            value = report["rungs"][rung]["summary"][key]
            diff = report["rungs"][rung]["difference"][key]
            text = "—" if value != value else format(value, fmt)
            if rung != "grid" and value == value and diff == diff:
                text += f" ({diff:+{fmt}})"
            cells.append(text)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    if "planar_vs_wheeled" in report:
        from .physics.comparison import comparison_markdown

        lines += ["", *comparison_markdown(report["planar_vs_wheeled"], *COMPARED)]
        lines.pop()  # the verdicts' blank line follows
    if "timing" in report:
        lines += ["", *timing_markdown(report["timing"])]
    lines += ["", "## Verdicts", ""]
    lines += [f"- **{rung}**: {report['rungs'][rung]['verdict']}" for rung in rungs if rung != "grid"]
    lines += ["", "![move durations](move_durations.png)", ""]
    if "video" in report:
        v = report["video"]
        lines += [
            f"Video: [{v['path']}]({v['path']}), episode 0 of the {v['rung']} rung, grid cells beside physics.",
            "",
        ]
    return "\n".join(lines)


def _plot(report: dict, path: Path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for rung, data in report["rungs"].items():
        if data["move_durations"]:
            ax.hist(data["move_durations"], bins=40, histtype="step", label=rung, linewidth=1.2)
    ax.set_xlabel("move duration (simulated s)")
    ax.set_ylabel("moves")
    ax.set_title("How long one grid move takes in each asynchronous rung")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    save_png(fig, path)
    plt.close(fig)


__all__: Sequence[str] = (
    "RUNGS",
    "Thresholds",
    "Timeline",
    "ValidateConfig",
    "chunk_size",
    "merge_chunks",
    "plan_jobs",
    "run_validation",
    "timing_summary",
)
