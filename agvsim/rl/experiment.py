"""``agvsim experiment paper``: the paper's comparison, PPO-LSTM vs plain PPO, 5 and 10 AGVs.

The paper trains both methods in several *experiment groups*, each a different random set of
outbound tasks, and reports the sum of rewards per episode (its Fig. 3: mean line and min-max
band per method), the steps needed to converge per group (its Fig. 4) and route metrics. Here a
group is one fixed task set (start cells, tasks, assignment): episode 0 of world seed ``group``, every
(fleet, method, group, seed) is an independent training run, and the runs go through a
pluggable executor. Runs are not stopped at convergence, so every curve spans the whole budget;
the convergence episode and env steps are recorded all the same.

Outputs (``out_dir``): ``fig3_rewards.png``, ``fig4_convergence.png``, ``results.csv`` (one row
per run) and ``results.md`` (the table per fleet and method).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from ..atomic import write_text_atomic
from ..grid import GridConfig
from ..metrics import ROUTE_METRICS, format_metric, nan_mean
from ..metrics import label as metric_label
from ..plots import pyplot, save_png
from ..typed import FOLDER_NAME, check, is_folder_name, non_empty, setting
from .config import PAPER_PPO, PPOConfig, TrainConfig, from_dict, to_dict
from .evaluate import evaluate_policy, summarise_runs
from .executors import make_executor


@dataclass(frozen=True)
class ExperimentConfig:
    """The grid of runs and where their results go."""

    name: str = setting("paper", test=is_folder_name, says=FOLDER_NAME)
    """Experiment name: run folders go to ``runs_dir/name``."""
    fleets: tuple[int, ...] = setting((5, 10), ge=1, test=non_empty, says="a non-empty list of integers >= 1")
    """Fleet sizes (the paper: 5 and 10 AGVs)."""
    methods: tuple[Literal["lstm", "mlp"], ...] = setting(
        ("lstm", "mlp"), test=non_empty, says='a non-empty list of "lstm", "mlp"'
    )
    """``lstm`` (the paper's method) and ``mlp`` (plain PPO, its comparison method)."""
    groups: int = setting(5, ge=1)
    """Experiment groups: different random outbound task sets, group g being the fixed task set of
    world seed g (episode 0 of that seed; no choosing of easy sets)."""
    seeds: int = setting(3, ge=1)
    """Training seeds per group."""
    episodes: int = setting(800, ge=1)
    """Episode budget per run (the paper: 800)."""
    n_envs: int = setting(8, ge=1)
    """Warehouses per iteration in each run."""
    eval_episodes: int = setting(8, ge=1)
    """Sampled evaluation episodes per run (plus one greedy) on the run's own task set."""
    layout: str = setting("paper", test=non_empty, says="a preset name or a layout file")
    """Preset name or layout file."""
    runs_dir: str = setting("runs/experiments", test=non_empty, says="a folder path")
    """Where the run folders go."""
    out_dir: str = setting("renders/paper", test=non_empty, says="a folder path")
    """Where figures and tables go."""
    executor: Literal["local", "ray"] = "local"
    """``local`` (process pool) or ``ray``."""
    workers: int = setting(2, ge=1)
    """Runs at once on this machine (local executor, or a Ray started here)."""
    ray_address: str | None = None
    """Address of a running Ray cluster (``ray`` executor); none starts a local one."""
    settings: Literal["default", "paper"] = "default"
    """``default``: every run trains with ``shared`` and ``ppo`` below (by default what
    ``agvsim train`` uses, the settings that converge here); ``paper``: the literal reading of the
    paper's Table 1 instead (one actor and critic per AGV, ``PAPER_PPO``), whatever ``shared`` and
    ``ppo`` say."""
    shared: bool = True
    """One network for the whole fleet (no AGV index is added: the observation tells AGVs apart by
    where they are and where they go); the paper gives every AGV its own actor and critic."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyper-parameters of every run (default: this project's, see the README's training section)."""
    best_rounds: int = setting(4, ge=1)
    """Batches of 4 seeded episodes each planner (and ``shortest-path``) plays on a task set to
    find its best known score B (a fixed count, not a time limit, so B is the same on every machine)."""
    target: tuple[float, ...] = setting((0.95, 0.90), gt=0, le=1, test=non_empty, says="fractions in (0, 1]")
    """Share of B a run's greedy policy must reach, per fleet of ``fleets`` (the last value serves any
    further fleets): the issue's 95 % for 5 AGVs, 90 % for 10."""
    min_tasks: float = setting(0.95, ge=0, le=1)
    """Share of its tasks a run's greedy policy must deliver (with no obstacle hit) to count."""

    def validate(self) -> None:
        """Raise :class:`~agvsim.typed.ConfigError` naming the first bad field (flags come from tyro)."""
        check(self)


def plan(cfg: ExperimentConfig) -> list[TrainConfig]:
    """Every run of the experiment, fleets first, then methods, groups and seeds."""
    shared, ppo = (False, PAPER_PPO) if cfg.settings == "paper" else (cfg.shared, cfg.ppo)
    runs = []
    for n in cfg.fleets:
        for method in cfg.methods:
            for group in range(cfg.groups):
                for seed in range(cfg.seeds):
                    runs.append(
                        TrainConfig(
                            name=f"{n}agv-{method}-g{group}-s{seed}",
                            layout=cfg.layout,
                            method=method,
                            n_envs=cfg.n_envs,
                            episodes=cfg.episodes,
                            seed=seed,
                            world_seed=group,
                            shared=shared,
                            fixed_tasks=True,
                            stop_on_convergence=False,
                            runs_dir=str(Path(cfg.runs_dir) / cfg.name),
                            grid=GridConfig(n_agvs=n),
                            ppo=ppo,
                        )
                    )
    return runs


def run_job(job: dict) -> dict:
    """Train one run (or finish it, if a checkpoint exists) and evaluate it. Top level for pickling."""
    from ..episode import tasks_per_episode
    from ..progress import log
    from .train import Trainer

    cfg = from_dict(TrainConfig, job["config"], "experiment job")
    label = f"experiment run {job['index'] + 1}/{job['total']} {cfg.name}" if "index" in job else cfg.name
    log(f"{label}: started")  # one line per run start and end: runs go side by side in other processes
    checkpoint = Path(cfg.runs_dir) / cfg.name / "checkpoint.pt"
    trainer = Trainer(cfg, resume=checkpoint.exists())
    summary = trainer.run(progress=False)
    log(f"{label}: done, {summary['episodes']} episodes in {summary['wall_s']:.0f} s")
    # The run's own task set (episode 0 of its world seed, exactly what it trained on): one greedy
    # episode (greedy episodes of one task set are all the same) and eval_episodes sampled ones.
    evaluation = {
        mode: evaluate_policy(
            cfg,
            trainer.net,
            episodes=n,
            seed=0,
            task_seed=cfg.world_seed,
            layout=trainer.layout,
            modes=(mode,),
        )[mode]
        for mode, n in (("greedy", 1), ("sampled", job["eval_episodes"]))
    }
    greedy = summarise_runs(evaluation["greedy"])
    return {
        "config": job["config"],
        "summary": summary,
        "rewards": [row["reward"] for row in trainer.rows],
        "tasks": tasks_per_episode(trainer.core),
        "greedy": greedy,
        "sampled": summarise_runs(evaluation["sampled"]),
    }


def best_job(job: dict) -> dict:
    """The best known score B of one task set (``agvsim best`` with a fixed number of rounds)."""
    from ..layout import resolve_layout
    from ..planners.best import search_best
    from ..progress import log

    layout = resolve_layout(job["layout"])
    grid = GridConfig(n_agvs=job["n_agvs"])
    found = search_best(layout, grid, job["group"], rounds=job["rounds"])
    log(f"best known score, {job['n_agvs']} AGVs, group {job['group']}: {found.score:.1f} ({found.actor})")
    return {
        "n_agvs": job["n_agvs"],
        "group": job["group"],
        "score": found.score,
        "actor": found.actor,
        "by_actor": found.by_actor,
    }


def run_experiment(
    cfg: ExperimentConfig, runs: list[TrainConfig] | None = None, report: bool = True
) -> list[dict]:
    """Find each task set's best known score, run every planned run (or ``runs``) through the
    configured executor, judge each run against its B, then write the report (unless ``report``
    is false: callers such as the ablation write their own)."""
    cfg.validate()  # before any executor starts or any run folder exists
    runs = plan(cfg) if runs is None else runs
    executor = make_executor(cfg.executor, cfg.workers, cfg.ray_address)
    try:
        sets = sorted({(r.grid.n_agvs, r.world_seed, r.layout) for r in runs})
        best = executor.map(
            best_job,
            [{"n_agvs": n, "group": g, "layout": lay, "rounds": cfg.best_rounds} for n, g, lay in sets],
        )
        jobs = [{"config": to_dict(r), "eval_episodes": cfg.eval_episodes} for r in runs]
        results = executor.map(
            run_job, [{**job, "index": i, "total": len(jobs)} for i, job in enumerate(jobs)]
        )
    finally:
        getattr(executor, "shutdown", lambda: None)()
    scores = {(b["n_agvs"], b["group"]): b for b in best}
    for r in results:
        judge(cfg, r, scores[_key(r)[0], _key(r)[2]])
    if report:
        write_report(cfg, results)
    return results


def target_share(cfg: ExperimentConfig, n_agvs: int) -> float:
    """The share of B a run with ``n_agvs`` AGVs must reach (``cfg.target``, per fleet of ``cfg.fleets``)."""
    k = cfg.fleets.index(n_agvs) if n_agvs in cfg.fleets else len(cfg.fleets) - 1
    return cfg.target[min(k, len(cfg.target) - 1)]


def judge(cfg: ExperimentConfig, result: dict, best: dict) -> None:
    """Add the run's verdict: its greedy score against its task set's best known score B."""
    g, share = result["greedy"], target_share(cfg, _key(result)[0])
    result["best"] = best
    result["share_of_best"] = g["reward"] / best["score"] if best["score"] > 0 else float("nan")
    result["target_met"] = bool(
        result["share_of_best"] >= share
        and g["tasks_done"] >= cfg.min_tasks * result["tasks"] - 1e-9
        and g["obstacle_hits"] == 0
    )


# ---------------------------------------------------------------------- report
def _key(result: dict) -> tuple[int, str, int, int]:
    c = result["config"]
    return c["grid"]["n_agvs"], c["method"], c["world_seed"], c["seed"]


def results_table(results: list[dict]) -> tuple[str, str]:
    """(CSV with one row per run, markdown table per fleet and method)."""
    fields = [
        "n_agvs",
        "method",
        "group",
        "seed",
        "episodes",
        "final_reward",
        "converged_episode",
        "converged_env_steps",
        "best_known",
        "best_actor",
        "share_of_best",
        "target_met",
    ]
    metrics = [m for m in ROUTE_METRICS if m != "success"]
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(fields + [f"greedy_{m}" for m in metrics] + ["wall_s", "agent_steps_per_s"])
    for r in sorted(results, key=_key):
        n, method, group, seed = _key(r)
        s = r["summary"]
        writer.writerow(
            [n, method, group, seed, s["episodes"], f"{final_reward(r):.1f}", s["converged_episode"]]
            + [s["converged_env_steps"], f"{r['best']['score']:.1f}", r["best"]["actor"]]
            + [f"{r['share_of_best']:.3f}", int(r["target_met"])]
            + [f"{r['greedy'][m]:.2f}" for m in metrics]
            + [f"{s['wall_s']:.1f}", f"{s['agent_steps_per_s']:.0f}"]
        )
    shown = ("path_length", "waits", "conflicts", "obstacle_hits", "tasks_done")
    md = [
        "| AGVs | method | runs | target met | greedy share of B | reward, last 50 episodes "
        "| converged (paper's rule) | episodes to converge | "
        + " | ".join(metric_label(m) for m in shown)
        + " | minutes per run |",
        "|---|---|---|---|---|---|---|---|" + "---|" * len(shown) + "---|",
    ]
    for (n, method), rs in _cells(results):
        finals = [final_reward(r) for r in rs]
        shares = [r["share_of_best"] for r in rs]
        conv = converged_episodes(rs)
        g = {m: nan_mean([r["greedy"][m] for r in rs]) for m in metrics}
        at = f"{np.mean(conv):.0f} ({min(conv)} to {max(conv)})" if conv else "—"
        md.append(
            f"| {n} | {LABEL[method]} | {len(rs)} | **{sum(r['target_met'] for r in rs)}/{len(rs)}** "
            f"| {_pct(np.mean(shares))} ({_pct(min(shares))} to {_pct(max(shares))}) "
            f"| {np.mean(finals):.1f} ({min(finals):.1f} to {max(finals):.1f}) | {len(conv)}/{len(rs)} | {at} | "
            + " | ".join(format_metric(m, g[m]) for m in shown)
            + f" | {np.mean([r['summary']['wall_s'] for r in rs]) / 60:.1f} |"
        )
    return out.getvalue(), "\n".join(md) + "\n"


def group_table(results: list[dict]) -> str:
    """Markdown: per fleet and task group, B, the paper's threshold and what each method reached."""
    methods = sorted({_key(r)[1] for r in results})
    head = "| AGVs | group | B (by) | shortest-path | paper's threshold | " + " | ".join(
        f"{LABEL[m]}: greedy, share of B (min to max) | {LABEL[m]}: converged, mean episode" for m in methods
    )
    md = [head + " |", "|---|---|---|---|---|" + "---|---|" * len(methods)]
    for n, group in sorted({(_key(r)[0], _key(r)[2]) for r in results}):
        rs = [r for r in results if (_key(r)[0], _key(r)[2]) == (n, group)]
        best = rs[0]["best"]
        threshold = rs[0]["summary"].get("threshold")
        row = [str(n), str(group), f"{best['score']:.0f} ({best['actor']})"]
        row += [f"{best['by_actor'].get('shortest-path', float('nan')):.0f}", _number(threshold)]
        for m in methods:
            mine = [r for r in rs if _key(r)[1] == m]
            if not mine:
                row += ["—", "—"]
                continue
            greedy = [r["greedy"]["reward"] for r in mine]
            shares = [r["share_of_best"] for r in mine]
            conv = converged_episodes(mine)
            row.append(
                f"{np.mean(greedy):.0f}, {_pct(np.mean(shares))} ({_pct(min(shares))} to {_pct(max(shares))})"
            )
            row.append(f"{len(conv)}/{len(mine)}" + (f", ep. {np.mean(conv):.0f}" if conv else ""))
        md.append("| " + " | ".join(row) + " |")
    return "\n".join(md) + "\n"


CLEAR_MARGIN = 0.05
"""Relative difference below which the report calls two methods level rather than one ahead:
with 15 runs per method, smaller gaps are well inside the spread between runs."""


def _compare(ours: float, theirs: float, lower_is_better: bool = False) -> str:
    """``holds`` / ``does not hold`` / ``no clear difference`` for "ours is better than theirs"."""
    gap = (theirs - ours if lower_is_better else ours - theirs) / max(abs(theirs), 1e-9)
    return (
        "holds" if gap > CLEAR_MARGIN else "does not hold" if gap < -CLEAR_MARGIN else "no clear difference"
    )


def verdict(results: list[dict]) -> str:
    """The paper's two claims, PPO-LSTM against plain PPO, per fleet, in numbers (markdown bullets).

    A claim holds when PPO-LSTM is ahead by more than :data:`CLEAR_MARGIN` on every figure it is
    judged by (rewards: the last-50-episode mean and the greedy final policy; convergence: runs
    converged, then the mean episode of convergence)."""
    lines = []
    for n in sorted({_key(r)[0] for r in results}):
        cell = {m: [r for r in results if _key(r)[:2] == (n, m)] for m in ("lstm", "mlp")}
        if not all(cell.values()):
            continue
        final = {m: np.mean([final_reward(r) for r in rs]) for m, rs in cell.items()}
        greedy = {m: np.mean([r["greedy"]["reward"] for r in rs]) for m, rs in cell.items()}
        words = {_compare(final["lstm"], final["mlp"]), _compare(greedy["lstm"], greedy["mlp"])}
        word = words.pop() if len(words) == 1 else "mixed"
        lines.append(
            f"- **{n} AGVs, claim 1 (PPO-LSTM gets higher rewards): {word}.** "
            f"Last-50-episode mean {final['lstm']:.1f} against {final['mlp']:.1f} for plain PPO; "
            f"greedy final policy {greedy['lstm']:.1f} against {greedy['mlp']:.1f} (runs: "
            f"{_span([final_reward(r) for r in cell['lstm']])} against {_span([final_reward(r) for r in cell['mlp']])})."
        )
        conv = {m: converged_episodes(rs) for m, rs in cell.items()}
        rate = {m: f"{len(conv[m])}/{len(cell[m])}" for m in cell}
        if len(conv["lstm"]) != len(conv["mlp"]):
            word = "holds" if len(conv["lstm"]) > len(conv["mlp"]) else "does not hold"
        elif conv["lstm"]:
            word = _compare(np.mean(conv["lstm"]), np.mean(conv["mlp"]), lower_is_better=True)
        else:
            word = "untested"
        detail = (
            f"episode {np.mean(conv['lstm']):.0f} against {np.mean(conv['mlp']):.0f} (mean over converged runs)"
            if conv["lstm"] and conv["mlp"]
            else "no run of one method converged"
        )
        wall = {m: np.mean([r["summary"]["wall_s"] for r in rs]) for m, rs in cell.items()}
        lines.append(
            f"- **{n} AGVs, claim 2 (PPO-LSTM converges in fewer steps): {word}.** Converged "
            f"{rate['lstm']} against {rate['mlp']} runs; {detail}. Wall time per run {wall['lstm']:.0f} s "
            f"against {wall['mlp']:.0f} s."
        )
    return "\n".join(lines) + "\n"


LABEL = {"lstm": "PPO-LSTM", "mlp": "PPO"}


def _cells(results: list[dict]) -> list[tuple[tuple[int, str], list[dict]]]:
    by_cell: dict[tuple[int, str], list[dict]] = {}
    for r in sorted(results, key=_key):
        by_cell.setdefault(_key(r)[:2], []).append(r)
    return sorted(by_cell.items())


def final_reward(result: dict) -> float:
    """Mean sum of rewards of the run's last 50 training episodes."""
    return float(np.mean(result["rewards"][-50:])) if result["rewards"] else float("nan")


def converged_episodes(results: list[dict]) -> list[int]:
    return [
        r["summary"]["converged_episode"] for r in results if r["summary"]["converged_episode"] is not None
    ]


def _span(values: list[float]) -> str:
    return f"{min(values):.0f} to {max(values):.0f}"


def _pct(x: float) -> str:
    return f"{100 * x:.0f} %"


def _number(x) -> str:
    return "—" if x is None else f"{x:.0f}"


def write_report(cfg: ExperimentConfig, results: list[dict]) -> None:
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table_csv, table_md = results_table(results)
    write_text_atomic(out / "results.csv", table_csv)
    shares = ", ".join(f"{_pct(target_share(cfg, n))} of B with {n} AGVs" for n in cfg.fleets)
    settings = (
        'the paper\'s literal Table 1 (`settings = "paper"`)'
        if cfg.settings == "paper"
        else (
            "this project's defaults" if (cfg.shared, cfg.ppo) == (True, PPOConfig()) else "custom settings"
        )
    )
    header = (
        f"# Experiment '{cfg.name}'\n\n{cfg.groups} task groups (world seeds 0 to {cfg.groups - 1}) x "
        f"{cfg.seeds} training seeds per method and fleet, {cfg.episodes} episodes per run on layout "
        f"'{cfg.layout}', trained with {settings}. B is each task set's best known score (the best of "
        f"shortest-path and the planners, {cfg.best_rounds} x 4 seeded episodes each). A run meets the "
        f"target when its greedy final policy reaches {shares}, delivers at least "
        f"{_pct(cfg.min_tasks)} of its tasks and hits no obstacle. Route metrics: the greedy episode of "
        "each final policy on its own task set, averaged over runs. Converged: the paper's rule "
        "(rolling mean of 20 episodes at or above the threshold for 10 episodes).\n\n"
    )
    body = header + table_md + "\n## Per task group\n\n" + group_table(results)
    body += "\n## The paper's claims\n\n" + verdict(results)
    write_text_atomic(out / "results.md", body)
    plot_rewards(results, out / "fig3_rewards.png")
    plot_convergence(results, cfg.episodes, out / "fig4_convergence.png")


COLOURS = {"lstm": "tab:blue", "mlp": "tab:red"}
LABELS = {"lstm": "PPO-LSTM (the paper's method)", "mlp": "PPO (comparison)"}


def plot_rewards(results: list[dict], path: Path) -> None:
    """Fig. 3: sum of rewards per episode, mean line and min-max band over groups and seeds."""
    plt = pyplot()
    fleets = sorted({_key(r)[0] for r in results})
    fig, axes = plt.subplots(1, len(fleets), figsize=(6 * len(fleets), 4), squeeze=False)
    for ax, n in zip(axes[0], fleets, strict=True):
        for method in ("lstm", "mlp"):
            curves = [r["rewards"] for r in results if _key(r)[:2] == (n, method)]
            if not curves:
                continue
            length = min(len(c) for c in curves)
            data = np.array([c[:length] for c in curves])
            x = np.arange(1, length + 1)
            ax.fill_between(x, data.min(0), data.max(0), color=COLOURS[method], alpha=0.2, linewidth=0)
            ax.plot(x, data.mean(0), color=COLOURS[method], label=LABELS[method], linewidth=1.2)
        ax.set_title(f"{n} AGVs")
        ax.set_xlabel("episode")
        ax.set_ylabel("sum of rewards per episode")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    save_png(fig, path, dpi=110)
    plt.close(fig)


def plot_convergence(results: list[dict], budget: int, path: Path) -> None:
    """Fig. 4: env steps to converge per group (mean over seeds); hatched bars never converged."""
    plt = pyplot()
    fleets = sorted({_key(r)[0] for r in results})
    fig, axes = plt.subplots(1, len(fleets), figsize=(6 * len(fleets), 4), squeeze=False)
    for ax, n in zip(axes[0], fleets, strict=True):
        groups = sorted({_key(r)[2] for r in results if _key(r)[0] == n})
        for k, method in enumerate(("lstm", "mlp")):
            for g in groups:
                rs = [r for r in results if _key(r)[:3] == (n, method, g)]
                if not rs:
                    continue
                steps = [r["summary"]["converged_env_steps"] for r in rs]
                ceiling = max(r["summary"]["env_steps"] for r in rs)
                done = [s for s in steps if s is not None]
                value = np.mean([s if s is not None else ceiling for s in steps])
                x = g + (k - 0.5) * 0.38
                hatch = None if len(done) == len(steps) else "//"
                ax.bar(
                    x,
                    value,
                    width=0.36,
                    color=COLOURS[method],
                    hatch=hatch,
                    edgecolor="black",
                    linewidth=0.5,
                    label=LABELS[method] if g == groups[0] else None,
                )
        ax.set_xticks(groups, [f"group {g + 1}" for g in groups])
        ax.set_title(f"{n} AGVs (hatched: not converged within {budget} episodes)")
        ax.set_ylabel("env steps to converge")
        ax.legend(fontsize=8)
    fig.tight_layout()
    save_png(fig, path, dpi=110)
    plt.close(fig)
