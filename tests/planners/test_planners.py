"""Classical planners: every plan checked by the independent validator, optima by brute force.

The validator itself is tested first on hand-made plans with known faults, so the planner tests
below can trust it. CBS is compared with an exhaustive joint search on instances small enough to
enumerate; prioritised planning must give up cleanly on an instance no order can solve.
"""

from __future__ import annotations

import heapq
import itertools

import numpy as np
import pytest

from agvsim.layout import Layout, LayoutError
from agvsim.moves import Move
from agvsim.planners import (
    PIBT,
    PlanError,
    Reservations,
    ScenError,
    assert_valid,
    cbs,
    load_scen,
    lower_bound,
    moves_from_path,
    pibt_solve,
    pibt_step,
    plan_graph,
    plan_path,
    prioritised_plan,
    random_instance,
    task_instance,
    validate_plan,
)
from agvsim.planners.lacam import lacam
from agvsim.planners.lns import improve, lns_plan

# A corridor with a side pocket above its middle: two agents can only trade ends via the pocket.
POCKET = ["SS.SS", "O...."]
# A dead-end corridor: agents in it can never pass each other.
DEAD_END = ["O...S"]
OPEN = ["O...", "....", "....", "...S"]


def cell(layout: Layout, row: int, col: int) -> int:
    return layout.cell(row, col)


@pytest.fixture(scope="module")
def paper() -> Layout:
    return Layout.preset("paper")


# ---------------------------------------------------------------------- brute force reference
def brute_force_soc(layout: Layout, starts: list[int], goals: list[int]) -> int:
    """Optimal sum of costs by Dijkstra over joint states (cells, agents finished for good).

    An agent's cost is the time it reaches its goal for the last time, so a state also records
    which agents have committed to staying; each step costs one per uncommitted agent.
    """
    succ = plan_graph(layout).succ
    n = len(starts)

    def commit(cells, done):
        at_goal = [i for i in range(n) if cells[i] == goals[i] and not done >> i & 1]
        for r in range(len(at_goal) + 1):
            for subset in itertools.combinations(at_goal, r):
                yield done | sum(1 << i for i in subset)

    full = (1 << n) - 1
    heap = [(0, tuple(starts), d) for d in commit(starts, 0)]
    heapq.heapify(heap)
    seen = set()
    while heap:
        cost, cells, done = heapq.heappop(heap)
        if done == full:
            return cost
        if (cells, done) in seen:
            continue
        seen.add((cells, done))
        options = [(c,) if done >> i & 1 else succ[c] for i, c in enumerate(cells)]
        step = n - bin(done).count("1")
        for nxt in itertools.product(*options):
            if len(set(nxt)) < n:
                continue
            if any(nxt[i] == cells[j] and nxt[j] == cells[i] for i in range(n) for j in range(i)):
                continue
            for d in commit(nxt, done):
                heapq.heappush(heap, (cost + step, nxt, d))
    raise AssertionError("instance has no solution")


# ---------------------------------------------------------------------- validator
def test_validator_accepts_following_and_rotation():
    layout = Layout.from_rows(OPEN)
    a, b, c, d = (cell(layout, r, k) for r, k in ((1, 1), (1, 2), (2, 2), (2, 1)))
    follow = [[a, b], [b, cell(layout, 1, 3)]]  # agent 0 enters the cell agent 1 leaves
    assert validate_plan(layout, [a, b], follow).ok
    rotate = [[a, b], [b, c], [c, d], [d, a]]  # four agents turn around a 2x2 block
    result = assert_valid(layout, [a, b, c, d], rotate)
    assert result.sum_of_costs == 4 and result.makespan == 1


