"""A training curriculum over fleet sizes and procedural warehouses (``[curriculum]``).

A policy for warehouses of 10 to 200 AGVs on layouts of their own is not learnt on one fleet in
one warehouse: small fleets teach routing cheaply, large ones teach giving way, and many layouts
keep the policy from learning one map by heart. A curriculum is a list of *stages*:

- ``n_agvs``: the fleet of each stage (e.g. ``[8, 32, 128]``; empty: one stage of ``grid.n_agvs``);
- a stage ends after ``episodes[k]`` of its episodes, or once the rolling mean (over
  ``stable_episodes``) of its sums of rewards per AGV reaches ``threshold[k]``, whichever comes
  first (each list empty or one value per stage but the last, which trains until the run's
  ``episodes`` budget);
- ``layouts``: a layout family (:mod:`agvsim.layout.family`) each stage draws its warehouse from,
  seeded by ``(world_seed, stage, draw)``, with room for ``cells_per_agv`` start cells per AGV; a
  fresh draw every ``redraw_every`` iterations (0: one per stage). The ``heldout`` family can
  never be trained on. Without ``layouts`` every stage trains on the run's ``layout``.

Between stages (and draws) the trainer's world is rebuilt; within one, all envs share the layout.
The world's generator carries over, so batch seeds go on as in one world. Policy, optimiser and
every counter carry over too, which needs a network with no fleet or layout dimension: a
curriculum that changes the fleet or the layout requires ``grid.obs = "local"``.

``--keep best`` evaluates a curriculum run on its last stage's fleet and on the run's ``layout``
(a preset, file or ``family:NAME:SEED`` name), whatever the stage trains on.

The stage, draw and counters are part of the checkpoint, so a resumed run rebuilds the world it
stopped in and goes on bit for bit.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..layout import Layout, resolve_layout
from ..layout.family import FAMILIES, family
from ..typed import ConfigError, setting


@dataclass(frozen=True)
class CurriculumConfig:
    """Stages of fleet sizes and layout draws (module docstring); off by default."""

    n_agvs: tuple[int, ...] = setting((), ge=1)
    """Fleet size of each stage, e.g. ``[8, 32, 128]``; empty: one stage of ``grid.n_agvs``."""
    episodes: tuple[int, ...] = setting((), ge=1)
    """Episodes of each stage but the last (which trains until the run's ``episodes``)."""
    threshold: tuple[float, ...] = ()
    """Per stage but the last: move on once the rolling mean sum of rewards per AGV reaches this."""
    layouts: str | None = None
    """Layout family to draw each stage's warehouse from (``train``); none: the run's ``layout``."""
    redraw_every: int = setting(0, ge=0)
    """Iterations between fresh layout draws within a stage (0: one layout per stage)."""
    cells_per_agv: float = setting(4.0, ge=1)
    """Start cells a drawn warehouse has at least per AGV of the stage."""

    @property
    def active(self) -> bool:
        return bool(self.n_agvs) or self.layouts is not None

    @property
    def stages(self) -> int:
        return max(len(self.n_agvs), 1)


def changes_fleet_or_layout(cfg) -> bool:
    """Whether ``cfg``'s curriculum trains on another fleet or layout than ``cfg`` itself."""
    cur = cfg.curriculum
    return cur.layouts is not None or any(n != cfg.grid.n_agvs for n in cur.n_agvs)


def check_curriculum(cfg, where: str | None = None) -> None:
    """Refuse a curriculum that cannot run, in one line naming the field."""
    cur = cfg.curriculum
    if not cur.active:
        return
    for name in ("episodes", "threshold"):
        given = getattr(cur, name)
        if given and len(given) != cur.stages - 1:
            raise ConfigError(
                f" has {len(given)} value(s): expected one per stage but the last ({cur.stages - 1})",
                field=f"curriculum.{name}",
                where=where,
            )
    if cur.stages > 1 and not (cur.episodes or cur.threshold):
        raise ConfigError(
            ": several stages need curriculum.episodes or curriculum.threshold to end them",
            field="curriculum.n_agvs",
            where=where,
        )
    if cur.layouts is not None and cur.layouts not in FAMILIES:
        raise ConfigError(
            f" = {cur.layouts!r}: expected a layout family ({', '.join(FAMILIES)})", field="curriculum.layouts",
            where=where,
        )  # fmt: skip
    if cur.layouts == "heldout":
        raise ConfigError(
            ' = "heldout": that family is held out from training (evaluate on family:heldout:SEED)',
            field="curriculum.layouts",
            where=where,
        )
    if cur.n_agvs and cfg.grid.n_agvs > min(cur.n_agvs):
        raise ConfigError(
            f" = {cfg.grid.n_agvs}: expected at most the curriculum's smallest fleet ({min(cur.n_agvs)})",
            field="grid.n_agvs",
            where=where,
        )
    if changes_fleet_or_layout(cfg) and getattr(cfg.grid, "obs", "paper") != "local":
        raise ConfigError(
            f' = "{getattr(cfg.grid, "obs", "paper")}": a curriculum over fleets or layouts needs grid.obs = "local" '
            "(the paper's observation is tied to one fleet and layout)",
            field="grid.obs",
            where=where,
        )
    if any(n != cfg.grid.n_agvs for n in cur.n_agvs) and cfg.stop_on_convergence:
        raise ConfigError(
            " = true: the convergence rule compares sums of rewards of one fleet; set it false with "
            "a curriculum over fleet sizes",
            field="stop_on_convergence",
            where=where,
        )


class Curriculum:
    """Where a run is in its curriculum, and the world of that place."""

    def __init__(self, cfg, base: Layout, build_world):
        """``build_world(cfg, layout)``: the trainer's world of a config on a layout."""
        self.cfg, self.base, self._build_world = cfg, base, build_world
        self.stage, self.stage_start, self.draw, self.iterations = 0, 0, 0, 0
        self.agent_steps = 0
        self.layout_name = base.name
        if cfg.curriculum.layouts is None:
            for n in self.fleets:
                base.check_fleet(n, "curriculum.n_agvs")
        if cfg.keep == "best":  # what it is evaluated on must hold the last fleet
            self.eval_setting()[1].check_fleet(self.fleets[-1], "curriculum.n_agvs")

    @property
    def fleets(self) -> tuple[int, ...]:
        return self.cfg.curriculum.n_agvs or (self.cfg.grid.n_agvs,)

    @property
    def fleet(self) -> int:
        return self.fleets[self.stage]

    @property
    def last(self) -> bool:
        return self.stage == self.cfg.curriculum.stages - 1

    def stage_config(self, n_agvs: int | None = None):
        """The run's config with the stage's fleet (or ``n_agvs``)."""
        cfg = self.cfg
        n = self.fleet if n_agvs is None else n_agvs
        return dataclasses.replace(cfg, grid=dataclasses.replace(cfg.grid, n_agvs=n))

    def layout(self) -> Layout:
        """The warehouse of the current stage and draw."""
        cur = self.cfg.curriculum
        if cur.layouts is None:
            return self.base
        seed = [self.cfg.seed if self.cfg.world_seed is None else self.cfg.world_seed, self.stage, self.draw]
        return family(cur.layouts).layout(seed, n_agvs=self.fleet, cells_per_agv=cur.cells_per_agv)

    def build(self, trainer) -> None:
        """Give ``trainer`` the world (and layout) of the current stage and draw, keeping its generator."""
        rng = trainer.core.rng
        trainer.layout = self.layout()
        self.layout_name = trainer.layout.name
        trainer.core = self._build_world(self.stage_config(), trainer.layout)
        trainer.core.rng = rng

    def after_iteration(self, trainer, steps: int) -> None:
        """Count the iteration (``steps`` env steps), then move to the next stage or draw if it is time."""
        cur = self.cfg.curriculum
        self.agent_steps += steps * self.fleet
        self.iterations += 1
        if not self.last and self._stage_over(trainer):
            self.stage, self.stage_start, self.draw, self.iterations = self.stage + 1, trainer.episodes, 0, 0
            self.build(trainer)
        elif cur.layouts is not None and cur.redraw_every and self.iterations % cur.redraw_every == 0:
            self.draw += 1
            self.build(trainer)

    def _stage_over(self, trainer) -> bool:
        cur, k = self.cfg.curriculum, self.stage
        played = trainer.episodes - self.stage_start
        if cur.episodes and played >= cur.episodes[k]:
            return True
        window = self.cfg.stable_episodes
        if cur.threshold and played >= window:
            recent = [row["reward"] for row in trainer.rows[-window:]]
            return float(np.mean(recent)) / self.fleet >= cur.threshold[k]
        return False

    def eval_setting(self):
        """What ``--keep best`` evaluates on: the last stage's fleet on the run's ``layout``."""
        layout = self.base if self.cfg.curriculum.layouts is None else resolve_layout(self.cfg.layout)
        return self.stage_config(self.fleets[-1]), layout

    # ------------------------------------------------------------------ state
    def state(self) -> dict:
        return {
            "stage": self.stage,
            "stage_start": self.stage_start,
            "draw": self.draw,
            "iterations": self.iterations,
            "agent_steps": self.agent_steps,
        }

    def restore(self, data: dict) -> None:
        for key, value in data.items():
            setattr(self, key, int(value))

    def summary(self) -> dict:
        return {**self.state(), "n_agvs": self.fleet, "layout": self.layout_name}


__all__ = ["Curriculum", "CurriculumConfig", "changes_fleet_or_layout", "check_curriculum"]
