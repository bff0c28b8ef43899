"""Plans executed through their action-dependency graph: the graph, its execution under delays, the actor.

The point of the ADG is that delays cannot make a plan collide or deadlock: we check the graph of
hand-made plans, that planners' plans give acyclic graphs, that an execution with random delays
never puts an AGV in a cell another still holds, and that the actor finishes every task with no
conflict in the grid world, with one AGV held back at random, and in lock-step physics.
"""

from __future__ import annotations

import numpy as np
import pytest

from agvsim.actors import actor_names, make_actor
from agvsim.episode import FleetView, Hook, actor_rngs, make_world, run_episodes
from agvsim.execution.adg import (
    ADG,
    ADGExecution,
    ADGPrioritisedActor,
    Makespan,
    MakespanHook,
    build_adg,
    is_acyclic,
    makespan,
)
from agvsim.grid import GridConfig
from agvsim.layout import Layout
from agvsim.moves import Move
from agvsim.planners import PlanError, cbs, prioritised_plan, random_instance, validate_plan


def test_two_agv_plan_has_the_expected_dependencies():
    # Agent 0 passes through cells 1 and 2 to 3; agent 1 waits two steps, then follows it into 1 and 2.
    paths = [[0, 1, 2, 3], [5, 5, 5, 1, 2]]
    adg = build_adg(paths)
    assert adg.cells == ((0, 1, 2, 3), (5, 1, 2)) and adg.times == ((0, 1, 2, 3), (0, 3, 4))
    # Agent 1 enters 1 (its action 1) once agent 0 has left 1 (its action 2), and 2 once 0 left 2.
    assert sorted(map(tuple, adg.edges.tolist())) == [(0, 2, 1, 1), (0, 3, 1, 2)]
    assert adg.needs[1] == ((), ((0, 2),), ((0, 3),)) and adg.needs[0] == ((), (), (), ())
    assert is_acyclic(adg) and adg.makespan == 4 and adg.n_actions == 5


def test_transitive_reduction_keeps_the_order_of_each_cell():
    # Three agents through cell 1 in turn: reduced, the last waits for the second only.
    paths = [[1, 2], [0, 0, 1, 3], [4, 4, 4, 4, 1]]
    reduced, full = build_adg(paths), build_adg(paths, reduce=False)
    assert reduced.needs[2][1] == ((1, 2),)
    assert set(full.needs[2][1]) == {(0, 1), (1, 2)} and len(full.edges) == len(reduced.edges) + 1


def test_swaps_rotations_and_shared_cells_are_caught():
    assert not is_acyclic(build_adg([[0, 1], [1, 0]]))  # swap
    assert not is_acyclic(build_adg([[0, 1], [1, 2], [2, 0]]))  # rotation: each follows the next
    with pytest.raises(PlanError, match="agents 0 and 1 are both planned in cell 1 at time 1"):
        build_adg([[0, 1], [2, 1]])
    with pytest.raises(PlanError, match="cell 1"):
        build_adg([[1], [0, 1]])  # agent 0 holds cell 1 for good


def test_an_agv_that_leaves_its_goal_makes_later_visitors_wait_for_the_replan():
    # Agent 0 gets its next leg in cell 1; agent 1 is planned through 1 after it arrived there.
    paths = [[0, 1], [2, 2, 1, 3]]
    with pytest.raises(PlanError, match="cell 1"):
        build_adg(paths)
    adg = build_adg(paths, leaves=[True, False])
    assert adg.needs[1][1] == ((0, 2),) and is_acyclic(adg)  # action 2 of agent 0: after the plan
    run = ADGExecution(adg)
    for t in range(1, 5):
        run.observe(run.next_cells([True, True]), [True, True], t)
    assert run.completed == [1, 0] and not run.exhausted  # agent 1 waits for the replan


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_planner_plans_give_acyclic_graphs(seed):
    lay = Layout.preset("paper")
    rng = np.random.default_rng(seed)
    starts, goals = random_instance(lay, 10, rng)
    for result in (prioritised_plan(lay, starts, goals, rng=rng), cbs(lay, starts, goals, time_limit=2.0)):
        assert result.solved, result.reason
        assert validate_plan(lay, starts, result.paths, goals).ok
        adg = build_adg(result.paths)
        assert is_acyclic(adg) and adg.makespan == result.makespan


