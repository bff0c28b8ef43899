"""Rollouts of worlds whose AGVs decide out of step, indexed by each AGV's own decisions.

In the asynchronous grid (:class:`~agvsim.grid.asynchronous.AsyncGridCore`) and asynchronous
physics (:class:`~agvsim.physics.asynchronous.AsyncPhysicsCore`) a world step ends when some
AGV's move ends; only the AGVs marked ``ready`` choose a move, and a move's reward arrives in the
step it ends. :func:`collect_decisions` re-indexes such an episode by decision: slot ``k`` of AGV
``i`` holds the observation, mask, move, log-probability and value of its ``k``-th decision and the
reward its move earned. Each AGV gets ``max_steps`` decisions, so the slots fill the same
``[max_steps, E, N]`` :class:`~agvsim.rl.ppo.Rollout` the grid's collector does, and the one PPO
update (:func:`agvsim.rl.ppo.update`, which rebuilds each AGV's window of its last observations
from the slots) trains on it unchanged. The window the policy reads while acting holds the
observations at the AGV's own decisions, as the checkpoint actor's does when it is deployed
(:class:`~agvsim.rl.actor.CheckpointActor` pushes only ready AGVs), so training and deployment
see the same thing.
"""

from __future__ import annotations

import numpy as np
import torch

from .networks import ActorCritic
from .ppo import Rollout, start_rollout


@torch.no_grad()
def collect_decisions(
    world,
    net: ActorCritic,
    window_len: int,
    rng: np.random.Generator,
    greedy: bool = False,
    task_seed: int | None = None,
    seed: int | None = None,
    first_episode: int = 0,
) -> Rollout:
    """Run one episode in every env of ``world`` (it has ``ready``); returns the decision-indexed rollout.

    Seeds as :func:`agvsim.rl.ppo.collect`: ``task_seed`` replays one fixed task set in every env;
    otherwise the batch seed is ``seed`` (env ``e`` playing its episode ``first_episode + e``), or
    drawn from ``world.rng``.
    """
    steps, n_envs, n = world.config.max_steps, world.n_envs, world.n_agvs
    mask, policy, out = start_rollout(world, net, window_len, task_seed, seed, first_episode)
    slot = np.zeros((n_envs, n), dtype=np.int64)  # decisions recorded so far, per AGV
    episodes: dict[int, dict[str, float]] = {}
    ended = np.zeros(n_envs, dtype=bool)
    cut = np.zeros((n_envs, n), dtype=bool)
    last_values = np.zeros((n_envs, n), dtype=np.float32)
    while not ended.all():
        w, actions, logp, value = policy(mask, rng, greedy)
        e, i = np.nonzero(world.ready & ~world.frozen & ~ended[:, None] & (slot < steps))
        k = slot[e, i]
        out["obs"][k, e, i], out["masks"][k, e, i], out["actions"][k, e, i] = (
            w[e, i, -1],
            mask[e, i],
            actions[e, i],
        )
        out["logp"][k, e, i], out["values"][k, e, i], out["alive"][k, e, i] = logp[e, i], value[e, i], True
        slot[e, i] += 1
        result = world.step(actions)
        # A move's reward arrives in the step it ends; it belongs to the AGV's latest decision.
        e, i = np.nonzero((slot > 0) & ~ended[:, None])
        out["rewards"][slot[e, i] - 1, e, i] += result.reward[e, i]
        over = (result.terminated | result.truncated) & ~ended
        for j, env in enumerate(result.final_envs.tolist()):
            if over[env]:
                episodes[env] = {name: float(v[j]) for name, v in result.final.items()}
        cut |= (result.truncated & over)[:, None] & ~result.agent_done & (slot == steps)
        mask = result.mask
        policy.push(result.obs, world.ready & ~ended[:, None])
        if (over[:, None] & cut).any():  # the critic's value of the states the step limit cut off
            last_values = np.where(over[:, None], policy(mask, rng, greedy=True)[3], last_values)
        ended |= over
    # Each AGV's last decision ends its trajectory; the slots after it are padding.
    out["dones"] = np.arange(steps)[:, None, None] >= slot[None] - 1
    return Rollout(**out, last_values=last_values, cut=cut, episodes=[episodes[e] for e in sorted(episodes)])


def join(rollouts: list[Rollout]) -> Rollout:
    """One rollout of the envs of ``rollouts``, in order (episodes played in separate worlds)."""
    if len(rollouts) == 1:
        return rollouts[0]
    fields = {}
    for name in ("obs", "masks", "actions", "logp", "values", "rewards", "dones", "alive"):
        fields[name] = np.concatenate([getattr(r, name) for r in rollouts], axis=1)
    for name in ("last_values", "cut"):
        fields[name] = np.concatenate([getattr(r, name) for r in rollouts], axis=0)
    return Rollout(**fields, episodes=[m for r in rollouts for m in r.episodes])


__all__ = ["collect_decisions", "join"]
