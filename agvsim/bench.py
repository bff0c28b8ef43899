"""Speed benchmarks (``agvsim bench ...``): measured, never asserted in tests.

``grid``: agent-steps per second of the batched grid world under random masked moves,
including action sampling and auto-resets, for the fleet/batch sizes the issues name. It keeps
its own minimal loop instead of the episode runner (:func:`agvsim.episode.run_episodes`): it
measures the world's steady-state throughput with automatic resets, which the runner (batches
of whole seeded episodes, no auto-reset, stop checks and hooks every step) does not do, and it
draws the moves from one generator for the whole batch, where the ``random`` actor draws each
env's from its own (a Python loop over envs, about 0.8 µs per env and step: a fifth of a
256 x 10 step). The world's own draws follow the seed rule here too.
``train``: agent-steps per second of the whole training loop (rollout plus PPO update);
``train --profile`` (:func:`profile_train`): where an iteration's CPU time goes.
"""

from __future__ import annotations

import platform
import time
from dataclasses import replace

import numpy as np

from .grid import GridConfig, GridCore
from .layout import Layout
from .layout.mapf import mapf_warehouse
from .policies import random_masked

GRID_CASES = ((1, 5), (1, 10), (256, 10), (64, 50))
"""(n_envs, n_agvs) pairs of ``agvsim bench grid``."""
LARGE_GRID_CASES = ((1, 100),)
"""(n_envs, n_agvs) pairs run on the 63 x 161 MovingAI-style warehouse (:func:`~agvsim.layout.mapf.mapf_warehouse`)."""


def bench_grid(
    layout: Layout, cases=GRID_CASES, wall_seconds: float = 2.0, seed: int = 0, large_cases=LARGE_GRID_CASES
) -> list[dict]:
    """Step each case for about ``wall_seconds`` (after a short warm-up) and report its throughput.

    ``cases`` run on ``layout``, ``large_cases`` on a warehouse-scale map.
    """
    rows = []
    runs = [(layout, n_envs, n_agvs) for n_envs, n_agvs in cases]
    if large_cases:
        large = mapf_warehouse()
        runs += [(large, n_envs, n_agvs) for n_envs, n_agvs in large_cases]
    for layout, n_envs, n_agvs in runs:
        core = GridCore(layout, GridConfig(n_agvs=n_agvs), n_envs=n_envs, autoreset=True)
        rng = np.random.default_rng(seed)
        _, mask = core.reset(seed=seed)
        for _ in range(20):  # warm-up: caches, first allocations
            mask = core.step(random_masked(rng, mask)).mask
        steps, start = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - start) < wall_seconds:
            for _ in range(10):
                mask = core.step(random_masked(rng, mask)).mask
            steps += 10
        rows.append(
            {
                "layout": layout.name,
                "n_envs": n_envs,
                "n_agvs": n_agvs,
                "env_steps_per_s": steps * n_envs / elapsed,
                "agent_steps_per_s": steps * n_envs * n_agvs / elapsed,
                "us_per_step": elapsed / steps * 1e6,
            }
        )
    return rows


def machine() -> dict:
    """What the figures were measured on."""
    import os

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "cpus": os.cpu_count(),
        "machine": platform.machine(),
    }


def bench_train(
    n_agvs=(5, 10),
    iterations: int = 4,
    n_envs: int = 8,
    method: str = "lstm",
    torch_threads: int = 1,
    epochs: int | None = None,
    obs: str = "paper",
) -> list[dict]:
    """Time ``iterations`` training iterations per fleet size in ``n_agvs`` after one warm-up iteration
    (``obs``: the paper's observation and network, or the fleet-scale ``local`` ones)."""
    import tempfile

    from .rl import Trainer

    rows = []
    for n in n_agvs:
        with tempfile.TemporaryDirectory() as tmp:
            cfg = _bench_config("bench", method, n_envs, tmp, torch_threads, n, epochs)
            if obs != "paper":  # the paper's rows stay as they were (no obs key)
                cfg = replace(cfg, grid=replace(cfg.grid, obs=obs))
            trainer = Trainer(cfg)
            trainer.iterate()  # warm-up
            before, start = trainer.env_steps, time.perf_counter()
            for _ in range(iterations):
                trainer.iterate()
            elapsed = time.perf_counter() - start
            agent_steps = (trainer.env_steps - before) * n
            rows.append(
                {
                    "n_agvs": n,
                    "method": method,
                    "n_envs": n_envs,
                    "torch_threads": torch_threads,
                    "epochs": trainer.cfg.ppo.epochs,
                    "agent_steps_per_s": agent_steps / elapsed,
                    "env_steps_per_s": (trainer.env_steps - before) / elapsed,
                    "s_per_iteration": elapsed / iterations,
                }
                | ({} if obs == "paper" else {"obs": obs})
            )
    return rows