def test_validator_reports_vertex_swap_move_start_and_goal_faults():
    layout = Layout.from_rows(OPEN, v_flow=["....", "..v.", "..v.", "..v."])
    a, b, c = cell(layout, 1, 1), cell(layout, 1, 2), cell(layout, 1, 3)
    vertex = validate_plan(layout, [a, c], [[a, b], [c, b]])
    assert [(x.kind, x.time, x.agents, x.cells) for x in vertex.conflicts] == [("vertex", 1, (0, 1), (b,))]
    swap = validate_plan(layout, [a, b], [[a, b], [b, a]])
    assert [(x.kind, x.time, x.agents) for x in swap.conflicts] == [("swap", 0, (0, 1))]
    jump = validate_plan(layout, [a], [[a, c]])
    assert [(x.kind, x.time, x.cells) for x in jump.conflicts] == [("move", 0, (a, c))]
    shelf = cell(layout, 3, 3)
    wall = validate_plan(layout, [cell(layout, 2, 3)], [[cell(layout, 2, 3), shelf]])
    assert {x.kind for x in wall.conflicts} == {"move"}
    below, here = cell(layout, 3, 2), cell(layout, 2, 2)  # column 2 is one-way south from row 1
    assert validate_plan(layout, [here], [[here, below]]).ok
    assert validate_plan(layout, [below], [[below, here]]).conflicts[0].kind == "move"
    assert validate_plan(layout, [b], [[a, b]]).conflicts[0].kind == "start"
    missed = validate_plan(layout, [a], [[a, b]], goals=[[c, b]])
    assert missed.conflicts[0].kind == "goal"
    assert validate_plan(layout, [a], [[a, b, c, b]], goals=[[c, b]]).ok


def test_validator_stay_versus_disappear_and_assert_message():
    layout = Layout.from_rows(OPEN)
    a, b, c = cell(layout, 0, 1), cell(layout, 0, 2), cell(layout, 0, 3)
    paths = [[b], [a, b, c]]  # agent 0 stays on b, where agent 1 passes at time 1
    assert validate_plan(layout, [b, a], paths).conflicts[0].kind == "vertex"
    assert validate_plan(layout, [b, a], paths, disappear=True).ok
    with pytest.raises(PlanError, match=r"vertex conflict of agent 0 and agent 1 at time 1"):
        assert_valid(layout, [b, a], paths)


def test_moves_from_path_round_trip_and_impossible_step():
    layout = Layout.from_rows(OPEN)
    path = [
        cell(layout, 1, 1),
        cell(layout, 0, 1),
        cell(layout, 0, 1),
        cell(layout, 0, 2),
        cell(layout, 1, 2),
    ]
    moves = moves_from_path(layout, path)
    assert moves == [Move.NORTH, Move.WAIT, Move.EAST, Move.SOUTH]
    replay = [path[0]]
    for m in moves:
        replay.append(int(layout.next_cell[replay[-1], m]))
    assert replay == path
    with pytest.raises(PlanError, match=r"agent 3 at time 1: no move leads from cell 1 \(row 0, col 1\)"):
        moves_from_path(layout, [cell(layout, 0, 0), cell(layout, 0, 1), cell(layout, 2, 1)], agent=3)


# ---------------------------------------------------------------------- space-time A*
def test_plan_path_is_shortest_through_goals_and_respects_reservations(paper):
    graph = plan_graph(paper)
    start, pick, out = cell(paper, 3, 5), cell(paper, 9, 10), cell(paper, 18, 20)
    path = plan_path(graph, start, [pick, out])
    assert len(path) - 1 == graph.chain_cost(start, [pick, out]) == lower_bound(paper, [start], [[pick, out]])
    assert pick in path and path[-1] == out
    assert_valid(paper, [start], [path], goals=[[pick, out]])
    # Someone sits on the path's second cell at time 1 and stays on the goal until time 30.
    res = Reservations(paper.n_cells)
    res.forbid_vertex(path[1], 1)
    res.forbid_vertex(out, 30)
    late = plan_path(graph, start, [pick, out], res)
    assert late[1] != path[1] and len(late) - 1 >= 31  # must arrive after the goal's last reservation


def reference_cost(layout: Layout, start: int, goal: int, walks: list[list[int]]) -> int | None:
    """Earliest time ``start`` reaches ``goal`` for good around agents walking ``walks``: BFS over (cell, time).

    The walkers stay on their last cell afterwards; a brute-force stand-in for the interval search.
    """
    succ = plan_graph(layout).succ
    horizon = max(len(w) for w in walks) + layout.n_cells

    def at(w, t):
        return w[min(t, len(w) - 1)]

    def free(c, t):
        return all(at(w, t) != c for w in walks)

    def no_swap(a, b, t):
        return all(not (at(w, t) == b and at(w, t + 1) == a) for w in walks)

    layer = {start} if free(start, 0) else set()
    for t in range(horizon):
        if goal in layer and all(free(goal, u) for u in range(t, horizon)):
            return t
        layer = {c1 for c in layer for c1 in succ[c] if free(c1, t + 1) and (c1 == c or no_swap(c, c1, t))}
    return None


