"""The ablation table: which reading of the paper makes PPO-LSTM route, and why.

    .venv/bin/python training/ablation.py [--episodes 400] [--groups 5] [--workers 2]

Every config in ``training/ablation/`` is one row: this project's defaults with one deviation
from the paper reverted (or, for ``path-progress``, one more deviation tried), plus ``default``
and ``paper`` (all of them reverted). Each row trains 5 AGVs with PPO-LSTM on the same task groups
(world seeds 0 to groups - 1) with the same training seed 0, is judged like ``agvsim experiment
paper`` (greedy final policy against the task set's best known score B) and goes into
``renders/paper/ablation.md`` and ``ablation.csv``. Run folders go to ``runs/ablation/``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
from pathlib import Path

import numpy as np

from agvsim.atomic import write_text_atomic
from agvsim.rl.config import load_config
from agvsim.rl.experiment import ExperimentConfig, converged_episodes, final_reward, run_experiment

ROWS = Path(__file__).parent / "ablation"
ORDER = (
    "default",
    "paper",
    "per-agv",
    "paper-lr",
    "paper-entropy",
    "terminal-limit",
    "no-reward-scale",
    "epochs-4x4",
    "envs-4",
    "path-progress",
)


def rows() -> dict[str, str]:
    """``{row name: config file}`` in table order (files not in ``ORDER`` last, by name)."""
    files = {p.stem: str(p) for p in sorted(ROWS.glob("*.toml"))}
    return {
        name: files[name] for name in (*[n for n in ORDER if n in files], *sorted(set(files) - set(ORDER)))
    }


def what(path: str) -> str:
    """The row's one-line description: its file's first comment, without ``Ablation row:``."""
    first = Path(path).read_text(encoding="utf-8").splitlines()[0]
    return first.lstrip("# ").removeprefix("Ablation row: ").rstrip(".")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=400)
    parser.add_argument("--groups", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--runs-dir", default="runs")
    parser.add_argument("--out-dir", default="renders/paper")
    args = parser.parse_args()
    table = rows()
    runs = []
    for name, path in table.items():
        base = load_config(path)
        for group in range(args.groups):
            runs.append(
                dataclasses.replace(
                    base,
                    name=f"{name}-g{group}",
                    world_seed=group,
                    seed=0,
                    episodes=args.episodes,
                    fixed_tasks=True,
                    stop_on_convergence=False,
                    runs_dir=str(Path(args.runs_dir) / "ablation"),
                )
            )
    cfg = ExperimentConfig(
        name="ablation",
        fleets=(5,),
        groups=args.groups,
        seeds=1,
        workers=args.workers,
        episodes=args.episodes,
        runs_dir=args.runs_dir,
        out_dir=args.out_dir,
    )
    results = run_experiment(cfg, runs, report=False)
    by_row: dict[str, list[dict]] = {}
    for r in results:
        by_row.setdefault(r["config"]["name"].rsplit("-g", 1)[0], []).append(r)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(
        [
            "row",
            "group",
            "share_of_best",
            "target_met",
            "tasks_done",
            "converged_episode",
            "final_reward",
            "greedy_reward",
            "wall_s",
        ]
    )
    md = [
        f"# Ablation: PPO-LSTM, 5 AGVs, task groups 0-{args.groups - 1}, training seed 0, {args.episodes} episodes",
        "",
        "Each row is this project's defaults with one change. Target: the greedy final policy reaches "
        "95 % of the task set's best known score B, delivers every task and hits nothing. Converged: "
        "the paper's rule (threshold 400). Final reward: mean of the last 50 training episodes.",
        "",
        "| row | what changes | target met | greedy share of B (min to max) | converged | episodes to converge "
        "| final reward | s per run |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, path in table.items():
        rs = sorted(by_row[name], key=lambda r: r["config"]["world_seed"])
        for r in rs:
            s = r["summary"]
            writer.writerow(
                [
                    name,
                    r["config"]["world_seed"],
                    f"{r['share_of_best']:.3f}",
                    int(r["target_met"]),
                    r["greedy"]["tasks_done"],
                    s["converged_episode"],
                    f"{final_reward(r):.1f}",
                    f"{r['greedy']['reward']:.1f}",
                    f"{s['wall_s']:.1f}",
                ]
            )
        shares = [r["share_of_best"] for r in rs]
        conv = converged_episodes(rs)
        md.append(
            f"| `{name}` | {what(path)} | {sum(r['target_met'] for r in rs)}/{len(rs)} "
            f"| {100 * np.mean(shares):.0f} % ({100 * min(shares):.0f} to {100 * max(shares):.0f} %) "
            f"| {len(conv)}/{len(rs)} | {f'{np.mean(conv):.0f}' if conv else '—'} "
            f"| {np.mean([final_reward(r) for r in rs]):.0f} "
            f"| {np.mean([r['summary']['wall_s'] for r in rs]):.0f} |"
        )
    Path(args.out_dir).mkdir(parents=True, exist_ok=True)
    write_text_atomic(Path(args.out_dir) / "ablation.csv", out.getvalue())
    write_text_atomic(Path(args.out_dir) / "ablation.md", "\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
