"""Episode metrics from the worlds' counters (agvsim.metrics)."""

from __future__ import annotations

import numpy as np
import pytest

from agvsim.metrics import COUNTERS, episode_summaries


def test_mean_delivery_time_is_per_delivered_task_not_per_agv():
    """Four AGVs deliver 3 tasks in env 0 (times summed per AGV: 10 + 0 + 20 + 0 s), none in env 1."""
    counters = {name: np.zeros((2, 4)) for name in COUNTERS}
    counters["tasks_done"][0] = [1, 0, 2, 0]
    counters["delivery_time"][0] = [10.0, 0.0, 20.0, 0.0]
    out = episode_summaries(counters, np.zeros((5, 2, 4)), step_time=1.0, turn_time=0.5)
    assert out["tasks_done"].tolist() == [3, 0]
    assert out["delivery_time"][0] == pytest.approx(10.0)  # 30 s over 3 tasks (over 4 AGVs: 7.5)
    assert np.isnan(out["delivery_time"][1])  # no task delivered: no mean, not zero


def test_an_episode_reports_its_counters_per_delivered_task(make_world_episode):
    """A whole episode with several AGVs: the reported mean is the counters' total over the tasks done."""
    metrics, counters = make_world_episode
    done = counters["tasks_done"].sum()
    assert metrics["tasks_done"] == done and 1 < done != counters["tasks_done"].shape[-1]
    assert metrics["delivery_time"] == pytest.approx(counters["delivery_time"].sum() / done)


@pytest.fixture
def make_world_episode():
    from agvsim.actors import make_actor
    from agvsim.episode import Hook, run_episodes
    from agvsim.grid import GridConfig, GridCore
    from agvsim.layout import Layout

    class Counters(Hook):
        def on_end(self, world, env, episode, metrics):
            self.counters = {k: v[env].copy() for k, v in world.counters.items()}

    layout = Layout.preset("small")
    config = GridConfig(n_agvs=3, max_steps=60, lifelong=True)  # more tasks than AGVs
    world = GridCore(layout, config)
    hook = Counters()
    metrics = run_episodes(
        world, make_actor("shortest-path", layout, config), 1, seed=2, hooks=[hook]
    ).metrics[0]
    return metrics, hook.counters


def test_nan_mean_keeps_each_callers_order_of_summation():
    """One NaN-aware mean, bit for bit the arithmetic each command used before it existed."""
    import math
    import warnings

    from agvsim.metrics import nan_mean

    rng = np.random.default_rng(3)
    differs = set()
    for n in (1, 3, 9, 20, 57):
        values = list(rng.random(n) * 40)
        for i in rng.choice(n, size=n // 4, replace=False):
            values[i] = math.nan
        kept = [v for v in values if v == v]
        want = {
            "numpy": float(np.mean(kept)),  # compare, validate, experiment
            "sequential": sum(kept) / len(kept),  # rollout's mean column
            "in-place": float(np.nanmean(values)),  # evaluate, keep-best
        }
        for summation, value in want.items():
            assert nan_mean(values, summation) == value, (n, summation)
        differs |= {(a, b) for a in want for b in want if want[a] != want[b]}
    assert differs  # the orders do give different last bits: none may stand in for another
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert all(math.isnan(nan_mean([math.nan, math.nan], s)) for s in ("numpy", "sequential", "in-place"))
        assert math.isnan(nan_mean([]))
    with pytest.raises(ValueError, match="summation must be one of numpy, sequential, in-place"):
        nan_mean([1.0], "pairwise")


def test_physics_metrics_count_every_contact_kind_the_physics_index_has():
    from agvsim.metrics import PHYSICS_METRICS
    from agvsim.physics import PHYSICAL_METRICS
    from agvsim.physics.index import CONTACT_KINDS

    assert PHYSICAL_METRICS is PHYSICS_METRICS  # one list, not two kept in step by hand
    assert [m for m in PHYSICS_METRICS if m.startswith("contacts_")] == [
        f"contacts_{k}" for k in CONTACT_KINDS
    ]
