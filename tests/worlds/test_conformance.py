"""Every registered world keeps the World contract: its step events add up to its metrics, its
clock is an ``[n_envs]`` array that never runs backwards, ``ready`` means what the protocol says,
and episode ``k`` of a seed is the same alone or in a batch. The example world of
``docs/worlds.md`` (``example_world``) is registered here too, so the documented example is held
to the same contract."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path
from typing import get_args

import example_world  # noqa: F401  (registers half-speed-grid, the docs' example)
import numpy as np
import pytest

from agvsim.actors import make_actor
from agvsim.episode import Hook, run_episodes
from agvsim.grid import GridConfig
from agvsim.layout import Layout
from agvsim.worlds import (
    EVENTS,
    World,
    WorldName,
    make_world,
    register_world,
    world_entry,
    world_names,
)

SMALL = Layout.preset("small")
CONFIG = GridConfig(n_agvs=3, max_steps=12)
ROOT = Path(__file__).resolve().parents[2]


def _cases():
    """One case per registered world, and per accepted value of a parameter with choices."""
    for name in world_names():
        entry = world_entry(name)
        marks = [pytest.mark.slow] if entry.physical else []
        choices = {k: v for k, v in entry.parameters.items() if v is not None}
        if not choices:
            yield pytest.param(name, {}, marks=marks, id=name)
            continue
        for key, values in choices.items():
            for value in values:
                yield pytest.param(name, {key: value}, marks=marks, id=f"{name}-{value}")


class Contract(Hook):
    """Checks every step against the protocol and sums each env's events over its episode;
    ``all_ready``: every AGV must be ready at every step (worlds that move all AGVs at once)."""

    def __init__(self, all_ready: bool):
        self.all_ready = all_ready
        self.summed: dict[int, dict[str, np.ndarray]] = {}  # by episode, over every batch
        self.done_at_end: dict[int, int] = {}

    def on_reset(self, world, episodes):
        n = (world.n_envs, world.n_agvs)
        self.sums = {kind: np.zeros(n, dtype=np.int64) for kind in (*EVENTS, "refused")}
        self.last_clock = world.clock().copy()
        self._check_state(world)

    def _check_state(self, world):
        clock = world.clock()
        assert clock.shape == (world.n_envs,) and clock.dtype.kind == "f"
        ready = world.ready
        assert ready.dtype == bool and ready.shape == (world.n_envs, world.n_agvs)
        assert world.view.ready.shape == ready.shape
        assert ready.all() or not self.all_ready

    def on_step(self, world, actions, result, running):
        self._check_state(world)
        now = world.clock()
        assert (now[running] >= self.last_clock[running] - 1e-12).all(), "the clock ran backwards"
        self.last_clock = now.copy()
        events = result.events
        for kind in (*EVENTS, "refused"):
            happened = getattr(events, kind)
            assert happened.dtype == bool and happened.shape == (world.n_envs, world.n_agvs), kind
            self.sums[kind] += happened & running[:, None]
        np.testing.assert_array_equal(events.refused, events.conflict | events.obstacle_hit)

    def on_end(self, world, env, episode, metrics):
        self.summed[episode] = {kind: s[env].copy() for kind, s in self.sums.items()}
        self.done_at_end[episode] = int(world.done[env].sum())


def _play(name, parameters, episodes=2, first_episode=0, seed=3, hooks=()):
    world = make_world(name, SMALL, CONFIG, episodes, **parameters)
    actor = make_actor("random", SMALL, CONFIG)
    out = run_episodes(world, actor, episodes, seed=seed, hooks=hooks, first_episode=first_episode)
    return world, out


@pytest.mark.parametrize(("name", "parameters"), list(_cases()))
def test_every_world_keeps_the_contract(name, parameters):
    entry = world_entry(name)
    contract = Contract(all_ready=not entry.out_of_step or parameters.get("execution") == "lockstep")
    world, out = _play(name, parameters, hooks=[contract])
    assert isinstance(world, World)
    assert world.simulated == entry.physical  # the registry answers what the world does
    assert world.n_envs == (2 if entry.batched else 1)
    for k, metrics in enumerate(out.metrics):
        summed = contract.summed[k]
        assert summed["task_done"].sum() == metrics["tasks_done"]
        assert summed["conflict"].sum() == metrics["conflicts"]
        assert summed["obstacle_hit"].sum() == metrics["obstacle_hits"]
        assert summed["refused"].sum() == metrics["conflicts"] + metrics["obstacle_hits"]
        assert summed["finished"].sum() == contract.done_at_end[k]  # nothing woke them again
        assert summed["failed"].sum() == 0  # no event failed an AGV
        assert (summed["task_done"] <= metrics["steps"]).all()
    metrics = world.metrics()
    assert all(np.shape(v) == (world.n_envs,) for v in metrics.values())


@pytest.mark.parametrize(("name", "parameters"), list(_cases()))
def test_episode_k_is_the_same_alone_or_in_a_batch(name, parameters):
    _, batch = _play(name, parameters, episodes=3, seed=5)
    for k in range(3):
        _, alone = _play(name, parameters, episodes=1, first_episode=k, seed=5)
        np.testing.assert_equal(alone.metrics[0], batch.metrics[k], err_msg=f"episode {k}")


class FailOne(Hook):
    """Fails AGV 0 of every env after step 2, as a disruption scenario would."""

    def on_step(self, world, actions, result, running):
        if (world.t == 2).any():
            for env in np.flatnonzero(running & (world.t == 2) & ~world.ended).tolist():
                world.fail_agv(env, 0)


def test_a_breakdown_between_steps_is_an_event_of_the_step_it_follows():
    world = make_world("grid", SMALL, CONFIG, 2)
    out = run_episodes(world, make_actor("random", SMALL, CONFIG), 2, seed=1, hooks=[FailOne()], trace=True)
    for trace in out.traces:
        assert [(s, a) for s, a, kind in trace.events if kind == "failed"] == [(2, 0)]
        assert trace.failed[2, 0] and not trace.failed[1, 0]  # the state the same step shows


def test_the_registry_names_and_refuses_in_one_line():
    assert set(get_args(WorldName)) == {"grid", "async-grid", "physics"}  # built in, in every command
    assert "half-speed-grid" in world_names()
    with pytest.raises(ValueError, match="unknown world 'nope': expected one of grid, async-grid, physics"):
        make_world("nope", SMALL, CONFIG)
    with pytest.raises(ValueError, match="already registered"):
        register_world("grid", "agvsim.grid.core:GridCore", description="again")
    with pytest.raises(ValueError, match="world 'grid' takes no parameter 'execution'"):
        make_world("grid", SMALL, CONFIG, execution="async")
    with pytest.raises(ValueError, match="takes no physics config"):
        make_world("grid", SMALL, CONFIG, physics=object())


def test_listing_the_worlds_imports_no_world():
    code = "import sys, agvsim.worlds as w; w.world_names(); print('mujoco' in sys.modules, 'agvsim.grid' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.split() == ["False", "False"]


def test_no_module_but_the_registry_compares_world_names():
    pattern = re.compile(r'[!=]= "(grid|async-grid|physics)"')
    offenders = [
        f"{path.relative_to(ROOT)}:{n}"
        for path in sorted((ROOT / "agvsim").rglob("*.py"))
        if path.name != "worlds.py"
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if pattern.search(line) and "rung" not in line  # validation's reference rung is named grid too
    ]
    assert offenders == []


@pytest.mark.parametrize("command", ["rollout", "evaluate"])
def test_commands_offer_exactly_the_registered_worlds(command, capsys):
    from agvsim.cli import main

    main([command, "--help"])
    assert "--world {" + ",".join(get_args(WorldName)) + "}" in capsys.readouterr().out
    from agvsim.rl.config import TrainConfig

    assert TrainConfig.__dataclass_fields__["world"].type in ("WorldName", WorldName)
