"""``agvsim results``: every headline figure and table the README and docs quote, rerun from fixed seeds.

The docs include the files this writes (``--8<-- "renders/results/learned.md"``) instead of copying
numbers, so a figure in the docs is always one command away from being measured again. Five parts,
each runnable alone (``--only PART``), each writing under the output folder (``renders/``):

- ``learned`` (``results/learned.md``): every shipped checkpoint of ``assets/checkpoints/`` against
  PIBT and shortest-path on the same seeded episodes, greedy, with and without the PIBT collision
  shield; a paper-observation one on its own warehouse and fleet, a local-observation (fleet-scale)
  one on held-out task sets and warehouses (README "Fleet-scale policy", ``training/fleet_heldout.py``);
- ``planners`` (``results/planners.md``): every one-shot solver of the registry on seeded instances
  (50 AGVs on the paper warehouse, 200 and 400 agents on the 63 x 161 MovingAI-style warehouse):
  solved, sum of costs over the lower bound, seconds to the plan;
- ``validation`` (``results/validation.md`` and ``validate/NAME/``): the shipped generalists and
  shortest-path up the fidelity ladder, with and without back-off 4 (``agvsim validate``);
- ``training`` (``results/training.md``): the 60 runs of ``agvsim experiment paper``, reformatted
  from their committed per-run table ``paper/results.csv`` (about 50 minutes to retrain on 2 cores,
  so that file is this part's input, not something it recomputes);
- ``compare`` (``compare/``): ``agvsim compare`` with every shipped checkpoint.

Seeds are constants of this module, fixed before the figures were looked at. Wall-clock columns
(:data:`TIMING_LABELS`) depend on the machine; everything else is the same bit for bit on a rerun,
except the rows of anytime solvers (``Solver.anytime``), which improve until their time limit. ``quick``
runs every part small, in seconds, to test the command; its files say so in their first line.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .atomic import write_text_atomic
from .compare import CompareConfig, compare_metric, run_compare, write_compare
from .metrics import nan_mean

PARTS = ("learned", "planners", "validation", "training", "compare")
CHECKPOINTS = Path("assets/checkpoints")
"""The shipped checkpoints: every ``*.pt`` file here is measured (``learned``, ``compare``)."""
EVAL_SEED = 12345
"""Seed of the task sets a paper-observation checkpoint is measured on (README "Collision shield")."""
EVAL_EPISODES = 100
SEED = 777
"""Seed of the fleet-scale policy's held-out task sets, fixed before any figure was looked at
(training and ``--keep best`` use other seeds)."""
HELDOUT = "family:heldout:7"
"""The held-out family's warehouse (34 x 42 cells), never trained on, fixed before looking."""
ACTORS = ("learned", "learned+shield", "pibt", "shortest-path")
"""The rows of each learned case: the checkpoint greedy, behind ``--shield pibt``, and two baselines."""
PLANNER_SECONDS = "seconds to the plan, mean (wall)"
FIRST_SECONDS = "seconds to the first plan, mean (wall)"
TIMING_LABELS = (
    PLANNER_SECONDS,
    FIRST_SECONDS,
    compare_metric("plan_ms").label,
    compare_metric("lifelong_plan_ms").label,
)
"""Column headers whose values are wall-clock times (the rest of every table is deterministic)."""

Log = Callable[[str], None]


def caption(part: str, quick: bool, about: str) -> str:
    """The first line of a part's file: the exact command that regenerates it, and what it measured."""
    command = f"agvsim results --only {part}" + (" --quick" if quick else "")
    quick_note = " **Quick run: reduced settings, not the headline figures.**" if quick else ""
    return f"*Regenerate with `{command}`: {about}*{quick_note}\n"


def markdown_table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A plain Markdown table (no padding, so that files diff cleanly)."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _num(value: float, fmt: str) -> str:
    return "—" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, fmt)