def _execute_with_delays(adg: ADG, rng: np.random.Generator, p_move: float = 0.5, limit: int = 1000):
    """Lock-step steps in which every granted move happens with probability ``p_move``; the cells per step."""
    run = ADGExecution(adg)
    cells = [seq[0] for seq in adg.cells]
    history = [list(cells)]
    for t in range(1, limit):
        wanted = run.next_cells([True] * len(cells))
        cells = [w if rng.random() < p_move else c for w, c in zip(wanted, cells, strict=True)]
        history.append(list(cells))
        run.observe(cells, [True] * len(cells), t)
        if run.exhausted:
            return run, history
    raise AssertionError("the execution did not finish")


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_delayed_execution_never_enters_an_occupied_or_vacating_cell(seed):
    lay = Layout.preset("paper")
    rng = np.random.default_rng(seed)
    starts, goals = random_instance(lay, 12, rng)
    plan = prioritised_plan(lay, starts, goals, rng=rng)
    assert plan.solved
    adg = build_adg(plan.paths)
    run, history = _execute_with_delays(adg, rng)
    for before, after in zip(history, history[1:], strict=False):
        assert len(set(after)) == len(after)  # never two AGVs in one cell
        for j, (b, a) in enumerate(zip(before, after, strict=True)):
            # An AGV only enters a cell nobody stood in a step before: not even one leaving it.
            assert a == b or a not in before[:j] + before[j + 1 :]
    assert [h for h in history[-1]] == [seq[-1] for seq in adg.cells]  # everyone at its goal
    cost = makespan([run])
    assert cost.planned == plan.makespan and cost.executed > cost.planned and cost.ratio > 1


def test_makespan_reports_planned_executed_and_seconds():
    run = ADGExecution(build_adg([[0, 1, 2]]), start=3)
    run.observe([1], [True], 5)
    run.observe([2], [True], 8)
    cost = makespan([run], times={3: 1.0, 8: 4.5})
    assert cost == Makespan(planned=2, executed=5, seconds=3.5, plans=1) and cost.ratio == 2.5
    assert cost.as_dict()["makespan_ratio"] == 2.5 and "ratio 2.500" in cost.summary()
    assert np.isnan(makespan([]).ratio)


def test_an_agv_whose_move_has_not_ended_has_not_completed_it():
    run = ADGExecution(build_adg([[0, 1, 2], [3, 3, 3, 1]]))
    run.observe([1, 3], [False, True], 1)  # agent 0's centre is in 1, but its move goes on
    assert run.completed == [0, 0] and run.next_cells([False, True]) == [0, 3]
    run.observe([2, 3], [True, True], 2)
    assert run.completed == [2, 0] and run.next_cells([True, True]) == [2, 1]


def test_a_decision_spends_the_plan_steps_it_uses_and_a_hold_spends_none():
    # Agent 0 passes through 1 and 2 to 3; agent 1 waits two steps, then follows it into 1 and 2.
    run = ADGExecution(build_adg([[0, 1, 2, 3], [5, 5, 5, 1, 2]]))
    # Agent 0 starts its one-step move; agent 1 is held (its entry into 1 waits for 0 to leave it).
    assert run.spent([True, True]) == [1, 0]
    # Held for an agent that will not move again in the episode, it waits as the actor would.
    assert run.spent([True, True], live=[False, True]) == [1, 1]
    assert run.spent([False, False]) == [0, 0]  # moves under way: nothing to start
    run.observe([1, 5], [True, True], 1)
    run.observe([2, 5], [True, True], 2)  # agent 0 has left 1: agent 1's first action spans 3 steps
    assert run.spent([True, True]) == [1, 3] and not run.through([True, True])
    run.observe([3, 5], [True, True], 3)  # agent 0 is through its plan: it waits, spending one
    assert run.spent([True, True]) == [1, 3] and run.through([True, True])
    assert not run.through([False, True])  # its last move has not ended