@pytest.mark.parametrize("seed", range(16))
def test_plan_path_matches_a_brute_force_search(seed):
    layout = Layout.from_rows(OPEN if seed % 2 else POCKET)
    graph = plan_graph(layout)
    rng = np.random.default_rng(seed)
    free = [int(c) for c in layout.free_cells]
    start, goal, *others = rng.choice(free, 4, replace=False).tolist()
    walks: list[list[int]] = []
    for o in others:  # random walks, conflict-free among themselves, that never touch the start
        for _ in range(200):
            walk = [o]
            for _ in range(int(rng.integers(3, 12))):
                walk.append(int(rng.choice([c for c in graph.succ[walk[-1]] if c != start])))
            if validate_plan(layout, [w[0] for w in [*walks, walk]], [*walks, walk]).ok:
                walks.append(walk)
                break
    res = Reservations(layout.n_cells)
    for w in walks:
        res.reserve_path(w)
    path = plan_path(graph, start, [goal], res)
    expected = reference_cost(layout, start, goal, walks)
    assert (None if path is None else len(path) - 1) == expected
    if path is not None:
        assert_valid(
            layout,
            [start, *[w[0] for w in walks]],
            [path, *walks],
            goals=[[goal]] + [[w[-1]] for w in walks],
        )


def test_plan_path_returns_none_when_boxed_in():
    layout = Layout.from_rows(DEAD_END)
    graph = plan_graph(layout)
    res = Reservations(layout.n_cells)
    res.reserve_path([cell(layout, 0, 1)])  # another agent holds the corridor's middle for good
    assert plan_path(graph, cell(layout, 0, 0), [cell(layout, 0, 2)], res) is None


# ---------------------------------------------------------------------- CBS
@pytest.mark.parametrize(
    ("rows", "starts", "goals"),
    [
        (POCKET, [(1, 1), (1, 3)], [(1, 3), (1, 1)]),  # corridor swap using the pocket
        (OPEN, [(1, 0), (0, 1)], [(1, 3), (3, 1)]),  # two agents crossing
        (OPEN, [(1, 0), (0, 1), (1, 3)], [(1, 3), (2, 1), (1, 0)]),  # three, head-on and crossing
        (POCKET, [(1, 0), (1, 4)], [(1, 4), (1, 0)]),  # swap of the corridor ends
    ],
)
def test_cbs_is_optimal_on_small_instances(rows, starts, goals):
    layout = Layout.from_rows(rows)
    s = [cell(layout, *rc) for rc in starts]
    g = [cell(layout, *rc) for rc in goals]
    result = cbs(layout, s, [[x] for x in g], time_limit=10.0)
    assert result.solved, result.reason
    check = assert_valid(layout, s, result.paths, goals=[[x] for x in g])
    assert check.sum_of_costs == result.sum_of_costs == brute_force_soc(layout, s, g)
    assert result.sum_of_costs >= lower_bound(layout, s, [[x] for x in g])


def test_cbs_gives_up_within_its_time_limit_on_an_impossible_instance():
    layout = Layout.from_rows(DEAD_END)
    result = cbs(
        layout, [cell(layout, 0, 1), cell(layout, 0, 2)], [[cell(layout, 0, 2)], [cell(layout, 0, 1)]], 0.3
    )
    assert not result.solved and result.paths == ()
    assert "time limit" in result.reason or "no conflict-free plan" in result.reason


# ---------------------------------------------------------------------- prioritised planning
def test_prioritised_fails_cleanly_when_no_order_works():
    layout = Layout.from_rows(DEAD_END)
    starts = [cell(layout, 0, 1), cell(layout, 0, 2)]
    goals = [[cell(layout, 0, 2)], [cell(layout, 0, 1)]]
    result = prioritised_plan(layout, starts, goals, time_limit=5.0)
    assert not result.solved and result.paths == ()
    assert result.reason == "all 2 priority orders fail"
    single = prioritised_plan(layout, starts, goals, order="fixed", restarts=False)
    assert not single.solved and "under the fixed priority order" in single.reason


