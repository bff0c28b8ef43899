"""``--execution adg``: any actor executed through the ADGs of plans rolled out in the grid model."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from agvsim.actors import resolve_actor
from agvsim.cli import main
from agvsim.episode import Hook, run_episodes
from agvsim.execution.rolled import RolledADG, _without_rotations, with_execution
from agvsim.grid import GridConfig
from agvsim.layout import resolve_layout
from agvsim.planners.graph import plan_graph
from agvsim.planners.pibt import PIBT
from agvsim.worlds import FleetView, make_world

SEEDS = (0, 1)
"""Fixed before looking at any result."""


def _play(policy: str, wrap: bool, seed: int, episodes: int = 2):
    act, layout, config = resolve_actor(policy, None, resolve_layout("small"), GridConfig(n_agvs=4))
    if wrap:
        act = RolledADG(act, config, 8)
    world = make_world("async-grid", layout, config, episodes)
    return run_episodes(world, act, episodes, seed=seed).metrics, act


@pytest.mark.parametrize("policy", ["shortest-path", "pibt"])
def test_no_conflicts_out_of_step(policy):
    plain = [r for s in SEEDS for r in _play(policy, False, s)[0]]
    rolled = [r for s in SEEDS for r in _play(policy, True, s)[0]]
    assert sum(r["conflicts"] for r in plain) > 0
    assert sum(r["conflicts"] for r in rolled) == 0


class _Charges(Hook):
    """Checks that the world charges each AGV what the execution layer said its action spends
    (only the AGVs that were ready and not frozen when the actor acted start an action)."""

    def __init__(self, actor):
        self.actor, self.checked = actor, 0

    def on_reset(self, world, ks):
        self._seen(world)

    def on_step(self, world, actions, result, running):
        spent = np.where(self.started, self.actor.spent, 0)
        assert (world.decisions - self.before == spent).all()
        self.checked += int(spent.sum())
        self._seen(world)

    def _seen(self, world):  # what the world shows the actor before its next act
        self.before = world.decisions.copy()
        self.started = world.ready & ~world.frozen


def test_holds_spend_no_decisions_so_the_fleet_runs_the_plan_steps_the_grid_runs():
    """Out of step, an AGV the graph holds waits for another's move to end: the executor's wait,
    not the actor's decision. Charged as decisions, holds end the episode after far fewer plan
    steps than the grid runs (a turn takes longer than a straight move)."""
    act, layout, config = resolve_actor("pibt", None, resolve_layout("paper"), GridConfig(n_agvs=10))
    act = RolledADG(act, config, 8)
    charges = _Charges(act)

    world = make_world("async-grid", layout, config, 4)
    free = run_episodes(world, act, 4, seed=0, hooks=[charges]).metrics
    assert charges.checked > 0

    class Charged(RolledADG):  # every hold spends a decision, as a plain actor's WAIT does
        @property
        def spent(self):
            return None

        @spent.setter
        def spent(self, value):
            pass

    charged = Charged(resolve_actor("pibt", None, layout, config)[0], config, 8)
    held = run_episodes(make_world("async-grid", layout, config, 4), charged, 4, seed=0).metrics
    assert sum(r["conflicts"] for r in free) == 0
    # Measured (seed 0, 4 episodes): 36 tasks against 23; the lock-step grid delivers 33.
    assert sum(r["tasks_done"] for r in free) > sum(r["tasks_done"] for r in held)
    assert all(r["decisions"] <= config.n_agvs * (config.max_steps + 8) for r in free)


def test_deterministic():
    a, _ = _play("pibt", True, 3)
    b, _ = _play("pibt", True, 3)
    assert a == b


def test_replans_with_agvs_out_of_step_and_reports_makespan():
    act, layout, config = resolve_actor("pibt", None, resolve_layout("small"), GridConfig(n_agvs=4))
    act = RolledADG(act, config, 4)
    world = make_world("async-grid", layout, config, 1)
    obs, mask = world.reset(seed=2)
    view = FleetView(world)
    act.reset(view, [np.random.default_rng(2)])
    out_of_step = 0
    for _ in range(60):
        before = act.stats.replans
        actions = act.act(obs, mask, view)
        if act.stats.replans > before and not view.ready[0].all():
            out_of_step += 1
        result = world.step(actions)
        obs, mask = result.obs, result.mask
    assert out_of_step > 0  # never waits for every move to end before it replans
    spent = act.makespan(0)
    assert spent.plans > 1 and spent.planned > 0 and spent.executed >= spent.planned


def test_rotations_undone():
    before = np.array([0, 1, 2, 3, 9])
    after = np.array([1, 2, 3, 0, 9])  # a cycle of four followers
    assert _without_rotations(before, after).tolist() == before.tolist()
    chain = np.array([1, 2, 5, 3, 9])  # followers only: kept
    assert _without_rotations(before, chain).tolist() == chain.tolist()


def test_bad_input_one_line(tmp_path, capsys):
    assert main(["rollout", "--policy", "pibt", "--execution", "nope"]) == 2
    assert main(["rollout", "--policy", "pibt", "--execution", "adg", "--execution-window", "0"]) == 2
    out = tmp_path / "v"
    argv = ["validate", "--policy", "pibt", "--episodes", "1", "--rungs", "async-grid", "--out-dir", str(out)]
    assert main([*argv, "--execution", "adg", "--execution-window", "0"]) == 2
    assert main([*argv, "--execution", "nope"]) == 2
    assert not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all("--execution" in line for line in err)
    with pytest.raises(ValueError, match="--execution-window without"):
        with_execution(object(), None, GridConfig(), 4)


def test_pibt_shared_cell_waits_as_one():
    """Physics can hand PIBT two AGVs in one cell: they wait there as one, nobody enters it."""
    layout = resolve_layout("small")
    fleet = PIBT(layout, 3, 0)
    graph = plan_graph(layout)
    a, b = [c for c in range(layout.n_cells) if len(graph.succ[c]) > 2][:2]
    nxt = fleet.step([a, a, b], [b, b, a])
    assert nxt[0] == a and nxt[1] == a and nxt[2] != a


@pytest.mark.slow
def test_pibt_in_physics_no_assertion():
    assert main(["rollout", "--policy", "pibt", "--world", "physics", "--episodes", "3", "--seed", "5"]) == 0


def test_an_agv_out_of_decisions_brings_a_replan_that_plans_round_it():
    act, layout, config = resolve_actor("pibt", None, resolve_layout("small"), GridConfig(n_agvs=3))
    config = replace(config, max_steps=4)
    act = RolledADG(act, config, 4)
    world = make_world("async-grid", layout, config, 1)
    obs, mask = world.reset(seed=0)
    act.reset(world.view, [np.random.default_rng(0)])
    moves = act.act(obs, mask, world.view)
    spent = np.where(np.arange(3) == 0, config.max_steps, act.spent)  # AGV 0 spends all it has
    result = world.step(moves, spent=spent)
    for _ in range(20):  # until its last move is over
        replans = act.stats.replans
        act.act(result.obs, result.mask, world.view)
        if world.pos[0, 0] == act._moves.dst[0, 0]:
            break
        result = world.step(np.zeros((1, 3), dtype=np.int64), spent=np.zeros((1, 3), dtype=np.int64))
    assert world.view.decisions_left[0, 0] == 0 and not world.ready[0, 0]
    assert act.stats.replans > replans  # the plan key holds who is out of decisions
    run = act._envs[0].run
    # It stands in its cell in the plan (parked in the model), its last move counted as done.
    assert run.adg.cells[0] == (int(world.pos[0, 0]),) and run.completed[0] == 0


def test_asynchronous_physics_charges_plan_steps_too():
    from agvsim.episode import Stop

    act, layout, config = resolve_actor("pibt", None, resolve_layout("small"), GridConfig(n_agvs=3))
    act = RolledADG(act, config, 4)
    world = make_world("physics", layout, config, 1, execution="async")
    charges = _Charges(act)

    run_episodes(world, act, 1, seed=0, hooks=[charges], stop=Stop(steps=12))
    assert charges.checked > 0 and world.view.decisions_left.shape == (1, 3)
