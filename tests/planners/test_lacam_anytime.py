"""LaCAM's anytime refinement (LaCAM*) and its free-cell tie-break, on node budgets, not seconds.

A wall-clock limit makes a refined plan depend on the machine's speed, so these tests give the
search a generous time limit and stop it by ``max_nodes`` instead: then the result depends on
the seed and the budget alone.
"""

from __future__ import annotations

import numpy as np
import pytest

from agvsim.layout import Layout
from agvsim.planners import lower_bound, pibt_step, plan_graph, random_instance, validate_plan
from agvsim.planners.lacam import lacam

BUDGETS = (30, 200, 1000, 3000)


@pytest.fixture(scope="module")
def small():
    return Layout.preset("small")


def _instance(layout, n, seed):
    return random_instance(layout, n, np.random.default_rng(seed))


@pytest.mark.parametrize("seed", [1, 2, 5])
def test_refined_plans_stay_valid_and_never_get_worse_as_the_budget_grows(small, seed):
    starts, goals = _instance(small, 4, seed)
    costs = []
    for budget in BUDGETS:
        result = lacam(small, starts, goals, time_limit=60.0, rng=seed, anytime=True, max_nodes=budget)
        assert result.solved, result.reason
        check = validate_plan(small, starts, result.paths, goals=goals)
        assert check.ok, check.summary()
        assert check.sum_of_costs == result.sum_of_costs <= result.stats["first_cost"]
        assert result.sum_of_costs >= lower_bound(small, starts, goals)
        assert result.stats["nodes"] <= budget
        costs.append(result.sum_of_costs)
    assert costs == sorted(costs, reverse=True)  # a bigger budget only searches on from a smaller one


def test_refinement_finds_cheaper_plans_than_the_first(small):
    improved = 0
    for seed in (1, 2, 5):
        starts, goals = _instance(small, 4, seed)
        result = lacam(small, starts, goals, time_limit=60.0, rng=seed, anytime=True, max_nodes=3000)
        if result.sum_of_costs < result.stats["first_cost"]:
            improved += 1
            assert result.stats["improvements"] >= 1
    assert (
        improved >= 2
    )  # measured: seeds 1 and 2 (first plans 1.65x and 1.61x the bound, then 1.55x and 1.08x)


def test_the_first_plan_is_the_plain_search_and_a_budget_makes_it_deterministic(small):
    starts, goals = _instance(small, 4, 2)
    plain = lacam(small, starts, goals, time_limit=60.0, rng=2)
    refined = lacam(small, starts, goals, time_limit=60.0, rng=2, anytime=True, max_nodes=1000)
    again = lacam(small, starts, goals, time_limit=60.0, rng=2, anytime=True, max_nodes=1000)
    assert refined.stats["first_cost"] == plain.sum_of_costs  # refinement starts from the same plan
    assert refined.paths == again.paths and refined.stats == {
        **again.stats,
        "first_seconds": refined.stats["first_seconds"],
    }
    stopped = lacam(
        small, starts, goals, time_limit=60.0, rng=2, anytime=True, max_nodes=plain.stats["nodes"]
    )
    assert stopped.paths == plain.paths  # no node left for refinement: the first plan


def test_an_exhausted_search_ends_before_its_budget_with_the_best_plan(small):
    starts, goals = _instance(small, 2, 0)
    result = lacam(small, starts, goals, time_limit=60.0, rng=0, anytime=True, max_nodes=10**6)
    assert result.solved and result.stats["nodes"] < 10**6
    assert validate_plan(small, starts, result.paths, goals=goals).ok


def test_a_node_budget_without_a_first_plan_is_an_unsolved_result_that_says_so(small):
    starts, goals = _instance(small, 6, 3)
    result = lacam(small, starts, goals, time_limit=60.0, rng=3, anytime=True, max_nodes=1)
    assert not result.solved and "node budget of 1" in result.reason


def test_prefer_free_takes_the_free_cell_among_equally_near_ones():
    layout = Layout.from_rows(["O...", "....", "....", "...S"])
    graph = plan_graph(layout)
    a, goal = layout.cell(1, 1), layout.cell(2, 2)
    right, down = layout.cell(1, 2), layout.cell(2, 1)
    blocker = right  # an agent resting on its goal east of a: a should go south instead
    pushed = 0
    for r in range(5):  # every rotation of the candidate list: the tie-break decides, not the draw
        assert pibt_step(graph, [a, blocker], [goal, blocker], [1.0, 0.0], [r, 0], prefer_free=True) == [
            down,
            blocker,
        ]
        pushed += pibt_step(graph, [a, blocker], [goal, blocker], [1.0, 0.0], [r, 0])[0] == right
    assert pushed > 0  # without the tie-break some rotations push the resting agent
