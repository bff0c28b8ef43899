"""``agvsim calibrate``: measure how long grid moves take in physics and write a timing table.

Plays seeded episodes of an actor (``shortest-path`` by default) in asynchronous physics with
one AGV model (the validation rung ``async`` for ``wheeled``, ``planar`` for ``planar``:
:data:`RUNG_OF_MODEL`), through validation's own jobs (:func:`agvsim.validate.rung_job`, in a
process pool), logs every move's kind and duration (:class:`agvsim.physics.comparison.MoveLog`)
and fits a :class:`agvsim.timing.TimingTable` to them (:func:`agvsim.timing.fit_table`). The
table records what it was fitted to (episodes, seed, physics throughput, per-kind figures), so
``agvsim validate --timing TABLE`` on other seeds measures how well it predicts physics.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from .atomic import check_writable, write_text_atomic
from .grid import GridConfig
from .timing import KINDS, Calibration, TimingTable, fit_table, measured, table_text
from .typed import check, setting

RUNG_OF_MODEL = {"wheeled": "async", "planar": "planar"}
"""The validation rung that plays each AGV model in asynchronous physics (local safety only)."""


@dataclass(frozen=True)
class CalibrateConfig:
    """One calibration: the AGV model, the episodes it is measured on and the table's tick."""

    agv_model: Literal["wheeled", "planar"] = "wheeled"
    out: str = "assets/timing/wheeled.toml"
    policy: str = "shortest-path"
    layout: str = "paper"
    n_agvs: int = setting(5, ge=1)
    episodes: int = setting(8, ge=1)
    seed: int = setting(0, ge=0)
    tick_s: float = setting(0.5, gt=0)
    """Seconds per tick of the asynchronous grid (finer: closer durations, more steps)."""
    workers: int = setting(2, ge=1)

    def __post_init__(self) -> None:
        check(self)


def command_line(cfg: CalibrateConfig) -> str:
    """The ``agvsim calibrate`` command that measures ``cfg``'s table (written into its header)."""
    return (
        f"agvsim calibrate --agv-model {cfg.agv_model} --out {shlex.quote(cfg.out)} --policy {cfg.policy} "
        f"--layout {shlex.quote(cfg.layout)} --n-agvs {cfg.n_agvs} --episodes {cfg.episodes} "
        f"--seed {cfg.seed} --tick {cfg.tick_s}"
    )


def calibrate(cfg: CalibrateConfig) -> TimingTable:
    """Measure, fit and write the table to ``cfg.out`` (checked writable before any episode)."""
    from .actors import resolve_actor
    from .physics.comparison import MOVE_KINDS, durations_by_kind
    from .rl.executors import make_executor
    from .validate import chunk_size, merge_chunks, plan_jobs, rung_job, rung_summary

    out = check_writable(cfg.out, "--out")
    rung = RUNG_OF_MODEL[cfg.agv_model]
    _, layout, config = resolve_actor(cfg.policy, None, cfg.layout, GridConfig(n_agvs=cfg.n_agvs))
    job = {
        "policy": cfg.policy,
        "checkpoint": None,
        "layout": cfg.layout,
        "config": config,
        "episodes": cfg.episodes,
        "seed": cfg.seed,
        "scenario": None,
        "backoff": None,
        "shield": None,
        "compare": True,  # the move log of every episode
    }
    jobs = plan_jobs(job, [rung], chunk_size(cfg.episodes, cfg.workers))
    result = merge_chunks(make_executor("local", cfg.workers).map(rung_job, jobs), [rung])[0]
    by_kind = dict(zip(KINDS, (durations_by_kind(result["moves"])[kind] for kind in MOVE_KINDS), strict=True))
    calibration = Calibration(
        policy=cfg.policy,
        layout=layout.name,
        n_agvs=config.n_agvs,
        episodes=cfg.episodes,
        seed=cfg.seed,
        rung=rung,
        throughput=rung_summary(result)["throughput"],
        **{kind: measured(seconds) for kind, seconds in by_kind.items()},
    )
    table = fit_table(by_kind, cfg.agv_model, cfg.tick_s, calibration)
    write_text_atomic(Path(out), table_text(table, command_line(cfg)))
    return table


__all__ = ["RUNG_OF_MODEL", "CalibrateConfig", "calibrate", "command_line"]
