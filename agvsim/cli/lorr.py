"""League of Robot Runners problems: ``agvsim lorr run PROBLEM.json``."""

from __future__ import annotations

import json as jsonlib
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import tyro

from .args import Switch, UsageError, one_actor, positive
from .output import console, print_json, table


def lorr_run(
    problem: Annotated[Path, tyro.conf.Positional],
    policy: str | None = None,
    checkpoint: Path | None = None,
    shield: str | None = None,
    max_steps: int = 1000,
    seed: int = 0,
    lorr_out: Path | None = None,
    json: Switch = False,
) -> None:
    """Play a League of Robot Runners problem (its map, robots, tasks and delays) with an actor.

    Args:
        problem: A LoRR problem JSON (mapFile, agentFile, taskFile, teamSize, numTasksReveal,
            agentCounter, delayConfig); its files are read relative to it.
        policy: An actor name: pibt (the default), shortest-path, random, or another planner.
        checkpoint: A trained local-observation policy instead of --policy (it has no fleet-size
            or layout dimension, so it plays the problem's map and team; paper-observation ones are refused).
        shield: pibt: a collision shield over the checkpoint's moves (agvsim.execution.shield).
        max_steps: Ticks to simulate (LoRR's --simulationTime).
        seed: Seed of the actor's moves; the problem's delays come from its delayConfig.seed.
        lorr_out: Write LoRR's output JSON here (actualPaths, events, tasks...), for LoRR's tools.
        json: Print the summary as JSON instead of a table.
    """
    from ..actors import load_checkpoint_actor, make_actor
    from ..atomic import check_writable, write_text_atomic
    from ..episode import Stop, run_episodes
    from ..lorr import load_lorr
    from ..lorr_out import lorr_output
    from ..lorr_world import LorrWorld, lorr_config

    positive(max_steps=max_steps)
    name = one_actor(policy, checkpoint, default="pibt")
    out = check_writable(lorr_out, "--lorr-out") if lorr_out is not None else None
    lorr = load_lorr(problem)
    if checkpoint is None:
        world = LorrWorld(lorr, max_steps)
        actor = make_actor(name, lorr.layout, world.config)
    else:
        trained = load_checkpoint_actor(checkpoint)
        own = trained.config
        if own.obs != "local":
            raise UsageError(
                f"checkpoint {checkpoint} reads the paper observation, tied to layout "
                f"'{trained.layout.name}' and {own.n_agvs} AGVs; a LoRR problem needs a local-observation checkpoint"
            )
        base, _ = lorr_config(lorr, max_steps)
        world = LorrWorld(
            lorr,
            max_steps,
            replace(base, obs=own.obs, obs_window=own.obs_window, action_masks=own.action_masks),
        )
        actor = trained.actor
    if shield is not None:
        from ..execution.wrappers import wrapped

        try:
            actor = wrapped(actor, world.config, "async-grid", shield=shield)
        except ValueError as err:
            raise UsageError(str(err)) from None
    label = actor.name if checkpoint is None else str(checkpoint)
    run_episodes(world, actor, episodes=1, seed=seed, stop=Stop(steps=max_steps))
    output = lorr_output(world)
    if out is not None:
        write_text_atomic(out, jsonlib.dumps(output) + "\n")
    summary = {
        "problem": str(problem),
        "policy": label,
        "seed": seed,
        "team_size": lorr.team_size,
        "ticks": output["makespan"],
        "tasks_finished": output["numTaskFinished"],
        "errands_reached": len(output["events"]),
        "sum_of_cost": output["sumOfCost"],
        "delays": sum(map(len, output["delayIntervals"])),
        "lorr_out": None if out is None else str(out),
    }
    if json:
        print_json(summary)
        return
    rows = [(key.replace("_", " "), str(value)) for key, value in summary.items() if value is not None]
    console.print(table(f"LoRR {problem.name}, {label}", ["", "value"], rows))