# ---------------------------------------------------------------------- learned routing
def actor_runs(
    checkpoint: str | Path,
    actor: str,
    episodes: int,
    seed: int,
    layout: str | None = None,
    n_agvs: int | None = None,
    steps: int | None = None,
    lifelong: bool | None = None,
) -> list[dict[str, float]]:
    """Metrics of ``episodes`` seeded episodes of one actor on a checkpoint's case.

    ``actor`` is one of :data:`PAPER_ACTORS`: the checkpoint greedy (``learned``), drawing from
    its policy (``learned, sampled``), greedy behind the PIBT collision shield
    (``learned+shield``), or a baseline actor by name. The case is the checkpoint's own layout,
    fleet, episode length and mode, each moved where given (only a local-observation checkpoint
    moves). Every actor is scored with the paper's reward (the sign of straight-line progress)
    whatever shaping trained the checkpoint, so rows compare.
    """
    from .actors import make_actor
    from .execution.wrappers import wrapped
    from .reward import RewardConfig
    from .rl.evaluate import evaluate_actor, evaluate_policy
    from .runspec import resolve_run

    moved = {"layout": layout, "n_agvs": n_agvs, "max_steps": steps}
    spec = resolve_run(checkpoint=checkpoint, **{k: v for k, v in moved.items() if v is not None})
    mode = {} if lifelong is None else {"lifelong": lifelong}
    grid = replace(spec.config, progress="euclidean", reward=RewardConfig(), **mode)
    if not actor.startswith("learned"):
        return evaluate_actor(make_actor(actor, spec.layout, grid), spec.layout, grid, episodes, seed)
    cfg = replace(spec.actor.cfg, grid=grid)
    shielded = actor.endswith("shield")
    wrap = (lambda act: wrapped(act, grid, "grid", shield="pibt")) if shielded else None
    how = "sampled" if actor.endswith("sampled") else "greedy"
    return evaluate_policy(cfg, spec.actor.net, episodes, seed, layout=spec.layout, modes=(how,), wrap=wrap)[
        how
    ]


PAPER_ACTORS = ("learned", "learned, sampled", "learned+shield", "pibt", "shortest-path")
"""The rows of a paper-observation checkpoint's case (``agvsim evaluate``'s greedy and sampled
columns, the greedy policy behind ``--shield pibt``, and two baselines)."""


def summary_row(runs: Sequence[dict[str, float]], n_agvs: int, steps: int) -> dict[str, float]:
    """Means over episodes: tasks, tasks per 1000 steps, sum of rewards, success, refused moves
    (conflicts and obstacle hits) per AGV-step."""

    def mean(key):
        return float(nan_mean([run[key] for run in runs]))

    refused = mean("conflicts") + mean("obstacle_hits")
    return {
        "tasks": mean("tasks_done"),
        "tasks_per_1000": mean("tasks_done") * 1000 / steps,
        "reward": mean("reward"),
        "success": mean("success"),
        "refused_per_agv_step": refused / (n_agvs * steps),
    }


def shipped_checkpoints(folder: Path = CHECKPOINTS) -> list[Path]:
    """Every shipped checkpoint, by name."""
    return sorted(Path(folder).glob("*.pt"))


def _own_case_table(paths: Sequence[Path], episodes: int, lifelong: bool, log: Log) -> str:
    """Each paper-observation checkpoint of ``paths`` on its own case, one row per actor."""
    from .metrics import throughput
    from .rl.evaluate import summarise_runs
    from .runspec import resolve_run

    shown = ("tasks_done", "waits", "conflicts", "reward", "success", "obstacle_hits")
    shown = tuple(k for k in shown if not (lifelong and k == "success"))
    formats = {"tasks_done": ".2f", "reward": ".0f", "success": ".2f"}
    rows = []
    for path in paths:
        config = resolve_run(checkpoint=path).config
        for actor in PAPER_ACTORS:
            begin = time.perf_counter()
            runs = actor_runs(path, actor, episodes, EVAL_SEED)
            means = summarise_runs(runs)
            row = [f"`{path.stem}`", str(config.n_agvs), actor]
            row += [_num(float(nan_mean([throughput(r) for r in runs])), ".0f")] if lifelong else []
            rows.append(row + [_num(means[k], formats.get(k, ".1f")) for k in shown])
            log(f"learned {path.stem} {actor}: {time.perf_counter() - begin:.1f} s")
    head = ["checkpoint", "AGVs", "actor", *(["tasks per 1000 steps"] if lifelong else [])]
    labels = {"tasks_done": "tasks done", "reward": "sum of rewards", "obstacle_hits": "obstacle hits"}
    return markdown_table([*head, *(labels.get(k, k) for k in shown)], rows)


