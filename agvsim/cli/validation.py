"""``agvsim validate``: a grid-trained policy (or a planner) on the fidelity ladder of physics worlds."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from .args import LAYOUT, N_AGVS, UsageError, one_actor, positive
from .output import print_json


def validate(
    checkpoint: Path | None = None,
    policy: str | None = None,
    episodes: int = 5,
    seed: int = 0,
    scenario: Path | None = None,
    rungs: tuple[str, ...] = (),
    layout: str = LAYOUT,
    n_agvs: int = N_AGVS,
    lifelong: bool = False,
    name: str | None = None,
    out_dir: Path = Path("renders/validate"),
    workers: int = 2,
    chunk: int | None = None,
    backoff: int | None = None,
    shield: str | None = None,
    execution: str | None = None,
    execution_window: int | None = None,
    video: bool = True,
    timing: Path | None = None,
    executor: Literal["local", "ray"] = "local",
    address: str | None = None,
    max_agv_contacts: float = 0.0,
    max_shelf_contacts: float = 0.0,
    max_deadlocks: float = 0.0,
    completion_points: float = 2.0,
    throughput_ratio: float = 0.1,
    json: bool = False,
) -> None:
    """Validate an actor in the grid world and up the physics fidelity ladder; writes a report.

    Every rung plays the same seeded episodes (and scenario) with the same actor: grid, lockstep
    physics with the grid's referee, asynchronous physics with only each AGV's safety layer, plus
    cell reservation, then sensor noise, actuator noise and latency, per-AGV variation. Writes
    renders/validate/NAME/: report.md, report.json, move_durations.png and a side-by-side video.

    Args:
        checkpoint: A trained checkpoint (runs on its own layout and fleet; a local-observation
            one on --layout and --n-agvs when given).
        policy: An actor name instead: shortest-path, pibt, prioritised, adg-prioritised, ...
        episodes: Seeded episodes per rung (episode k is episode k of --seed in every rung).
        seed: Seed of the task sets, the actor and the noise.
        scenario: A disruption scenario file (training/scenarios/*.toml), replayed in every rung.
        rungs: Rungs to run besides the grid world (default: all): async-grid lockstep async
            async-reserve sensor-noise actuator-noise variation; and, only when named, planar
            (async with the planar AGV model; with async too, the report compares the two).
        layout: Preset name or layout file (a checkpoint brings its own; a local-observation
            one moves to this one).
        n_agvs: AGVs (a checkpoint brings its own; a local-observation one takes this many).
        lifelong: AGVs keep taking new tasks (with --policy; a local-observation checkpoint moves
            to it, a paper-observation one plays its own mode): rungs are judged on throughput
            per simulated hour against the async grid, not on completion.
        name: Report folder name (default: the checkpoint's file name or the policy).
        out_dir: Where report folders go.
        workers: Processes playing chunks of episodes at once (the same report for any number).
        chunk: Episodes per job of a physics rung (default: episodes / (2 x workers), rounded up).
        backoff: Wrap the actor in random back-off: an AGV on duty that chose WAIT at this many
            decisions in a row while it could move takes a random allowed move (every rung).
        shield: pibt: a checkpoint's moves behind a collision shield (agvsim.execution.shield),
            every rung; not with --backoff.
        execution: adg: execute the actor through the action-dependency graphs of short plans
            rolled out in the grid (agvsim.execution.rolled), every rung.
        execution_window: Steps rolled out per plan with --execution adg (default 8; >= 1).
        video: Also film one episode of the highest asynchronous rung, grid cells beside physics.
        timing: A calibrated timing table (agvsim calibrate; assets/timing/wheeled.toml or
            planar.toml): the grid rung's step and turn time and the async-grid rung's move
            durations come from it, and the report gives each grid world's throughput error
            against each physics rung.
        executor: Where the jobs run: local (a pool of --workers processes) or ray (a Ray
            cluster: the same report).
        address: The Ray cluster with --executor ray (host:port, ray://host:port or auto;
            default: start a Ray of --workers CPUs here).
        max_agv_contacts: Most AGV-AGV contact ticks per episode for a rung to transfer.
        max_shelf_contacts: Most AGV-shelf contact ticks per episode for a rung to transfer.
        max_deadlocks: Most deadlocks per episode for a rung to transfer.
        completion_points: Most percentage points of completion a rung may lose against the grid.
        throughput_ratio: Lifelong: most relative difference of a physics rung's throughput per
            simulated hour from the async grid's.
        json: Print the whole report as JSON instead of the markdown.
    """
    from ..validate import RUNGS, Thresholds, ValidateConfig, run_validation

    positive(episodes=episodes, n_agvs=n_agvs, workers=workers, chunk=chunk, backoff=backoff)
    if not throughput_ratio >= 0:
        raise UsageError(f"--throughput-ratio must be >= 0, got {throughput_ratio}")
    if checkpoint is None and policy is None:
        raise UsageError("validate needs --checkpoint F (a trained policy) or --policy NAME")
    one_actor(policy, checkpoint, default=None)
    where = {"layout": str(layout), "n_agvs": int(n_agvs)}
    if checkpoint is not None:  # --layout and --n-agvs must fit it or move it (read once per process)
        from ..runspec import is_default, resolve_run

        resolve_run(checkpoint=checkpoint, layout=layout, n_agvs=n_agvs, lifelong=lifelong)
        where = {k: None if is_default(v) else where[k] for k, v in (("layout", layout), ("n_agvs", n_agvs))}
    cfg = ValidateConfig(
        policy=policy,
        checkpoint=None if checkpoint is None else str(checkpoint),
        **where,
        episodes=episodes,
        seed=seed,
        scenario=None if scenario is None else str(scenario),
        rungs=tuple(rungs) or RUNGS,
        name=name,
        out_dir=str(out_dir),
        workers=workers,
        chunk=chunk,
        backoff=backoff,
        shield=shield,
        execution=execution,
        execution_window=execution_window,
        video=video,
        timing=None if timing is None else str(timing),
        executor=executor,
        address=address,
        lifelong=lifelong,
        thresholds=Thresholds(
            max_agv_contacts, max_shelf_contacts, max_deadlocks, completion_points, throughput_ratio
        ),
    )
    report = run_validation(cfg)
    if json:
        print_json(report)
        return
    print(f"report in {report['out']}/\n")
    print(Path(report["out"], "report.md").read_text(), end="")


def calibrate(
    agv_model: Literal["wheeled", "planar"] = "wheeled",
    out: Path | None = None,
    policy: str = "shortest-path",
    layout: str = LAYOUT,
    n_agvs: int = N_AGVS,
    episodes: int = 8,
    seed: int = 0,
    tick: float = 0.5,
    workers: int = 2,
    json: bool = False,
) -> None:
    """Measure move durations in asynchronous physics and write a fitted timing table.

    Plays --episodes seeded episodes of --policy with the AGV model (validation's async rung for
    wheeled, planar for planar), logs every move's kind (straight, quarter turn, half turn,
    wait) and duration, and writes the table the grid worlds take with validate --timing or
    timing.table in a training config (agvsim.timing): per kind a whole number of ticks plus a
    geometric tail with the measured mean, and the grid's step and quarter-turn time.

    Args:
        agv_model: wheeled (differential drive on wheel contacts) or planar.
        out: The table to write (default: assets/timing/AGV_MODEL.toml).
        policy: The actor whose moves are measured.
        layout: Preset name or layout file.
        n_agvs: AGVs.
        episodes: Seeded episodes played (episode k is episode k of --seed).
        seed: Seed of the task sets and the actor.
        tick: Seconds per tick of the asynchronous grid (> 0; finer: closer durations, more steps).
        workers: Processes playing chunks of episodes at once (the same table for any number).
        json: Print the table as JSON instead of its TOML.
    """
    from dataclasses import asdict

    from ..calibrate import CalibrateConfig
    from ..calibrate import calibrate as run_calibration

    positive(episodes=episodes, n_agvs=n_agvs, workers=workers, tick=tick)
    out = out or Path("assets/timing") / f"{agv_model}.toml"
    cfg = CalibrateConfig(
        agv_model=agv_model,
        out=str(out),
        policy=policy,
        layout=str(layout),
        n_agvs=int(n_agvs),
        episodes=episodes,
        seed=seed,
        tick_s=tick,
        workers=workers,
    )
    table = run_calibration(cfg)
    if json:
        print_json(asdict(table))
        return
    print(f"timing table in {out}\n")
    print(out.read_text(), end="")
