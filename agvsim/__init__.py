"""Multi-AGV warehouse routing: a batched grid world with PettingZoo and Gymnasium adapters."""

from .registration import register_envs

register_envs()

__all__ = ["register_envs"]