def _fleet_rows(path: Path, episodes: int, log: Log, **case) -> dict[str, dict]:
    """:func:`summary_row` of each of :data:`ACTORS` on one case of a local-observation checkpoint."""
    rows = {}
    for actor in ACTORS:
        begin = time.perf_counter()
        runs = actor_runs(path, actor, episodes, SEED, **case)
        rows[actor] = summary_row(runs, case["n_agvs"], case["steps"])
        log(
            f"learned {path.stem} {case['layout']} {case['n_agvs']} AGVs {actor}: {time.perf_counter() - begin:.1f} s"
        )
    return rows


def _fleet_tables(path: Path, quick: bool, log: Log) -> list[str]:
    """A fleet-scale checkpoint, held out: lifelong on two warehouses, episode mode on ``paper``."""
    episodes, steps = (1, 50) if quick else (2, 500)
    cases = (("warehouse-10x10", 10),) if quick else tuple(
        (lay, n) for lay in ("warehouse-10x10", HELDOUT) for n in (10, 50, 100, 200)
    )  # fmt: skip
    body = []
    for lay, n in cases:
        by = _fleet_rows(path, episodes, log, layout=lay, n_agvs=n, steps=steps, lifelong=True)
        pibt = by["pibt"]["tasks_per_1000"]
        body.append(
            [f"`{lay}`", str(n), *(_num(by[a]["tasks_per_1000"], ".0f") for a in ACTORS)]
            + [_pct(by["learned+shield"]["tasks_per_1000"] / pibt), _pct(by["learned"]["tasks_per_1000"] / pibt)]
            + [f"{by['learned']['refused_per_agv_step']:.3f}, {by['shortest-path']['refused_per_agv_step']:.3f}"]
        )  # fmt: skip
    head = ("layout", "AGVs", "learned", "learned + shield", "PIBT", "shortest-path", "shielded / PIBT")
    head += ("unshielded / PIBT", "refused per AGV-step: learned, shortest-path")
    out = [
        f"**`{path.stem}`, lifelong, held out** ({_plural(episodes, 'episode')} of {steps} steps per case, "
        f"seed {SEED}; throughput in tasks per 1000 steps):\n",
        markdown_table(head, body),
    ]
    episodes = 2 if quick else 100
    body = []
    for n in (5,) if quick else (5, 10):
        by = _fleet_rows(path, episodes, log, layout="paper", n_agvs=n, steps=50, lifelong=False)
        for actor, row in by.items():
            body.append([str(n), actor, _num(row["tasks"], ".2f"), _num(row["reward"], ".0f")])
            body[-1] += [_num(row["success"], ".2f"), _num(row["refused_per_agv_step"], ".4f")]
    out.append(
        f"**`{path.stem}`, episode mode on `paper`** ({episodes} held-out task sets of seed {SEED}, 50 steps, "
        "one task per AGV):\n"
    )
    head = ("AGVs", "actor", "tasks done", "sum of rewards", "success", "refused moves per AGV-step")
    out.append(markdown_table(head, body))
    return out


def learned_markdown(quick: bool, log: Log, folder: Path = CHECKPOINTS) -> str:
    """``learned.md``: each shipped checkpoint beside PIBT and shortest-path (see the module docstring)."""
    from .runspec import resolve_run

    episodes = 2 if quick else EVAL_EPISODES
    by_kind: dict[str, list[Path]] = {"episode": [], "lifelong": [], "local": []}
    for path in shipped_checkpoints(folder):
        config = resolve_run(checkpoint=path).config
        by_kind["local" if config.obs == "local" else "lifelong" if config.lifelong else "episode"].append(
            path
        )
    parts = [
        caption(
            "learned",
            quick,
            "policies on seeded task sets, greedy unless said, every actor scored with the paper's reward.",
        )
    ]
    for kind in ("episode", "lifelong"):
        if by_kind[kind]:
            steps = (
                "50-step episodes, one task per AGV" if kind == "episode" else "lifelong, 100-step episodes"
            )
            parts.append(
                f"**The shipped paper-observation checkpoints, {steps}**, on their own warehouse (`paper`) and "
                f"fleet ({_plural(episodes, 'task set')} of seed {EVAL_SEED}: `agvsim evaluate --checkpoint F "
                f"--episodes {episodes} --seed {EVAL_SEED} [--shield pibt]`; waits, conflicts and obstacle hits "
                "per episode):\n"
            )
            parts.append(_own_case_table(by_kind[kind], episodes, kind == "lifelong", log))
    for path in by_kind["local"]:
        parts += _fleet_tables(path, quick, log)
    return "\n".join(parts)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _pct(x: float) -> str:
    return "—" if not np.isfinite(x) else f"{100 * x:.0f} %"


