"""``agvsim train``: the training loop, its run folder, convergence rule and resume.

A run folder ``runs/<name>/`` holds:

- ``config.toml``: the resolved config;
- ``metrics.csv``: one row per episode (sum of rewards, each reward term, route metrics) —
  no wall-clock columns, so the same seed gives the same file byte for byte;
- ``progress.json``: wall time, speed, and convergence so far;
- ``tb/``: TensorBoard event files: per episode the reward terms, per iteration the update's
  diagnostics (``train/``: entropy, approximate KL, clip fraction, policy and value loss,
  explained variance, samples per network, the first minibatch's log-ratio; see
  :func:`agvsim.rl.ppo.update`), also in ``progress.json`` as ``last_update``;
- ``checkpoint.pt``: the latest checkpoint (weights, optimiser, config, layout, progress, RNG states);
- ``best.pt`` and ``evals.csv`` (``keep = "best"``): the best policy of the periodic held-out
  evaluations, and every evaluation (:mod:`agvsim.rl.keep_best`);
- ``run.lock``: locked while a run writes the folder (:mod:`agvsim.rl.runlock`), so a second run on
  the same folder, fresh or ``--resume``, is refused instead of overwriting the first.

Convergence (the paper's early stop, made precise): after episode ``k`` the rolling mean of
the last ``stable_episodes`` sums of rewards is compared with the threshold; the run has
converged at the episode where that rolling mean has been at or above the threshold for
``stable_hold`` consecutive episodes. The episode index and the env steps simulated up to it
are recorded.

Options around PPO, each in a module of its own and off by default (then the run is exactly the
paper's protocol): ``imitate`` pretrains by behaviour cloning of a planner before the first
iteration (:mod:`agvsim.rl.imitation`), ``curriculum`` changes fleet and layout between stages
(:mod:`agvsim.rl.curriculum`), ``keep = "best"`` keeps the best evaluated policy.
"""

from __future__ import annotations

import contextlib
import functools
import json
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .. import tomlio
from ..atomic import write_text_atomic
from ..execution.shield import CollisionShield, PIBTResolver
from ..layout import PRESETS, Layout, layout_record, layout_sha256, resolve_layout
from ..metrics import TRAINING_CSV, csv_text
from ..worlds import make_world, world_entry
from .checkpoint import (
    CheckpointError,
    check_fits,
    load_checkpoint,
    load_weights,
    restore,
    save_checkpoint,
)
from .config import TrainConfig, to_dict
from .curriculum import Curriculum
from .decisions import collect_decisions
from .imitation import imitate
from .keep_best import KeepBest
from .networks import ActorCritic
from .physics_pool import PhysicsPool
from .policy import build_policy
from .ppo import collect, update
from .runlock import RunLock

CHECKPOINT = "checkpoint.pt"

CSV_FIELDS = ("episode", "iteration", "env_steps", *TRAINING_CSV)  # metric names: agvsim.metrics


@dataclass
class Convergence:
    """Where the run met the paper's stopping rule (``None`` fields until it does)."""

    episode: int | None = None
    env_steps: int | None = None
    rolling_mean: float | None = None


def build_world(cfg: TrainConfig, layout: Layout):
    """The world of ``cfg.world`` (:mod:`agvsim.worlds`): ``n_envs`` envs of a batched world, its
    parameters taken from the config's fields of the same names (``timing``); a world of one env
    (physics) plays the ``n_envs`` episodes in worker processes (:class:`PhysicsPool`)."""
    entry = world_entry(cfg.world)
    if not entry.batched:
        return PhysicsPool(layout, cfg)
    parameters = {name: getattr(cfg, name) for name in entry.parameters}
    return make_world(cfg.world, layout, cfg.grid, cfg.n_envs, **parameters)


def _initialise(net: ActorCritic, cfg: TrainConfig, layout: Layout) -> None:
    """Load the weights of checkpoint ``cfg.init`` into ``net`` (``init``: fine-tuning; a paper-
    observation network only on its own layout, a ``local`` one on any)."""
    data = load_checkpoint(cfg.init)
    check_fits(data["config"], cfg, cfg.init)
    if cfg.grid.obs == "paper" and layout_sha256(data["layout"]) != layout_sha256(layout):
        raise CheckpointError(
            f"{cfg.init}: init checkpoint was trained on layout '{data['layout'].name}', "
            f"the run uses '{layout.name}'"
        )
    load_weights(net, data["model"], cfg.init)


