"""League of Robot Runners problems: ``agvsim lorr run PROBLEM.json``."""

from __future__ import annotations

import json as jsonlib
from pathlib import Path
from typing import Annotated

import tyro

from .args import Switch, positive
from .output import console, print_json, table


def lorr_run(
    problem: Annotated[Path, tyro.conf.Positional],
    policy: str = "pibt",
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
        max_steps: Ticks to simulate (LoRR's --simulationTime).
        seed: Seed of the actor's moves; the problem's delays come from its delayConfig.seed.
        lorr_out: Write LoRR's output JSON here (actualPaths, events, tasks...), for LoRR's tools.
        json: Print the summary as JSON instead of a table.
    """
    from ..actors import make_actor
    from ..atomic import check_writable, write_text_atomic
    from ..episode import Stop, run_episodes
    from ..lorr import load_lorr
    from ..lorr_out import lorr_output
    from ..lorr_world import LorrWorld

    positive(max_steps=max_steps)
    out = check_writable(lorr_out, "--lorr-out") if lorr_out is not None else None
    lorr = load_lorr(problem)
    world = LorrWorld(lorr, max_steps)
    actor = make_actor(policy, lorr.layout, world.config)
    run_episodes(world, actor, episodes=1, seed=seed, stop=Stop(steps=max_steps))
    output = lorr_output(world)
    if out is not None:
        write_text_atomic(out, jsonlib.dumps(output) + "\n")
    summary = {
        "problem": str(problem),
        "policy": policy,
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
    console.print(table(f"LoRR {problem.name}, {policy}", ["", "value"], rows))
