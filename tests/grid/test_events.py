"""Events while running (``insert_task``, ``fail_agv``, ``set_io``) never strand or lose work.

Scripted tests pin one defect each (parking next to I/O points, a failed AGV on a pick cell or in
a one-lane aisle, a requeued task at the end of an episode, every output closed, inserting tasks
into an ended episode); property tests drive random storms of events through the grid world and
the physics world and check after every step, against independent computations from the layout:

- every task is queued, in progress or done exactly once (``task_accounting``, unique task ids);
- no released task stays queued while an idle AGV that is not failed could reach its shelf, and
  ``blocked`` counts exactly the queued tasks no working AGV can reach;
- the world never keeps an AGV on an open I/O cell: a finished AGV never stands on one, and an
  AGV standing on one always has somewhere else to go within ``IO_DWELL`` steps (its target is
  another cell), unless failed AGVs leave it no free parking cell;
- no two AGVs share a cell, and no AGV is sent to a closed point or told to park on an I/O cell.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agvsim.grid import GridConfig, GridCore
from agvsim.grid.core import IDLE, LEG1, LEG2, PARK, EventError
from agvsim.layout import Cell, IOPoint, Layout, WarehouseConfig
from agvsim.moves import Move
from agvsim.policies import ShortestPath, random_masked
from agvsim.tasks import INBOUND, OUTBOUND, TaskConfig, TaskError

W, N, S, WE, E = Move.WAIT, Move.NORTH, Move.SOUTH, Move.WEST, Move.EAST

IO_DWELL = 1
"""Steps an AGV may stand on an open I/O cell with that cell as its target: the step its leg ends there."""


# ---------------------------------------------------------------------- helpers
def retarget(core: GridCore, env: int = 0) -> None:
    """Recompute the leg targets of env ``env``'s AGVs on duty after :func:`place`."""
    on_leg = np.flatnonzero(np.isin(core.phase[env], (LEG1, LEG2)))
    core._set_leg_target(np.full(len(on_leg), env), on_leg)


def rc(core: GridCore, cell) -> tuple[int, int]:
    return tuple(int(x) for x in divmod(int(cell), core.layout.width))


def bfs(layout: Layout, start: int, blocked=(), to: bool = False) -> np.ndarray:
    """Moves from ``start`` to every cell (``to``: from every cell to ``start``) avoiding ``blocked``.

    A plain reference BFS over the move table, independent of the world's fields; -1: never.
    """
    table = layout.next_cell[:, 1:]
    stop = np.zeros(layout.n_cells, dtype=bool)
    stop[list(blocked)] = True
    dist = np.full(layout.n_cells, -1)
    dist[start] = 0
    frontier, step = np.array([start]), 0
    while len(frontier):
        step += 1
        nxt = np.flatnonzero(np.isin(table, frontier).any(axis=1)) if to else np.unique(table[frontier])
        nxt = nxt[(dist[nxt] < 0) & ~stop[nxt]]
        dist[nxt] = step
        frontier = nxt
    return dist


def reach(layout: Layout, start: int, blocked=(), backward: bool = False) -> np.ndarray:
    """Cells reachable from ``start`` (or that reach it, ``backward``) without entering ``blocked``."""
    return bfs(layout, start, blocked, to=backward) >= 0


def neighbours(layout: Layout, cell: int) -> set[int]:
    r, c = divmod(int(cell), layout.width)
    out = set()
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        if 0 <= r + dr < layout.height and 0 <= c + dc < layout.width:
            out.add((r + dr) * layout.width + c + dc)
    return out


def drive(core: GridCore, planner, steps: int, rng, until=None):
    """Step with ``planner`` up to ``steps`` times (or until ``until(core, result)``); last result."""
    _, mask = core.observe()
    res = None
    for _ in range(steps):
        res = core.step(planner(rng, mask, core.pos, core.target))
        mask = res.mask
        if until is not None and until(core, res):
            break
    return res