class Trainer:
    """Owns the world, the policy, the optimiser and the run folder of one training run.

    The run folder is locked from construction until :meth:`run` returns (or :meth:`close`): the
    check for an earlier run and the read of the checkpoint to resume happen under the lock, so
    two runs can neither both start in one folder nor resume a run that is still being written.
    A resumed run uses the layout embedded in its checkpoint.
    """

    def __init__(self, cfg: TrainConfig, resume: bool = False):
        cfg.validate()
        torch.set_num_threads(cfg.torch_threads)
        self.cfg = cfg
        self.run_dir = Path(cfg.runs_dir) / cfg.name
        checkpoint = self.run_dir / CHECKPOINT
        if resume and not self.run_dir.is_dir():
            raise CheckpointError(f"{checkpoint}: checkpoint not found, so there is no run to resume")
        fresh = None if resume else resolve_layout(cfg.layout)  # a bad layout fails before any write
        self.core = None
        self.net = build_policy(cfg)
        try:
            if fresh is not None:  # every check of a fresh run before its folder exists
                self.core = build_world(cfg, fresh)  # the fleet fits, the task settings and files are there
                if cfg.init is not None:
                    _initialise(self.net, cfg, fresh)
            self._lock = RunLock(self.run_dir)
        except BaseException:
            self._close_world()
            raise
        try:
            self._setup(checkpoint, fresh)
        except BaseException:
            self._lock.release()
            self._close_world()
            raise

    def _setup(self, checkpoint: Path, fresh: Layout | None) -> None:
        """Everything done under the lock: a fresh run on layout ``fresh``, or (``fresh`` None) a resumed one."""
        cfg = self.cfg
        saved = None
        if fresh is None:
            saved = load_checkpoint(checkpoint)
            check_fits(saved["config"], cfg, checkpoint)
            _check_same(saved["config"], cfg, checkpoint)
            self.layout = (
                saved["layout"]  # a layout family's draw, not the run's layout
                if cfg.curriculum.layouts is not None
                else _resumed_layout(saved["layout"], saved["config"].layout, cfg.layout, checkpoint)
            )
        elif checkpoint.exists():
            raise ValueError(
                f"{self.run_dir} already holds a run; pass --resume to continue it or pick another --name"
            )
        else:
            self.layout = fresh
        if self.core is None:
            self.core = build_world(cfg, self.layout)
        self.world_seed = cfg.seed if cfg.world_seed is None else cfg.world_seed
        self.core.rng = np.random.default_rng(self.world_seed)
        self.window = cfg.window if cfg.method == "lstm" else 1
        # foreach: the multi-tensor Adam, the same steps bit for bit as the per-tensor loop (torch's
        # default on CPU) in a fifth of the small tensor operations.
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=cfg.ppo.lr, eps=1e-5, foreach=True)
        self.rng = np.random.default_rng([cfg.seed, 7])  # action sampling and minibatch order
        self.iteration = 0
        self.env_steps = 0
        self.rows: list[dict] = []
        self.convergence = Convergence()
        self._hold = 0
        self.wall = 0.0
        self.last_update: dict[str, float] = {}
        self.keeper = KeepBest(self) if cfg.keep == "best" else None
        self.curriculum = Curriculum(cfg, self.layout, build_world) if cfg.curriculum.active else None
        self.imitation: dict | None = None
        self.shield = None if cfg.shield is None else PIBTResolver(follow=True, patience=cfg.shield_patience)
        if saved is not None:
            self._restore(saved, checkpoint)
        if self.curriculum is not None:  # the stage's world: the first, or the one a resumed run stopped in
            self.curriculum.build(self)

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
        if isinstance(self.core, PhysicsPool):
            rollout = self.core.collect(self.net, self.window, self.rng, task_seed=task_seed)
        elif world_entry(self.cfg.world).out_of_step:  # one sample per decision
            rollout = collect_decisions(self.core, self.net, self.window, self.rng, task_seed=task_seed)
        else:
            rollout = collect(
                self.core, self.net, self.window, self.rng, task_seed=task_seed, shield=self.shield
            )
        stats = update(self.net, self.optimizer, rollout, self.cfg.ppo, self.rng, self.window)
        self.last_update = stats
        self.iteration += 1
        for metrics in rollout.episodes:
            if self.episodes >= self.cfg.episodes:
                break
            self.env_steps += int(metrics["steps"])
            self._record(metrics)
        return stats

    def run(self, progress: bool = True, stop_after: int | None = None) -> dict:
        """Train until converged (if stopping on it) or out of episodes; returns the summary.

        ``stop_after`` ends the call after that many iterations (used to test resume). The run
        folder's lock is released when the call ends, however it ends (a crash too).
        """
        self._lock.acquire()  # a no-op unless an earlier run() released it
        try:
            summary = self._train(progress, stop_after)
        except BaseException:  # Ctrl-C, SIGTERM or a crash: the workers go at once, jobs or not
            self._lock.release()
            self._close_world(wait=False)
            raise
        self._lock.release()
        self._close_world()
        return summary

    def close(self) -> None:
        """Release the run folder without training (``run`` releases it by itself)."""
        self._lock.release()
        self._close_world()

    def _close_world(self, wait: bool = True) -> None:
        if isinstance(getattr(self, "core", None), PhysicsPool):
            self.core.close(wait=wait)

    def _train(self, progress: bool, stop_after: int | None) -> dict:
        from ..progress import progress as show_progress

        self.run_dir.mkdir(parents=True, exist_ok=True)
        write_text_atomic(self.run_dir / "config.toml", tomlio.dumps(to_dict(self.cfg)))
        # A resumed run drops whatever a killed run logged after its last checkpoint, so no step
        # shows twice in TensorBoard (the checkpoint's own step was logged before it was saved).
        writer = tensorboard_writer(
            self.run_dir / "tb", purge_step=self.env_steps + 1 if self.env_steps else None
        )
        if self.cfg.imitate is not None and self.imitation is None:  # before the first iteration
            self.imitation = imitate(self)
            for key in ("loss", "agreement"):
                writer.add_scalar(f"imitation/{key}", self.imitation[key], 0)
        label = f"train {self.cfg.name}"
        with (
            show_progress(self.cfg.episodes, label, "episodes", progress, completed=self.episodes) as bar,
            _interrupts_after_iteration() as interrupted,
        ):
            iterations = 0
            while not self.done and (stop_after is None or iterations < stop_after):
                if interrupted():  # Ctrl-C: keep everything up to the last whole iteration
                    self.save()
                    writer.close()
                    raise KeyboardInterrupt
                start, before, episodes = time.perf_counter(), self.env_steps, self.episodes
                stats = self.iterate()
                self.wall += time.perf_counter() - start
                iterations += 1
                self._log(writer, stats)
                fleet = self.cfg.grid.n_agvs if self.curriculum is None else self.curriculum.fleet
                speed = (self.env_steps - before) * fleet / max(time.perf_counter() - start, 1e-9)
                note = f"reward {self._recent_mean():.1f}, {speed:,.0f} agent-steps/s"
                bar.update(completed=self.episodes, note=note)
                if self.keeper is not None and self.keeper.due(episodes):
                    self.keeper.evaluate(writer)
                if self.curriculum is not None:
                    stage = self.curriculum.stage
                    self.curriculum.after_iteration(self, self.env_steps - before)
                    if self.cfg.imitate_stages and self.cfg.imitate and self.curriculum.stage != stage:
                        self._imitate_stage(writer)
                if self.iteration % self.cfg.checkpoint_every == 0 or self.done:
                    self.save()
        self.save()
        writer.close()
        return self.summary()

    def shielded(self, actor):
        """``actor`` behind the shield the run trains behind (``keep = "best"`` evaluates so)."""
        return CollisionShield(actor, follow=True, patience=self.cfg.shield_patience)

    def _imitate_stage(self, writer) -> None:
        """Imitation again in the new stage's world (``imitate_stages``); its statistics join the run's."""
        stage = self.curriculum.stage
        stats = imitate(self, stage=stage)
        self.imitation = {**(self.imitation or {}), f"stage{stage}": stats}
        for key in ("loss", "agreement"):
            writer.add_scalar(f"imitation/{key}", stats[key], self.env_steps)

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
        writer.flush()  # what a run killed later leaves is what its next resume purges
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
            "last_update": self.last_update,
            **self._options(lambda option: option.summary()),
        }

    def _options(self, part) -> dict:
        """``part(option)`` of each option in use (keep best, curriculum), keyed as in checkpoints;
        with imitation, its statistics. Empty for the paper's protocol, whose files stay as they were."""
        out = {}
        if self.keeper is not None:
            out["keep_best"] = part(self.keeper)
        if self.curriculum is not None:
            out["curriculum"] = part(self.curriculum)
        if self.imitation is not None:
            out["imitation"] = self.imitation
        return out

    def eval_setting(self) -> tuple[TrainConfig, Layout]:
        """The config and layout ``keep = "best"`` evaluates on (a curriculum's last fleet)."""
        return (self.cfg, self.layout) if self.curriculum is None else self.curriculum.eval_setting()

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict:
        return {
            "config": to_dict(self.cfg),
            "layout": layout_record(self.layout),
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
            **self._options(lambda option: option.state()),
        }

    def save(self) -> Path:
        self._lock.acquire()  # a no-op while the run holds it
        return save_checkpoint(self.run_dir / CHECKPOINT, self.state())

    def _restore(self, data: dict, path: Path) -> None:
        """Continue from a checkpoint that :func:`load_checkpoint` has checked."""
        load_weights(self.net, data["model"], path)
        restore(self.optimizer.load_state_dict, data["optimizer"], path, "optimizer")
        for field, generator in (("rng", self.rng.bit_generator), ("world_rng", self.core.rng.bit_generator)):
            restore(functools.partial(setattr, generator, "state"), data[field], path, field)
        self.iteration, self.env_steps = data["iteration"], data["env_steps"]
        self.rows = data["rows"]
        self.convergence = Convergence(**data["convergence"])
        self._hold, self.wall = data["hold"], data["wall"]
        for key, option in (("keep_best", self.keeper), ("curriculum", self.curriculum)):
            if option is not None:
                option.restore(data[key])
        self.imitation = data.get("imitation")


