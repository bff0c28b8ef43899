"""Training configuration: frozen dataclasses that tyro turns into flags and TOML files fill in.

The resolved config is written into every run folder and every checkpoint, so a run can always
be told apart from another and resumed with exactly its own settings.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from ..grid import GridConfig
from ..reward import RewardConfig
from ..tasks import TaskConfig


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters; the first three are the paper's Table 1."""

    lr: float = 1e-4
    """Adam learning rate (the paper: 0.0001)."""
    gamma: float = 0.99
    """Discount ("reward decay", the paper: 0.99)."""
    clip: float = 0.2
    """PPO clipping factor (the paper: 0.2)."""
    gae_lambda: float = 0.95
    """GAE lambda (not in the paper; the usual default)."""
    epochs: int = 10
    """Passes over each rollout (many, because the paper's budget is 800 episodes: samples are dear)."""
    minibatches: int = 8
    """Minibatches per pass, each a group of whole episodes (envs) with all their AGVs."""
    ent_coef: float = 0.01
    """Entropy bonus coefficient."""
    vf_coef: float = 0.5
    """Value loss coefficient."""
    max_grad_norm: float = 0.5
    """Gradient norm clip; a non-finite norm stops training with an error."""
    norm_adv: bool = True
    """Normalise advantages per minibatch (over AGVs on duty)."""
    reward_scale: float = 0.1
    """Rewards are multiplied by this inside PPO only (logs keep the paper's values), so value
    targets stay near unit scale and the value loss does not swamp the shared gradient clip."""


@dataclass(frozen=True)
class TrainConfig:
    """One training run of PPO-LSTM (the paper's method) or plain PPO (its comparison method)."""

    name: str = "run"
    """Run folder name under ``runs_dir``."""
    layout: str = "paper"
    """Preset name or layout file."""
    method: Literal["lstm", "mlp"] = "lstm"
    """``lstm``: PPO with an LSTM over the last ``window`` states; ``mlp``: plain PPO, current state only."""
    window: int = 5
    """LSTM input length (the paper: 5)."""
    hidden: int = 32
    """LSTM hidden units (the paper: 32); also the width of plain PPO's dense layer."""
    shared: bool = False
    """One network for all AGVs instead of the paper's own actor and critic per AGV."""
    n_envs: int = 8
    """Warehouses simulated side by side; each iteration runs one episode in each."""
    episodes: int = 800
    """Most episodes to train for (the paper: 800)."""
    threshold: float | None = None
    """Sum of rewards per episode that counts as solved; default 400 for 5 AGVs and 800 for 10
    (the paper), 80 per AGV otherwise."""
    stable_episodes: int = 20
    """Converged when the mean of the last this many episodes is at or above the threshold..."""
    stable_hold: int = 10
    """...and has been for this many consecutive episodes."""
    stop_on_convergence: bool = True
    """Stop training once converged (the paper does)."""
    seed: int = 0
    """Seed of the networks, action sampling and minibatches."""
    world_seed: int | None = None
    """Seed of start cells and tasks (the paper's experiment group); default ``seed``."""
    fixed_tasks: bool = False
    """Every episode replays one task set (start cells, tasks, assignment) drawn from
    ``world_seed``: the paper's experiment groups. Off, every episode draws new tasks."""
    checkpoint_every: int = 10
    """Iterations between checkpoints (and one at the end)."""
    runs_dir: str = "runs"
    """Folder of run folders."""
    torch_threads: int = 1
    """Threads for torch; 1 keeps runs deterministic and lets runs go side by side."""
    grid: GridConfig = field(default_factory=GridConfig)
    """The grid world (fleet size, episode length, masks, reward, tasks)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyper-parameters."""

    @property
    def solved_at(self) -> float:
        if self.threshold is not None:
            return self.threshold
        return {5: 400.0, 10: 800.0}.get(self.grid.n_agvs, 80.0 * self.grid.n_agvs)

    def validate(self) -> None:
        checks = {
            "window": self.window >= 1,
            "hidden": self.hidden >= 1,
            "n_envs": self.n_envs >= 1,
            "episodes": self.episodes >= 1,
            "stable_episodes": self.stable_episodes >= 1,
            "stable_hold": self.stable_hold >= 1,
            "checkpoint_every": self.checkpoint_every >= 1,
            "torch_threads": self.torch_threads >= 1,
            "method": self.method in ("lstm", "mlp"),
            "ppo.lr": self.ppo.lr > 0,
            "ppo.gamma": 0 <= self.ppo.gamma <= 1,
            "ppo.clip": self.ppo.clip > 0,
            "ppo.epochs": self.ppo.epochs >= 1,
            "ppo.minibatches": self.ppo.minibatches >= 1,
            "ppo.max_grad_norm": self.ppo.max_grad_norm > 0,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"train config field '{name}' is invalid")
        self.grid.validate()


_NESTED = {"grid": GridConfig, "ppo": PPOConfig, "reward": RewardConfig, "tasks": TaskConfig}


def from_dict(cls, data: dict, where: str):
    """Build dataclass ``cls`` from nested plain data, naming unknown fields by their path."""
    known = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        if key not in known:
            raise ValueError(f"{where}: unknown field '{key}' (known: {', '.join(known)})")
        if isinstance(value, dict) and key in _NESTED:
            value = from_dict(_NESTED[key], value, f"{where}.{key}")
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[key] = value
    return cls(**kwargs)


def to_dict(cfg) -> dict:
    """Plain nested data (for TOML/JSON files, logs and checkpoints)."""
    return dataclasses.asdict(cfg)


def load_config(path: str | Path) -> TrainConfig:
    """A ``TrainConfig`` from a TOML file (tables ``[grid]``, ``[grid.reward]``, ``[ppo]``...)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{path}: config file not found") from None
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{path}: invalid TOML: {err}") from None
    cfg = from_dict(TrainConfig, data, str(path))
    cfg.validate()
    return cfg