# ---------------------------------------------------------------------- planners
@dataclass(frozen=True)
class PlanCase:
    """Seeded instances of one kind: ``task`` (pick cell, nearest output point, parking cell, as the
    grid world runs them) or ``random`` (distinct random starts and goals, the MAPF benchmark kind)."""

    layout: str
    """A preset, or ``mapf`` for the 63 x 161 MovingAI-style warehouse."""
    n_agents: int
    kind: str
    seeds: tuple[int, ...]
    time_limit: float

    def label(self) -> str:
        name = "63 x 161 MovingAI-style warehouse" if self.layout == "mapf" else f"`{self.layout}`"
        kind = "one task each" if self.kind == "task" else "random starts and goals"
        return f"{name}, {self.n_agents} agents, {kind}"


PLAN_CASES = (
    PlanCase("paper", 10, "task", tuple(range(10)), 5.0),
    PlanCase("paper", 50, "task", tuple(range(10)), 5.0),
    PlanCase("paper", 50, "random", tuple(range(10)), 5.0),
    PlanCase("mapf", 200, "random", (0, 1, 2), 5.0),
    PlanCase("mapf", 400, "random", (0, 1, 2), 5.0),
)
"""The planner table's instances: seeds 0-9 (0-2 at 200 and 400 agents), 5 s each."""
QUICK_PLAN_CASES = (PlanCase("small", 4, "task", (0, 1), 2.0), PlanCase("paper", 10, "random", (0,), 2.0))


def _plan_layout(name: str):
    from .layout import resolve_layout
    from .layout.mapf import mapf_warehouse

    return mapf_warehouse() if name == "mapf" else resolve_layout(name)


def plan_rows(case: PlanCase, solvers: Sequence[str], log: Log) -> list[list[str]]:
    """One row per solver: solved (and checked by the independent validator), sum of costs over
    the lower bound (mean and max over solved instances), seconds to the plan."""
    from .planners import lower_bound, random_instance, task_instance, validate_plan
    from .planners.solvers import SOLVERS, fits

    layout = _plan_layout(case.layout)
    draw = {"task": task_instance, "random": random_instance}[case.kind]
    instances = [draw(layout, case.n_agents, np.random.default_rng(seed)) for seed in case.seeds]
    bounds = [lower_bound(layout, starts, goals) for starts, goals in instances]
    rows = []
    for name in solvers:
        if not fits(name, case.n_agents):
            continue
        begin = time.perf_counter()
        ratios, seconds, firsts = [], [], []
        for seed, (starts, goals), bound in zip(case.seeds, instances, bounds, strict=True):
            result = SOLVERS[name].solve(layout, starts, goals, time_limit=case.time_limit, seed=seed)
            if result.solved and validate_plan(layout, starts, result.paths, goals=goals).ok:
                ratios.append(result.sum_of_costs / bound)
                seconds.append(result.seconds)
                firsts.append(result.stats.get("first_seconds", result.seconds))  # anytime: its first plan
        solved = f"{len(ratios)}/{len(instances)}"
        ratio = f"{np.mean(ratios):.2f} ({max(ratios):.2f})" if ratios else "—"
        rows.append(
            [
                case.label(),
                name,
                solved,
                ratio,
                *(_num(float(np.mean(t)) if t else None, ".2f") for t in (firsts, seconds)),
            ]
        )
        log(f"planners {case.label()} {name}: {time.perf_counter() - begin:.1f} s")
    return rows


