"""Issue check: the paper's last-policy protocol against ``--keep best`` on per-task-set training.

Run from the repository root after `make install`:
    .venv/bin/python training/keep_best_check.py [--episodes 400] [--groups 5] [--seeds 3] [--workers 2]
        [--eval-tasks held-out|own] [--eval-every 50] [--eval-episodes 8]

The runs are those of `agvsim experiment paper` for PPO-LSTM with 5 AGVs (task group g = the fixed
task set of world seed g, default settings), each trained with `keep = "best"`. Every run is
judged twice with the experiment's own rule (greedy policy on its task set: at least 95 % of the
set's best known score B, 95 % of its tasks delivered, no obstacle hit): its last policy
(`checkpoint.pt`, the paper's protocol) and its best evaluated one (`best.pt`). Prints one line
per run and the count of runs meeting the target under each protocol.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

from agvsim.rl.evaluate import evaluate_policy, summarise_runs
from agvsim.rl.experiment import ExperimentConfig, judge, plan, run_experiment
from agvsim.rl.keep_best import BEST
from agvsim.rl.policy import load_trained


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=400)
    parser.add_argument("--groups", type=int, default=5)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--eval-tasks", choices=("held-out", "own"), default="held-out")
    parser.add_argument("--eval-every", type=int, default=50)
    parser.add_argument("--eval-episodes", type=int, default=8)
    parser.add_argument("--runs-dir", default="runs/keep-best")
    parser.add_argument("--json", type=Path, default=None, help="also write every run's verdicts here")
    args = parser.parse_args()
    cfg = ExperimentConfig(
        name=f"keep-best-{args.eval_tasks}", fleets=(5,), methods=("lstm",), groups=args.groups,
        seeds=args.seeds, episodes=args.episodes, workers=args.workers, runs_dir=args.runs_dir,
    )  # fmt: skip
    runs = [
        dataclasses.replace(
            r,
            keep="best",
            eval_tasks=args.eval_tasks,
            eval_every=args.eval_every,
            eval_episodes=args.eval_episodes,
        )
        for r in plan(cfg)
    ]
    begin = time.perf_counter()
    results = run_experiment(cfg, runs, report=False)  # judged on the last policy
    rows = []
    for r, run in zip(results, runs, strict=True):
        trained = load_trained(Path(run.runs_dir) / run.name / BEST)
        greedy = evaluate_policy(
            trained.cfg,
            trained.net,
            episodes=1,
            task_seed=run.world_seed,
            layout=trained.layout,
            modes=("greedy",),
        )["greedy"]
        best = {**r, "greedy": summarise_runs(greedy)}
        judge(cfg, best, r["best"])
        rows.append(
            {
                "run": run.name,
                "B": r["best"]["score"],
                "last_share": r["share_of_best"],
                "last_met": r["target_met"],
                "best_share": best["share_of_best"],
                "best_met": best["target_met"],
            }
        )
        print(
            f"{run.name}: B {r['best']['score']:.0f}; last {100 * r['share_of_best']:.0f} % "
            f"({'met' if r['target_met'] else 'missed'}); best {100 * best['share_of_best']:.0f} % "
            f"({'met' if best['target_met'] else 'missed'})"
        )
    met = {k: sum(row[f"{k}_met"] for row in rows) for k in ("last", "best")}
    print(
        f"runs meeting 95 % of B: last {met['last']}/{len(rows)}, best ({args.eval_tasks}) "
        f"{met['best']}/{len(rows)}; {args.episodes} episodes per run, {time.perf_counter() - begin:.0f} s"
    )
    if args.json is not None:
        args.json.write_text(
            json.dumps({"args": vars(args) | {"json": str(args.json)}, "runs": rows}, indent=2)
        )


if __name__ == "__main__":
    main()
