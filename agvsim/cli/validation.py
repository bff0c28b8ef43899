"""``agvsim validate``: a grid-trained policy (or a planner) on the fidelity ladder of physics worlds."""

from __future__ import annotations

from pathlib import Path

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
    name: str | None = None,
    out_dir: Path = Path("renders/validate"),
    workers: int = 2,
    chunk: int | None = None,
    backoff: int | None = None,
    shield: str | None = None,
    execution: str | None = None,
    execution_window: int | None = None,
    video: bool = True,
    max_agv_contacts: float = 0.0,
    max_shelf_contacts: float = 0.0,
    max_deadlocks: float = 0.0,
    completion_points: float = 2.0,
    json: bool = False,
) -> None:
    """Validate an actor in the grid world and up the physics fidelity ladder; writes a report.

    Every rung plays the same seeded episodes (and scenario) with the same actor: grid, lockstep
    physics with the grid's referee, asynchronous physics with only each AGV's safety layer, plus
    cell reservation, then sensor noise, actuator noise and latency, per-AGV variation. Writes
    renders/validate/NAME/: report.md, report.json, move_durations.png and a side-by-side video.

    Args:
        checkpoint: A trained checkpoint (runs on its own layout and fleet).
        policy: An actor name instead: shortest-path, pibt, prioritised, adg-prioritised, ...
        episodes: Seeded episodes per rung (episode k is episode k of --seed in every rung).
        seed: Seed of the task sets, the actor and the noise.
        scenario: A disruption scenario file (training/scenarios/*.toml), replayed in every rung.
        rungs: Rungs to run besides the grid world (default: all): async-grid lockstep async
            async-reserve sensor-noise actuator-noise variation; and, only when named, planar
            (async with the planar AGV model; with async too, the report compares the two).
        layout: Preset name or layout file (with --policy; a checkpoint brings its own).
        n_agvs: AGVs (with --policy; a checkpoint brings its own).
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
        max_agv_contacts: Most AGV-AGV contact ticks per episode for a rung to transfer.
        max_shelf_contacts: Most AGV-shelf contact ticks per episode for a rung to transfer.
        max_deadlocks: Most deadlocks per episode for a rung to transfer.
        completion_points: Most percentage points of completion a rung may lose against the grid.
        json: Print the whole report as JSON instead of the markdown.
    """
    from ..validate import RUNGS, Thresholds, ValidateConfig, run_validation

    positive(episodes=episodes, n_agvs=n_agvs, workers=workers, chunk=chunk, backoff=backoff)
    if checkpoint is None and policy is None:
        raise UsageError("validate needs --checkpoint F (a trained policy) or --policy NAME")
    one_actor(policy, checkpoint, default=None)
    if checkpoint is not None:  # --layout and --n-agvs must fit it (the file is read once per process)
        from ..runspec import resolve_run

        resolve_run(checkpoint=checkpoint, layout=layout, n_agvs=n_agvs, movable=False)  # its own, even local
    cfg = ValidateConfig(
        policy=policy,
        checkpoint=None if checkpoint is None else str(checkpoint),
        layout=str(layout),
        n_agvs=int(n_agvs),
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
        thresholds=Thresholds(max_agv_contacts, max_shelf_contacts, max_deadlocks, completion_points),
    )
    report = run_validation(cfg)
    if json:
        print_json(report)
        return
    print(f"report in {report['out']}/\n")
    print(Path(report["out"], "report.md").read_text(), end="")
