"""``agvsim train``: the training loop, its run folder, convergence rule and resume.

A run folder ``runs/<name>/`` holds:

- ``config.toml``: the resolved config;
- ``metrics.csv``: one row per episode (sum of rewards, each reward term, route metrics) —
  no wall-clock columns, so the same seed gives the same file byte for byte;
- ``progress.json``: wall time, speed, and convergence so far;
- ``tb/``: TensorBoard event files;
- ``checkpoint.pt``: the latest checkpoint (weights, optimiser, config, progress, RNG states).

Convergence (the paper's early stop, made precise): after episode ``k`` the rolling mean of
the last ``stable_episodes`` sums of rewards is compared with the threshold; the run has
converged at the episode where that rolling mean has been at or above the threshold for
``stable_hold`` consecutive episodes. The episode index and the env steps simulated up to it
are recorded.
"""

from __future__ import annotations

import csv
import io
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .. import tomlio
from ..atomic import write_text_atomic
from ..grid import GridCore
from ..layout import resolve_layout
from .checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from .config import TrainConfig, from_dict, to_dict
from .networks import ActorCritic
from .ppo import collect, update

CSV_FIELDS = (
    "episode",
    "iteration",
    "env_steps",
    "reward",
    "r_d",
    "r_g",
    "r_w",
    "r_t",
    "r_o",
    "path_length",
    "waits",
    "turns",
    "delivery_time",
    "route_time",
    "conflicts",
    "obstacle_hits",
    "tasks_done",
    "steps",
)


@dataclass
class Convergence:
    """Where the run met the paper's stopping rule (``None`` fields until it does)."""

    episode: int | None = None
    env_steps: int | None = None
    rolling_mean: float | None = None


def build_policy(cfg: TrainConfig, spec) -> ActorCritic:
    return ActorCritic(
        spec,
        cfg.grid.n_agvs,
        recurrent=cfg.method == "lstm",
        shared=cfg.shared,
        hidden=cfg.hidden,
        seed=cfg.seed,
    )