# ---------------------------------------------------------------------- parking
@pytest.mark.parametrize("name", ["paper", "small", "depot"])
def test_parking_cells_touch_no_io_point_or_shelf_and_cut_nothing_off(name):
    layout = Layout.preset(name)
    park = layout.parking_cells
    assert len(park) >= {"paper": 12, "small": 2, "depot": 20}[name]
    touching = set(layout.io_cells.tolist())
    for cell in np.concatenate([layout.io_cells, layout.shelf_cells]):
        touching |= neighbours(layout, cell)
    assert not touching & set(park.tolist())
    # With an AGV standing on every parking cell, the rest of the warehouse is still connected.
    free = np.setdiff1d(layout.free_cells, park)
    for backward in (False, True):
        seen = reach(layout, int(free[0]), blocked=park, backward=backward)
        assert seen[free].all(), name


def test_fleets_larger_than_the_parking_cells_fall_back_to_worse_tiers(make_core):
    layout = Layout.preset("small")
    cells, tier = layout.parking_for(15)
    assert len(cells) >= 15 and len(set(cells.tolist())) == len(cells)
    assert (np.diff(tier) >= 0).all() and tier[0] == 0
    assert not np.isin(cells, layout.io_cells).any()
    np.testing.assert_array_equal(layout.parking_for(2)[0], layout.parking_cells)
    # The world considers every tier, best first: worse cells only once the better ones are held.
    core = make_core(layout, seed=None, n_agvs=15, lifelong=True)
    core.reset(seed=0)
    assert len(core.parking) == len(core.start_cells) and not np.isin(core.parking, layout.io_cells).any()
    core.phase[0] = PARK
    core._choose_parking(np.ones((1, 15), dtype=bool))
    targets = core.target[0]
    assert len(set(targets.tolist())) == 15
    tier = layout.parking_tier[targets]
    assert sorted(tier.tolist()) == sorted(layout.parking_tier[core.parking[:15]].tolist())


# An output point at (1, 0) whose only neighbour is (1, 1): parking there would wall it in.
POCKET = ("#.....", "O.....", "#.....", ".S..S.", "......")


def test_a_finished_agv_never_parks_where_it_walls_an_output_in(make_core, place):
    layout = Layout.from_rows(list(POCKET))
    core = make_core(layout, seed=None, n_agvs=2, max_steps=200)
    core.reset(seed=0)
    place(core, 0, [(2, 2), (4, 5)])  # the first AGV delivers long before the second
    retarget(core)
    planner, rng = ShortestPath(layout, explore=0.0), np.random.default_rng(0)
    parked_at = set()

    def until(core, res):
        parked_at.update(core.target[0, core.phase[0] == PARK].tolist())
        return res.terminated[0]

    res = drive(core, planner, 80, rng, until)
    assert layout.cell(1, 1) not in parked_at
    assert res.terminated[0] and core.task_accounting(0)["done"] == 2


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_outputs_closed_then_one_reopened_every_task_is_delivered(make_core, seed):
    # The paper's warehouse, three AGVs: all outputs close for 120 steps, then one reopens.
    layout = Layout.preset("paper")
    core = make_core(layout, seed=None, n_agvs=3, max_steps=1000)
    core.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for io in range(len(layout.io_cells)):
        core.set_io(0, io, False)
    drive(core, ShortestPath(layout), 120, rng)
    assert not np.isin(core.pos[0], layout.io_cells).any()  # nobody stands on a closed point
    assert not np.isin(core.target[0], layout.io_cells).any()
    assert core.io_wait[0].all() and (core.phase[0] == LEG2).all()
    core.set_io(0, 0, True)
    drive(core, ShortestPath(core), 150, rng, until=lambda core, res: res.terminated[0])
    assert core.task_accounting(0) == {"created": 3, "queued": 0, "in_progress": 0, "done": 3, "blocked": 0}


# ---------------------------------------------------------------------- failed AGVs
# One shelf at (2, 2) with four free sides; the usual pick cell is the north one, (1, 2).
OPEN_SHELF = ("O.....", "......", "..S...", "......")
# A shelf at (2, 1) with a single free side, (1, 1).
ONE_SIDED = ("O.....", "......", "#S#...", "###...")