def planners_markdown(quick: bool, log: Log) -> str:
    """``planners.md``: every registered solver on the seeded instances of :data:`PLAN_CASES`."""
    from .planners.solvers import SOLVERS

    cases = QUICK_PLAN_CASES if quick else PLAN_CASES
    anytime = [name for name, entry in SOLVERS.items() if entry.anytime]  # rows that depend on the machine
    solvers = [name for name in SOLVERS if not (quick and name in anytime)]
    rows = [row for case in cases for row in plan_rows(case, solvers, log)]
    limits = sorted({c.time_limit for c in cases})
    about = (
        f"one-shot solvers (`agvsim plan --solver NAME`) on seeded instances, {' or '.join(f'{t:g}' for t in limits)} s "
        "each; a plan counts as solved when the independent plan checker accepts it. Lower bound: the sum of "
        "single-agent shortest paths through each goal sequence. "
        + " and ".join(f"`{a}`" for a in anytime)
        + " improve until the time limit, so their rows depend on the machine's speed"
        + (" (left out of the quick run)" if quick else "")
        + "; so do the seconds (an anytime solver's first plan comes before its last)."
    )
    head = (
        "instances",
        "solver",
        "solved",
        "sum of costs / lower bound, mean (max)",
        FIRST_SECONDS,
        PLANNER_SECONDS,
    )
    return caption("planners", quick, about) + "\n" + markdown_table(head, rows)


# ---------------------------------------------------------------------- validation
@dataclass(frozen=True)
class Ladder:
    """One ``agvsim validate`` run of the headline: its report folder name and settings."""

    name: str
    label: str
    checkpoint: str | None = None
    policy: str | None = None
    n_agvs: int = 5
    episodes: int = 10
    backoff: int | None = None
    shield: str | None = None
    execution: str | None = None
    planar: bool = False
    """Play the ``planar`` rung too (``agvsim.validate.ALL_RUNGS``; else ``RUNGS``)."""
    video: bool = True
    """Film an asynchronous episode (the ADG ladders do not: their episodes run two to three
    minutes of simulated time, and the machine's time goes to the rungs)."""

    @property
    def variant(self) -> bool:
        """A row under the one before (the same actor with an execution layer): no delivery ratio."""
        return self.backoff is not None


LADDERS = (
    Ladder(
        "generalist-5agv-lstm", "5-AGV generalist", checkpoint="assets/checkpoints/generalist-5agv-lstm.pt"
    ),
    Ladder(
        "generalist-5agv-lstm-backoff",
        "+ back-off 4",
        "assets/checkpoints/generalist-5agv-lstm.pt",
        backoff=4,
    ),
    Ladder(
        "generalist-10agv-lstm",
        "10-AGV generalist",
        "assets/checkpoints/generalist-10agv-lstm.pt",
        episodes=20,
    ),
    Ladder(
        "generalist-10agv-lstm-backoff",
        "+ back-off 4",
        "assets/checkpoints/generalist-10agv-lstm.pt",
        episodes=20,
        backoff=4,
    ),  # fmt: skip
    Ladder("shortest-path", "shortest-path, 5 AGVs", policy="shortest-path"),
    Ladder("shortest-path-backoff", "+ back-off 4", policy="shortest-path", backoff=4),
    Ladder(
        "pibt-adg-10agv",
        "PIBT, ADG, 10 AGVs",
        policy="pibt",
        n_agvs=10,
        execution="adg",
        planar=True,
        video=False,
    ),
    Ladder(
        "fleet-paper-episode-adg-10agv",
        "fleet policy, shield, ADG, 10 AGVs",
        "assets/checkpoints/fleet-paper-episode-lstm.pt",
        n_agvs=10,
        shield="pibt",
        execution="adg",
        planar=True,
        video=False,
    ),
)
"""The ladders the validation headline shows, seed 0 (README "Our own policies on the ladder")."""
QUICK_RUNGS = ("async-grid",)


