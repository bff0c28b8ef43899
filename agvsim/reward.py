"""The paper's dense shaped reward ``r = r_d + r_g + r_w + r_t + r_o``, one small function per term.

Grid and physics worlds both call :func:`reward_terms` with the facts of a step (who is on
duty, who reached a target, distances before and after, who chose to wait, who was blocked),
so the reward is implemented once. Each term is returned separately and logged; the total is
always their sum (a test checks it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TERMS = ("r_d", "r_g", "r_w", "r_t", "r_o")
"""Names of the five reward terms, in the paper's order."""
MAX_POTENTIAL_STEP = 1000.0
"""With ``potential``, a change of distance larger than this (one end unreachable) counts as its sign."""


@dataclass(frozen=True)
class RewardConfig:
    """Scales of the five terms; the defaults are the paper's values."""

    reach: float = 5.0
    """``r_d``: reaching a target point (the shelf, then the I/O point)."""
    progress: float = 5.0
    """``r_g``: +this for a move that gets closer to the target, -this for one that gets farther."""
    wait: float = -1.0
    """``r_w``: choosing to wait."""
    step: float = -1.0
    """``r_t``: every step an AGV is on duty."""
    obstacle: float = -2.0
    """``r_o``: running into a static obstacle or another AGV (the AGV stays where it was)."""
    potential: bool = False
    """``r_g`` times the change of distance instead of its sign (the paper): potential-based
    shaping, so a loop earns nothing. With path distances on one-way lanes a legal move can take
    an AGV many moves farther from its target but at most one closer, so the sign pays for
    driving round a one-way loop; the change does not. On two-way lanes the two are equal."""


def reach_term(cfg: RewardConfig, reached: np.ndarray, out: np.ndarray) -> None:
    np.multiply(reached, cfg.reach, out=out)


def progress_term(cfg: RewardConfig, d_old: np.ndarray, d_new: np.ndarray, on_duty: np.ndarray, out) -> None:
    # Both distances come from the same table, so "unchanged" is an exact comparison.
    delta = d_old - d_new
    if cfg.potential:  # a distance to or from nowhere (UNREACHABLE) still counts as its sign
        delta = np.where(np.abs(delta) > MAX_POTENTIAL_STEP, np.sign(delta), delta)
    else:
        delta = np.sign(delta)
    np.multiply(delta, on_duty * cfg.progress, out=out)


def wait_term(cfg: RewardConfig, waited: np.ndarray, out: np.ndarray) -> None:
    np.multiply(waited, cfg.wait, out=out)


def step_term(cfg: RewardConfig, on_duty: np.ndarray, out: np.ndarray) -> None:
    np.multiply(on_duty, cfg.step, out=out)


def obstacle_term(cfg: RewardConfig, blocked: np.ndarray, out: np.ndarray) -> None:
    np.multiply(blocked, cfg.obstacle, out=out)


def reward_terms(
    cfg: RewardConfig,
    on_duty: np.ndarray,
    reached: np.ndarray,
    d_old: np.ndarray,
    d_new: np.ndarray,
    waited: np.ndarray,
    blocked: np.ndarray,
) -> np.ndarray:
    """The five terms stacked as a float32 array ``[5, *shape]`` in ``TERMS`` order.

    AGVs off duty (idle, failed, finished) earn nothing: callers pass ``reached``, ``waited``
    and ``blocked`` already restricted to AGVs on duty.

    Args:
        on_duty: AGVs with a task or on their way to park.
        reached: AGVs that arrived at their shelf or I/O target this step.
        d_old, d_new: distance to the step's target before and after the step.
        waited: AGVs whose chosen action was ``WAIT``.
        blocked: AGVs whose move was refused (static obstacle, one-way rule or another AGV).
    """
    out = np.empty((len(TERMS), *on_duty.shape), dtype=np.float32)
    reach_term(cfg, reached, out[0])
    progress_term(cfg, d_old, d_new, on_duty, out[1])
    wait_term(cfg, waited, out[2])
    step_term(cfg, on_duty, out[3])
    obstacle_term(cfg, blocked, out[4])
    return out


def as_dict(terms: np.ndarray) -> dict[str, np.ndarray]:
    """Name each row of a stacked ``[5, ...]`` term array."""
    return dict(zip(TERMS, terms, strict=True))


def total(terms: np.ndarray) -> np.ndarray:
    """The reward: the sum of the five terms (rows of the stacked array)."""
    return terms.sum(axis=0)