def test_a_failed_agv_on_the_usual_pick_cell_sends_the_task_to_another_side(make_core, place):
    layout = Layout.from_rows(list(OPEN_SHELF))
    core = make_core(layout, seed=None, n_agvs=2, max_steps=100)
    core.reset(seed=0)
    place(core, 0, [(1, 2), (3, 5)])
    retarget(core)
    core.fail_agv(0, 0)  # on the usual pick cell; its task goes back and AGV 1 works on
    target = int(core.target[0, 1])
    assert rc(core, target) == (3, 2)  # the nearest other side of the shelf
    assert target in layout.pick_cells[0] and target != layout.pick_cell[0]
    assert core.task_accounting(0)["queued"] == 1
    res = drive(core, ShortestPath(core, explore=0.0), 40, np.random.default_rng(0))
    assert core.task_accounting(0)["done"] == 2 and res.terminated[0]


def test_a_shelf_a_failed_agv_cuts_off_stays_queued_and_is_reported_blocked(make_core, place):
    layout = Layout.from_rows(list(ONE_SIDED))
    core = make_core(layout, seed=None, n_agvs=2, max_steps=100)
    core.reset(seed=0)
    place(core, 0, [(1, 1), (0, 4)])
    core.fail_agv(0, 0)  # on the shelf's only pick cell
    core.fail_agv(0, 0)
    res = core.step(np.zeros((1, 2), dtype=np.int64))
    # Every task is for that shelf: none can be reached, so the other AGV finishes, and the
    # episode ends with them queued, counted and reported.
    acc = core.task_accounting(0)
    assert acc["queued"] == 2 and acc["in_progress"] == 0 and core.phase[0, 1] == IDLE
    assert res.terminated[0] and acc["blocked"] == 2
    assert acc["created"] == acc["queued"] + acc["in_progress"] + acc["done"]
    assert sorted(core.blocked_tasks(0).tolist()) == [0, 1]
    assert (layout.pick_cells[0] >= 0).sum() == 1


# A one-lane top aisle (row 0); the shelf at (1, 2) is picked from (0, 2) only; row 3 is the detour.
LANE = ("O......", ".#S###.", "..#....", ".......")


def test_distances_route_around_a_failed_agv_in_a_one_lane_aisle(make_core, place):
    layout = Layout.from_rows(list(LANE))
    tasks = TaskConfig(n_tasks=2, batch_size=1, batch_interval=1000, assignment="nearest")
    core = make_core(layout, seed=None, n_agvs=3, max_steps=200, progress="path", tasks=tasks)
    core.reset(seed=0)
    (w,) = np.flatnonzero(core.phase[0] == LEG1)
    x, y = (i for i in range(3) if i != w)
    cells = [None] * 3
    cells[w], cells[x], cells[y] = (0, 4), (0, 5), (3, 1)
    place(core, 0, cells)
    pick, failed = layout.pick_cell[0], layout.cell(0, 4)
    # Statically x is 3 moves from the pick cell and y 6; around the failed AGV x is 15.
    assert layout.path_dist[layout.target_slot[pick], core.pos[0, [x, y]]].tolist() == [3, 6]
    core.fail_agv(0, w)
    core.step(np.zeros((1, 3), dtype=np.int64))
    assert core.phase[0, y] == LEG1 and core.phase[0, x] == IDLE  # the truly nearest took it
    around = bfs(layout, pick, blocked=[failed], to=True)
    assert around[core.pos[0, x]] == 15
    assert core.path_distance(0, pick, core.pos[0, [x, y]]).tolist() == around[core.pos[0, [x, y]]].tolist()
    # The path progress reward follows the detour: x heading east, away in a straight line, is closer.
    core.insert_task(0, shelf=0)
    core.step(np.zeros((1, 3), dtype=np.int64))
    assert core.phase[0, x] == LEG1
    moves = np.zeros((1, 3), dtype=np.int64)
    moves[0, x] = E
    res = core.step(moves)
    assert res.terms["r_g"][0, x] == 5.0


