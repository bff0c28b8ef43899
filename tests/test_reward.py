"""The progress term r_g: the sign of the change of distance (the paper) or, with ``potential``, the change."""

from __future__ import annotations

import numpy as np

from agvsim.layout import UNREACHABLE
from agvsim.reward import RewardConfig, progress_term

D_OLD = np.array([5.0, 3.0, 2.0, 4.0, 7.0], dtype=np.float32)
D_NEW = np.array([4.0, 9.0, float(UNREACHABLE), 4.0, 6.0], dtype=np.float32)
ON_DUTY = np.array([True, True, True, True, False])


def _r_g(cfg: RewardConfig) -> list[float]:
    out = np.empty(len(D_OLD), dtype=np.float32)
    progress_term(cfg, D_OLD, D_NEW, ON_DUTY, out)
    return out.tolist()


def test_the_paper_pays_the_sign_of_the_change():
    assert _r_g(RewardConfig()) == [5.0, -5.0, -5.0, 0.0, 0.0]


def test_potential_pays_the_change_so_a_one_way_loop_earns_nothing():
    # a move six farther (a one-way detour) costs six closer moves; a move to nowhere its sign
    assert _r_g(RewardConfig(potential=True)) == [5.0, -30.0, -5.0, 0.0, 0.0]
    loop = np.array([4.0, 3.0, 2.0, 1.0, 4.0], dtype=np.float32)  # round a loop back to the start
    out = np.empty(4, dtype=np.float32)
    progress_term(RewardConfig(potential=True), loop[:-1], loop[1:], np.ones(4, bool), out)
    assert out.sum() == 0.0
    progress_term(RewardConfig(), loop[:-1], loop[1:], np.ones(4, bool), out)
    assert out.sum() == 10.0  # the sign pays for the loop