def test_prioritised_stops_at_its_time_limit():
    # Two agents must swap in a dead-end corridor and seven more just stay: 9! orders are far
    # too many to try, so the time limit ends the search.
    layout = Layout.from_rows(["O..........S"])
    starts = [cell(layout, 0, 1), cell(layout, 0, 2)] + [cell(layout, 0, k) for k in range(4, 11)]
    goals = [[starts[1]], [starts[0]]] + [[c] for c in starts[2:]]
    result = prioritised_plan(layout, starts, goals, order="random", time_limit=0.2)
    assert not result.solved and result.reason.startswith("time limit of 0.2 s reached after")
    assert result.seconds < 5.0  # generous: the point is that it returns, not how fast


@pytest.mark.parametrize("order", ["fixed", "distance", "random"])
def test_prioritised_plans_are_valid_and_near_the_lower_bound(paper, order):
    starts, goals = task_instance(paper, 10, np.random.default_rng(3))
    result = prioritised_plan(paper, starts, goals, order=order, time_limit=5.0)
    assert result.solved, result.reason
    check = assert_valid(paper, starts, result.paths, goals=goals)
    bound = lower_bound(paper, starts, goals)
    assert bound <= check.sum_of_costs <= 1.5 * bound


def test_windowed_prioritised_plan_is_conflict_free_within_the_window(paper):
    starts, goals = random_instance(paper, 40, np.random.default_rng(5))
    window = 8
    result = prioritised_plan(paper, starts, goals, time_limit=0.5, window=window)
    assert result.solved, result.reason
    head = [list(p[: window + 1]) for p in result.paths]
    assert_valid(paper, starts, head)


def test_prioritised_plan_on_a_given_graph_with_goals_held_up_to_arrival(paper):
    """What the lifelong actors ask for: a graph with a stopped AGV blocked, and agents sharing a
    last goal (an output point) that they reserve only up to their arrival."""
    from agvsim.execution import BlockedGraph

    out = int(paper.io_cells[paper.io_is_output][0])
    starts, _ = random_instance(paper, 4, np.random.default_rng(2))
    blocked = starts[3]
    graph = BlockedGraph(plan_graph(paper), [blocked])
    goals = [[out], [out], [out], [blocked]]
    with pytest.raises(PlanError, match="both end at"):
        prioritised_plan(paper, starts, goals)  # one-shot planning: goals must be distinct
    hold = [False, False, False, True]
    result = prioritised_plan(paper, starts, goals, time_limit=1.0, graph=graph, hold=hold, failed_first=True)
    assert result.solved, result.reason
    assert result.paths[3] == (blocked,)  # the stopped AGV stays where it is
    assert all(p[-1] == out for p in result.paths[:3]) and all(blocked not in p for p in result.paths[:3])
    arrivals = sorted(len(p) for p in result.paths[:3])
    assert len(set(arrivals)) == 3  # one after another: each leaves the point to the next


# ---------------------------------------------------------------------- PIBT and LaCAM
def test_pibt_step_honours_fixed_moves_and_rejects_impossible_ones():
    layout = Layout.from_rows(DEAD_END)
    graph = plan_graph(layout)
    a, b, c = cell(layout, 0, 1), cell(layout, 0, 2), cell(layout, 0, 3)
    # Agent 0 is told to move onto agent 1, which must then make way towards the end.
    assert pibt_step(graph, [a, b], [a, b], [1.0, 0.0], fixed={0: b}) == [b, c]
    # Agent 1 at the end is pushed by a fixed move it cannot escape from.
    assert pibt_step(graph, [b, c], [b, c], [1.0, 0.0], fixed={0: c}) is None
    assert pibt_step(graph, [a, b], [b, a], [0.0, 1.0], fixed={0: b, 1: a}) is None  # a swap