def test_shortest_path_baseline_routes_around_a_failed_agv(make_core, place):
    layout = Layout.from_rows(list(LANE))
    ended = []
    for source in ("layout", "world"):
        core = make_core(layout, seed=None, n_agvs=2, max_steps=200)
        core.reset(seed=0)
        place(core, 0, [(0, 4), (0, 5)])
        core.phase[0] = LEG2  # both carry a load to the output point (0, 0)
        core.task["task_id"][0] = [0, 1]
        retarget(core)
        core.fail_agv(0, 0)  # in the one-lane aisle, between AGV 1 and the output point
        planner = ShortestPath(layout if source == "layout" else core, explore=0.0)
        drive(core, planner, 40, np.random.default_rng(0), until=lambda c, r: c.phase[0, 1] == PARK)
        ended.append(int(core.phase[0, 1]))
    assert ended == [LEG2, PARK]  # static fields queue behind it for ever; the world's go round


# ---------------------------------------------------------------------- episode mode
def test_a_task_requeued_after_the_others_finished_is_done_by_a_finished_agv(make_core, place):
    layout = Layout.from_rows(["O....", "..S..", "....."])
    core = make_core(layout, seed=None, n_agvs=2, max_steps=200)
    core.reset(seed=0)
    place(core, 0, [(0, 3), (2, 4)])
    retarget(core)
    rng = np.random.default_rng(0)
    drive(core, ShortestPath(layout, explore=0.0), 40, rng, until=lambda c, r: c.done[0, 0])
    assert core.done[0, 0] and core.phase[0, 1] in (LEG1, LEG2)
    core.fail_agv(0, 1)
    assert not core.done[0, 0] and not core.frozen[0, 0]  # woken: there is work again
    res = drive(core, ShortestPath(core, explore=0.0), 60, rng, until=lambda c, r: r.terminated[0])
    assert res.terminated[0]
    assert core.task_accounting(0) == {"created": 2, "queued": 0, "in_progress": 0, "done": 2, "blocked": 0}
    assert core.agent_metrics(0)["tasks_done"].tolist() == [2, 0]


def test_insert_task_wakes_finished_agvs(make_core):
    layout = Layout.from_rows(["O....", "..S..", "....."])
    core = make_core(layout, seed=None, n_agvs=2, max_steps=200, tasks=TaskConfig(n_tasks=1))
    core.reset(seed=0)
    assert core.done[0].sum() == 1  # the AGV without a task finished at once
    core.insert_task(0, shelf=0)
    assert not core.done[0].any()
    core.step(np.zeros((1, 2), dtype=np.int64))
    assert (core.phase[0] == LEG1).all()


# ---------------------------------------------------------------------- I/O points
IO_ROWS = ("O.....O", "..S....", ".......")


def test_an_agv_with_nothing_left_to_do_does_not_finish_on_an_io_point(make_core, place):
    layout = Layout.from_rows(list(IO_ROWS))
    tasks = TaskConfig(n_tasks=2, batch_size=1, batch_interval=3, assignment="nearest")
    core = make_core(layout, seed=None, n_agvs=3, max_steps=100, tasks=tasks)
    core.reset(seed=0)
    (a,) = np.flatnonzero(core.phase[0] == LEG1)
    b, c = (i for i in range(3) if i != a)
    cells = [None] * 3
    cells[a], cells[b], cells[c] = (2, 6), (0, 0), (0, 3)  # b idles on the output point
    place(core, 0, cells)
    retarget(core)
    for _ in range(3):  # the second task is released at step 3 and goes to c, the nearest
        core.step(np.zeros((1, 3), dtype=np.int64))
    assert core.phase[0, c] == LEG1 and core.task_accounting(0)["queued"] == 0
    assert not core.done[0, b] and core.phase[0, b] == PARK  # it parks first, then finishes
    assert core.target[0, b] in core.parking and core.target[0, b] not in layout.io_cells


