"""``--imitate NAME``: pretrain the policy by behaviour cloning of a planner, then PPO.

PPO starts from a random policy and spends most of a budget finding out that AGVs should follow
their routes and give way. A planner (PIBT, LaCAM, prioritised planning: any actor registered in
:mod:`agvsim.actors`) already moves a fleet well, so the run first plays it in its own training
world and fits the actor to its moves (MAPF-GPT's recipe: learning from planner demonstrations):

1. :func:`demonstrations`: ``imitate_episodes`` episodes of the planner, recording what the policy
   will see (each AGV's observation, and so its window, and its action mask) and the planner's
   move. Episode ``k`` is episode ``k`` of ``world_seed`` (the seed rule), or with ``fixed_tasks``
   the run's own task set; PPO's batches are drawn from seeds of ``world_seed``'s generator, and
   ``--keep best`` evaluates on seeds from ``2**63`` up, so neither sees these episodes.
2. :func:`clone`: ``imitate_epochs`` passes of cross-entropy between the actor's masked logits
   and the planner's moves, in minibatches of whole episodes (windows are rebuilt as PPO rebuilds
   them: :meth:`ActorCritic.evaluate_episodes`), with its own Adam; only samples of AGVs on duty
   whose planner move the mask allows count. The critic is left alone.

3. :func:`dagger` (``imitate_rounds`` > 0): behaviour cloning alone drifts: the cloned policy's
   small mistakes take the fleet to states the planner never showed it (measured: a cloned
   policy that repeats 88 % of PIBT's moves delivered nothing), and behind the collision shield
   the policy's *ranking* of moves is what decides. So each DAgger round (Ross et al. 2011)
   plays the current policy behind the PIBT shield (:mod:`agvsim.execution.shield`, as it is
   deployed) for ``imitate_episodes`` episodes, while the planner runs alongside on the same
   states and says what it would do (its labels, never played); the new samples join the old
   ones and the actor is fitted again. Round ``r`` plays episodes ``(r + 1) * imitate_episodes``
   on of ``world_seed``, after the behaviour-cloning ones.

With a curriculum and ``imitate_stages``, all of this runs again at the start of every stage,
in the stage's world (its fleet and warehouse), where the larger fleets' congestion is.

Then PPO goes on from those weights with a fresh optimiser. Nothing here depends on the
observation: the world the trainer built observes as the config says (``paper`` or ``local``)
and the network is the one that reads it. Same seed, same demonstrations, same weights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..actors import make_actor
from ..seeding import actor_rngs
from .actor import CheckpointActor
from .networks import ActorCritic


@dataclass
class Demonstrations:
    """Planner episodes, arrays ``[E, T, N, ...]`` (episode, step, AGV), env-major as PPO's update reads them."""

    obs: np.ndarray
    masks: np.ndarray
    actions: np.ndarray
    weight: np.ndarray
    """``[E, T, N]`` 1 where the sample counts: an AGV on duty whose planner move is allowed."""


@torch.no_grad()
def demonstrations(
    world,
    actor,
    episodes: int,
    seed: int,
    task_seed: int | None = None,
    driver=None,
    first_episode: int = 0,
) -> Demonstrations:
    """Play ``episodes`` episodes in the batched lockstep ``world`` (``n_envs`` at a time) and
    record observations, masks and ``actor``'s moves; episode ``k`` is episode
    ``first_episode + k`` of ``seed`` (or, with ``task_seed``, every episode the task set of
    ``task_seed``). ``driver`` (default: ``actor`` itself) is who moves the fleet: with one,
    ``actor`` only labels the states the driver leads to (DAgger)."""
    steps, n_envs = world.config.max_steps, world.n_envs
    end = first_episode + episodes
    batches = []
    for first in range(first_episode, end, n_envs):
        if task_seed is None:
            obs, mask = world.reset(seed=seed, first_episode=first)
        else:
            obs, mask = world.reset(seed=task_seed, replicate=True)
        ids = range(first, first + n_envs)
        actor.reset(world.view, actor_rngs(seed, ids))
        if driver is not None:
            driver.reset(world.view, actor_rngs(seed, ids, key=2))
        out = {
            "obs": np.zeros((steps, *obs.shape), dtype=np.float32),
            "masks": np.zeros((steps, *mask.shape), dtype=np.int8),
            "actions": np.zeros((steps, *mask.shape[:2]), dtype=np.int64),
            "weight": np.zeros((steps, *mask.shape[:2]), dtype=np.float32),
        }
        ended = np.arange(first, first + n_envs) >= end  # a last batch's spare envs do not count
        for t in range(steps):
            actions = np.asarray(actor.act(obs, mask, world.view), dtype=np.int64)
            played = actions if driver is None else np.asarray(driver.act(obs, mask, world.view))
            alive = ~world.frozen & ~ended[:, None]
            allowed = np.take_along_axis(mask, actions[..., None], axis=-1)[..., 0] > 0
            out["obs"][t], out["masks"][t], out["actions"][t] = obs, mask, actions
            out["weight"][t] = alive & allowed
            result = world.step(played)
            ended |= result.terminated | result.truncated
            obs, mask = result.obs, result.mask
            if ended.all():
                break
        batches.append({k: np.swapaxes(v, 0, 1) for k, v in out.items()})
    data = {k: np.concatenate([b[k] for b in batches])[:episodes] for k in batches[0]}
    return Demonstrations(**data)