def run_ladders(out: Path, quick: bool, log: Log) -> None:
    """Play every ladder of :data:`LADDERS` into ``out/NAME/`` (quick: one episode, grid and async grid)."""
    from .validate import ALL_RUNGS, RUNGS, ValidateConfig, run_validation

    for ladder in LADDERS:
        begin = time.perf_counter()
        run_validation(
            ValidateConfig(
                policy=ladder.policy,
                checkpoint=ladder.checkpoint,
                n_agvs=ladder.n_agvs,
                episodes=1 if quick else ladder.episodes,
                seed=0,
                rungs=QUICK_RUNGS if quick else ALL_RUNGS if ladder.planar else RUNGS,
                name=ladder.name,
                out_dir=str(out),
                workers=1 if quick else 2,
                video=ladder.video and not quick,
                backoff=ladder.backoff,
                shield=ladder.shield,
                execution=ladder.execution,
            )
        )
        log(f"validation {ladder.name}: {time.perf_counter() - begin:.1f} s")


def validation_markdown(reports: Path, quick: bool) -> str:
    """``validation.md`` from the ``report.json`` of each ladder under ``reports``: completion,
    deadlocks and (without back-off) delivery ratio per rung."""
    played = {ladder.name: json.loads((Path(reports) / ladder.name / "report.json").read_text())["rungs"]
              for ladder in LADDERS}  # fmt: skip
    order = ["grid", *[r for r in _rung_order() if r != "grid" and any(r in rs for rs in played.values())]]
    head, rows = ("actor", "figure", *order), []
    for ladder in LADDERS:
        rungs = played[ladder.name]

        def row(figure, cell, rungs=rungs):
            return ["", figure, *(cell(rungs[r]["summary"]) if r in rungs else "—" for r in order)]

        rows.append(row("completion (%)", lambda s: _num(s["completion"], "g")))
        rows[-1][0] = ladder.label if ladder.variant else f"**{ladder.label}**"
        rows.append(row("deadlocks", lambda s: _num(s["deadlocks"], ".2f")))
        if not ladder.variant:
            rows.append(row("delivery ratio", _delivery_ratio))
    episodes = "1 episode of seed 0, the grid and the asynchronous grid" if quick else (
        "10 episodes of seed 0 (20 for the 10-AGV generalist), every rung"
    )  # fmt: skip
    about = (
        f"`agvsim validate` of each actor, {episodes}; reports in `renders/validate/NAME/`. "
        "Completion in % of the tasks, deadlocks per episode, delivery ratio: delivery time measured in "
        "physics over the grid world's estimate."
    )
    return caption("validation", quick, about) + "\n" + markdown_table(head, rows)


def _rung_order() -> tuple[str, ...]:
    from .validate import ALL_RUNGS

    return ALL_RUNGS


def _delivery_ratio(summary: dict) -> str:
    measured = summary.get("delivery_time_measured", math.nan)
    return _num(measured / summary["delivery_time"], ".1f")


# ---------------------------------------------------------------------- training
TRAINING_INPUT = Path("paper/results.csv")
"""The per-run table of ``agvsim experiment paper --workers 2`` (60 runs, about 50 minutes on
2 cores), under the output folder: the training part reformats it instead of retraining."""


def experiment_records(text: str) -> list[dict]:
    """The rows of an experiment's ``results.csv`` as the run records its report is built from
    (:func:`agvsim.rl.experiment.results_table`): the CSV's columns, with the last-50-episode mean
    standing for the episodes' rewards."""
    from .metrics import ROUTE_METRICS

    records = []
    for row in csv.DictReader(text.splitlines()):
        conv = row["converged_episode"]
        records.append(
            {
                "config": {
                    "grid": {"n_agvs": int(row["n_agvs"])},
                    "method": row["method"],
                    "world_seed": int(row["group"]),
                    "seed": int(row["seed"]),
                },
                "summary": {
                    "episodes": int(row["episodes"]),
                    "converged_episode": None if conv in ("", "None") else int(conv),
                    "converged_env_steps": row["converged_env_steps"],
                    "wall_s": float(row["wall_s"]),
                    "agent_steps_per_s": float(row["agent_steps_per_s"]),
                },
                "rewards": [float(row["final_reward"])],
                "best": {"score": float(row["best_known"]), "actor": row["best_actor"]},
                "share_of_best": float(row["share_of_best"]),
                "target_met": bool(int(row["target_met"])),
                "greedy": {m: float(row[f"greedy_{m}"]) for m in ROUTE_METRICS if f"greedy_{m}" in row},
            }
        )
    return records