def test_with_every_output_closed_agvs_wait_at_parking_cells_and_resume_to_the_nearest_open_one(
    make_core, place
):
    layout = Layout.from_rows(list(IO_ROWS))
    core = make_core(layout, seed=None, n_agvs=2, max_steps=300)
    core.reset(seed=0)
    place(core, 0, [(0, 2), (2, 5)])
    core.phase[0, 0] = LEG2  # AGV 0 has picked its load and heads to the nearest output, (0, 0)
    retarget(core)
    assert core.target[0, 0] == layout.cell(0, 0)
    core.set_io(0, 0, False)
    core.set_io(0, 1, False)
    assert core.target[0, 0] not in layout.io_cells  # not to a closed point: it goes to park
    planner, rng = ShortestPath(core, explore=0.0), np.random.default_rng(0)
    drive(core, planner, 25, rng)
    io = set(layout.io_cells.tolist())
    assert not io & set(core.pos[0].tolist()) and not io & set(core.target[0].tolist())
    assert (core.phase[0] == LEG2).all() and core.io_wait[0].all()
    assert set(core.target[0].tolist()) <= set(core.parking.tolist())
    metrics = core.agent_metrics(0)
    assert (metrics["io_wait"] == 1).all() and (metrics["io_wait_steps"] > 0).all()
    assert core.task_accounting(0)["in_progress"] == 2

    core.set_io(0, 1, True)  # one point opens: one waiting AGV at a time goes there
    assert (core.target_io[0] == 1).sum() == 1 and core.io_wait[0].sum() == 1
    res = drive(core, planner, 60, rng, until=lambda c, r: r.terminated[0])
    assert res.terminated[0] and core.task_accounting(0)["done"] == 2
    assert not core.io_wait[0].any()


def test_waiting_agvs_resume_one_per_free_point_nearest_first(make_core, place):
    layout = Layout.from_rows(list(IO_ROWS))
    core = make_core(layout, seed=None, n_agvs=2, max_steps=300)
    core.reset(seed=0)
    place(core, 0, [(0, 2), (2, 2)])
    core.phase[0] = LEG2
    retarget(core)
    core.set_io(0, 0, False)
    core.set_io(0, 1, False)
    assert core.io_wait[0].all() and (core.target_io[0] == -1).all()
    place(core, 0, [(2, 5), (2, 3)])  # AGV 1 is nearer to output 0 at (0, 0), AGV 0 to output 1
    core.set_io(0, 0, True)  # output 0 takes the nearer waiting AGV; the other keeps waiting
    assert core.target_io[0].tolist() == [-1, 0] and core.io_wait[0].tolist() == [True, False]
    core.set_io(0, 1, True)
    assert core.target_io[0].tolist() == [1, 0] and not core.io_wait[0].any()
    assert core.target[0, 0] == layout.cell(0, 6)


# ---------------------------------------------------------------------- event arguments
def test_insert_task_into_an_ended_episode_or_the_past_is_refused(make_core):
    layout = Layout.from_rows(list(IO_ROWS))
    core = make_core(layout, seed=None, n_agvs=1, max_steps=3)
    with pytest.raises(EventError, match=r"insert_task: env 0 has no running episode"):
        core.insert_task(0, shelf=0)  # before the first reset
    core.reset(seed=0)
    core.step(np.zeros((1, 1), dtype=np.int64))
    core.step(np.zeros((1, 1), dtype=np.int64))
    with pytest.raises(EventError, match=r"insert_task: release -10 is negative \(env 0\)"):
        core.insert_task(0, shelf=0, release=-10)
    with pytest.raises(EventError, match=r"insert_task: release 1 is before the current step 2 \(env 0\)"):
        core.insert_task(0, shelf=0, release=1)
    core.insert_task(0, shelf=0, release=2)
    core.insert_task(0, shelf=0, release=50)
    res = core.step(np.zeros((1, 1), dtype=np.int64))
    assert res.truncated[0]
    created = core.task_accounting(0)["created"]
    for call in (
        lambda: core.insert_task(0, shelf=0),
        lambda: core.fail_agv(0, 0),
        lambda: core.set_io(0, 0, False),
    ):
        with pytest.raises(EventError, match=r"env 0 has no running episode at step 3"):
            call()
    assert core.task_accounting(0)["created"] == created
    core.reset()
    core.insert_task(0, shelf=0)  # a new episode takes events again


