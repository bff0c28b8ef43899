"""LNS: it starts from LaCAM's plan when prioritised planning has none, its goal neighbourhood,
and iteration budgets that make its refinement the same on any machine."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agvsim.cli import main
from agvsim.layout import Layout
from agvsim.layout.mapf import mapf_warehouse
from agvsim.planners import lower_bound, plan_graph, random_instance, validate_plan
from agvsim.planners.lacam import lacam
from agvsim.planners.lns import _goal_group, improve, lns_plan
from agvsim.planners.timetable import TimeTable


@pytest.fixture(scope="module")
def paper():
    return Layout.preset("paper")


def test_lns_starts_from_lacam_when_prioritised_planning_has_no_time(paper):
    starts, goals = random_instance(paper, 30, np.random.default_rng(0))
    result = lns_plan(paper, starts, goals, time_limit=60.0, rng=0, share=0.0, max_iterations=5)
    assert result.solved, result.reason
    assert result.stats["first"] == "lacam-swap"
    assert result.stats["candidates"]["prioritised"] is None  # a zero budget: no prioritised plan
    assert 0 < result.stats["first_seconds"] <= result.seconds
    check = validate_plan(paper, starts, result.paths, goals=goals)
    assert check.ok, check.summary()
    assert check.sum_of_costs <= result.stats["first_cost"]


def test_lns_takes_the_cheaper_first_plan(paper):
    starts, goals = random_instance(paper, 6, np.random.default_rng(3))
    result = lns_plan(paper, starts, goals, time_limit=60.0, rng=3, max_iterations=0)
    costs = {name: c for name, c in result.stats["candidates"].items() if c is not None}
    assert result.stats["first_cost"] == min(costs.values()) == result.sum_of_costs
    assert result.stats["first"] == min(costs, key=costs.__getitem__)


def test_an_iteration_budget_makes_lns_deterministic_and_never_worse(paper):
    starts, goals = random_instance(paper, 30, np.random.default_rng(1))
    first = lacam(paper, starts, goals, time_limit=60.0, rng=1, prefer_free=True)
    runs = [
        improve(paper, starts, goals, first.paths, time_limit=600.0, rng=5, size=8, max_iterations=25)
        for _ in range(2)
    ]
    assert runs[0].paths == runs[1].paths and runs[0].stats == runs[1].stats
    assert runs[0].stats["iterations"] == 25
    assert runs[0].sum_of_costs < first.sum_of_costs  # 30 agents with PIBT's detours: LNS finds savings
    assert validate_plan(paper, starts, runs[0].paths, goals=goals).ok


def test_the_goal_neighbourhood_is_a_delayed_agent_and_who_passed_its_goal():
    # Agent 0 could be home (cell 3) at time 3 but agent 2 crosses cell 3 at time 5 and agent 3
    # at time 4, so 0 only settles at time 6; agent 1 never goes near.
    plan = [[0, 1, 2, 3, 2, 2, 3], [10, 11], [5, 5, 5, 4, 4, 3, 4], [6, 6, 6, 6, 3, 7]]
    costs = [len(p) - 1 for p in plan]
    shortest = [3, 1, 6, 5]
    table = TimeTable(plan_graph(Layout.from_rows(["O...", "....", "...S"])), 8)
    for i, path in enumerate(plan):
        table.reserve(i, path)
    group = _goal_group(table, plan, costs, shortest, 3, np.random.default_rng(0))
    assert group == [0, 3, 2]  # the delayed agent first, then its goal's passers, earliest first


@pytest.mark.slow
def test_lns_brings_200_agents_on_the_63x161_warehouse_near_the_lower_bound():
    """The issue-19 case on an iteration budget (seconds would make it machine dependent)."""
    layout = mapf_warehouse()
    starts, goals = random_instance(layout, 200, np.random.default_rng(0))
    bound = lower_bound(layout, starts, goals)
    result = lns_plan(layout, starts, goals, time_limit=600.0, rng=0, share=0.0, max_iterations=60)
    assert validate_plan(layout, starts, result.paths, goals=goals).ok
    assert result.stats["first_cost"] / bound > 1.4  # LaCAM's plan: agents knocked off their goals
    assert result.sum_of_costs / bound < 1.2  # measured: 1.48x first, 1.175x after 60 neighbourhoods


@pytest.mark.parametrize("solver", ["lacam", "lns", "prioritised"])
def test_plan_reports_the_ratio_to_the_lower_bound_and_when_the_first_plan_came(capsys, tmp_path, solver):
    rows = ["....", ".@@.", "....", ".@@.", "...."]
    (tmp_path / "m.map").write_text("type octile\nheight 5\nwidth 4\nmap\n" + "\n".join(rows) + "\n")
    agents = [((0, 0), (3, 4)), ((3, 0), (0, 4)), ((0, 2), (3, 2))]
    lines = ["version 1", *("\t".join(map(str, (0, "m.map", 4, 5, *s, *g, 5.0))) for s, g in agents)]
    (tmp_path / "m.scen").write_text("\n".join(lines) + "\n")
    argv = [
        "plan",
        "--solver",
        solver,
        "--layout",
        str(tmp_path / "m.map"),
        "--scen",
        str(tmp_path / "m.scen"),
    ]
    assert main([*argv, "--wall-seconds", "0.5", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["solved"] and data["valid"]
    assert data["ratio"] == round(data["sum_of_costs"] / data["lower_bound"], 4) >= 1.0
    assert 0 < data["first_seconds"] <= data["seconds"]
