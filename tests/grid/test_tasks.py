"""Tests of task generation, shelf popularity and order-log loading (agvsim.tasks)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from agvsim.layout import Layout
from agvsim.tasks import (
    INBOUND,
    OUTBOUND,
    TaskBatch,
    TaskConfig,
    TaskError,
    abc_class,
    concat,
    generate_tasks,
    load_task_csv,
    shelf_popularity,
    shelf_rank,
)

STREAMS = ("uniform", "zipf", "abc")


@pytest.fixture(scope="module")
def paper() -> Layout:
    return Layout.preset("paper")


@pytest.fixture(scope="module")
def depot() -> Layout:
    return Layout.preset("depot")


def _nearest_output_dist(layout: Layout) -> np.ndarray:
    """Brute force: for each shelf, min over output points of the BFS distance field."""
    fields = [layout.distance(int(c)).reshape(-1) for c in layout.io_cells[layout.io_is_output]]
    return np.array([min(int(f[layout.pick_cell[s]]) for f in fields) for s in range(layout.n_shelves)])


# ---------------------------------------------------------------------- popularity
@pytest.mark.parametrize("preset", ["paper", "small", "depot"])
@pytest.mark.parametrize("stream", STREAMS)
def test_popularity_is_a_distribution(preset, stream):
    layout = Layout.preset(preset)
    p = shelf_popularity(layout, TaskConfig(stream=stream))
    assert p.shape == (layout.n_shelves,)
    assert np.all(p > 0)
    assert p.sum() == pytest.approx(1.0, abs=1e-12)


def test_uniform_is_flat(paper):
    p = shelf_popularity(paper, TaskConfig())
    np.testing.assert_allclose(p, 1 / paper.n_shelves)


@pytest.mark.parametrize("stream", ["zipf", "abc"])
def test_skewed_streams_fall_with_rank_and_favour_shelves_near_outputs(paper, stream):
    rank = shelf_rank(paper)
    p = shelf_popularity(paper, TaskConfig(stream=stream))[rank]
    assert np.all(np.diff(p) <= 1e-15)
    assert p[0] > p[-1]
    dist = _nearest_output_dist(paper)
    assert dist[rank[0]] == dist.min() == 1
    assert np.all(np.diff(dist[rank]) >= 0)  # ranking is by distance to the nearest output


def test_rank_is_deterministic_with_ties_by_shelf_id(paper):
    rank = shelf_rank(paper)
    dist = _nearest_output_dist(paper)
    np.testing.assert_array_equal(rank, np.lexsort((np.arange(paper.n_shelves), dist)))
    assert sorted(rank.tolist()) == list(range(paper.n_shelves))


def test_zipf_follows_power_law(paper):
    cfg = TaskConfig(stream="zipf", zipf_exponent=1.5)
    p = shelf_popularity(paper, cfg)[shelf_rank(paper)]
    k = np.arange(1, paper.n_shelves + 1)
    np.testing.assert_allclose(p / p[0], 1 / k**1.5)


def test_abc_demand_shares_per_class_are_exact(paper):
    cfg = TaskConfig(stream="abc")
    p = shelf_popularity(paper, cfg)
    cls = abc_class(paper, cfg)
    assert np.bincount(cls).tolist() == [36, 54, 90]  # 20 / 30 / 50 % of 180
    np.testing.assert_allclose(np.bincount(cls, weights=p), cfg.abc_demand_shares, atol=1e-12)
    for c in range(3):  # even within a class
        assert np.ptp(p[cls == c]) < 1e-15
    # class A holds the shelves nearest the outputs
    dist = _nearest_output_dist(paper)
    assert dist[cls == 0].max() <= dist[cls == 1].min()


# ---------------------------------------------------------------------- generation
def test_generation_is_deterministic_per_seed(depot):
    cfg = TaskConfig(stream="zipf", n_tasks=50, inbound_fraction=0.3)
    a = generate_tasks(depot, cfg, n_agvs=4, n_envs=8, rng=np.random.default_rng(7))
    b = generate_tasks(depot, cfg, n_agvs=4, n_envs=8, rng=np.random.default_rng(7))
    c = generate_tasks(depot, cfg, n_agvs=4, n_envs=8, rng=np.random.default_rng(8))
    for field in dataclasses.fields(TaskBatch):
        np.testing.assert_array_equal(getattr(a, field.name), getattr(b, field.name))
    assert not np.array_equal(a.shelf, c.shelf)
    assert (a.n_envs, a.capacity) == (8, 50)
    assert a.kind.dtype == np.int8 and a.shelf.dtype == np.int64 and a.valid.all()
    assert np.all(a.io == -1)
    assert a.shelf.min() >= 0 and a.shelf.max() < depot.n_shelves


def test_default_is_one_task_per_agv_all_at_step_zero(paper):
    batch = generate_tasks(paper, TaskConfig(), n_agvs=6, n_envs=3, rng=np.random.default_rng(0))
    assert (batch.n_envs, batch.capacity) == (3, 6)
    assert np.all(batch.release == 0) and np.all(batch.kind == OUTBOUND)


def test_abc_top_class_gets_its_demand_share(paper):
    cfg = TaskConfig(stream="abc", n_tasks=500)
    batch = generate_tasks(paper, cfg, n_agvs=1, n_envs=40, rng=np.random.default_rng(1))
    share_a = np.mean(abc_class(paper, cfg)[batch.shelf] == 0)
    assert share_a == pytest.approx(0.8, abs=0.02)


def test_release_times_follow_batches(paper):
    cfg = TaskConfig(n_tasks=10, batch_size=4, batch_interval=25)
    batch = generate_tasks(paper, cfg, n_agvs=2, n_envs=2, rng=np.random.default_rng(0))
    expected = [0, 0, 0, 0, 25, 25, 25, 25, 50, 50]
    assert batch.release.tolist() == [expected, expected]


def test_inbound_fraction_on_depot_gives_both_kinds(depot):
    cfg = TaskConfig(n_tasks=200, inbound_fraction=0.5)
    batch = generate_tasks(depot, cfg, n_agvs=4, n_envs=2, rng=np.random.default_rng(3))
    share = np.mean(batch.kind == INBOUND)
    assert 0.4 < share < 0.6
    first, second = batch.waypoints(depot)
    inbound = batch.kind == INBOUND
    # inbound starts at the (nearest, chosen later) input point and ends at the shelf
    assert np.all(first[inbound] == -1)
    np.testing.assert_array_equal(second[inbound], depot.pick_cell[batch.shelf[inbound]])
    np.testing.assert_array_equal(first[~inbound], depot.pick_cell[batch.shelf[~inbound]])
    assert np.all(second[~inbound] == -1)


def test_inbound_without_input_point_raises(paper):
    with pytest.raises(TaskError, match="inbound_fraction.*no input point"):
        generate_tasks(paper, TaskConfig(inbound_fraction=0.1), 4, 1, np.random.default_rng(0))


def test_waypoints_with_explicit_io(depot):
    batch = TaskBatch(
        kind=[[OUTBOUND, INBOUND, OUTBOUND]],
        shelf=[[5, 9, 0]],
        io=[[2, 0, -1]],
        release=[[0, 0, 0]],
        valid=[[True, True, False]],
    )
    first, second = batch.waypoints(depot)
    assert first.tolist() == [[depot.pick_cell[5], depot.io_cells[0], -1]]
    assert second.tolist() == [[depot.io_cells[2], depot.pick_cell[9], -1]]
    assert depot.io_points[0].role == "input" and depot.io_is_output[2]


def test_concat_pads_to_longest(paper):
    rng = np.random.default_rng(0)
    a = generate_tasks(paper, TaskConfig(n_tasks=3), 1, 2, rng)
    b = generate_tasks(paper, TaskConfig(n_tasks=5, batch_size=1), 1, 1, rng)
    out = concat([a, b])
    assert (out.n_envs, out.capacity) == (3, 5)
    assert out.valid.sum(axis=1).tolist() == [3, 3, 5]
    np.testing.assert_array_equal(out.shelf[:2, :3], a.shelf)
    np.testing.assert_array_equal(out.release[2], b.release[0])
    assert np.all(out.io[:2, 3:] == -1)
    with pytest.raises(TaskError):
        concat([])


# ---------------------------------------------------------------------- CSV
def _write(tmp_path, text: str, name: str = "orders.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_csv_by_shelf_id_sorted_by_release(tmp_path, depot):
    path = _write(
        tmp_path,
        "order_id,release,kind,shelf,io\n"
        "a,30,outbound,4,1\n"
        "b,0,inbound,7,0\n"
        "\n"
        "c,30,,2,\n"
        "d,10,Outbound,95,3\n",
    )
    batch = load_task_csv(path, depot)
    assert (batch.n_envs, batch.capacity) == (1, 4)
    assert batch.release.tolist() == [[0, 10, 30, 30]]
    assert batch.shelf.tolist() == [[7, 95, 4, 2]]  # stable: a before c
    assert batch.kind.tolist() == [[INBOUND, OUTBOUND, OUTBOUND, OUTBOUND]]
    assert batch.io.tolist() == [[0, 3, 1, -1]]
    assert batch.valid.all()


def test_csv_by_row_col(tmp_path, depot):
    shelf = 11
    r, c = divmod(int(depot.shelf_cells[shelf]), depot.width)
    path = _write(
        tmp_path, f"release,shelf_row,shelf_col,io_row,io_col,kind\n5,{r},{c},0,0,inbound\n0,{r},{c},,,\n"
    )
    batch = load_task_csv(path, depot)
    assert batch.shelf.tolist() == [[shelf, shelf]]
    assert batch.io.tolist() == [[-1, 0]]
    assert batch.kind.tolist() == [[OUTBOUND, INBOUND]]
    first, _ = batch.waypoints(depot)
    assert first[0, 1] == depot.io_cells[0]


def test_generate_tasks_tiles_the_csv(tmp_path, paper):
    path = _write(tmp_path, "release,shelf\n3,1\n0,2\n")
    batch = generate_tasks(paper, TaskConfig(csv=str(path)), 4, 3, np.random.default_rng(0))
    assert batch.shelf.tolist() == [[2, 1]] * 3
    assert batch.release.tolist() == [[0, 3]] * 3


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", r"line 1, column 'release': file is empty"),
        ("\n\n", r"line 1, column 'release': file is empty"),
        ("release,shelf\n", r"line 2, column 'release': no task rows"),
        ("shelf,kind\n1,outbound\n", r"line 1, column 'release': missing required column"),
        ("release,kind\n1,outbound\n", r"line 1, column 'shelf': missing required column"),
        ("release,shelf_row\n1,1\n", r"line 1, column 'shelf_col': missing column"),
        ("release,shelf,shelf_row,shelf_col\n1,1,1,1\n", r"line 1, column 'shelf': .*not both"),
        ("release,shelf,io,io_row\n1,1,1,0\n", r"line 1, column 'io': .*not both"),
        ("release,shelf\n0,1\n1.5,2\n", r"line 3, column 'release': expected an integer, got '1.5'"),
        ("release,shelf\n0,1\n\n-2,2\n", r"line 4, column 'release': must be >= 0"),
        ("release,shelf\n0,\n", r"line 2, column 'shelf': missing value"),
        ("release,shelf,kind\n0,1,pickup\n", r"line 2, column 'kind': unknown kind 'pickup'"),
        ("release,shelf\n0,1\n0,96\n", r"line 3, column 'shelf': shelf id 96 out of range 0..95"),
        ("release,shelf\n0,-1\n", r"line 2, column 'shelf': shelf id -1 out of range"),
        ("release,shelf\n0,x\n", r"line 2, column 'shelf': expected an integer"),
        ("release,shelf_row,shelf_col\n0,1,1\n", r"line 2, columns 'shelf_row', 'shelf_col': .*not a shelf"),
        ("release,shelf_row,shelf_col\n0,99,2\n", r"line 2, columns 'shelf_row', 'shelf_col': .*not a shelf"),
        ("release,shelf,io\n0,1,4\n", r"line 2, column 'io': I/O point 4 out of range"),
        ("release,shelf,io_row,io_col\n0,1,1,1\n", r"line 2, columns 'io_row', 'io_col': .*not an I/O point"),
        ("release,shelf,io\n0,1,0\n", r"line 2, column 'io': outbound task needs an output point"),
        ("release,shelf,kind,io\n0,1,inbound,2\n", r"line 2, column 'io': inbound task needs an input point"),
        (
            "release,shelf,kind,io_row,io_col\n0,1,inbound,0,18\n",
            r"line 2, columns 'io_row', 'io_col': inbound task needs an input point",
        ),
    ],
)
def test_csv_errors_name_file_line_and_column(tmp_path, depot, text, match):
    path = _write(tmp_path, text)
    with pytest.raises(TaskError, match=match) as info:
        load_task_csv(path, depot)
    assert str(path) in str(info.value)


def test_csv_inbound_on_layout_without_input(tmp_path, paper):
    path = _write(tmp_path, "release,shelf,kind\n0,1,outbound\n0,1,inbound\n")
    with pytest.raises(TaskError, match=r"line 3, column 'kind': inbound task.*no input point"):
        load_task_csv(path, paper)


def test_csv_missing_file(tmp_path, paper):
    with pytest.raises(TaskError, match="cannot read task file"):
        load_task_csv(tmp_path / "nope.csv", paper)


# ---------------------------------------------------------------------- config
@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"stream": "poisson"}, "stream"),
        ({"assignment": "greedy"}, "assignment"),
        ({"n_tasks": 0}, "n_tasks"),
        ({"n_tasks": 2.5}, "n_tasks"),
        ({"batch_size": 0}, "batch_size"),
        ({"batch_interval": -1}, "batch_interval"),
        ({"inbound_fraction": 1.5}, "inbound_fraction"),
        ({"inbound_fraction": -0.1}, "inbound_fraction"),
        ({"zipf_exponent": 0.0}, "zipf_exponent"),
        ({"abc_shelf_shares": (0.5, 0.5, 0.0)}, "abc_shelf_shares"),
        ({"abc_shelf_shares": (0.2, 0.3, 0.4)}, "abc_shelf_shares"),
        ({"abc_demand_shares": (0.9, 0.1)}, "abc_demand_shares"),
        ({"abc_demand_shares": (1.2, -0.1, -0.1)}, "abc_demand_shares"),
    ],
)
def test_validate_names_the_field(kwargs, field):
    cfg = TaskConfig(**kwargs)
    with pytest.raises(TaskError, match=rf"^field '{field}(\[\d\])?' = "):
        cfg.validate()


def test_default_config_is_valid(paper):
    """The defaults are the paper's single batch: one outbound task per AGV, all released at step
    0, on shelves of the layout; the extreme valid settings are accepted too."""
    assert TaskConfig().validate() is None
    batch = generate_tasks(paper, TaskConfig(), 5, 2, np.random.default_rng(0))
    assert (batch.n_envs, batch.capacity) == (2, 5) and batch.valid.all()
    assert (batch.kind == OUTBOUND).all() and (batch.release == 0).all() and (batch.io == -1).all()
    assert ((batch.shelf >= 0) & (batch.shelf < paper.n_shelves)).all()
    edge = TaskConfig(n_tasks=1, batch_size=1, batch_interval=0, inbound_fraction=1.0)
    assert edge.validate() is None
    depot = Layout.preset("depot")  # has an input point, so all-inbound tasks can be drawn
    batch = generate_tasks(depot, edge, 3, 1, np.random.default_rng(0))
    assert batch.capacity == 1 and (batch.kind == INBOUND).all() and (batch.release == 0).all()


def test_a_csv_release_past_the_episode_is_refused_naming_the_file_and_line(tmp_path, depot):
    from agvsim.grid import GridConfig, GridCore

    path = _write(tmp_path, "release,shelf\n0,1\n49,2\n50,3\n")
    config = GridConfig(n_agvs=2, max_steps=50, tasks=TaskConfig(csv=str(path)))
    with pytest.raises(
        TaskError, match=rf"^{path}: line 4, column 'release': 50 is past .*max_steps = 50"
    ) as err:
        GridCore(depot, config)
    assert "\n" not in str(err.value)
    GridCore(depot, dataclasses.replace(config, max_steps=51))  # 50 falls inside a longer episode
    assert load_task_csv(path, depot).release.tolist() == [[0, 49, 50]]  # no episode: no bound


def test_insert_task_with_an_enormous_release_is_one_task_error(paper):
    from agvsim.grid import GridConfig, GridCore

    core = GridCore(paper, GridConfig(n_agvs=2))
    core.reset(seed=0)
    with pytest.raises(
        TaskError, match=r"^insert_task: release 10+ is too large \(at most 9223372036854775807\)$"
    ):
        core.insert_task(0, shelf=0, release=10**30)
    core.insert_task(0, shelf=0, release=2**63 - 1)  # the largest step there is still fits
