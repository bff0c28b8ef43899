"""The sliding window of each AGV's last ``length`` observations that PPO-LSTM reads.

The paper feeds the states ``s_{t-4} .. s_t`` to the LSTM: a window of observations, not a
hidden state carried through the episode. A window never mixes two episodes: when an episode
starts, every slot is filled with its first observation, so at step ``t < 4`` the window reads
``s_0, .., s_0, s_1, .., s_t`` (the AGV "has been standing there"), exactly what it would see
had it waited in its start cell before the episode began.
"""

from __future__ import annotations

import numpy as np


class ObservationWindow:
    """Windows ``[n_envs, n_agvs, length, dim]``, oldest first."""

    def __init__(self, n_envs: int, n_agvs: int, length: int, dim: int):
        if length < 1:
            raise ValueError(f"window length must be >= 1, got {length}")
        self.length = length
        self.buffer = np.zeros((n_envs, n_agvs, length, dim), dtype=np.float32)

    def start(self, obs: np.ndarray, envs: np.ndarray | None = None) -> None:
        """Begin episodes: fill every slot of the envs in mask ``envs`` (all if None) with ``obs``."""
        if envs is None:
            self.buffer[:] = obs[:, :, None, :]
        else:
            self.buffer[envs] = obs[envs][:, :, None, :]

    def push(self, obs: np.ndarray, agents: np.ndarray | None = None) -> None:
        """Append the newest observation, dropping the oldest: for every AGV, or only those in
        the ``[n_envs, n_agvs]`` mask ``agents`` (in asynchronous physics, the AGVs about to move)."""
        if agents is None:
            self.buffer[:, :, :-1] = self.buffer[:, :, 1:]
            self.buffer[:, :, -1] = obs
        else:
            self.buffer[agents, :-1] = self.buffer[agents, 1:]
            self.buffer[agents, -1] = obs[agents]

    def current(self) -> np.ndarray:
        """A copy of the windows (safe to store while the buffer moves on)."""
        return self.buffer.copy()
