"""Training commands: ``train``, ``evaluate``, ``experiment paper``, ``bench train``."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

from ..metrics import label
from ..worlds import WorldName
from .args import (
    LAYOUT,
    MAX_STEPS,
    N_AGVS,
    Switch,
    UsageError,
    one_actor,
    parse,
    pop_switch,
    pop_value,
    positive,
)
from .output import console, print_bench, print_json, print_pairs, table

TRAIN_HELP = (
    "Train PPO-LSTM (the paper's method) or plain PPO in the grid world. Settings come from the defaults, "
    "then the TOML file given with --config FILE.toml, then the flags below (every TrainConfig field, e.g. "
    "--name, --method mlp, --n-agvs 10 (short for --grid.n-agvs), --ppo.lr 3e-4). The run goes to "
    "runs/<name>/ (config.toml, metrics.csv, progress.json, tb/, checkpoint.pt). --resume continues "
    "runs/<name>/ from its checkpoint, bit for bit as if it had never stopped; --quiet hides the progress; "
    "--json prints the run's summary as JSON."
)


def train(argv: list[str]) -> None:
    """Train the paper's PPO-LSTM (or plain PPO) and write runs/<name>/."""
    from ..rl import TrainConfig, Trainer, load_config
    from ..rl.config import check_minibatches
    from ..typed import ConfigError

    args = list(argv)
    config = pop_value(args, "--config")
    resume, quiet, as_json = (pop_switch(args, flag) for flag in ("--resume", "--quiet", "--json"))
    # --n-agvs is the fleet size everywhere; here it is short for the config's --grid.n-agvs.
    args = [("--grid.n-agvs" + a[len("--n-agvs") :]) if a.split("=")[0] == "--n-agvs" else a for a in args]
    base = load_config(config) if config is not None else TrainConfig()
    cfg = parse(TrainConfig, args, "agvsim train", default=base, description=TRAIN_HELP)
    if resume and config is None:  # the run's own settings, then the flags given (checked by the trainer)
        cfg = parse(TrainConfig, args, "agvsim train", default=_run_config(cfg), description=TRAIN_HELP)
    try:
        cfg.validate()
        minibatches = any(a.split("=")[0] == "--ppo.minibatches" for a in args)
        if minibatches:  # the default adapts to fewer envs; a file's value is checked as it is read
            check_minibatches(cfg)
    except ConfigError as err:  # a value given by a flag (a file's are checked as it is read): name the flag
        raise UsageError(_as_flag(err)) from None
    summary = Trainer(cfg, resume=resume).run(progress=not quiet)
    print_pairs(f"run {summary['name']}", summary, as_json)


def _run_config(cfg):
    """The config a run was started with (its ``config.toml``), as the base of ``--resume``: so
    ``--name ten --resume`` continues a run started with ``--grid.n-agvs 10`` without repeating
    it. The paths are taken as written: they were given relative to where the run started."""
    import tomllib

    from ..rl.config import TrainConfig, from_dict

    path = Path(cfg.runs_dir) / cfg.name / "config.toml"
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return cfg  # no run there: the trainer says so, naming its checkpoint
    except (OSError, ValueError) as err:
        raise UsageError(f"{path}: cannot read the run's config: {err}") from None
    return from_dict(TrainConfig, data, str(path))


def _as_flag(err) -> str:
    """A config error on a field as the flag that set it: ``--seed -1: expected ...``."""
    if err.field is None or err.where is not None:
        return str(err)
    flag = "--" + ".".join(part.replace("_", "-") for part in err.field.split("."))
    return f"{flag}{err.message.replace(' = ', ' ', 1)}"


