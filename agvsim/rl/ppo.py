"""Masked, recurrent, multi-agent PPO: rollouts from the batched grid world, GAE, clipped update.

One iteration runs one full episode (``max_steps`` steps) in each of ``n_envs`` warehouses,
all started together, so every iteration begins at an episode boundary (which is what lets a
resumed run continue bit for bit). Each AGV is its own agent: its own reward, value and
advantage. Samples where an AGV had already finished or failed (it can only wait and earns
nothing) are left out of the loss. The end of an AGV's task life (parked with nothing left)
ends its trajectory. The ``max_steps`` limit is the paper's unit of reward (its sum of rewards
per episode); PPO treats it either as terminal (``PPOConfig.truncation = "terminal"``, the literal
reading) or as what it is, a truncation (``"bootstrap"``): the return of an AGV still on duty at
the limit is completed with the critic's value of the state it was left in. The observation has no
clock, so a critic asked to predict a return that is cut off at step 50 cannot know how much of
it is left; with bootstrapping it need not.

Action masks are stored with every step and applied both when sampling and in the update,
so a masked move has probability exactly zero in both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..execution.shield import rank_moves
from ..grid import GridCore
from ..seeding import next_seed
from .config import PPOConfig
from .networks import ActorCritic
from .window import ObservationWindow


@dataclass
class Rollout:
    """One iteration of experience, arrays ``[T, E, N, ...]`` (time, env, AGV).

    Observations, not windows, are stored: every rollout starts its episodes at ``t = 0``, so
    the update rebuilds each window from them (see ``ActorCritic.evaluate_episodes``).
    """

    obs: np.ndarray
    masks: np.ndarray
    actions: np.ndarray
    logp: np.ndarray
    values: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    alive: np.ndarray
    last_values: np.ndarray
    """``[E, N]`` the critic's value of each AGV's state after the last step (bootstrapping)."""
    cut: np.ndarray
    """``[E, N]`` AGVs still on duty when the episode hit ``max_steps`` (not finished, not failed)."""
    episodes: list[dict[str, float]]
    """Metrics of the episodes finished in this rollout, in env order."""


def sample_actions(rng: np.random.Generator, logits: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """Sample from masked logits with a numpy generator (inverse CDF); returns actions and log-probs.

    Masked moves have probability exactly 0 (their logits are ``MASKED_LOGIT``), and ``u`` is
    drawn in ``[0, 1)`` strictly below the last cumulative probability of an allowed move.
    """
    logp_all = torch.log_softmax(logits, dim=-1)
    probs = logp_all.exp().numpy().astype(np.float64)
    cdf = np.cumsum(probs, axis=-1)
    u = rng.random(probs.shape[:-1])[..., None] * cdf[..., -1:]
    actions = (u >= cdf).sum(axis=-1)
    actions = np.minimum(actions, probs.shape[-1] - 1)
    # Never land on a zero-probability move through rounding: step back to the last allowed one.
    bad = np.take_along_axis(probs, actions[..., None], axis=-1)[..., 0] == 0
    if bad.any():
        allowed = probs > 0
        last_allowed = probs.shape[-1] - 1 - np.argmax(allowed[..., ::-1], axis=-1)
        actions = np.where(bad, last_allowed, actions)
    logp = np.take_along_axis(logp_all.numpy(), actions[..., None], axis=-1)[..., 0]
    return actions, logp


class PolicyStep:
    """One step of a trained policy for every env and AGV at once: the sliding window of each
    AGV's last observations, the network's masked logits (and values), then a move, greedy (the
    most likely allowed one) or sampled with :func:`sample_actions`.

    The one implementation of acting with a network: the training collector (:func:`collect`,
    which keeps log-probabilities and values) and the checkpoint actor
    (:class:`agvsim.rl.actor.CheckpointActor`) both step through it. ``start`` begins episodes
    (every window slot holds the first observation), ``push`` adds the observation after a step.

    A network with ``step_features`` and ``from_steps`` (the fleet-scale
    :class:`~agvsim.rl.local_net.LocalActorCritic`) has each observation encoded once, when it
    arrives, and the window holds those features; ``window`` then keeps the newest observation
    only (what the collectors store, ``w[..., -1]``).
    """

    def __init__(self, net: ActorCritic, window_len: int):
        self.net, self.length = net, window_len
        self.window: ObservationWindow | None = None
        self.encodes = hasattr(net, "step_features")
        self.encoded: ObservationWindow | None = None  # windows of step features (encoding nets)

    def start(self, obs: np.ndarray) -> None:
        """Begin episodes in every env with their first observations ``[E, N, dim]``."""
        length = self.length
        if self.encodes:
            feats = self._encode(obs)
            self.encoded = ObservationWindow(obs.shape[0], obs.shape[1], length, feats.shape[-1])
            self.encoded.start(feats)
            length = 1
        self.window = ObservationWindow(obs.shape[0], obs.shape[1], length, obs.shape[-1])
        self.window.start(obs)

    def push(self, obs: np.ndarray, agents: np.ndarray | None = None) -> None:
        """The observations after a step (of the AGVs in mask ``agents`` only, if given)."""
        if self.encodes:
            self.encoded.push(self._encode(obs), agents)
        self.window.push(obs, agents)

    @torch.no_grad()
    def _encode(self, obs: np.ndarray) -> np.ndarray:
        return self.net.step_features(torch.from_numpy(obs)).numpy()

    @torch.no_grad()
    def forward(self, mask: np.ndarray) -> tuple[np.ndarray, torch.Tensor, torch.Tensor]:
        """``(window, masked logits [E, N, 5], value)`` of the current window: the one forward pass
        of acting, shared by :meth:`__call__` and a collision shield's move preferences."""
        w = self.window.current()
        if self.encodes:
            logits, value = self.net.from_steps(
                torch.from_numpy(self.encoded.current()), torch.from_numpy(mask)
            )
        else:
            logits, value = self.net(torch.from_numpy(w), torch.from_numpy(mask))
        return w, logits, value

    @torch.no_grad()
    def __call__(
        self, mask: np.ndarray, rng=None, greedy: bool = False
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(window, actions, logp, value)`` for masks ``[E, N, 5]``; ``logp`` is 0 when greedy.

        ``rng`` (a generator, or :class:`agvsim.seeding.RowGenerators` for one per env) draws
        the sampled moves.
        """
        w, logits, value = self.forward(mask)
        self.logits = logits  # what a collision shield ranks the other moves by (collect)
        if greedy:
            actions = logits.argmax(dim=-1).numpy()
            logp = np.zeros(actions.shape, dtype=np.float32)
        else:
            actions, logp = sample_actions(rng, logits)
        return w, actions, logp, value.numpy()


def start_rollout(
    world,
    net: ActorCritic,
    window_len: int,
    task_seed: int | None = None,
    seed: int | None = None,
    first_episode: int = 0,
) -> tuple[np.ndarray, PolicyStep, dict[str, np.ndarray]]:
    """Start one rollout's episodes: ``(mask, policy, buffers)``, the first masks, the policy's
    window begun on the first observations, and zeroed ``[max_steps, E, N, ...]`` buffers of the
    :class:`Rollout` fields that are per step.

    With ``task_seed`` every env plays episode 0 of it; otherwise env ``e`` plays episode
    ``first_episode + e`` of ``seed``, drawn from ``world.rng`` when not given.
    """
    if task_seed is None:
        seed = next_seed(world.rng) if seed is None else seed
        obs, mask = world.reset(seed=seed, first_episode=first_episode)
    else:
        obs, mask = world.reset(seed=task_seed, replicate=True)
    policy = PolicyStep(net, window_len)
    policy.start(obs)
    shape = (world.config.max_steps, world.n_envs, world.n_agvs)
    buffers = {
        "obs": np.zeros((*shape, obs.shape[-1]), dtype=np.float32),
        "masks": np.zeros((*shape, mask.shape[-1]), dtype=np.int8),
        "actions": np.zeros(shape, dtype=np.int64),
        "logp": np.zeros(shape, dtype=np.float32),
        "values": np.zeros(shape, dtype=np.float32),
        "rewards": np.zeros(shape, dtype=np.float32),
        "dones": np.zeros(shape, dtype=bool),
        "alive": np.zeros(shape, dtype=bool),
    }
    return mask, policy, buffers


@torch.no_grad()
def collect(
    core: GridCore,
    net: ActorCritic,
    window_len: int,
    rng: np.random.Generator,
    greedy: bool = False,
    task_seed: int | None = None,
    shield=None,
) -> Rollout:
    """Run one episode in every env of ``core`` with the current policy.

    With ``shield`` (a :class:`~agvsim.execution.shield.PIBTResolver`) the fleet trains behind
    the collision shield it will be deployed with: each AGV's drawn move is its first choice,
    its other moves follow by probability, and the shield's conflict-free moves are played; the
    drawn moves are what PPO learns from (the shield is part of the world the policy acts in),
    so the policy learns which first choice serves it best behind the shield. Its base
    priorities come from generators spawned from ``rng``.

    With ``task_seed`` every env plays the same episode set-up (start cells, tasks, assignment):
    episode 0 of that seed, every time (training on one fixed task set; ``agvsim evaluate
    --fixed`` replays the same one). Without it, the batch seed is drawn from ``core.rng``, so
    env ``k`` plays episode ``k`` of a fresh seed each call and a seeded ``core.rng`` replays
    the same batches (a resumed run restores it).
    """
    steps, n_envs, n = core.config.max_steps, core.n_envs, core.n_agvs
    mask, policy, out = start_rollout(core, net, window_len, task_seed)
    episodes: dict[int, dict[str, float]] = {}
    ended = np.zeros(n_envs, dtype=bool)
    cut = np.zeros((n_envs, n), dtype=bool)
    if shield is not None:
        shield.reset(core.view, rng.spawn(n_envs))
    for t in range(steps):
        w, actions, logp, value = policy(mask, rng, greedy)
        alive = ~core.frozen & ~ended[:, None]
        played = actions
        if shield is not None:
            ranked = rank_moves(torch.softmax(policy.logits, dim=-1).numpy(), actions)
            played = shield.resolve(ranked, mask, core.view)
        result = core.step(played)
        out["obs"][t], out["masks"][t], out["actions"][t] = w[:, :, -1], mask, actions
        out["logp"][t], out["values"][t] = logp, value
        out["rewards"][t] = result.reward
        out["alive"][t] = alive
        episode_over = result.terminated | result.truncated | (t == steps - 1)
        out["dones"][t] = result.agent_done | episode_over[:, None]
        cut |= (result.truncated & ~ended)[:, None] & alive & ~result.agent_done
        for k, env in enumerate(result.final_envs):
            if not ended[env]:
                episodes[int(env)] = {name: float(v[k]) for name, v in result.final.items()}
        ended |= episode_over
        mask = result.mask
        policy.push(result.obs)
    last_values = policy(mask, rng, greedy=True)[3] if cut.any() else np.zeros((n_envs, n), np.float32)
    return Rollout(**out, last_values=last_values, cut=cut, episodes=[episodes[e] for e in sorted(episodes)])


def advantages(
    ro: Rollout, gamma: float, lam: float, scale: float = 1.0, bootstrap: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """GAE(lambda) per AGV on rewards times ``scale``; returns advantages and value targets.

    Every rollout ends its episodes. With ``bootstrap`` the AGVs cut off by the step limit
    (``ro.cut``) get the critic's value of their last state as the value after the final step;
    otherwise the limit is terminal and nothing is bootstrapped.
    """
    rewards = ro.rewards * np.float32(scale)
    adv = np.zeros_like(ro.rewards)
    last = np.zeros(ro.rewards.shape[1:], dtype=np.float32)
    next_value = np.zeros_like(last)
    end = rewards.shape[0] - 1
    tail = gamma * ro.last_values * ro.cut if bootstrap else 0.0  # the return beyond the step limit
    for t in reversed(range(rewards.shape[0])):
        go_on = 1.0 - ro.dones[t]
        delta = rewards[t] + gamma * next_value * go_on - ro.values[t] + (tail if t == end else 0.0)
        last = delta + gamma * lam * go_on * last
        adv[t] = last
        next_value = ro.values[t]
    return adv, adv + ro.values


def ppo_loss(
    new_logp: torch.Tensor,
    old_logp: torch.Tensor,
    adv: torch.Tensor,
    value: torch.Tensor,
    returns: torch.Tensor,
    entropy: torch.Tensor,
    weight: torch.Tensor,
    cfg: PPOConfig,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Clipped surrogate + value + entropy loss, averaged over samples with ``weight`` 1.

    Returns the loss and its parts (policy, value, entropy, approximate KL, clip fraction).
    """
    n = weight.sum().clamp(min=1.0)
    if cfg.norm_adv:
        mean = (adv * weight).sum() / n
        std = (((adv - mean) ** 2 * weight).sum() / n).sqrt()
        adv = (adv - mean) / (std + 1e-8)
    ratio = (new_logp - old_logp).exp()
    surrogate = torch.minimum(ratio * adv, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * adv)
    policy_loss = -(surrogate * weight).sum() / n
    value_loss = 0.5 * (((value - returns) ** 2) * weight).sum() / n
    entropy_mean = (entropy * weight).sum() / n
    loss = policy_loss + cfg.vf_coef * value_loss - cfg.ent_coef * entropy_mean
    with torch.no_grad():
        log_ratio = new_logp - old_logp
        stats = {
            "policy_loss": float(policy_loss),
            "value_loss": float(value_loss),
            "entropy": float(entropy_mean),
            "approx_kl": float((((ratio - 1) - log_ratio) * weight).sum() / n),
            "clip_frac": float((((ratio - 1).abs() > cfg.clip).float() * weight).sum() / n),
        }
    return loss, stats


def explained_variance(values: np.ndarray, returns: np.ndarray, weight: np.ndarray) -> float:
    """``1 - Var(returns - values) / Var(returns)`` over samples with ``weight``: 1 is a perfect
    critic, 0 one no better than a constant, negative one worse (NaN if the returns are constant)."""
    w = weight.astype(bool)
    target, error = returns[w].astype(np.float64), (returns - values)[w].astype(np.float64)
    var = target.var() if target.size else 0.0
    return float(1.0 - error.var() / var) if var > 0 else float("nan")


def update(
    net: ActorCritic,
    optimizer: torch.optim.Optimizer,
    ro: Rollout,
    cfg: PPOConfig,
    rng: np.random.Generator,
    window: int,
) -> dict[str, float]:
    """``cfg.epochs`` passes of minibatch PPO over one rollout; returns diagnostics.

    Minibatches are groups of whole episodes (envs), so each sample's window is rebuilt from
    its own episode and every AGV of an env stays in the same minibatch (per-AGV weights).

    The stats: the loss parts averaged over minibatches (``policy_loss``, ``value_loss``,
    ``entropy``, ``approx_kl``, ``clip_frac``); ``explained_variance`` of the rollout's values;
    ``samples_per_network`` (AGV steps on duty each actor/critic pair learns from in this update:
    all of them with ``shared``, one AGV's otherwise) and ``minibatch_samples_per_network``;
    ``gradient_steps``; and ``first_log_ratio``, the largest ``|log pi_new - log pi_old|`` of the
    first minibatch before any gradient step, which must be 0: the update recomputes exactly the
    masked log-probabilities the rollout sampled with.
    """
    adv, returns = advantages(
        ro, cfg.gamma, cfg.gae_lambda, cfg.reward_scale, bootstrap=cfg.truncation == "bootstrap"
    )
    env_major = lambda x: torch.from_numpy(np.ascontiguousarray(np.swapaxes(x, 0, 1)))  # noqa: E731
    obs, masks, actions = env_major(ro.obs), env_major(ro.masks), env_major(ro.actions)
    old_logp, adv_t, ret_t = env_major(ro.logp), env_major(adv), env_major(returns)
    weight = env_major(ro.alive).float()
    n_envs = obs.shape[0]
    groups = min(cfg.minibatches, n_envs)
    totals: dict[str, float] = {}
    count = 0
    first_log_ratio = float("nan")
    for _ in range(cfg.epochs):
        for idx in np.array_split(rng.permutation(n_envs), groups):
            idx = torch.from_numpy(idx)
            if weight[idx].sum() == 0:
                continue
            logits, value = net.evaluate_episodes(obs[idx], masks[idx], window)
            logp_all = torch.log_softmax(logits, dim=-1)
            new_logp = logp_all.gather(-1, actions[idx][..., None])[..., 0]
            if count == 0:
                first_log_ratio = float(((new_logp.detach() - old_logp[idx]).abs() * weight[idx]).max())
            entropy = -(logp_all.exp() * logp_all).sum(-1)
            loss, stats = ppo_loss(
                new_logp, old_logp[idx], adv_t[idx], value, ret_t[idx], entropy, weight[idx], cfg
            )
            optimizer.zero_grad()
            loss.backward()
            try:
                torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.max_grad_norm, error_if_nonfinite=True)
            except RuntimeError as err:
                raise FloatingPointError(f"PPO update produced a non-finite gradient ({err})") from None
            optimizer.step()
            for key, value_ in stats.items():
                totals[key] = totals.get(key, 0.0) + value_
            count += 1
    out = {key: v / max(count, 1) for key, v in totals.items()}
    samples = float(ro.alive.sum()) / net.per_role
    out.update(
        explained_variance=explained_variance(ro.values, returns, ro.alive),
        samples_per_network=samples,
        minibatch_samples_per_network=samples / groups,
        gradient_steps=float(count),
        first_log_ratio=first_log_ratio,
    )
    return out
