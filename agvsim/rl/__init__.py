"""Masked multi-agent PPO with an LSTM over the last five states (the paper's method) and plain PPO."""

from .config import PPOConfig, TrainConfig, load_config
from .networks import MASKED_LOGIT, ActorCritic
from .train import Trainer

__all__ = ["MASKED_LOGIT", "ActorCritic", "PPOConfig", "TrainConfig", "Trainer", "load_config"]
