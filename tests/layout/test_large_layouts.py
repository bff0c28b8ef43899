"""Warehouse-scale layouts: lazy distance fields, parking search, long paths, memory, quick views."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from agvsim.cli import main, world
from agvsim.grid import GridConfig, GridCore
from agvsim.grid.routing import EnvDistances
from agvsim.layout import UNREACHABLE, Layout, WarehouseConfig, fields
from agvsim.layout.fields import DistanceFields, bfs, nearest, neighbours
from agvsim.layout.mapf import mapf_warehouse, warehouse_map
from agvsim.moves import DIRECTIONS
from agvsim.policies import ShortestPath, random_masked
from agvsim.tasks import TaskConfig


def dense_bfs_to(next_cell: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """The old eager BFS (all targets, a dense frontier per level), with int64 distances, as the reference."""
    n_cells = next_cell.shape[0]
    dist = np.full((len(targets), n_cells), int(UNREACHABLE), dtype=np.int64)
    rows = np.arange(len(targets))
    dist[rows, targets] = 0
    frontier = np.zeros((len(targets), n_cells), dtype=bool)
    frontier[rows, targets] = True
    step = 0
    while frontier.any():
        step += 1
        reached = np.zeros_like(frontier)
        for dest in (next_cell[:, m] for m in DIRECTIONS):
            reached |= frontier[:, dest]
        frontier = reached & (dist == UNREACHABLE)
        dist[frontier] = step
    return dist


# ---------------------------------------------------------------------- lazy fields
@pytest.mark.parametrize("name", ["paper", "paper-oneway"])
def test_lazy_fields_equal_the_old_eager_bfs_for_every_target(name):
    layout = Layout.preset(name)
    free = layout.free_cells
    expected = dense_bfs_to(layout.next_cell, free)
    np.testing.assert_array_equal(layout.path_dist, expected)  # small: the eager table
    assert layout.fields.complete and layout.path_dist.dtype == np.int32
    # A lazy cache of 16 fields, asked in shuffled chunks: computes, evicts and recomputes.
    lazy = DistanceFields(layout.next_cell, free, eager=False, cache_bytes=16 * layout.n_cells * 4)
    order = np.random.default_rng(0).permutation(len(free))
    cells = np.arange(layout.n_cells)
    for chunk in np.array_split(order, 40):
        np.testing.assert_array_equal(lazy.lookup(chunk[:, None], cells[None, :]), expected[chunk])
        assert len(lazy) <= 16
    assert lazy.computed == len(free)
    wide = order[:40]  # one lookup wider than the cache still gets every field
    np.testing.assert_array_equal(lazy.lookup(wide[:, None], cells[None, :]), expected[wide])
    t = int(free[7])
    np.testing.assert_array_equal(layout.distance(t).reshape(-1), expected[layout.target_slot[t]])


def test_nearest_is_the_cheapest_candidate_with_its_tie_order():
    layout = Layout.preset("paper-oneway")
    rng = np.random.default_rng(3)
    forward = neighbours(layout.next_cell, reverse=False)
    to_every = dense_bfs_to(layout.next_cell, layout.free_cells)  # [slot, cell]
    for _ in range(30):
        source = int(rng.choice(layout.free_cells))
        extra = np.full(layout.n_cells, np.inf)
        cand = rng.choice(layout.free_cells, 25, replace=False)
        extra[cand] = rng.integers(0, 3, 25) * 4.0
        skip = np.zeros(layout.n_cells, dtype=bool)
        skip[cand[:5]] = True
        cell, cost = nearest(forward, source, extra, skip)
        ok = cand[5:]
        want = to_every[layout.target_slot[ok], source] + extra[ok]
        best = min(zip(want, extra[ok], ok, strict=True))
        assert (cost, cell) == (best[0], best[2])


def test_env_routes_search_and_look_up_around_failed_agvs():
    layout = Layout.from_rows(["O......", ".#S###.", "..#....", "......."])
    routes = EnvDistances(layout, n_envs=2)
    failed, source, goal = layout.cell(0, 4), layout.cell(0, 5), layout.cell(0, 1)
    routes.block(1, [failed])
    extra = np.full(layout.n_cells, np.inf)
    extra[goal] = 0.0
    around = layout.distances_without([failed], [goal])[0]
    assert routes.nearest(0, source, extra) == (goal, 4.0)  # straight along the top lane
    assert routes.nearest(1, source, extra) == (goal, float(around[source])) and around[source] > 4
    slot = layout.target_slot[goal]
    assert routes.lookup(np.array([0, 1]), slot, source).tolist() == [4, around[source]]
    routes.clear(np.array([False, True]))
    assert not routes.active and routes.nearest(1, source, extra) == (goal, 4.0)


def test_a_world_with_lazy_fields_matches_the_eager_one(monkeypatch):
    """Parking by search from the AGV, lazy fields and per-env fields around failures give the same episode."""
    tasks = TaskConfig(n_tasks=40, assignment="nearest")
    cfg = GridConfig(n_agvs=12, max_steps=200, progress="path", tasks=tasks)
    eager = GridCore(Layout.preset("paper"), cfg, n_envs=2)
    monkeypatch.setattr(fields, "EAGER_TABLE_BYTES", 0)
    lazy_layout = Layout.preset("paper")
    lazy = GridCore(lazy_layout, cfg, n_envs=2)
    assert not lazy_layout.fields.eager and lazy.park_cost is None and eager.park_cost is not None
    for core in (eager, lazy):
        core.reset(seed=5)
    policy = ShortestPath(eager)
    rng = np.random.default_rng(0)
    for step in range(120):
        if step == 30:
            for core in (eager, lazy):
                core.fail_agv(0, 3)
                core.fail_agv(1, 7)
        if step == 60:
            for core in (eager, lazy):
                core.set_io(1, 0, False)
        a = policy(rng, eager.observe()[1], eager.pos, eager.target)
        results = [core.step(a) for core in (eager, lazy)]
        for name in ("pos", "target", "phase", "io_wait"):
            np.testing.assert_array_equal(getattr(lazy, name), getattr(eager, name), err_msg=f"{name} {step}")
        np.testing.assert_array_equal(results[0].reward, results[1].reward)
    assert eager.counters["tasks_done"].sum() > 0
    assert len(lazy_layout.fields) < len(lazy_layout.free_cells)  # only the targets in use


# ---------------------------------------------------------------------- warehouse-scale maps
def test_the_63_x_161_benchmark_warehouse_resets_and_steps_with_100_agvs():
    text = warehouse_map()
    assert text.splitlines()[:4] == ["type octile", "height 63", "width 161", "map"]
    layout = mapf_warehouse()
    assert (layout.height, layout.width, len(layout.free_cells)) == (63, 161, 5699)
    core = GridCore(layout, GridConfig(n_agvs=100, max_steps=500))
    _, mask = core.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(30):
        mask = core.step(random_masked(rng, mask)).mask
    assert (core.phase > 0).all()  # 100 tasks, every AGV on one
    assert len(layout.fields) <= len(layout.io_cells)  # no all-pairs table: the I/O fields alone
    policy = ShortestPath(layout)
    before = layout.fields.lookup(layout.target_slot[core.target], core.pos)
    for _ in range(5):
        mask = core.step(policy(rng, mask, core.pos, core.target)).mask
    assert len(layout.fields) <= len(layout.io_cells) + 100  # plus one field per target in use
    moving = (core.phase > 0) & (layout.fields.lookup(layout.target_slot[core.target], core.pos) < before)
    assert moving.sum() > 50  # the greedy planner gets most AGVs closer


def test_paths_longer_than_int16_are_exact():
    """A serpentine corridor 33,108 moves long: int32 fields, the exact distance to every cell."""
    width, lanes = 300, 110
    rows = []
    for k in range(lanes):
        rows.append("." * width)
        if k < lanes - 1:  # a wall of shelves with a gap at alternating ends
            gap = width - 1 if k % 2 == 0 else 0
            rows.append("".join("." if c == gap else "S" for c in range(width)))
    rows[0] = "O" + rows[0][1:]
    layout = Layout.from_rows(rows)
    along = np.full(layout.n_cells, int(UNREACHABLE), dtype=np.int64)  # moves from the I/O point
    step = 0
    for k in range(lanes):
        cols = range(width) if k % 2 == 0 else range(width - 1, -1, -1)
        for c in cols:
            along[layout.cell(2 * k, c)] = step
            step += 1
        if k < lanes - 1:
            along[layout.cell(2 * k + 1, cols[-1])] = step
            step += 1
    field = layout.distance(layout.cell(0, 0))
    assert field.dtype == np.int32 and field.max(initial=0, where=field < UNREACHABLE) == 33108
    np.testing.assert_array_equal(field.reshape(-1), along)
    assert np.iinfo(np.int32).max == UNREACHABLE


MEMORY_SCRIPT = """
import json, resource
import numpy as np
from agvsim.cli import main, world
from agvsim.grid import GridConfig, GridCore
from agvsim.grid.routing import EnvDistances
from agvsim.layout import Layout, WarehouseConfig
from agvsim.policies import random_masked
layout = Layout.from_config(WarehouseConfig(group_rows=165, group_cols=45, group_width=10, border=3))
core = GridCore(layout, GridConfig(n_agvs=1000, max_steps=1000))
_, mask = core.reset(seed=0)
rng = np.random.default_rng(0)
for _ in range(5):
    mask = core.step(random_masked(rng, mask)).mask