def test_every_event_checks_its_indices_the_same_way(make_core):
    core = make_core(Layout.from_rows(list(IO_ROWS)), n_envs=2, seed=None, n_agvs=2)
    core.reset(seed=0)
    events = {
        "insert_task": lambda env: core.insert_task(env, shelf=0),
        "fail_agv": lambda env: core.fail_agv(env, 0),
        "set_io": lambda env: core.set_io(env, 0, False),
    }
    for name, call in events.items():
        for env in (2, -1):
            with pytest.raises(EventError, match=rf"^{name}: env {env} is out of range 0\.\.1$"):
                call(env)
        with pytest.raises(EventError, match=rf"^{name}: env must be an integer, got 0\.5$"):
            call(0.5)
    for bad in (2, -1):
        with pytest.raises(EventError, match=rf"^fail_agv: agv {bad} is out of range 0\.\.1 \(env 1\)$"):
            core.fail_agv(1, bad)
        with pytest.raises(EventError, match=rf"^set_io: io {bad} is out of range 0\.\.1 \(env 1\)$"):
            core.set_io(1, bad, True)
    with pytest.raises(EventError, match=r"^insert_task: io 2 is out of range 0\.\.1 \(env 1\)$"):
        core.insert_task(1, shelf=0, io=2)
    with pytest.raises(EventError, match=r"^fail_agv: agv must be an integer, got True \(env 0\)$"):
        core.fail_agv(0, True)
    with pytest.raises(TaskError, match=r"no input point"):
        core.insert_task(0, shelf=0, kind=INBOUND)
    assert not core.failed.any() and core.io_open.all()
    assert [core.task_accounting(e)["created"] for e in range(2)] == [2, 2]


# ---------------------------------------------------------------------- storms
@functools.cache
def build_layout(cfg: WarehouseConfig) -> Layout:
    return Layout.from_config(cfg)


@st.composite
def storms(draw):
    if draw(st.integers(0, 4)) == 0:
        layout = Layout.preset("paper")
        recipe = "paper"
    else:
        rows, cols = draw(st.integers(1, 2)), draw(st.integers(1, 3))
        depth, width = draw(st.integers(1, 2)), draw(st.integers(1, 3))
        base = WarehouseConfig(group_rows=rows, group_cols=cols, group_depth=depth, group_width=width)
        inputs, one_way = draw(st.booleans()), draw(st.booleans())
        recipe = f"groups {rows}x{cols} of {depth}x{width}, one_way={one_way}, inputs={inputs}"
        io = None
        if inputs:
            h, w = base.height, base.width
            io = (
                IOPoint(0, 0, "input"),
                IOPoint(0, w - 1),
                IOPoint(h - 1, 0),
                IOPoint(h - 1, w - 1, "input"),
            )
        layout = build_layout(
            WarehouseConfig(
                group_rows=rows,
                group_cols=cols,
                group_depth=depth,
                group_width=width,
                one_way=one_way,
                io_points=io,
            )
        )
    kind = layout.kind.reshape(-1)
    n_start = int((kind[layout.free_cells] != Cell.IO).sum())
    has_input = not layout.io_is_output.all()
    tasks = TaskConfig(
        n_tasks=draw(st.none() | st.integers(1, 8)),
        batch_size=draw(st.none() | st.integers(1, 3)),
        batch_interval=draw(st.integers(0, 10)),
        inbound_fraction=draw(st.sampled_from([0.0, 0.4])) if has_input else 0.0,
        assignment=draw(st.sampled_from(["random", "nearest"])),
    )
    config = GridConfig(
        n_agvs=draw(st.integers(1, min(8, n_start))),
        max_steps=draw(st.integers(10, 50)),
        lifelong=draw(st.booleans()),
        tasks=tasks,
    )
    return {
        "recipe": recipe,
        "layout": layout,
        "config": config,
        "n_envs": draw(st.integers(1, 2)),
        "seed": draw(st.integers(0, 2**32 - 1)),
        "steps": draw(st.integers(20, 60)),
        "policy": draw(st.sampled_from(["random", "shortest-path"])),
        "rate": draw(st.sampled_from([0.2, 0.6, 1.5])),
    }