#: Fields a resumed run may change: how long to train, how often to save, where the folders are
#: (a run resumed from another directory names them by other paths), nothing that shapes results.
#: The layout is compared by content instead (:func:`_resumed_layout`).
RESUMABLE_CHANGES = ("episodes", "checkpoint_every", "stop_on_convergence", "runs_dir", "layout")


def _check_same(saved: TrainConfig, given: TrainConfig, path: Path) -> None:
    """A resumed run must use its own settings (but may train longer, save more often, or move)."""
    a, b = _flat(to_dict(saved)), _flat(to_dict(given))
    for key in RESUMABLE_CHANGES:
        a.pop(key), b.pop(key)
    for key in a:
        if a[key] != b.get(key):
            raise CheckpointError(
                f"{path}: cannot resume: config field '{key}' is {b.get(key)!r} but the run used {a[key]!r}"
            )


def _flat(data: dict, prefix: str = "") -> dict:
    """Nested config data keyed by dotted field names, so a mismatch names ``grid.n_agvs``, not ``grid``."""
    out = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _resumed_layout(embedded: Layout, started_on: str, name: str, path: Path) -> Layout:
    """The checkpoint's own layout; refused if the config's layout ``name`` (when there) is another.

    A layout file that has gone is no obstacle: the checkpoint carries the warehouse. One that is
    there but differs would mean training on a different warehouse than the run started on.
    """
    if name in PRESETS or Path(name).is_file():
        now, then = layout_sha256(resolve_layout(name)), layout_sha256(embedded)
        if now != then:
            what = (
                "changed since the run started"
                if name == started_on
                else f"is not the run's ({started_on!r})"
            )
            raise CheckpointError(
                f"{path}: cannot resume: layout {name!r} {what} (sha256 {now[:12]} now, {then[:12]} "
                "in the checkpoint); restore it or start a new run"
            )
    return embedded