def test_pibt_steps_are_valid_and_every_agent_reaches_its_goal(paper):
    starts, goals = random_instance(paper, 50, np.random.default_rng(0))
    targets = [g[0] for g in goals]
    fleet = PIBT(paper, 50, rng=0)
    cells, trace = list(starts), [[c] for c in starts]
    reached = [s == t for s, t in zip(starts, targets, strict=True)]
    for _ in range(300):
        cells = fleet.step(cells, targets)
        for i, c in enumerate(cells):
            trace[i].append(c)
            reached[i] |= c == targets[i]
    assert_valid(paper, starts, trace)
    assert all(reached)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pibt_with_swap_brings_fifty_agents_home_at_once(paper, seed):
    starts, goals = random_instance(paper, 50, np.random.default_rng(seed))
    result = pibt_solve(paper, starts, goals, max_steps=500, rng=seed)
    assert result.solved, result.reason
    assert_valid(paper, starts, result.paths, goals=goals)
    plain = pibt_solve(paper, starts, goals, max_steps=500, rng=seed, swap=False)
    assert not plain.solved and "step budget of 500 steps exhausted" in plain.reason  # why swap exists


@pytest.mark.parametrize("seed", [0, 1])
def test_lacam_gets_every_agent_to_its_goal_at_once(paper, seed):
    starts, goals = random_instance(paper, 50, np.random.default_rng(seed))
    result = lacam(paper, starts, goals, time_limit=20.0, rng=seed)
    assert result.solved, result.reason
    assert_valid(paper, starts, result.paths, goals=goals)


def test_pibt_solve_small_fleet_with_goal_sequences(paper):
    starts, goals = task_instance(paper, 10, np.random.default_rng(4))
    result = pibt_solve(paper, starts, goals, max_steps=500, rng=0)
    assert result.solved, result.reason
    assert_valid(paper, starts, result.paths, goals=goals)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fifty_agents_with_one_task_each(paper, seed):
    """LaCAM plans every instance; LNS then only lowers the sum of costs (ratios: training/plan_check.py)."""
    starts, goals = task_instance(paper, 50, np.random.default_rng(seed))
    first = lacam(paper, starts, goals, time_limit=60.0, rng=seed)
    assert first.solved, first.reason
    assert_valid(paper, starts, first.paths, goals=goals)
    better = improve(paper, starts, goals, first.paths, time_limit=0.5, rng=seed)
    check = assert_valid(paper, starts, better.paths, goals=goals)
    assert lower_bound(paper, starts, goals) <= check.sum_of_costs <= first.sum_of_costs


def test_lns_plan_improves_the_cheapest_first_plan(paper):
    starts, goals = task_instance(paper, 10, np.random.default_rng(8))
    alone = prioritised_plan(paper, starts, goals)
    result = lns_plan(paper, starts, goals, time_limit=5.0, rng=0, max_iterations=20)
    candidates = result.stats["candidates"]
    assert candidates["prioritised"] == alone.sum_of_costs  # the distance order works at once
    assert result.stats["first_cost"] == min(c for c in candidates.values() if c is not None)
    check = assert_valid(paper, starts, result.paths, goals=goals)
    assert lower_bound(paper, starts, goals) <= check.sum_of_costs <= result.stats["first_cost"]
    with pytest.raises(PlanError, match="invalid plan"):  # LNS only starts from a valid plan
        improve(paper, starts, goals, [[s] for s in starts], time_limit=0.1)


def test_cbs_handles_goal_sequences_and_beats_prioritised(paper):
    starts, goals = task_instance(paper, 4, np.random.default_rng(10))
    result = cbs(paper, starts, goals, time_limit=20.0)
    assert result.solved, result.reason
    check = assert_valid(paper, starts, result.paths, goals=goals)
    assert lower_bound(paper, starts, goals) <= check.sum_of_costs
    assert check.sum_of_costs <= prioritised_plan(paper, starts, goals).sum_of_costs


# ---------------------------------------------------------------------- instances and scenarios
def test_instances_are_checked(paper):
    with pytest.raises(PlanError, match=r"agents 0 and 1 both start at cell 1 \(row 0, col 1\)"):
        prioritised_plan(paper, [1, 1], [[0], [20]])
    with pytest.raises(PlanError, match=r"agent 1 goal 0 cell 22 \(row 1, col 1\) is not a passable cell"):
        prioritised_plan(paper, [0, 20], [[20], [paper.cell(1, 1)]])


