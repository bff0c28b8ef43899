"""The compiled table search of LNS: the same optimal costs as the safe-interval search, conflict-free
paths, its cost bound, and a change table that stays right through every write."""

from __future__ import annotations

import numpy as np
import pytest

from agvsim.layout import Layout
from agvsim.planners import assert_valid, plan_graph, plan_path, random_instance, task_instance
from agvsim.planners.lacam import lacam
from agvsim.planners.spacetime import Reservations
from agvsim.planners.timetable import TimeTable


@pytest.fixture(scope="module")
def paper():
    return Layout.preset("paper")


def turns(occupied: np.ndarray) -> np.ndarray:
    """What ``TimeTable.changes`` must hold, by brute force: the next time each cell turns free or taken."""
    taken = occupied >= 0
    n, rows = taken.shape
    out = np.full((n, rows), rows, dtype=np.int64)
    for c in range(n):
        for t in range(rows):
            later = np.flatnonzero(taken[c, t + 1 :] != taken[c, t])
            if later.size:
                out[c, t] = t + 1 + later[0]
    return out


@pytest.mark.parametrize(("draw", "n", "seed"), [(task_instance, 20, 0), (random_instance, 30, 1)])
def test_table_search_finds_the_safe_interval_searchs_costs(paper, draw, n, seed):
    """Replan each agent of a LaCAM plan around all the others: both searches are optimal, so their
    costs agree, and the table's path slots into the plan without a conflict."""
    starts, goals = draw(paper, n, np.random.default_rng(seed))
    plan = [list(p) for p in lacam(paper, starts, goals, time_limit=30.0, rng=seed).paths]
    graph = plan_graph(paper)
    table, reservations = TimeTable(graph, 16), Reservations(paper.n_cells)
    for i, path in enumerate(plan):
        table.reserve(i, path)
        reservations.reserve_path(path)
    for i in range(n):
        table.release(i, plan[i])
        reservations.release_path(plan[i])
        fast = table.plan(starts[i], goals[i])
        slow = plan_path(graph, starts[i], goals[i], reservations)
        assert len(fast) == len(slow) <= len(plan[i])
        assert_valid(paper, starts, [*plan[:i], fast, *plan[i + 1 :]], goals=goals)
        plan[i] = fast
        table.reserve(i, fast)
        reservations.reserve_path(fast)
    assert np.array_equal(table.changes, turns(table.occupied))


def test_cost_bound_resting_agents_and_a_goal_crossed_late():
    layout = Layout.from_rows(["O.....", "......", "S....."])
    table = TimeTable(plan_graph(layout), 4)
    assert table.plan(0, [5]) == [0, 1, 2, 3, 4, 5]
    assert table.plan(0, [5], max_cost=4) is None  # five moves at least
    assert table.plan(0, [5], max_cost=5) == [0, 1, 2, 3, 4, 5]
    table.reserve(0, [11, 11, 11, 11, 11, 11, 11, 11, 11, 5, 4])  # crosses cell 5 at time 9, rests at 4
    late = table.plan(0, [5])
    assert late is not None and len(late) - 1 >= 10 and late[-1] == 5  # home after the crossing
    assert_valid(layout, [11, 0], [[11] * 9 + [5, 4], late], goals=[[4], [5]])
    assert table.plan(0, [4]) is None  # agent 0 rests on cell 4 for good
    table.release(0, [11] * 9 + [5, 4])
    assert table.plan(0, [4]) == [0, 1, 2, 3, 4]
    assert table.occupied.shape[1] > 11  # grown for the long path; every cell free again
    assert (table.occupied < 0).all() and np.array_equal(table.changes, turns(table.occupied))


def test_changes_stay_right_through_random_writes(paper):
    starts, goals = random_instance(paper, 12, np.random.default_rng(4))
    plan = [list(p) for p in lacam(paper, starts, goals, time_limit=30.0, rng=4).paths]
    table = TimeTable(plan_graph(paper), 8)
    for i, path in enumerate(plan):
        table.reserve(i, path)
    rng = np.random.default_rng(5)
    for _ in range(40):
        i = int(rng.integers(len(plan)))
        table.release(i, plan[i])
        path = table.plan(starts[i], goals[i])
        plan[i] = path if path is not None and rng.random() < 0.5 else plan[i]
        table.reserve(i, plan[i])
    assert np.array_equal(table.changes, turns(table.occupied))
    assert_valid(paper, starts, plan, goals=goals)