def training_markdown(root: Path, quick: bool) -> str:
    """``training.md``: the experiment's table per fleet and method and the paper's two claims."""
    from .rl.experiment import results_table, verdict

    source = Path(root) / TRAINING_INPUT
    records = experiment_records(source.read_text())
    about = (
        f"reformats `renders/{TRAINING_INPUT}` (one row per run of `agvsim experiment paper --workers 2`: 5 task groups x "
        "3 seeds x PPO-LSTM and PPO x 5 and 10 AGVs, 800 episodes; about 50 minutes on 2 cores, so it is "
        "this part's input and is not retrained). A run meets the target when its greedy final policy reaches "
        "95 % of its task set's best known score B (90 % with 10 AGVs), delivers at least 95 % of its tasks "
        "and hits no obstacle."
    )
    # the same file with --quick: there is nothing to reduce
    return caption("training", False, about) + "\n" + results_table(records)[1] + "\n" + verdict(records)


# ---------------------------------------------------------------------- compare
CLOCK_FREE = ("shortest-path", "pibt")
"""The planners of the quick comparison: ``prioritised`` and ``cbs`` fall back to a simpler plan
when their time limit runs out, so on a loaded machine their rows change from run to run."""


def compare_config(quick: bool, folder: Path = CHECKPOINTS) -> CompareConfig:
    """The committed comparison: paper, warehouse-10x10 and the held-out warehouse at 5, 10 and 50
    AGVs with every shipped checkpoint, the defaults otherwise (README "Best known score, comparison")."""
    checkpoints = tuple(str(p) for p in shipped_checkpoints(folder))
    if quick:  # only planners without a wall-clock limit, so two quick runs agree on a busy machine
        return CompareConfig(
            layouts=("paper",), fleets=(5,), checkpoints=checkpoints, episodes=1, max_steps=40,
            lifelong_steps=60, sweep_fleets=(10,), sweep_steps=40, planners=CLOCK_FREE,
            sweep_planners=CLOCK_FREE,
        )  # fmt: skip
    return CompareConfig(
        layouts=("paper", "warehouse-10x10", HELDOUT), fleets=(5, 10, 50), checkpoints=checkpoints
    )


# ---------------------------------------------------------------------- all of it
def run_results(
    parts: Sequence[str], quick: bool, out: Path, log: Log, root: Path = Path("renders")
) -> list[Path]:
    """Run ``parts`` (of :data:`PARTS`, in that order) into ``out``; the files written.

    ``root`` holds the inputs that are not recomputed (the training part's ``paper/results.csv``);
    it is ``out`` itself when that has them.
    """
    unknown = [p for p in parts if p not in PARTS]
    if unknown:
        raise ValueError(f"--only: unknown part {unknown[0]!r}: expected some of {', '.join(PARTS)}")
    out = Path(out)
    tables = out / "results"
    written: list[Path] = []
    source = out if (out / TRAINING_INPUT).is_file() else Path(root)
    if "training" in parts and not (source / TRAINING_INPUT).is_file():
        raise ValueError(f"{source / TRAINING_INPUT}: the training part's input not found")
    if {"learned", "compare"} & set(parts) and not shipped_checkpoints():
        raise ValueError(f"{CHECKPOINTS}: no shipped checkpoint (*.pt) found; run from the repository root")
    for part in (p for p in PARTS if p in parts):
        begin = time.perf_counter()
        if part == "learned":
            written.append(write_text_atomic(tables / "learned.md", learned_markdown(quick, log)))
        elif part == "planners":
            written.append(write_text_atomic(tables / "planners.md", planners_markdown(quick, log)))
        elif part == "validation":
            run_ladders(out / "validate", quick, log)
            written.append(
                write_text_atomic(tables / "validation.md", validation_markdown(out / "validate", quick))
            )
        elif part == "training":
            written.append(write_text_atomic(tables / "training.md", training_markdown(source, quick)))
        else:
            cfg = compare_config(quick)
            cases, sweep = run_compare(cfg, log=log)
            written += write_compare(cfg, cases, sweep, out / "compare")
        log(f"results {part}: {time.perf_counter() - begin:.0f} s")
    return written
