"""``--keep best``: keep the best policy a run has seen, judged on held-out task sets.

The paper's protocol judges the policy a run ends with (``keep = "last"``, the default). PPO's
policy does not improve monotonically: a run can pass through a better policy than the one it
stops at. With ``keep = "best"`` the trainer evaluates the current policy greedily every
``eval_every`` episodes (and once more when training ends) on ``eval_episodes`` fixed episodes it
never trains on, and saves the best policy seen, by mean sum of rewards (ties go to the earlier),
as ``best.pt`` beside ``checkpoint.pt``: a checkpoint like any other, so ``agvsim evaluate
--checkpoint runs/NAME/best.pt`` and ``compare`` take it. This is what stable-baselines3's
``EvalCallback`` does.

Held-out task sets: evaluation episode ``k`` is episode ``k`` of seed :func:`held_out_seed`
``= 2**63 + world_seed``. Training draws its batch seeds below ``2**63``
(:func:`agvsim.seeding.next_seed`) and a fixed task set is episode 0 of ``world_seed`` itself, so
no evaluation episode is a training episode. ``eval_tasks = "own"`` instead judges a
``fixed_tasks`` run on its own task set (the one the paper's per-task-set protocol scores it on;
one greedy episode, as greedy episodes of one task set are all alike).

Every evaluation is a row of ``evals.csv`` and ``eval/*`` scalars in TensorBoard; the best so far
is part of ``checkpoint.pt``, so a resumed run keeps it (and replays, bit for bit, the evaluations
a killed run made after its last checkpoint).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..atomic import write_text_atomic
from ..metrics import csv_text
from .checkpoint import save_checkpoint
from .evaluate import evaluate_policy, summarise_runs

BEST = "best.pt"
EVALS = "evals.csv"
HELD_OUT_BASE = 2**63
"""Evaluation seeds start here, above every batch seed training draws."""

EVAL_FIELDS = ("episode", "iteration", "env_steps", "reward", "tasks_done", "success", "conflicts", "best")


def held_out_seed(world_seed: int) -> int:
    """The seed of a run's held-out evaluation episodes (see the module docstring)."""
    return HELD_OUT_BASE + int(world_seed)


class KeepBest:
    """The periodic evaluation of one run and its best policy so far."""

    def __init__(self, trainer):
        self.trainer = trainer
        self.evals: list[dict] = []
        self.best: dict | None = None
        self._last_at: int | None = None

    @property
    def path(self) -> Path:
        return self.trainer.run_dir / BEST

    def due(self, before: int) -> bool:
        """Whether an evaluation is due after an iteration that took the run from ``before``
        episodes to ``trainer.episodes``: it crossed a multiple of ``eval_every``, or training is over."""
        t = self.trainer
        if self._last_at == t.episodes:
            return False
        every = t.cfg.eval_every
        return t.episodes // every > before // every or t.done

    def evaluate(self, writer) -> dict:
        """Evaluate the current policy greedily, log it, and save it as ``best.pt`` if it is the best."""
        t = self.trainer
        cfg, layout = t.eval_setting()
        world_seed = t.world_seed
        own = t.cfg.eval_tasks == "own"
        results = evaluate_policy(
            cfg,
            t.net,
            episodes=1 if own else t.cfg.eval_episodes,
            seed=0 if own else held_out_seed(world_seed),
            task_seed=world_seed if own else None,
            layout=layout,
            modes=("greedy",),
            world=cfg.world,
            wrap=None if t.shield is None else t.shielded,
        )["greedy"]
        means = summarise_runs(results, ("reward", "tasks_done", "success", "conflicts"))
        row = {"episode": t.episodes, "iteration": t.iteration, "env_steps": t.env_steps, **means}
        better = self.best is None or means["reward"] > self.best["reward"]
        row["best"] = int(better)
        self.evals.append(row)
        self._last_at = t.episodes
        if better:
            self.best = dict(row)
            save_checkpoint(self.path, {**t.state(), "keep_best": self.state()})
        for key in ("reward", "tasks_done", "success", "conflicts"):
            writer.add_scalar(f"eval/{key}", means[key], t.env_steps)
        writer.add_scalar("eval/best_reward", self.best["reward"], t.env_steps)
        write_text_atomic(t.run_dir / EVALS, csv_text(self.evals, EVAL_FIELDS))
        return row

    # ------------------------------------------------------------------ state
    def state(self) -> dict:
        return {"evals": [dict(r) for r in self.evals], "best": self.best, "last_at": self._last_at}

    def restore(self, data: dict) -> None:
        self.evals = [dict(r) for r in data["evals"]]
        self.best = data["best"]
        self._last_at = data["last_at"]

    def summary(self) -> dict:
        return {"best": self.best, "evaluations": len(self.evals)}


def eval_config(cfg, n_agvs: int):
    """``cfg`` with fleet ``n_agvs`` (a curriculum's last stage), for evaluation."""
    if cfg.grid.n_agvs == n_agvs:
        return cfg
    return dataclasses.replace(cfg, grid=dataclasses.replace(cfg.grid, n_agvs=n_agvs))


__all__ = ["BEST", "EVALS", "HELD_OUT_BASE", "KeepBest", "eval_config", "held_out_seed"]