def rows_to_csv(rows: list[dict]) -> str:
    """A run's ``metrics.csv``: one row per episode."""
    return csv_text(rows, CSV_FIELDS)


class _NoWriter:
    def add_scalar(self, *args, **kwargs) -> None:
        pass

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass


def tensorboard_writer(path: Path, purge_step: int | None = None):
    """A TensorBoard writer logging to ``path`` (``purge_step``: drop what a killed run logged at or
    after it), or one that writes nothing when tensorboard is not installed. Public because
    ``agvsim bench train --profile`` logs through the same writer as training."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # tensorboard is a dependency; keep training if an install lacks it
        return _NoWriter()
    return SummaryWriter(log_dir=str(path), purge_step=purge_step)


@contextlib.contextmanager
def _interrupts_after_iteration():
    """Within: the first Ctrl-C (SIGINT) is noted rather than raised, so the loop ends after the
    iteration under way and saves a checkpoint a resume continues bit for bit; a second Ctrl-C
    interrupts at once. Yields a callable that says whether Ctrl-C was pressed. Outside the main
    thread (where no signal handler can be set) Ctrl-C interrupts as usual."""
    pressed = []

    def note(signum, frame):
        if pressed:
            raise KeyboardInterrupt
        pressed.append(signum)

    try:
        previous = signal.signal(signal.SIGINT, note)
    except ValueError:  # not the main thread
        yield lambda: False
        return
    try:
        yield lambda: bool(pressed)
    finally:
        signal.signal(signal.SIGINT, previous)