def bench_policy_step(wall_seconds: float, seed: int = 0, n: int = 200, window: int = 11) -> list[dict]:
    """The fleet-scale policy per fleet step on one core: ``local observation`` (every AGV's window
    and scalars), ``local policy step`` (encode the new observations, the LSTM over the last 5,
    the heads, the greedy move) and ``shield step`` (the PIBT collision shield over the policy's
    ranking, :class:`~agvsim.execution.shield.PIBTResolver`, whose moves are played) for ``n``
    AGVs, lifelong, on the large warehouse of ``pibt step`` (:mod:`agvsim.planners.bench`). A
    fresh network: its speed does not depend on its weights."""
    import torch

    from .execution.shield import PIBTResolver, rank_moves
    from .planners.bench import LARGE, timing_row
    from .rl import TrainConfig
    from .rl.policy import build_policy
    from .rl.ppo import PolicyStep

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        layout = Layout.from_config(LARGE)
        grid = GridConfig(n_agvs=n, max_steps=100_000, lifelong=True, obs="local", obs_window=window)
        cfg = TrainConfig(grid=grid)
        core = GridCore(layout, grid)
        obs, mask = core.reset(seed=seed)
        policy = PolicyStep(build_policy(cfg).eval(), cfg.window)
        policy.start(obs)
        shield = PIBTResolver(patience=0)
        shield.reset(core.view, [np.random.default_rng([seed, 1])])
        observe_ms, act_ms, shield_ms, begin = [], [], [], time.perf_counter()
        while time.perf_counter() - begin < wall_seconds or len(act_ms) < 10:
            t0 = time.perf_counter()
            actions = policy(mask, greedy=True)[1]
            acting = time.perf_counter() - t0
            t0 = time.perf_counter()
            ranked = rank_moves(torch.softmax(policy.logits, dim=-1).numpy())
            actions = shield.resolve(ranked, mask, core.view)
            shield_ms.append(1e3 * (time.perf_counter() - t0))
            result = core.step(actions)
            t0 = time.perf_counter()
            core.observe()  # what the step just computed, timed on its own
            observe_ms.append(1e3 * (time.perf_counter() - t0))
            t0 = time.perf_counter()
            policy.push(result.obs)
            act_ms.append(1e3 * (acting + time.perf_counter() - t0))
            mask = result.mask
    finally:
        torch.set_num_threads(threads)
    return [
        timing_row("local observation", layout, n, "step", observe_ms),
        timing_row("local policy step", layout, n, "step", act_ms),
        timing_row("shield step", layout, n, "step", shield_ms),
    ]


def _bench_config(
    name: str, method: str, n_envs: int, runs_dir: str, torch_threads: int, n_agvs: int, epochs
):
    """The default training config the speed measurements time (``epochs`` overrides PPO's)."""
    from .rl import PPOConfig, TrainConfig

    ppo = PPOConfig() if epochs is None else replace(PPOConfig(), epochs=epochs)
    return TrainConfig(
        name=name,
        method=method,
        n_envs=n_envs,
        runs_dir=runs_dir,
        torch_threads=torch_threads,
        grid=GridConfig(n_agvs=n_agvs),
        ppo=ppo,
    )