def _log_probs(net: ActorCritic, demos: Demonstrations, idx: np.ndarray, window: int) -> torch.Tensor:
    obs = torch.from_numpy(np.ascontiguousarray(demos.obs[idx]))
    masks = torch.from_numpy(np.ascontiguousarray(demos.masks[idx]))
    logits, _ = net.evaluate_episodes(obs, masks, window)
    return torch.log_softmax(logits, dim=-1)


def clone(
    net: ActorCritic,
    demos: Demonstrations,
    window: int,
    epochs: int,
    lr: float,
    minibatches: int,
    rng: np.random.Generator,
) -> dict[str, float]:
    """Fit ``net``'s actor to the demonstrated moves; returns the last epoch's mean cross-entropy
    (``loss``), the share of counted samples whose most likely move is the planner's
    (``agreement``, after training) and the number of samples."""
    optimizer = torch.optim.Adam(net.parameters(), lr=lr, eps=1e-5, foreach=True)
    n = len(demos.obs)
    groups = min(minibatches, n)
    loss_sum = 0.0
    for _ in range(epochs):
        loss_sum, count = 0.0, 0
        for idx in np.array_split(rng.permutation(n), groups):
            weight = torch.from_numpy(demos.weight[idx])
            if weight.sum() == 0:
                continue
            logp = _log_probs(net, demos, idx, window)
            target = torch.from_numpy(demos.actions[idx])
            nll = -logp.gather(-1, target[..., None])[..., 0]
            loss = (nll * weight).sum() / weight.sum()
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), 0.5)
            optimizer.step()
            loss_sum, count = loss_sum + float(loss.detach()), count + 1
        loss_sum /= max(count, 1)
    return {
        "loss": loss_sum,
        "agreement": agreement(net, demos, window),
        "samples": float(demos.weight.sum()),
    }


@torch.no_grad()
def agreement(net: ActorCritic, demos: Demonstrations, window: int) -> float:
    """Share of counted samples where ``net``'s greedy move is the demonstrated one."""
    logp = _log_probs(net, demos, np.arange(len(demos.obs)), window)
    same = (logp.argmax(dim=-1).numpy() == demos.actions) * demos.weight
    return float(same.sum() / max(demos.weight.sum(), 1.0))


def concatenate(a: Demonstrations, b: Demonstrations) -> Demonstrations:
    """``a``'s episodes then ``b``'s (of one world: the same step count and fleet)."""
    return Demonstrations(**{k: np.concatenate([getattr(a, k), getattr(b, k)]) for k in vars(a)})


def imitate(trainer, stage: int = 0) -> dict[str, float]:
    """Pretrain ``trainer``'s network on demonstrations of ``cfg.imitate`` in its training world
    (behaviour cloning, then ``imitate_rounds`` DAgger rounds); ``stage``: the curriculum stage it
    runs at the start of (its generator is the stage's own; stage 0 draws as before DAgger)."""
    cfg, world = trainer.cfg, trainer.core
    actor = make_actor(cfg.imitate, trainer.layout, world.config)
    task_seed = trainer.world_seed if cfg.fixed_tasks else None
    demos = demonstrations(world, actor, cfg.imitate_episodes, trainer.world_seed, task_seed)
    # not the PPO generator: its stream stays the same
    rng = np.random.default_rng([cfg.seed, 11] if stage == 0 else [cfg.seed, 11, stage])
    fit = (trainer.window, cfg.imitate_epochs, cfg.imitate_lr, cfg.ppo.minibatches, rng)
    stats = clone(trainer.net, demos, *fit)
    for r in range(cfg.imitate_rounds):
        demos, stats = dagger(trainer, actor, demos, r, task_seed, fit)
    return {"planner": cfg.imitate, **stats}


def dagger(trainer, actor, demos: Demonstrations, round_: int, task_seed, fit) -> tuple:
    """One DAgger round (module docstring, 3): the current policy behind the PIBT shield moves,
    ``actor`` labels, the samples join ``demos`` and the network is fitted again on all of them."""
    cfg, world = trainer.cfg, trainer.core
    driver = trainer.shielded(CheckpointActor(cfg, trainer.net, trainer.layout, greedy=True))
    first = (round_ + 1) * cfg.imitate_episodes
    new = demonstrations(
        world, actor, cfg.imitate_episodes, trainer.world_seed, task_seed, driver=driver, first_episode=first
    )
    demos = concatenate(demos, new)
    stats = clone(trainer.net, demos, *fit)
    return demos, {**stats, "rounds": float(round_ + 1), "shield_changed": float(driver.changed)}


__all__ = ["Demonstrations", "agreement", "clone", "concatenate", "dagger", "demonstrations", "imitate"]