def evaluate(
    checkpoint: Path | None = None,
    policy: str | None = None,
    episodes: int = 10,
    seed: int = 0,
    fixed: bool = False,
    layout: str = LAYOUT,
    n_agvs: int = N_AGVS,
    max_steps: int = MAX_STEPS,
    lifelong: Switch = False,
    world: WorldName = "grid",
    save_trace: Path | None = None,
    shield: str | None = None,
    execution: str | None = None,
    execution_window: int | None = None,
    json: bool = False,
) -> None:
    """Evaluate a checkpoint (greedy and sampled) or a policy on seeded task sets: route metrics.

    Episode k is episode k of --seed (start cells, tasks, assignment), the same in every command.

    Args:
        checkpoint: A run's checkpoint.pt (a trained policy), evaluated greedy and sampled.
        policy: An actor name instead of a checkpoint: random, shortest-path, or a planner.
        episodes: Episodes per mode, each a fresh seeded task set.
        seed: Seed of the task sets and of the actor's moves; the same seed gives the same warehouses.
        fixed: Every episode replays one task set: the run's own (what it trained on), or episode 0 of --seed.
        layout: Preset name or layout file (with --policy; a checkpoint brings its own: leave it out).
        n_agvs: AGVs (with --policy; a checkpoint brings its own).
        max_steps: Steps per episode (with --policy; a checkpoint brings its own).
        lifelong: AGVs keep taking new tasks (with --policy; a checkpoint brings its own mode).
        world: A registered world (agvsim.worlds): grid, async-grid (random move durations: AGVs out of step) or physics (MuJoCo; slower).
        save_trace: Also save episode 0 (greedy with --checkpoint) to this .npz file, for render --trace.
        shield: pibt: both modes behind a collision shield (agvsim.execution.shield): PIBT with
            priority inheritance over each AGV's move probabilities; no conflicts.
        execution: adg: both modes executed through the action-dependency graphs of short plans
            rolled out in the grid (agvsim.execution.rolled); deadlock-free out of step.
        execution_window: Steps rolled out per plan with --execution adg (default 8; >= 1).
        json: Print the means per mode and every episode's metrics as JSON instead of a table.
    """
    from ..metrics import LIFELONG_ROUTE_METRICS, ROUTE_METRICS, format_metric, throughput
    from ..rl.evaluate import evaluate_actor, evaluate_policy, summarise_runs
    from ..runspec import resolve_run

    positive(episodes=episodes, n_agvs=n_agvs, max_steps=max_steps)
    if checkpoint is None and policy is None:
        raise UsageError("evaluate needs --checkpoint F (a trained policy) or --policy NAME")
    name = one_actor(policy, checkpoint, default=None)
    if save_trace is not None:
        from ..atomic import check_writable

        check_writable(save_trace, "--save-trace")
    spec = resolve_run(
        policy=name, checkpoint=checkpoint, layout=layout, n_agvs=n_agvs, max_steps=max_steps,
        lifelong=lifelong, world=world, seed=seed,
    )  # fmt: skip
    actor, lay, grid = spec.actor, spec.layout, spec.config
    wrap = None
    if shield is not None or execution is not None or execution_window is not None:
        from ..execution.wrappers import wrapped  # refused here for a bad shield, execution or window

        def wrap(act):
            return wrapped(act, grid, world, shield=shield, execution=execution, window=execution_window)

        actor = wrap(actor)
    if checkpoint is not None:
        cfg, net = spec.actor.cfg, spec.actor.net  # the checkpoint, loaded once by the run spec
        cfg = dataclasses.replace(cfg, grid=grid)  # a local-observation one may have moved
        task_seed = (cfg.seed if cfg.world_seed is None else cfg.world_seed) if fixed else None
        runs = evaluate_policy(
            cfg, net, episodes=episodes, seed=seed, task_seed=task_seed, layout=lay, world=world, wrap=wrap
        )
        about = {"checkpoint": str(checkpoint), "method": cfg.method, "n_agvs": cfg.grid.n_agvs}
        about |= {"shield": shield} if shield is not None else {}
        about |= {"execution": execution} if execution is not None else {}
        title = f"{checkpoint}: {cfg.method}, {cfg.grid.n_agvs} AGVs"
        title += "" if shield is None else f", shield {shield}"
    else:
        task_seed = seed if fixed else None
        runs = {name: evaluate_actor(actor, lay, grid, episodes, seed, task_seed, world)}
        about = {"policy": name, "layout": lay.name, "n_agvs": grid.n_agvs}
        about |= {"execution": execution} if execution is not None else {}
        title = f"{name}: {grid.n_agvs} AGVs, layout {lay.name}"
    names = ROUTE_METRICS
    if grid.lifelong:  # no lifelong episode succeeds (success is nan): judge deliveries per 1000 steps
        names = LIFELONG_ROUTE_METRICS
        for results in runs.values():
            for episode in results:
                episode["throughput"] = throughput(episode)
    means = {mode: summarise_runs(results, names) for mode, results in runs.items()}
    if save_trace is not None:  # the run spec's actor: a checkpoint's acts greedily
        about["trace"] = str(_save_episode_trace(save_trace, actor, lay, grid, seed, task_seed, world))
    if json:
        print_json(
            {
                **about,
                "seed": seed,
                "episodes": episodes,
                "fixed": fixed,
                "world": world,
                **means,
                "runs": runs,
            }
        )
        return
    title += f", {episodes} episodes, seed {seed}{', fixed task set' if fixed else ''}, {world} world"
    rows = [(label(key), *(format_metric(key, m[key]) for m in means.values())) for key in names]
    console.print(table(title, ("metric", *means), rows))
    if save_trace is not None:
        print(f"trace of episode 0 ({actor.name}) saved to {save_trace}")