def random_event(core: GridCore, rng: np.random.Generator) -> None:
    layout = core.layout
    env = int(rng.integers(core.n_envs))
    if core.ended[env]:  # every AGV failed and no auto-reset: events are refused (tested above)
        return
    roll = rng.random()
    if roll < 0.25:
        core.fail_agv(env, int(rng.integers(core.n_agvs)))
    elif roll < 0.55:
        kind = INBOUND if (not layout.io_is_output.all() and rng.random() < 0.3) else OUTBOUND
        points = np.flatnonzero(layout.io_is_output == (kind == OUTBOUND))
        io = int(rng.choice(points)) if rng.random() < 0.3 else -1
        release = int(core.t[env] + rng.integers(0, 4))
        core.insert_task(env, int(rng.integers(layout.n_shelves)), kind=kind, io=io, release=release)
    elif roll < 0.9:
        core.set_io(env, int(rng.integers(len(layout.io_cells))), bool(rng.random() < 0.4))
    else:  # every point of one role at once
        for io in range(len(layout.io_cells)):
            core.set_io(env, io, False)


def check_tasks(core: GridCore) -> None:
    """Each task exactly once; ``blocked`` counts exactly the queued tasks no working AGV can reach."""
    layout = core.layout
    for e in range(core.n_envs):
        acc = core.task_accounting(e)
        assert acc["created"] == acc["queued"] + acc["in_progress"] + acc["done"], acc
        on_duty = np.isin(core.phase[e], (LEG1, LEG2))
        ids = core.queue.task_id[e, core.queue.valid[e]].tolist() + core.task["task_id"][e, on_duty].tolist()
        assert len(ids) == len(set(ids)) == acc["created"] - acc["done"], ids
        assert min(ids, default=0) >= 0 and max(ids, default=0) < acc["created"]
        failed_cells = core.pos[e, core.failed[e]].tolist()
        working = np.flatnonzero(~core.failed[e])
        seen = [reach(layout, int(core.pos[e, i]), failed_cells) for i in working]
        blocked = 0
        for s in np.flatnonzero(core.queue.valid[e]):
            picks = layout.pick_cells[core.queue.shelf[e, s]]
            picks = picks[picks >= 0]
            blocked += not any(sn[picks].any() for sn in seen)
        assert acc["blocked"] == blocked, (acc, failed_cells)


def check_nothing_stranded(core: GridCore) -> None:
    """After a step no released task waits while an idle AGV that is not failed can reach its shelf."""
    layout = core.layout
    for e in range(core.n_envs):
        released = np.flatnonzero(core.queue.valid[e] & (core.queue.release[e] <= core.t[e]))
        idle = np.flatnonzero((core.phase[e] == IDLE) & ~core.failed[e])
        if not (len(released) and len(idle)):
            continue
        failed_cells = core.pos[e, core.failed[e]].tolist()
        for i in idle:
            seen = reach(layout, int(core.pos[e, i]), failed_cells)
            for s in released:
                picks = layout.pick_cells[core.queue.shelf[e, s]]
                assert not seen[picks[picks >= 0]].any(), (
                    f"env {e}: task {core.queue.task_id[e, s]} waits while AGV {i} (done={core.done[e, i]}) "
                    "could take it"
                )


def check_cells(core: GridCore, dwell: np.ndarray) -> None:
    """No shared cells; targets are legal; the world keeps nobody on an open I/O cell."""
    layout = core.layout
    is_io = np.zeros(layout.n_cells, dtype=bool)
    is_io[layout.io_cells] = True
    io_index = np.full(layout.n_cells, -1)
    io_index[layout.io_cells] = np.arange(len(layout.io_cells))
    for e in range(core.n_envs):
        assert len(np.unique(core.pos[e])) == core.n_agvs, core.pos[e]
        assert layout.passable[core.pos[e]].all() and layout.passable[core.target[e]].all()
        live = ~core.failed[e]
        if not core.failed[e].any():  # with failures every free parking cell may be out of reach
            parking = (core.phase[e] == PARK) | core.io_wait[e]
            assert not is_io[core.target[e, parking]].any(), ("told to park on an I/O cell", state(core, e))
        heading = core.target_io[e] >= 0
        assert core.io_open[e, core.target_io[e, heading]].all(), "sent to a closed point"
        assert (layout.io_cells[core.target_io[e, heading]] == core.target[e, heading]).all()
        assert not is_io[core.pos[e, core.done[e]]].any(), "finished on an I/O cell"
        point = io_index[core.pos[e]]
        on_open = live & (point >= 0) & core.io_open[e, np.maximum(point, 0)]
        stays = on_open & (core.target[e] == core.pos[e])
        dwell[e] = np.where(stays, dwell[e] + 1, 0)
        if not core.failed[e].any():  # with failures a free parking cell may be out of reach
            assert (dwell[e] <= IO_DWELL).all(), ("kept on an open I/O cell", state(core, e))


