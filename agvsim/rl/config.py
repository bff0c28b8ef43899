"""Training configuration: frozen dataclasses that tyro turns into flags and TOML files fill in.

The resolved config is written into every run folder and every checkpoint, so a run can always
be told apart from another and resumed with exactly its own settings.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from ..grid import GridConfig
from ..grid.asynchronous import AsyncGridConfig
from ..typed import FOLDER_NAME, ConfigError, check, is_folder_name, non_empty, read, setting, show
from ..worlds import WorldName
from .curriculum import CurriculumConfig, check_curriculum


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters; the first three are the paper's Table 1.

    The defaults are what trains best here (README "Training"); ``training/paper-*.toml`` pin
    the paper's reading (learning rate 1e-4, entropy 0.01, the step limit terminal).
    """

    lr: float = setting(1e-3, gt=0)
    """Adam learning rate (the paper: 0.0001, which barely moves within its 800 episodes)."""
    gamma: float = setting(0.99, ge=0, le=1)
    """Discount ("reward decay", the paper: 0.99)."""
    clip: float = setting(0.2, gt=0)
    """PPO clipping factor (the paper: 0.2)."""
    gae_lambda: float = setting(0.95, ge=0, le=1)
    """GAE lambda (not in the paper; the usual default)."""
    epochs: int = setting(10, ge=1)
    """Passes over each rollout (many, because the paper's budget is 800 episodes: samples are dear)."""
    minibatches: int = setting(8, ge=1)
    """Minibatches per pass, each a group of whole episodes (envs) with all their AGVs."""
    ent_coef: float = setting(0.001, ge=0)
    """Entropy bonus coefficient (not in the paper; ``training/paper-*.toml`` keep the earlier 0.01)."""
    vf_coef: float = setting(0.5, ge=0)
    """Value loss coefficient."""
    max_grad_norm: float = setting(0.5, gt=0)
    """Gradient norm clip; a non-finite norm stops training with an error."""
    norm_adv: bool = True
    """Normalise advantages per minibatch (over AGVs on duty)."""
    reward_scale: float = setting(0.1, gt=0)
    """Rewards are multiplied by this inside PPO only (logs keep the paper's values), so value
    targets stay near unit scale and the value loss does not swamp the shared gradient clip."""
    truncation: Literal["terminal", "bootstrap"] = "bootstrap"
    """What the ``max_steps`` limit is to PPO: ``terminal`` (the literal reading: the episode's
    sum of rewards is the return) or ``bootstrap`` (a truncation: an AGV still on duty at the
    limit gets the critic's value of its last state, since the observation has no clock)."""


PAPER_PPO = PPOConfig(lr=1e-4, ent_coef=0.01, truncation="terminal")
"""The paper's Table 1 read literally (learning rate 1e-4, discount 0.99, clip 0.2) with the step
limit as terminal and the usual entropy 0.01: what ``agvsim experiment paper`` and
``training/paper-*.toml`` run."""