def test_scen_reader_maps_x_to_column_and_y_to_row(tmp_path):
    layout = Layout.from_rows(["O....", ".SS..", "....."])
    path = tmp_path / "tiny.scen"
    path.write_text("version 1\n0\ttiny.map\t5\t3\t0\t2\t4\t0\t6.0\n1\ttiny.map\t5\t3\t3\t1\t1\t0\t3.5\n")
    scen = load_scen(path)
    assert scen.version == "1" and len(scen.agents) == 2
    assert scen.agents[1].start == (3, 1) and scen.agents[1].optimal == 3.5
    starts, goals = scen.cells(layout)
    assert starts == [layout.cell(2, 0), layout.cell(1, 3)]
    assert goals == [[layout.cell(0, 4)], [layout.cell(0, 1)]]
    assert scen.cells(layout, n_agents=1)[0] == [layout.cell(2, 0)]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", r"line 1: expected 'version <number>', got an empty file"),
        ("version one\n", r"line 1: expected 'version <number>'"),
        ("version 1\n", r"no agent lines after the version line"),
        ("version 1\n0\tm.map\t5\t3\t0\t2\t4\t0\n", r"line 2: expected 9 tab-separated fields"),
        ("version 1\n0\tm.map\t5\t3\t0\t2\t4\t0\t6\n0 m.map 5 3 0 2 4 0 6\n", r"line 3: expected 9"),
        (
            "version 1\n0\tm.map\t5\t3\tx\t2\t4\t0\t6\n",
            r"line 2: field 'start x' must be a non-negative integer",
        ),
        ("version 1\n0\tm.map\t5\t3\t0\t3\t4\t0\t6\n", r"line 2: start \(x 0, y 3\) is outside the 5x3 map"),
        ("version 1\n0\tm.map\t5\t3\t0\t2\t4\t0\tfar\n", r"line 2: field 'optimal length' must be a number"),
    ],
)
def test_scen_reader_rejects_malformed_files(tmp_path, text, message):
    path = tmp_path / "bad.scen"
    path.write_text(text)
    with pytest.raises(ScenError, match=message) as err:
        load_scen(path)
    assert str(err.value).startswith(str(path)) and "\n" not in str(err.value)
    assert isinstance(err.value, LayoutError)


def test_scen_cells_reject_obstacles_and_other_maps(tmp_path):
    layout = Layout.from_rows(["O....", ".SS..", "....."])
    path = tmp_path / "s.scen"
    path.write_text("version 1\n0\tm.map\t5\t3\t1\t1\t4\t0\t6\n")
    with pytest.raises(
        ScenError, match=r"s.scen line 2: start \(x 1, y 1\) = \(row 1, col 1\) is not passable"
    ):
        load_scen(path).cells(layout)
    path.write_text("version 1\n0\tm.map\t6\t3\t0\t0\t4\t0\t6\n")
    with pytest.raises(ScenError, match=r"line 2: map is 6x3 \(width x height\) but layout"):
        load_scen(path).cells(layout)


def test_pibt_takes_its_next_best_cell_when_its_push_fails():
    """A hand-built case for the step after a failed push: agent 0 at the corner wants its goal two
    ways round, through the cell of agent 1 first (south comes before east in the move table).
    Agent 1 cannot give way: its other neighbour is held by agent 2 (higher priority, at its goal)
    and stepping into agent 0's cell would be a swap. So the push fails and agent 0 must take its
    second-best cell, east, which is as near its goal; staying would cost it a step."""
    lay = Layout.from_rows(["O..", "...", "SSS"])
    graph = plan_graph(lay)
    corner, east, goal = lay.cell(0, 0), lay.cell(0, 1), lay.cell(1, 2)
    south, middle = lay.cell(1, 0), lay.cell(1, 1)
    assert graph.succ[corner].index(south) < graph.succ[corner].index(east)
    assert graph.dist(goal)[south] == graph.dist(goal)[east] == graph.dist(goal)[corner] - 1
    cells, goals = [corner, south, middle], [goal, south, middle]
    for swap in (False, True):
        nxt = pibt_step(graph, cells, goals, priorities=[1.0, 0.0, 2.0], swap=swap)
        assert nxt == [east, south, middle], (swap, nxt)
