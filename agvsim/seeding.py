"""The seed rule: episode ``k`` of a batch seeded with ``seed`` is a function of ``(seed, k)`` alone.

Every random draw that shapes an episode (start cells, the task stream with its lifelong
top-ups, random assignment) comes from the generator of the env that plays it, seeded by
:func:`episode_seed` ``(seed, k)``; actors draw env ``k``'s random numbers from their own
generator :func:`actor_rngs` ``(seed, [k])``. So an episode is the same whatever the batch size,
the world (grid or physics) and the command that runs it.

Batched code draws for many envs at once through :class:`EnvGenerators` (the world's) and
:class:`RowGenerators` (a generator-like view whose ``random(shape)`` fills row ``j`` of the
leading axis from generator ``j``), with a Python loop over only the envs that draw.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np


def episode_seed(seed: int, k: int) -> np.random.SeedSequence:
    """The world seed of episode ``k`` of a batch seeded with ``seed``."""
    return np.random.SeedSequence([int(seed), int(k)])


def actor_rngs(seed: int, episodes: range | list[int], key: int = 1) -> list[np.random.Generator]:
    """One generator per episode for the actor, independent of the world's (spawn key 1; another
    ``key`` for a second actor in the same episodes)."""
    return [np.random.default_rng(np.random.SeedSequence([int(seed), int(k), int(key)])) for k in episodes]


class RowGenerators:
    """Generator-like: ``random(shape)`` draws row ``j`` of the leading axis from ``generators[j]``.

    Lets code written for one ``numpy.random.Generator`` over a batch (``random_masked``,
    ``ShortestPath``, ``sample_actions``, ``TaskGenerator.sample``) draw each env's numbers from
    that env's own generator, unchanged. Only ``random`` is offered: it is all that code uses,
    and anything else fails loudly instead of mixing envs.
    """

    __slots__ = ("generators",)

    def __init__(self, generators: Sequence[np.random.Generator]):
        self.generators = list(generators)

    def random(self, size) -> np.ndarray:
        shape = (size,) if np.isscalar(size) else tuple(size)
        if not shape or shape[0] != len(self.generators):
            raise ValueError(f"draws of shape {shape} need a leading axis of {len(self.generators)} rows")
        if len(self.generators) == 1:  # the same numbers, in the same order, as one row
            return self.generators[0].random(shape)
        out = np.empty(shape)
        for g, row in zip(self.generators, out, strict=True):
            g.random(out=row)
        return out


class EnvGenerators:
    """One generator per env of a batched world; a new core's come from fresh OS entropy."""

    def __init__(self, n_envs: int):
        self.generators = [np.random.default_rng(s) for s in np.random.SeedSequence().spawn(n_envs)]

    def seed(self, envs: Iterable[int], seed: int, first_episode: int = 0, child: bool = False) -> None:
        """Env ``e`` of ``envs`` starts episode ``first_episode + e`` of ``seed``; with ``child``,
        from the first child of that episode's seed: a stream of its own (move durations, say)
        that leaves the episode's set-up the seed's."""
        for e in envs:
            sequence = episode_seed(seed, first_episode + int(e))
            self.generators[e] = np.random.default_rng(sequence.spawn(1)[0] if child else sequence)

    def rows(self, envs: Iterable[int]) -> RowGenerators:
        """The generators of ``envs``, in that order, as one generator-like object."""
        return RowGenerators([self.generators[e] for e in envs])

    def random(self, envs: np.ndarray, size: int) -> np.ndarray:
        """``[len(envs), size]`` uniform draws, row ``j`` from env ``envs[j]``'s generator."""
        return self.rows(envs.tolist()).random((len(envs), size))

    def copy(self, src: int, dst: Iterable[int]) -> None:
        """Envs ``dst`` go on drawing exactly as env ``src`` will (a replicated episode)."""
        state = self.generators[src].bit_generator.state
        for e in dst:
            g = np.random.default_rng()
            g.bit_generator.state = state
            self.generators[e] = g

    @property
    def state(self) -> list[dict]:
        """Every env's generator state (for checkpoints)."""
        return [g.bit_generator.state for g in self.generators]

    @state.setter
    def state(self, states: list[dict]) -> None:
        if len(states) != len(self.generators):
            raise ValueError(f"{len(states)} generator states for {len(self.generators)} envs")
        for g, s in zip(self.generators, states, strict=True):
            g.bit_generator.state = s


def next_seed(rng: np.random.Generator) -> int:
    """A fresh batch seed from ``rng``, for code that starts batch after batch (training)."""
    return int(rng.integers(2**63))