@dataclass(frozen=True)
class TrainConfig:
    """One training run of PPO-LSTM (the paper's method) or plain PPO (its comparison method)."""

    name: str = setting("run", test=is_folder_name, says=FOLDER_NAME)
    """Run folder name under ``runs_dir`` (one folder name, so a run never lands outside it)."""
    layout: str = setting("paper", test=non_empty, says="a preset name or a layout file")
    """Preset name or layout file."""
    method: Literal["lstm", "mlp"] = "lstm"
    """``lstm``: PPO with an LSTM over the last ``window`` states; ``mlp``: plain PPO, current state only."""
    window: int = setting(5, ge=1)
    """LSTM input length (the paper: 5)."""
    hidden: int = setting(32, ge=1)
    """LSTM hidden units (the paper: 32); also the width of plain PPO's dense layer."""
    shared: bool = True
    """One actor-critic for the whole fleet (the default: it learns from every AGV's steps, five
    times the samples per update with 5 AGVs) instead of the paper's own pair per AGV (``false``)."""
    n_envs: int = setting(8, ge=1)
    """Warehouses simulated side by side; each iteration runs one episode in each."""
    episodes: int = setting(800, ge=1)
    """Most episodes to train for (the paper: 800)."""
    threshold: float | None = None
    """Sum of rewards per episode that counts as solved; default 400 for 5 AGVs and 800 for 10
    (the paper), 80 per AGV otherwise."""
    stable_episodes: int = setting(20, ge=1)
    """Converged when the mean of the last this many episodes is at or above the threshold..."""
    stable_hold: int = setting(10, ge=1)
    """...and has been for this many consecutive episodes."""
    stop_on_convergence: bool = True
    """Stop training once converged (the paper does)."""
    seed: int = setting(0, ge=0)
    """Seed of the networks, action sampling and minibatches."""
    world_seed: int | None = setting(None, ge=0)
    """Seed of start cells and tasks (the paper's experiment group); default ``seed``."""
    fixed_tasks: bool = False
    """Every episode replays one task set (start cells, tasks, assignment) drawn from
    ``world_seed``: the paper's experiment groups. Off, every episode draws new tasks."""
    checkpoint_every: int = setting(10, ge=1)
    """Iterations between checkpoints (and one at the end)."""
    runs_dir: str = setting("runs", test=non_empty, says="a folder path")
    """Folder of run folders."""
    torch_threads: int = setting(1, ge=1)
    """Threads for torch; 1 keeps runs deterministic and lets runs go side by side."""
    world: WorldName = "grid"
    """Where the episodes run, a registered world (:mod:`agvsim.worlds`): ``grid`` (every AGV
    moves at once), ``async-grid`` (the grid with random move durations and sensing noise,
    ``timing``: AGVs out of step, as in asynchronous physics) or ``physics`` (asynchronous MuJoCo
    physics, ``execution``, one episode per env in ``workers`` processes; slow: for fine-tuning a
    grid-trained checkpoint, see ``init``)."""
    init: str | None = setting(None, test=non_empty, says="a checkpoint file")
    """Start from this checkpoint's network weights (a fresh optimiser and run): fine-tuning a
    grid-trained policy in ``async-grid`` or ``physics``, or a fleet-scale one on another layout,
    fleet or task mode. Its method, observation and network must be the run's, and for the paper's
    observation its fleet size and layout too."""
    timing: AsyncGridConfig = field(default_factory=AsyncGridConfig)
    """Move durations and sensing noise of the ``async-grid`` world."""
    execution: Literal["async", "async-reserve"] = "async-reserve"
    """Asynchronous execution of the ``physics`` world: the safety layer only, or plus cell reservation."""
    workers: int = setting(2, ge=1)
    """Processes that step the ``physics`` world's envs in parallel."""
    grid: GridConfig = field(default_factory=GridConfig)
    """The grid world (fleet size, episode length, masks, reward, tasks)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyper-parameters."""
    keep: Literal["last", "best"] = "last"
    """Which policy the run keeps: ``last`` (the paper's protocol: the policy training ends with, in
    ``checkpoint.pt``) or ``best``: also ``best.pt``, the best policy of greedy evaluations on
    held-out task sets every ``eval_every`` episodes (:mod:`agvsim.rl.keep_best`)."""
    eval_every: int = setting(50, ge=1)
    """Episodes between the evaluations of ``keep = "best"`` (and one when training ends)."""
    eval_episodes: int = setting(16, ge=1)
    """Held-out episodes per evaluation of ``keep = "best"``."""
    eval_tasks: Literal["held-out", "own"] = "held-out"
    """What ``keep = "best"`` evaluates on: held-out task sets (seeds from 2**63 up) or, with
    ``fixed_tasks``, the run's own task set (the paper's per-task-set score)."""
    imitate: str | None = setting(None, test=non_empty, says="a planner's actor name")
    """Pretrain by behaviour cloning of this planner's moves (an actor name: ``pibt``, ``lacam``,
    ``prioritised``...) before PPO (:mod:`agvsim.rl.imitation`)."""
    imitate_episodes: int = setting(32, ge=1)
    """Planner episodes recorded for imitation."""
    imitate_epochs: int = setting(20, ge=1)
    """Passes of cross-entropy over the recorded episodes."""
    imitate_lr: float = setting(1e-3, gt=0)
    """Adam learning rate of imitation."""
    imitate_rounds: int = setting(0, ge=0)
    """DAgger rounds after behaviour cloning: the policy plays behind the PIBT collision shield,
    the planner labels the states it reaches, and the actor is fitted on all samples again."""
    imitate_stages: bool = False
    """With a curriculum: imitate (cloning and DAgger rounds) again at the start of every stage,
    in the stage's world, not only before the first iteration."""
    shield: str | None = setting(None, test=non_empty, says="a collision shield's name")
    """Train behind this collision shield (``pibt``: :mod:`agvsim.execution.shield`), the way the
    policy will be deployed: the drawn moves are each AGV's first choice, the shield's
    conflict-free moves are played (:func:`agvsim.rl.ppo.collect`); ``keep = "best"`` then
    evaluates behind it too."""
    shield_patience: int | None = setting(2, ge=0)
    """The training shield's patience, and the one ``--shield`` deploys the checkpoint with (:class:`~agvsim.execution.shield.PIBTResolver`): steps an
    AGV waits before it pushes towards its target; 0 pushes at once, as PIBT itself does."""
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    """Stages over fleet sizes and procedural warehouses (:mod:`agvsim.rl.curriculum`); off by default."""

    @property
    def solved_at(self) -> float:
        if self.threshold is not None:
            return self.threshold
        return {5: 400.0, 10: 800.0}.get(self.grid.n_agvs, 80.0 * self.grid.n_agvs)

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first field (dotted, e.g. ``grid.n_agvs``) that is unusable.

        Flags parsed by tyro and configs built in Python come here; files get the same checks
        (and the file name in the message) from :func:`load_config`.
        """
        check(self)
        check_rewards(self)
        check_options(self)


def check_options(cfg: TrainConfig, where: str | None = None) -> None:
    """Refuse ``keep``, ``imitate`` and ``curriculum`` settings that cannot run, naming the field."""
    if cfg.eval_tasks == "own" and not cfg.fixed_tasks:
        raise ConfigError(
            ' = "own": a run has its own task set only with fixed_tasks', field="eval_tasks", where=where
        )
    if cfg.imitate is not None:
        from ..actors import actor_names
        from ..worlds import world_entry

        names = [n for n in actor_names() if n != "random"]
        if cfg.imitate not in names:
            raise ConfigError(
                f" = {cfg.imitate!r}: expected a planner, one of {', '.join(names)}",
                field="imitate",
                where=where,
            )
        world = world_entry(cfg.world)
        if world.physical or world.out_of_step:  # the planner's moves are recorded step by step
            raise ConfigError(
                f" = {cfg.world!r}: imitation plays the planner in the grid world", field="world", where=where
            )
    if (cfg.imitate_rounds or cfg.imitate_stages) and cfg.imitate is None:
        field_name = "imitate_rounds" if cfg.imitate_rounds else "imitate_stages"
        raise ConfigError(
            ": DAgger rounds and stage imitation need a planner to imitate (imitate, e.g. pibt)",
            field=field_name,
            where=where,
        )
    if cfg.imitate_stages and not cfg.curriculum.active:
        raise ConfigError(
            ": imitation at every stage needs a [curriculum]", field="imitate_stages", where=where
        )
    if cfg.shield is not None:
        from ..execution.shield import SHIELDS
        from ..worlds import world_entry

        if cfg.shield not in SHIELDS:
            raise ConfigError(
                f" = {cfg.shield!r}: unknown shield, expected one of {', '.join(SHIELDS)}",
                field="shield",
                where=where,
            )
        if world_entry(cfg.world).out_of_step or world_entry(cfg.world).physical:
            raise ConfigError(
                f" = {cfg.world!r}: training behind a shield runs in the grid world",
                field="world",
                where=where,
            )
    check_curriculum(cfg, where)


REWARD_LIMIT = 1e6
"""Largest reward scale (in size) a run may use: beyond it the returns overflow float32 and the
gradients turn non-finite long after the run started."""


def check_rewards(cfg: TrainConfig, where: str | None = None) -> None:
    """Refuse a non-finite or absurd reward scale (``grid.reward.*``) in one line naming the field."""
    reward = cfg.grid.reward
    for f in dataclasses.fields(reward):
        value = getattr(reward, f.name)
        if not math.isfinite(value) or abs(value) > REWARD_LIMIT:
            expected = f": expected a finite reward scale of at most {REWARD_LIMIT:g} in size"
            raise ConfigError(f" = {show(value)}{expected}", field=f"grid.reward.{f.name}", where=where)


def check_minibatches(cfg: TrainConfig, where: str | None = None) -> None:
    """Refuse ``ppo.minibatches`` above ``n_envs``, for a value the user set: each minibatch is a
    group of whole episodes, so there can be no more of them than envs (the default of 8 adapts
    to fewer envs by itself, so this is checked only where a file or a flag gives the field)."""
    if cfg.ppo.minibatches > cfg.n_envs:
        raise ConfigError(
            f" = {cfg.ppo.minibatches}: expected at most n_envs ({cfg.n_envs}): each minibatch is a "
            "group of whole episodes",
            field="ppo.minibatches",
            where=where,
        )


def resolve_paths(cfg: TrainConfig, folder: str | Path) -> TrainConfig:
    """``cfg`` with the file paths a config file gives (``init``, a layout file, ``grid.tasks.csv``) read against
    ``folder``, the config file's own, as a file names its neighbours; absolute paths and preset
    names stay as they are."""

    def near(value: str) -> str:
        return value if Path(value).is_absolute() else str(Path(folder) / value)

    changes = {}
    if cfg.init is not None:
        changes["init"] = near(cfg.init)
    if Path(cfg.layout).suffix:  # a layout file (.toml, .json, .map); a bare name is a preset
        changes["layout"] = near(cfg.layout)
    tasks = cfg.grid.tasks
    if tasks.csv is not None:
        changes["grid"] = dataclasses.replace(cfg.grid, tasks=dataclasses.replace(tasks, csv=near(tasks.csv)))
    return dataclasses.replace(cfg, **changes)


def from_dict(cls, data: dict, where: str):
    """Build config dataclass ``cls`` from nested plain data, checking every field (see :mod:`agvsim.typed`).

    ``where`` (a file, or "checkpoint config") starts every error message.
    """
    return read(cls, data, where)


def to_dict(cfg) -> dict:
    """Plain nested data (for TOML/JSON files, logs and checkpoints)."""
    return dataclasses.asdict(cfg)


def load_config(path: str | Path) -> TrainConfig:
    """A ``TrainConfig`` from a TOML file (tables ``[grid]``, ``[grid.reward]``, ``[ppo]``...).

    Every field is checked for type and range as it is read; an error is one :class:`ConfigError`
    line such as ``x.toml: field 'grid.lifelong' = "false": expected true or false``. File paths
    in it (``init``, a layout file, a task CSV) are read against the file's folder
    (:func:`resolve_paths`).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: cannot read config file: {err}") from None
    except ValueError as err:  # TOMLDecodeError, or an integer beyond Python's 4300-digit limit
        raise ConfigError(f"{path}: invalid TOML: {err}") from None
    except RecursionError:
        raise ConfigError(f"{path}: invalid TOML: nested too deeply") from None
    cfg = from_dict(TrainConfig, data, str(path))
    check_rewards(cfg, str(path))
    check_options(cfg, str(path))
    if "minibatches" in data.get("ppo", {}):
        check_minibatches(cfg, str(path))
    return resolve_paths(cfg, path.parent)