def state(core: GridCore, e: int) -> dict:
    """What an assertion message shows of env ``e``."""
    cells = lambda a: [rc(core, c) for c in a]  # noqa: E731
    return {
        "t": int(core.t[e]),
        "pos": cells(core.pos[e]),
        "target": cells(core.target[e]),
        "phase": core.phase[e].tolist(),
        "io_wait": core.io_wait[e].astype(int).tolist(),
        "failed": core.failed[e].astype(int).tolist(),
        "done": core.done[e].astype(int).tolist(),
        "io_open": core.io_open[e].astype(int).tolist(),
    }


def run_storm(core: GridCore, world: dict, rng: np.random.Generator) -> None:
    _, mask = core.reset(seed=world["seed"])
    planner = ShortestPath(core) if world["policy"] == "shortest-path" else None
    dwell = np.zeros(core.pos.shape, dtype=np.int64)
    for _ in range(world["steps"]):
        for _ in range(rng.poisson(world["rate"])):
            random_event(core, rng)
            check_tasks(core)
        _, mask = core.observe()
        a = random_masked(rng, mask) if planner is None else planner(rng, mask, core.pos, core.target)
        res = core.step(a)
        dwell[res.final_envs] = 0
        check_tasks(core)
        check_nothing_stranded(core)
        check_cells(core, dwell)
        mask = res.mask


@pytest.mark.slow
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(storms())
def test_event_storms_in_the_grid_world(world):
    core = GridCore(world["layout"], world["config"], n_envs=world["n_envs"], autoreset=True)
    run_storm(core, world, np.random.default_rng(world["seed"]))


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n_agvs=st.integers(2, 4), lifelong=st.booleans())
def test_event_storms_in_the_physics_world(seed, n_agvs, lifelong):
    from agvsim.physics.world import PhysicsCore

    world = {"seed": seed, "steps": 6, "policy": "shortest-path", "rate": 1.0}
    core = PhysicsCore(Layout.preset("small"), GridConfig(n_agvs=n_agvs, max_steps=40, lifelong=lifelong))
    run_storm(core, world, np.random.default_rng(seed))
    np.testing.assert_array_equal(core.driver.cells(), core.pos[0])  # the poses agree with the grid state


def test_pettingzoo_agents_rejoin_when_an_inserted_task_wakes_them():
    """A finished agent leaves ``agents``; a task inserted later brings it back, and it delivers."""
    from agvsim.grid import parallel_env
    from agvsim.layout import Layout
    from agvsim.policies import ShortestPath

    env = parallel_env(layout="small", n_agvs=2, max_steps=200)
    obs, _ = env.reset(seed=3)
    planner = ShortestPath(Layout.preset("small"), explore=0.0)
    rng = np.random.default_rng(0)
    core = env.unwrapped.core if hasattr(env, "unwrapped") else env.core
    inserted = False
    for _ in range(199):
        mask = np.stack([core.observe()[1][0]])
        moves = planner(rng, mask, core.pos, core.target)[0]
        _, _, term, _, _ = env.step({a: int(moves[env._index[a]]) for a in env.agents})
        if not inserted and len(env.agents) == 1:
            gone = next(a for a in env.possible_agents if a not in env.agents)
            env.insert_task(shelf=0)
            inserted = True
            assert gone in env.agents  # woken: it may take the task, so it must act again
        if not env.agents:
            break
    assert inserted
    assert env.task_accounting()["done"] == 3
