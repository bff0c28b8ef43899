"""Finished AGVs that make way (``GridConfig.finished = "yield"``, :mod:`agvsim.grid.yielding`).

The hand-built case: a one-lane dead-end aisle holds a shelf's only pick cell, and a finished AGV
stands in the aisle between a working AGV and that cell. Parked for good (the default) it is a
wall and the task is never done; making way, it backs into the dead end, the task is delivered
and it is parked again, still counted done, without touching a task counter.
"""

from __future__ import annotations

import numpy as np
import pytest

from agvsim.execution import PIBTActor
from agvsim.grid import GridConfig, GridCore
from agvsim.grid.core import IDLE, LEG1
from agvsim.layout import Layout
from agvsim.policies import ShortestPath
from agvsim.tasks import TaskConfig
from agvsim.typed import ConfigError

AISLE = ("O......", "##.####", "##.S###", "##.####")
"""Output (0, 0); the shelf at (2, 3) has one pick cell, (2, 2), down the aisle of column 2."""
IN_THE_AISLE, WORKER_START, DEAD_END = (1, 2), (0, 5), (3, 2)


def blocked_world(make_core, place, finished: str) -> tuple[GridCore, int, int]:
    """The hand-built case: ``(core, worker, finished AGV)``, the finished AGV in the aisle."""
    core = make_core(
        Layout.from_rows(list(AISLE)),
        seed=0,
        n_agvs=2,
        max_steps=60,
        finished=finished,
        tasks=TaskConfig(n_tasks=1),
    )
    (worker,) = np.flatnonzero(core.phase[0] == LEG1)
    other = 1 - worker
    assert core.done[0, other] and core.frozen[0, other] == (finished == "park")
    cells = [None, None]
    cells[worker], cells[other] = WORKER_START, IN_THE_AISLE
    place(core, 0, cells)
    core._set_leg_target(np.array([0]), np.array([worker]))
    return core, int(worker), int(other)


def shortest_path(core):
    planner = ShortestPath(core, explore=0.0)
    rng = np.random.default_rng(0)
    return lambda obs, mask: planner(rng, mask, core.pos, core.target)


def pibt(core):
    actor = PIBTActor()
    actor.reset(core.view, [np.random.default_rng(0)])
    return lambda obs, mask: actor.act(obs, mask, core.view)


def run(core: GridCore, make_actor, watch=None) -> list:
    """Run the episode to its end; ``watch(core)`` after every step. Returns the step results."""
    act = make_actor(core)
    obs, mask = core.observe()
    results = []
    while not core.ended[0]:
        res = core.step(act(obs, mask))
        obs, mask = res.obs, res.mask
        results.append(res)
        if watch is not None:
            watch(core)
    return results


@pytest.mark.parametrize("actor", [shortest_path, pibt], ids=["shortest-path", "pibt"])
def test_without_the_option_a_finished_agv_in_the_aisle_walls_the_task_off(make_core, place, actor):
    core, worker, other = blocked_world(make_core, place, "park")
    results = run(core, actor)
    assert results[-1].truncated[0] and not results[-1].terminated[0]
    assert core.counters["tasks_done"][0].sum() == 0
    assert core.pos[0, other] == core.layout.cell(*IN_THE_AISLE)  # it never moved


@pytest.mark.parametrize("actor", [shortest_path, pibt], ids=["shortest-path", "pibt"])
def test_a_finished_agv_makes_way_and_ends_parked_and_done(make_core, place, actor):
    core, worker, other = blocked_world(make_core, place, "yield")
    layout = core.layout
    seen = {"yielded": False}

    def watch(c):
        seen["yielded"] |= bool(c.yielding[0, other])
        assert c.done[0, other]  # done all along, making way or not
        assert c.phase[0, other] == IDLE and c.task["task_id"][0, other] == -1
        acc = c.task_accounting(0)
        assert acc["created"] == acc["queued"] + acc["in_progress"] + acc["done"] == 1

    results = run(core, actor, watch)
    assert results[-1].terminated[0]
    assert core.counters["tasks_done"][0].tolist() == [int(i == worker) for i in range(2)]
    assert seen["yielded"] and not core.yielding[0, other]
    here = core.pos[0, other]
    assert core.target[0, other] == here and np.isfinite(core.park_extra[here])  # parked again
    assert here == layout.cell(*DEAD_END)  # the nearest cell off the worker's way
    # Off duty: it drove (path length) but earned nothing and counted no waits, conflicts or duty.
    assert core.counters["path_length"][0, other] > 0
    for name in ("tasks_done", "delivery_time", "waits", "conflicts", "duty_steps"):
        assert core.counters[name][0, other] == 0, name
    assert (core.returns[:, 0, other] == 0).all()


def test_a_yield_target_is_the_same_for_every_actor_and_every_run(make_core, place):
    def trace(actor):
        core, worker, other = blocked_world(make_core, place, "yield")
        targets = []
        run(core, actor, lambda c: targets.append(int(c.target[0, other])))
        return targets, core.pos.tolist(), core.counters["path_length"].tolist()

    first = trace(pibt)
    assert trace(pibt) == first
    assert set(trace(shortest_path)[0]) == set(first[0])  # the world chooses the cell, not the actor


def test_finished_agvs_are_agents_to_the_planners_and_masks_only_when_yielding(make_core, place):
    park, _, p_other = blocked_world(make_core, place, "park")
    yld, _, y_other = blocked_world(make_core, place, "yield")
    _, park_mask = park.observe()
    _, yield_mask = yld.observe()
    assert park_mask[0, p_other].tolist() == [1, 0, 0, 0, 0]  # a wall: it may only wait
    assert yield_mask[0, y_other].sum() > 1  # an agent: it may move
    assert yld.settled[0, y_other] and park.settled[0, p_other]  # finished either way
    assert not yld.frozen[0].any() and park.frozen[0, p_other]


def test_on_the_paper_warehouse_pibt_finishes_the_fleet_it_could_not(make_core):
    def tasks_done(finished):
        core = make_core("paper", seed=7, n_agvs=40, max_steps=300, finished=finished)
        run(core, pibt)
        return int(core.queue.done[0])

    assert tasks_done("yield") == 40 > tasks_done("park")


@pytest.mark.parametrize("value", ["stay", "", None, 1])
def test_a_bad_finished_value_is_one_line_naming_the_field(value):
    with pytest.raises(ConfigError) as err:
        GridConfig(finished=value).validate()
    message = str(err.value)
    assert "finished" in message and "\n" not in message