class Trainer:
    """Owns the world, the policy, the optimiser and the run folder of one training run."""

    def __init__(self, cfg: TrainConfig, resume: bool = False):
        cfg.validate()
        torch.set_num_threads(cfg.torch_threads)
        self.cfg = cfg
        self.layout = resolve_layout(cfg.layout)
        self.core = GridCore(self.layout, cfg.grid, n_envs=cfg.n_envs)
        self.world_seed = cfg.seed if cfg.world_seed is None else cfg.world_seed
        self.core.rng = np.random.default_rng(self.world_seed)
        self.window = cfg.window if cfg.method == "lstm" else 1
        self.net = build_policy(cfg, self.core.spec)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=cfg.ppo.lr, eps=1e-5)
        self.rng = np.random.default_rng([cfg.seed, 7])  # action sampling and minibatch order
        self.run_dir = Path(cfg.runs_dir) / cfg.name
        self.iteration = 0
        self.env_steps = 0
        self.rows: list[dict] = []
        self.convergence = Convergence()
        self._hold = 0
        self.wall = 0.0
        if resume:
            self._resume()
        elif (self.run_dir / "checkpoint.pt").exists():
            raise ValueError(
                f"{self.run_dir} already holds a run; pass --resume to continue it or pick another --name"
            )

    # ------------------------------------------------------------------ loop
    @property
    def episodes(self) -> int:
        return len(self.rows)

    @property
    def done(self) -> bool:
        stop = self.cfg.stop_on_convergence and self.convergence.episode is not None
        return stop or self.episodes >= self.cfg.episodes

    def iterate(self) -> dict[str, float]:
        """One rollout (an episode in every env) and one PPO update."""
        task_seed = self.world_seed if self.cfg.fixed_tasks else None
        rollout = collect(self.core, self.net, self.window, self.rng, task_seed=task_seed)
        stats = update(self.net, self.optimizer, rollout, self.cfg.ppo, self.rng, self.window)
        self.iteration += 1
        for metrics in rollout.episodes:
            if self.episodes >= self.cfg.episodes:
                break
            self.env_steps += int(metrics["steps"])
            self._record(metrics)
        return stats

    def run(self, progress: bool = True, stop_after: int | None = None) -> dict:
        """Train until converged (if stopping on it) or out of episodes; returns the summary.

        ``stop_after`` ends the call after that many iterations (used to test resume).
        """
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

        self.run_dir.mkdir(parents=True, exist_ok=True)
        write_text_atomic(self.run_dir / "config.toml", tomlio.dumps(to_dict(self.cfg)))
        writer = _tensorboard(self.run_dir / "tb")
        columns = (
            TextColumn("[bold]{task.fields[name]}"),
            BarColumn(),
            TextColumn("ep {task.completed:.0f}/{task.total:.0f}"),
            TextColumn("reward {task.fields[reward]:>7.1f}"),
            TextColumn("{task.fields[speed]:>7.0f} agent-steps/s"),
            TimeRemainingColumn(),
        )
        with Progress(*columns, disable=not progress, transient=False) as bar:
            task = bar.add_task(
                "train",
                total=self.cfg.episodes,
                completed=self.episodes,
                name=self.cfg.name,
                reward=0.0,
                speed=0.0,
            )
            iterations = 0
            while not self.done and (stop_after is None or iterations < stop_after):
                start, before = time.perf_counter(), self.env_steps
                stats = self.iterate()
                self.wall += time.perf_counter() - start
                iterations += 1
                self._log(writer, stats)
                speed = (
                    (self.env_steps - before) * self.cfg.grid.n_agvs / max(time.perf_counter() - start, 1e-9)
                )
                bar.update(task, completed=self.episodes, reward=self._recent_mean(), speed=speed)
                if self.iteration % self.cfg.checkpoint_every == 0 or self.done:
                    self.save()
        self.save()
        writer.close()
        return self.summary()

    # ------------------------------------------------------------------ bookkeeping
    def _recent_mean(self) -> float:
        recent = [r["reward"] for r in self.rows[-self.cfg.stable_episodes :]]
        return float(np.mean(recent)) if recent else 0.0

    def _record(self, metrics: dict[str, float]) -> None:
        row = {"episode": self.episodes, "iteration": self.iteration, "env_steps": self.env_steps}
        row.update({k: metrics[k] for k in CSV_FIELDS if k in metrics})
        self.rows.append(row)
        cfg = self.cfg
        if self.convergence.episode is None and self.episodes >= cfg.stable_episodes:
            mean = self._recent_mean()
            self._hold = self._hold + 1 if mean >= cfg.solved_at else 0
            if self._hold >= cfg.stable_hold:
                self.convergence = Convergence(row["episode"], self.env_steps, mean)

    def _log(self, writer, stats: dict[str, float]) -> None:
        for key, value in stats.items():
            writer.add_scalar(f"train/{key}", value, self.env_steps)
        for row in self.rows[-self.cfg.n_envs :]:
            for key in ("reward", "r_d", "r_g", "r_w", "r_t", "r_o", "tasks_done", "conflicts"):
                writer.add_scalar(f"episode/{key}", row[key], row["env_steps"])
        write_text_atomic(self.run_dir / "metrics.csv", rows_to_csv(self.rows))
        write_text_atomic(self.run_dir / "progress.json", json.dumps(self.summary(), indent=2) + "\n")

    def summary(self) -> dict:
        agent_steps = self.env_steps * self.cfg.grid.n_agvs
        return {
            "name": self.cfg.name,
            "method": self.cfg.method,
            "n_agvs": self.cfg.grid.n_agvs,
            "iterations": self.iteration,
            "episodes": self.episodes,
            "env_steps": self.env_steps,
            "agent_steps": agent_steps,
            "wall_s": self.wall,
            "agent_steps_per_s": agent_steps / self.wall if self.wall else 0.0,
            "threshold": self.cfg.solved_at,
            "recent_reward": self._recent_mean(),
            "converged_episode": self.convergence.episode,
            "converged_env_steps": self.convergence.env_steps,
        }

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict:
        return {
            "config": to_dict(self.cfg),
            "model": self.net.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "rows": self.rows,
            "convergence": vars(self.convergence),
            "hold": self._hold,
            "wall": self.wall,
            "rng": self.rng.bit_generator.state,
            "world_rng": self.core.rng.bit_generator.state,
        }

    def save(self) -> Path:
        return save_checkpoint(self.run_dir / "checkpoint.pt", self.state())

    def _resume(self) -> None:
        data = load_checkpoint(self.run_dir / "checkpoint.pt")
        saved = from_dict(TrainConfig, data["config"], "checkpoint config")
        _check_same(saved, self.cfg)
        self.net.load_state_dict(data["model"])
        self.optimizer.load_state_dict(data["optimizer"])
        self.iteration, self.env_steps = data["iteration"], data["env_steps"]
        self.rows = data["rows"]
        self.convergence = Convergence(**data["convergence"])
        self._hold, self.wall = data["hold"], data["wall"]
        self.rng.bit_generator.state = data["rng"]
        self.core.rng.bit_generator.state = data["world_rng"]


#: Fields a resumed run may change: how long to train and how often to save, nothing that shapes results.
RESUMABLE_CHANGES = ("episodes", "checkpoint_every", "stop_on_convergence")


def _check_same(saved: TrainConfig, given: TrainConfig) -> None:
    """A resumed run must use its own settings (but may train longer or save more often)."""
    a, b = to_dict(saved), to_dict(given)
    for key in RESUMABLE_CHANGES:
        a.pop(key), b.pop(key)
    for key in a:
        if a[key] != b.get(key):
            raise CheckpointError(
                f"cannot resume: config field '{key}' is {b.get(key)!r} but the run used {a[key]!r}"
            )


def rows_to_csv(rows: list[dict]) -> str:
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=CSV_FIELDS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    return out.getvalue()


class _NoWriter:
    def add_scalar(self, *args, **kwargs) -> None:
        pass

    def close(self) -> None:
        pass


def _tensorboard(path: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # tensorboard is a dependency; keep training if an install lacks it
        return _NoWriter()
    return SummaryWriter(log_dir=str(path))
