"""``--execution adg``: any actor executed through the ADGs of plans rolled out in the grid model."""

from __future__ import annotations

import numpy as np
import pytest

from agvsim.actors import resolve_actor
from agvsim.cli import main
from agvsim.episode import run_episodes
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
    # Measured: fewer stalls than without (the actor's own grid jams remain, see README).
    assert sum(r["deadlocks"] for r in rolled) <= sum(r["deadlocks"] for r in plain)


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