size = [layout.height, layout.width]
print(json.dumps({"size": size, "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


@pytest.mark.slow
def test_a_500_x_500_world_with_1000_agvs_runs_in_bounded_memory():
    """The all-pairs table would be 94 GiB; reset and steps stay far below 2 GB (peak RSS)."""
    out = subprocess.run([sys.executable, "-c", MEMORY_SCRIPT], capture_output=True, text=True, check=True)
    data = json.loads(out.stdout)
    assert data["size"] == [500, 500]
    assert data["rss_mb"] < 2048


def test_layout_show_of_a_large_layout_computes_no_distance_field(monkeypatch, tmp_path, capsys):
    path = tmp_path / "big.toml"
    path.write_text("group_rows = 300\ngroup_cols = 90\ngroup_width = 10\nborder = 2\n")
    seen = []
    real = world.resolve_layout
    monkeypatch.setattr(world, "resolve_layout", lambda name: seen.append(real(name)) or seen[-1])
    assert main(["layout", "show", "--layout", str(path)]) in (0, None)
    (layout,) = seen
    assert len(capsys.readouterr().out.splitlines()) == layout.height == 903
    computed = {"fields", "parking_tier", "pick_cells", "target_slot"} & set(vars(layout))
    assert not computed  # only the move table and the connectivity check ran


def test_the_all_pairs_table_of_a_huge_layout_is_refused_not_allocated():
    layout = Layout.from_config(WarehouseConfig(group_rows=100, group_cols=30, group_width=10))
    with pytest.raises(ValueError, match="too large for the all-pairs path_dist table"):
        _ = layout.path_dist
    assert layout.distance(int(layout.io_cells[0])).shape == (layout.height, layout.width)


def test_batched_and_single_bfs_agree_on_a_large_map():
    layout = mapf_warehouse()
    table = neighbours(layout.next_cell, reverse=True)
    targets = layout.free_cells[[0, 1000, 3000, -1]]
    batch = bfs(table, targets)
    for row, t in zip(batch, targets, strict=True):
        np.testing.assert_array_equal(row, bfs(table, [t])[0])
    assert (batch[:, layout.free_cells] < UNREACHABLE).all()
