"""A collision shield from the policy's own preferences (CS-PIBT, Veerapaneni et al. 2024).

A learned policy picks each AGV's move alone; the grid world then refuses whatever clashes (two
AGVs into one cell, a swap, a move into an AGV that stays), and a fleet whose AGVs keep choosing
refused moves stalls. The shield turns the policy's choice into a ranking instead: each AGV's
five move probabilities order the cells it could be in next (most likely first; ties by move
index, so a greedy policy's first choice is exactly its ``argmax``), and one step of PIBT with
priority inheritance (:func:`agvsim.planners.pibt.pibt_step` with ``orders``) gives every AGV
the best cell of its ranking that is still free, pushing lower-priority AGVs out of the way
where the policy wants their cell. The step has no shared cell and no swap by construction, so
the grid refuses none of its moves; where the policy's own choices already clash with nothing,
every AGV keeps its first choice (but one that has waited ``patience`` steps, see Candidates).

- **Candidates.** The moves the mask allows, by probability; then (in a step-synchronous world)
  the masked moves into another AGV's cell, nearest the AGV's target first, tried only when that
  AGV is pushed on: the mask calls an occupied cell blocked, but the grid lets an AGV follow one
  that leaves. Moves into walls, the edge or against a one-way lane lead nowhere and are dropped.
  Since waiting is always allowed, an AGV would never push anyone of its own accord, and two
  AGVs facing each other in an aisle would wait for ever (the stand-off of
  :mod:`agvsim.backoff`); so an AGV on duty that has waited ``patience`` steps in a row away
  from its target ranks the pushes that bring it nearer its target just before waiting, and
  priority inheritance moves the AGV in its way if it can (measured: without it the shielded
  fleets deliver fewer tasks than the unshielded ones; README "Collision shield").
- **Priorities.** PIBT's rule (:class:`~agvsim.planners.pibt.PIBT`): an AGV's priority grows by
  one every step it ends away from its current target and drops back to a small distinct base
  (drawn once per episode) on arrival, so the AGV that has waited longest for its goal goes
  first and every AGV eventually does. Idle AGVs (target: their own cell) rank lowest and are
  the ones pushed aside.
- **Fixed AGVs.** Failed and finished AGVs, and AGVs still in the middle of a move (not
  ``ready``, out-of-step worlds), stay where they are and nobody enters their cells.
- **Out of step** (``follow=False``: the asynchronous grid, physics). A cell being left stays
  claimed there and the masks show claims, so only the moves the mask allows are candidates (no
  following, no pushing); the shield then only settles AGVs that want one free cell, by priority.
- **Sampled policies.** A policy acting by sampling (``greedy`` False) has its first choice
  drawn from its probabilities, the rest ranked by probability.

The shield draws from generators spawned from the episode's own (the seed rule): base
priorities and, for a sampled policy, its draws; the same seed gives the same moves.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ..episode import FleetView
from ..grid.lifecycle import IDLE
from ..moves import Move
from ..planners.pibt import PIBT
from ..worlds import world_entry

__all__ = ["SHIELDS", "CollisionShield", "PIBTResolver", "PreferenceActor", "rank_moves", "with_shield"]

SHIELDS = ("pibt",)
"""Names ``--shield`` takes."""

_WAIT = int(Move.WAIT)

PATIENCE = 2
"""Default :attr:`CollisionShield.patience`: chosen on 16 episodes of seed 99 of the
generalist-10agv, generalist-5agv and lifelong-10agv checkpoints (1 to 8 tried; 1 and 2 best), never on the evaluation seeds."""


@runtime_checkable
class PreferenceActor(Protocol):
    """An actor that can say how much it wants each move (a learned policy): what a shield needs.

    ``probabilities`` is called instead of ``act`` for a step (it takes the step's observation as
    ``act`` would) and returns ``[n_envs, n_agvs, 5]`` move probabilities, masked moves 0.
    """

    name: str

    def reset(self, view: FleetView, rngs: list[np.random.Generator]) -> None: ...

    def probabilities(self, obs: np.ndarray, mask: np.ndarray, view: FleetView) -> np.ndarray: ...


class PIBTResolver:
    """Conflict-free moves from each AGV's ranking of its moves: one PIBT step with priority
    inheritance per env (module docstring: Candidates, Priorities, Fixed AGVs). What a
    :class:`CollisionShield` runs on a learned actor's preferences, and what training behind the
    shield (``TrainConfig.shield``) runs on the moves the collector draws.

    Args:
        follow: the world lets an AGV enter a cell another AGV leaves in the same step (the
            grid); False in out-of-step worlds: no pushes then.
        patience: steps an AGV on duty waits in a row, away from its target, before it may push
            an AGV out of a cell nearer its target rather than wait (``None``: never; 0: at once,
            PIBT's own rule).
    """

    def __init__(self, follow: bool = True, patience: int | None = PATIENCE):
        if patience is not None and (not isinstance(patience, int) or patience < 0):
            raise ValueError(f"shield patience must be an integer >= 0 (steps) or None, got {patience!r}")
        self.follow, self.patience = follow, patience
        self.changed = 0
        """AGV moves that differ from their AGV's first choice since the last reset."""
        self.pibt: list[PIBT] = []
        """Each env's PIBT fleet (its priorities), from the last reset."""
        self.waited = np.zeros((0, 0), dtype=np.int64)
        """``[E, N]`` steps in a row each AGV on duty has waited away from its target."""

    def reset(self, view: FleetView, rngs: list[np.random.Generator]) -> None:
        """New episodes: base priorities drawn from ``rngs`` (one per env)."""
        self.pibt = [PIBT(view.layout, view.n_agvs, rng, swap=False) for rng in rngs]
        self._next = view.layout.next_cell
        self.waited = np.zeros((view.n_envs, view.n_agvs), dtype=np.int64)
        self.changed = 0

    def resolve(self, ranked: np.ndarray, mask: np.ndarray, view: FleetView) -> np.ndarray:
        """``[E, N]`` moves for rankings ``ranked`` ``[E, N, 5]`` (most wanted first) and masks."""
        pos, target = view.pos, view.target
        held = view.frozen | ~view.ready
        on_duty = (view.phase != IDLE) & ~held
        patience = np.inf if self.patience is None else self.patience
        moves = np.full(pos.shape, _WAIT, dtype=np.int64)
        for e in range(view.n_envs):
            if held[e].all():
                continue
            fleet, table = self.pibt[e], self._next[pos[e]]  # [N, 5]: the cell each move leads to
            cells, goals = pos[e].tolist(), target[e].tolist()
            orders, pushes = self._orders(pos[e], table, ranked[e], mask[e])
            stuck = self.waited[e] >= patience
            for i, push in pushes.items():
                dist = fleet.graph.dist(goals[i])
                orders[i] = self._with_pushes(orders[i], push, bool(stuck[i]), cells[i], dist)
            fixed = {i: cells[i] for i in np.flatnonzero(held[e]).tolist()}
            moves[e] = (table == np.asarray(fleet.step(cells, goals, orders, fixed))[:, None]).argmax(axis=1)
            waiting = on_duty[e] & (moves[e] == _WAIT) & (pos[e] != target[e])
            self.waited[e] = np.where(waiting, self.waited[e] + 1, 0)
            self.changed += int(((moves[e] != ranked[e, :, 0]) & ~held[e]).sum())
        return moves

    def _orders(self, pos, table, ranked, mask) -> tuple[list[list[int]], dict[int, list[int]]]:
        """Every AGV's candidate cells of one env (module docstring, Candidates), for the whole
        fleet at once: the cells of its allowed moves in its order, and the masked moves into
        another AGV's cell (pushes) of each AGV that has any (``{agv: cells}``, in its order), for
        :meth:`_with_pushes` to add."""
        nxt = np.take_along_axis(table, ranked, axis=1)  # [N, 5] the cell of each move, in order
        allowed = np.take_along_axis(mask, ranked, axis=1) != 0
        orders = [[c for c in row if c >= 0] for row in np.where(allowed, nxt, -1).tolist()]
        stays = (allowed & (nxt == pos[:, None])).sum(axis=1) > 1  # moves that lead nowhere (no masks)
        for i in np.flatnonzero(stays).tolist():
            orders[i] = list(dict.fromkeys(orders[i]))  # the AGV's own cell once
        if not self.follow:
            return orders, {}
        push = ~allowed & (nxt != pos[:, None])
        cells = np.where(push, nxt, -1)
        rows = np.flatnonzero(push.any(axis=1)).tolist()
        return orders, {i: [c for c in cells[i].tolist() if c >= 0] for i in rows}

    @staticmethod
    def _with_pushes(
        order: list[int], pushes: list[int], stuck: bool, cell: int, dist: list[int]
    ) -> list[int]:
        """``order`` (an AGV's allowed cells) with its ``pushes`` after them, nearest its target
        first (ties in the policy's order); an AGV that is ``stuck`` tries the pushes that bring
        it nearer its target just before waiting."""
        cells = sorted(pushes, key=dist.__getitem__)  # stable: equally near by the policy's order
        if stuck:  # push on towards the target rather than wait again
            nearer = [c for c in cells if dist[c] < dist[cell]]
            k = order.index(cell)
            order = order[:k] + nearer + order[k:]
            cells = [c for c in cells if c not in nearer]
        return order + cells


def rank_moves(probabilities: np.ndarray, first: np.ndarray | None = None) -> np.ndarray:
    """``[E, N, 5]`` each AGV's moves, most wanted first (ties by move index), or with ``first``
    (``[E, N]``, e.g. sampled moves) that move first and the others in that order."""
    ranked = np.argsort(-probabilities, axis=-1, kind="stable")
    if first is None:
        return ranked
    rest = ranked != first[..., None]
    others = ranked[rest].reshape(*ranked.shape[:-1], ranked.shape[-1] - 1)
    return np.concatenate([first[..., None], others], axis=-1)


class CollisionShield:
    """``actor``'s moves made conflict-free by PIBT over its own preferences (module docstring).

    Args:
        actor: a :class:`PreferenceActor` (``CheckpointActor``).
        follow, patience: as :class:`PIBTResolver`'s.
    """

    def __init__(self, actor: PreferenceActor, follow: bool = True, patience: int | None = PATIENCE):
        if not isinstance(actor, PreferenceActor):
            name = getattr(actor, "name", type(actor).__name__)
            raise ValueError(
                f"--shield: actor {name!r} gives no move probabilities; a shield wraps a learned "
                "actor (--checkpoint F), not a --policy"
            )
        self.resolver = PIBTResolver(follow, patience)
        self.actor, self.follow, self.patience = actor, follow, patience
        self.greedy = getattr(actor, "greedy", True)
        self.name = f"{actor.name}, PIBT collision shield"

    @property
    def changed(self) -> int:
        """AGV moves the shield changed from the policy's first choice since the last reset."""
        return self.resolver.changed

    @property
    def pibt(self) -> list[PIBT]:
        """Each env's PIBT fleet (its priorities), from the last reset."""
        return self.resolver.pibt

    @property
    def waited(self) -> np.ndarray:
        """``[E, N]`` steps in a row each AGV on duty has waited away from its target."""
        return self.resolver.waited

    def reset(self, view: FleetView, rngs: list[np.random.Generator]) -> None:
        self.actor.reset(view, rngs)
        own = [rng.spawn(2) for rng in rngs]
        self.resolver.reset(view, [priority for priority, _ in own])
        self._draw = [draw for _, draw in own]

    def act(self, obs: np.ndarray, mask: np.ndarray, view: FleetView) -> np.ndarray:
        return self.resolver.resolve(self.rank(self.actor.probabilities(obs, mask, view)), mask, view)

    def rank(self, probabilities: np.ndarray) -> np.ndarray:
        """``[E, N, 5]`` each AGV's moves, most wanted first (ties by move index; a sampled policy's
        first one drawn from its probabilities, from the env's generator)."""
        if self.greedy:
            return rank_moves(probabilities)
        first = np.zeros(probabilities.shape[:-1], dtype=np.int64)
        for e, draw in enumerate(self._draw):
            p = probabilities[e].astype(np.float64)
            cumulative = p.cumsum(axis=-1)
            u = draw.random(len(p)) * cumulative[:, -1]
            first[e] = np.minimum((cumulative <= u[:, None]).sum(axis=-1), p.shape[-1] - 1)
        return rank_moves(probabilities, first)


def with_shield(actor, shield: str | None, world: str = "grid"):
    """``actor`` behind collision shield ``shield`` (:data:`SHIELDS`; ``None``: as it is) for the
    registered world ``world`` (an out-of-step one gets ``follow=False``); a one-line ValueError
    naming ``--shield`` for an unknown name or an actor without move probabilities."""
    if shield is None:
        return actor
    if shield not in SHIELDS:
        raise ValueError(f"--shield {shield!r}: unknown shield, expected one of {', '.join(SHIELDS)}")
    return CollisionShield(actor, follow=not world_entry(world).out_of_step, patience=trained_patience(actor))


def trained_patience(actor) -> int | None:
    """The patience ``actor``'s policy was trained behind (its config's ``shield_patience`` when it
    trained behind a shield, ``TrainConfig.shield``), else :data:`PATIENCE`: a policy meets the
    shield it learnt with."""
    cfg = getattr(actor, "cfg", None)
    if cfg is not None and getattr(cfg, "shield", None) is not None:
        return cfg.shield_patience
    return PATIENCE