# ---------------------------------------------------------------------- the actor in the worlds
def test_adg_actors_are_registered():
    assert {"adg-prioritised", "adg-cbs"} <= set(actor_names())
    lay = Layout.preset("small")
    assert make_actor("adg-cbs", lay, GridConfig()).planner == "cbs"


def _play(name, layout, config, seed, hooks=(), wrap=None, world="grid"):
    actor = make_actor(name, layout, config)
    hook = MakespanHook(actor)
    w = make_world(world, layout, config, 1)
    out = run_episodes(w, wrap(actor) if wrap else actor, 1, seed=seed, hooks=[hook, *hooks], trace=True)
    return actor, out.metrics[0], out.traces[0], hook.results[0]


def _assert_strictly_ordered(cells: np.ndarray) -> None:
    """Every step: AGVs in distinct cells, and none entered a cell another AGV stood in before it."""
    for before, after in zip(cells[:-1].tolist(), cells[1:].tolist(), strict=True):
        assert len(set(after)) == len(after)
        for j, (b, a) in enumerate(zip(before, after, strict=True)):
            assert a == b or a not in before[:j] + before[j + 1 :], (j, b, a)


@pytest.mark.parametrize("name", ["adg-prioritised", "adg-cbs"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_adg_actor_finishes_every_task_without_conflicts(name, seed):
    lay = Layout.preset("paper")
    actor, m, trace, cost = _play(name, lay, GridConfig(n_agvs=5), seed)
    assert m["success"] == 1 and m["tasks_done"] == 5 and m["conflicts"] == 0 and m["obstacle_hits"] == 0
    _assert_strictly_ordered(trace.cells)
    assert actor.stats.fallbacks == 0 and actor.stats.off_plan == 0
    assert cost.plans == actor.stats.replans and cost.planned > 0 and cost.ratio >= 1


class HoldBack:
    """Wraps an actor: AGV 0's move becomes a WAIT on a random half of the steps (a slow AGV)."""

    name = "held-back"

    def __init__(self, actor, seed: int = 7):
        self.actor, self.rng = actor, np.random.default_rng(seed)

    def reset(self, view, rngs):
        self.actor.reset(view, rngs)

    def act(self, obs, mask, view):
        moves = np.array(self.actor.act(obs, mask, view))
        moves[:, 0] = np.where(self.rng.random(len(moves)) < 0.5, Move.WAIT, moves[:, 0])
        return moves


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_delayed_agv_causes_no_conflict_and_no_deadlock(seed):
    lay = Layout.preset("paper")
    config = GridConfig(n_agvs=5, max_steps=200)
    _, on_time, _, plain = _play("adg-prioritised", lay, config, seed)
    actor, m, trace, cost = _play("adg-prioritised", lay, config, seed, wrap=HoldBack)
    assert m["success"] == 1 and m["tasks_done"] == 5 and m["conflicts"] == 0 and m["obstacle_hits"] == 0
    _assert_strictly_ordered(trace.cells)
    assert actor.stats.off_plan == 0 and m["steps"] > on_time["steps"]
    assert cost.ratio > plain.ratio  # what the delays cost


@pytest.mark.slow
def test_lock_step_physics_runs_an_adg_plan_without_contacts():
    lay = Layout.preset("small")  # the paper layout takes 34 macro-steps, twice the time
    actor, m, trace, cost = _play("adg-cbs", lay, GridConfig(n_agvs=3), seed=0, world="physics")
    assert m["contacts_agv"] == 0 and m["conflicts"] == 0 and m["success"] == 1
    assert cost.seconds is not None and cost.seconds > 0 and cost.ratio >= 1


class Disrupt(Hook):
    """At step 15 AGV 0 breaks down and output point 0 closes."""

    def on_step(self, world, actions, result, running):
        if world.t[0] == 15:
            world.fail_agv(0, 0)
            world.set_io(0, 0, False)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["adg-prioritised", "adg-cbs"])
def test_lifelong_with_a_failure_keeps_tasks_flowing(name):
    lay = Layout.preset("paper")
    config = GridConfig(n_agvs=8, max_steps=200, lifelong=True)
    actor, m, trace, cost = _play(name, lay, config, seed=2, hooks=[Disrupt()])
    assert m["conflicts"] == 0 and m["obstacle_hits"] == 0 and m["tasks_done"] >= 25, m["tasks_done"]
    _assert_strictly_ordered(trace.cells)
    assert actor.stats.fallbacks == 0 and cost.plans > 50


class ReadyView(FleetView):
    """A fleet view with ``ready``, as an asynchronous world has it."""

    def __init__(self, world, ready):
        super().__init__(world)
        self._ready = ready

    @property
    def ready(self):
        return self._ready


def test_an_agv_still_settling_is_waited_for_through_ready():
    """AGV 0's moves take two steps: it reaches its next cell on the first, but its footprint is still
    in the cell it left until it is ready again on the second (its entry is ignored meanwhile). No
    AGV may enter that cell before; without ``ready`` the actor would let one in."""
    lay = Layout.preset("paper")
    config = GridConfig(n_agvs=5, max_steps=200)
    world, actor = make_world("grid", lay, config, 1), make_actor("adg-prioritised", lay, config)
    obs, mask = world.reset(seed=1)
    ready = np.ones((1, 5), dtype=bool)
    view = ReadyView(world, ready)
    actor.reset(view, actor_rngs(1, [0]))
    cells, settling = [world.pos[0].tolist()], 0
    while not (world.done.all() or world.t[0] >= config.max_steps):
        moves = np.array(actor.act(obs, mask, view))
        if not ready[0, 0]:
            moves[0, 0], ready[0, 0] = Move.WAIT, True  # it settles: ready for its next move
        before = world.pos[0].copy()
        result = world.step(moves)
        obs, mask = result.obs, result.mask
        if len(cells) >= 2 and cells[-2][0] != cells[-1][0] and ready[0, 0]:
            left = cells[-2][0]  # AGV 0 was settling in this step: its old cell was not free
            assert all(c != left for c in world.pos[0, 1:].tolist()), (left, world.pos[0])
        if world.pos[0, 0] != before[0]:
            ready[0, 0] = False
            settling += 1
        cells.append(world.pos[0].tolist())
    m = world.episode_metrics([0])
    assert m["tasks_done"][0] == 5 and m["conflicts"][0] == 0 and settling > 10
    _assert_strictly_ordered(np.array(cells))
    assert actor.stats.off_plan == 0 and actor.stats.fallbacks == 0


class PlanWatch(ADGPrioritisedActor):
    """``adg-prioritised`` that records, per replan, whether some AGV was still moving."""

    def _plan(self, e, view, graph, cells, goals, ready):
        self.moving_at_replan = getattr(self, "moving_at_replan", []) + [not all(ready)]
        return super()._plan(e, view, graph, cells, goals, ready)


def test_out_of_step_the_actor_replans_round_the_moves_under_way():
    """Out of step at most one AGV is ready at a time: once a leg ends the actor replans at once,
    AGVs still moving planned from where their move ends (waiting for every move to end, it
    stalled: episode 1 of seed 3 ended with 4 of 5 tasks, and asynchronous physics completed none)."""
    lay = Layout.preset("paper")
    config = GridConfig(n_agvs=5)
    actor = PlanWatch(lay, config)
    for m in run_episodes(make_world("async-grid", lay, config, 1), actor, 3, seed=3).metrics:
        assert m["success"] == 1 and m["tasks_done"] == 5 and m["conflicts"] == 0 and m["obstacle_hits"] == 0
    assert sum(actor.moving_at_replan) >= 3 and actor.stats.fallbacks == 0