def _save_episode_trace(
    path: Path, actor, layout, grid, seed: int, task_seed: int | None, world: str
) -> Path:
    """Play episode 0 of ``seed`` again, recording it (the seed rule makes it the evaluated one), and save it."""
    from ..episode import make_world, run_episodes
    from ..traces import save_trace

    played = run_episodes(
        make_world(world, layout, grid), actor, 1, seed=seed, task_seed=task_seed, trace=True
    )
    return save_trace(
        path, played.traces[0], layout=layout, config=grid, world=world, actor=actor.name, seed=seed,
        episode=0, metrics=played.metrics[0],
    )  # fmt: skip


EXPERIMENT_HELP = (
    "Reproduce the paper: PPO-LSTM and plain PPO, for each fleet size of --n-agvs, task groups x seeds, "
    "each an independent training run; figures and tables go to --out-dir. --json prints every run's "
    "summary and evaluation as JSON instead of the markdown table."
)


def experiment_paper(argv: list[str]) -> None:
    """Reproduce the paper: both methods, 5 and 10 AGVs, groups x seeds; figures to renders/."""
    from ..rl.experiment import ExperimentConfig, run_experiment

    args = list(argv)
    as_json = pop_switch(args, "--json")
    cfg = parse(
        ExperimentConfig,
        args,
        "agvsim experiment paper",
        description=EXPERIMENT_HELP,
        aliases={"--n-agvs": "--fleets"},
    )
    results = run_experiment(cfg)
    if as_json:
        runs = [{k: v for k, v in r.items() if k != "rewards"} for r in results]
        print_json({"out_dir": str(cfg.out_dir), "runs": runs})
        return
    print(f"{len(results)} runs; figures and tables in {cfg.out_dir}/\n")
    print(Path(cfg.out_dir, "results.md").read_text(), end="")  # markdown: printed as is, never re-wrapped


def bench_train(
    n_agvs: tuple[int, ...] = (5, 10),
    iterations: int = 4,
    n_envs: int = 8,
    method: Literal["lstm", "mlp"] = "lstm",
    torch_threads: int = 1,
    epochs: int | None = None,
    obs: Literal["paper", "local"] = "paper",
    profile: bool = False,
    json: bool = False,
) -> None:
    """Agent-steps per second of the whole training loop (rollout plus PPO update).

    Args:
        n_agvs: Fleet sizes to measure.
        iterations: Timed iterations per fleet (after one warm-up), each an episode in every env.
        n_envs: Warehouses per iteration.
        method: lstm (the paper's) or mlp.
        torch_threads: Threads for torch.
        epochs: PPO epochs per iteration (default: the PPOConfig default).
        obs: paper (the paper's observation and network) or local (the fleet-scale window and CNN).
        profile: Instead, where an iteration's CPU time goes (world step, forward, backward, optimiser, ...).
        json: Print JSON (with the machine) instead of a table.
    """
    from ..bench import bench_train as run
    from ..bench import profile_train

    positive(n_agvs=n_agvs, iterations=iterations, n_envs=n_envs, torch_threads=torch_threads, epochs=epochs)
    if profile:
        for n in n_agvs:
            rows = profile_train(n, iterations, n_envs, method, torch_threads, epochs)
            columns = {
                "phase": lambda r: r["phase"],
                "part": lambda r: r["part"],
                "CPU ms/iteration": lambda r: f"{r['s_per_iteration'] * 1000:.1f}",
                "share": lambda r: f"{r['share']:.1%}",
            }
            title = f"agvsim bench train --profile ({method}, {n} AGVs, {n_envs} envs, CPU time)"
            print_bench("train-profile", title, [{"n_agvs": n, **r} for r in rows], columns, json)
        return
    rows = run(n_agvs, iterations, n_envs, method, torch_threads, epochs, obs)
    columns = {
        "n_agvs": lambda r: str(r["n_agvs"]),
        "agent-steps/s": lambda r: f"{r['agent_steps_per_s']:,.0f}",
        "env-steps/s": lambda r: f"{r['env_steps_per_s']:,.0f}",
        "s/iteration": lambda r: f"{r['s_per_iteration']:.2f}",
    }
    title = (
        f"agvsim bench train ({method}, {n_envs} envs, {rows[0]['epochs']} epochs, {torch_threads} thread(s))"
    )
    if obs != "paper":
        title = title.replace(f"({method},", f"({method}, {obs} observation,")
    print_bench("train", title, rows, columns, json)


__all__ = ["bench_train", "evaluate", "experiment_paper", "train"]