def _profile_parts():
    """``(phase, part, owner, attribute)`` of what :func:`profile_train` times, in report order.

    A phase's own time less its parts is reported as its ``other`` (Python bookkeeping, tensor
    indexing, array copies).
    """
    import torch

    from .grid import GridCore
    from .rl import ppo, train
    from .rl.networks import ActorCritic
    from .rl.window import ObservationWindow

    return (
        ("rollout", None, train, "collect"),
        ("rollout", "world reset", GridCore, "reset"),
        ("rollout", "world step", GridCore, "step"),
        ("rollout", "window", ObservationWindow, "push"),
        ("rollout", "window", ObservationWindow, "current"),
        ("rollout", "policy forward", ActorCritic, "forward"),
        ("rollout", "action sampling", ppo, "sample_actions"),
        ("update", None, train, "update"),
        ("update", "advantages (GAE)", ppo, "advantages"),
        ("update", "forward (episodes)", ActorCritic, "evaluate_episodes"),
        ("update", "loss", ppo, "ppo_loss"),
        ("update", "backward", torch.Tensor, "backward"),
        ("update", "gradient clip", torch.nn.utils, "clip_grad_norm_"),
        ("update", "optimiser step", torch.optim.Adam, "step"),
        ("update", "optimiser step", torch.optim.Optimizer, "zero_grad"),
        ("logging", None, train.Trainer, "_log"),
        ("logging", None, train.Trainer, "save"),
    )


def profile_train(
    n_agvs: int = 10,
    iterations: int = 4,
    n_envs: int = 8,
    method: str = "lstm",
    torch_threads: int = 1,
    epochs: int | None = None,
    clock=time.process_time,
) -> list[dict]:
    """Where a training iteration's time goes: seconds per iteration of each part, after one warm-up.

    Each timed function is wrapped (for the duration of the call only) in a counter of
    ``clock``; the loop is the training loop's own (rollout, update, the per-iteration log, a
    checkpoint every ``checkpoint_every`` iterations). The default clock is this process's CPU
    time, not wall time: on a machine shared with other work, wall time also counts the waits for
    a core, which move from run to run, while the CPU time is what a change to the code changes.
    Rows: ``phase``, ``part``, ``s_per_iteration``, ``share`` (of the whole iteration); the last
    row is the total.
    """
    import tempfile
    from contextlib import ExitStack
    from unittest import mock

    from .rl import Trainer
    from .rl.train import tensorboard_writer

    parts = _profile_parts()
    spent: dict[tuple[str, str | None], float] = {(p, k): 0.0 for p, k, _, _ in parts}

    def timed(key, fn):
        def wrapper(*args, **kwargs):
            start = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[key] += clock() - start

        return wrapper

    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(_bench_config("profile", method, n_envs, tmp, torch_threads, n_agvs, epochs))
        trainer.run_dir.mkdir(parents=True, exist_ok=True)
        writer = tensorboard_writer(trainer.run_dir / "tb")

        def one_iteration():
            trainer._log(writer, trainer.iterate())
            if trainer.iteration % trainer.cfg.checkpoint_every == 0:
                trainer.save()

        one_iteration()  # warm-up
        with ExitStack() as stack:
            for phase, part, owner, attr in parts:
                stack.enter_context(
                    mock.patch.object(owner, attr, timed((phase, part), getattr(owner, attr)))
                )
            start = clock()
            for _ in range(iterations):
                one_iteration()
            total = clock() - start
        writer.close()
        trainer.close()
    rows = []
    for phase in dict.fromkeys(p for p, _, _, _ in parts):
        inner = [(k, s) for (p, k), s in spent.items() if p == phase and k is not None]
        rows += [{"phase": phase, "part": k, "seconds": s} for k, s in inner]
        rows.append(
            {"phase": phase, "part": "other", "seconds": spent[(phase, None)] - sum(s for _, s in inner)}
        )
    phases = sum(spent[(p, None)] for p in dict.fromkeys(p for p, _, _, _ in parts))
    rows.append({"phase": "loop", "part": "other", "seconds": total - phases})
    rows.append({"phase": "total", "part": "", "seconds": total})
    for row in rows:
        row["s_per_iteration"] = row.pop("seconds") / iterations
        row["share"] = row["s_per_iteration"] * iterations / total
    return rows
