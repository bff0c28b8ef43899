"""Planner actors in the worlds: legal, conflict-free moves, tasks flowing through events, the best
known score, and the ``compare`` / ``bench plan`` / ``best`` commands on tiny settings.

Without events a planner's moves must never be refused by the world: PIBT steps and prioritised
or CBS plans are conflict-free, so the world's traffic rule has nothing to refuse (we assert zero
refused moves, and an independent validator checks every recorded trajectory).
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from agvsim.actors import actor_names, make_actor
from agvsim.cli import main
from agvsim.episode import Hook, make_world, run_episodes
from agvsim.execution import PLANNER_ACTORS, BlockedGraph, queue_goals
from agvsim.grid import GridConfig
from agvsim.layout import UNREACHABLE, Layout
from agvsim.planners import plan_graph, validate_plan
from agvsim.planners.best import best_known_score

PLANNERS = tuple(PLANNER_ACTORS)


def play(name, layout, config, episodes=4, seed=0, hooks=(), trace=False):
    actor = make_actor(name, layout, config)
    world = make_world("grid", layout, config, episodes)
    return actor, world, run_episodes(world, actor, episodes, seed=seed, hooks=hooks, trace=trace)


def test_planners_are_registered_actors():
    assert set(PLANNERS) == {"pibt", "prioritised", "cbs", "lacam"} and set(PLANNERS) <= set(actor_names())


@pytest.mark.slow
@pytest.mark.parametrize("name", PLANNERS)
@pytest.mark.parametrize(("layout", "n_agvs"), [("small", 4), ("paper", 10)])
def test_planner_moves_are_never_refused_and_pass_the_validator(name, layout, n_agvs):
    lay = Layout.preset(layout)
    actor, _, out = play(name, lay, GridConfig(n_agvs=n_agvs, max_steps=80), seed=3, trace=True)
    for m, tr in zip(out.metrics, out.traces, strict=True):
        assert m["conflicts"] == 0 and m["obstacle_hits"] == 0, m
        assert m["tasks_done"] >= 1
        paths = tr.cells.T.tolist()  # [N, T + 1]: each AGV's cell over time
        check = validate_plan(lay, tr.cells[0].tolist(), paths)
        assert check.ok, check.summary()
    assert actor.stats.off_plan == 0 and actor.stats.steps > 0
    assert actor.stats.seconds > 0 and np.isfinite(actor.stats.ms_per_step)


@pytest.mark.slow
@pytest.mark.parametrize("name", PLANNERS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_planners_finish_at_least_as_many_tasks_as_shortest_path(name, seed):
    lay = Layout.preset("paper")
    config = GridConfig(n_agvs=10)  # the paper's 50-step episodes
    done = {
        a: sum(m["tasks_done"] for m in play(a, lay, config, seed=seed)[2].metrics)
        for a in (name, "shortest-path")
    }
    assert done[name] >= done["shortest-path"] and done[name] >= 0.8 * 40, done


class Events(Hook):
    """At step 15: AGV 0 breaks down and output point 0 closes; at step 20 a task is inserted."""

    def on_reset(self, world, episodes):
        self.before = None

    def on_step(self, world, actions, result, running):
        if world.t[0] == 15:
            world.fail_agv(0, 0)
            world.set_io(0, 0, False)
            self.before = float(world.counters["tasks_done"][0].sum())
        if world.t[0] == 20 and not world.config.lifelong:
            world.insert_task(0, shelf=7)


@pytest.mark.slow
@pytest.mark.parametrize("name", PLANNERS)
def test_replanning_on_events_keeps_tasks_flowing(name):
    lay = Layout.preset("paper")
    events = Events()
    config = GridConfig(n_agvs=8, max_steps=300, lifelong=True)
    actor, world, out = play(name, lay, config, episodes=1, seed=2, hooks=[events])
    after = out.metrics[0]["tasks_done"] - events.before
    assert after >= 40, after  # 50 to 55 delivered after the events (65 to 68 in all without them)
    assert world.failed[0, 0] and not world.io_open[0, 0]
    assert actor.stats.replans > 0 or name == "pibt"
    # Episode mode: the inserted task is delivered too, by the working AGVs.
    config = GridConfig(n_agvs=8, max_steps=300)
    _, world, out = play(name, lay, config, episodes=1, seed=2, hooks=[Events()])
    assert world.queue.created[0] == 9
    assert out.metrics[0]["tasks_done"] == world.queue.created[0] - world.task_accounting(0)["blocked"]


def test_prioritised_actor_replans_a_lifelong_fleet_without_conflicts():
    """The one lifelong replanner: windowed plans, replanned when due and on every new leg."""
    lay = Layout.preset("paper")
    config = GridConfig(n_agvs=20, max_steps=60, lifelong=True)
    actor, _, out = play("prioritised", lay, config, episodes=1, seed=11, trace=True)
    m, tr = out.metrics[0], out.traces[0]
    assert m["conflicts"] == 0 and m["obstacle_hits"] == 0 and m["tasks_done"] >= 5, m
    check = validate_plan(lay, tr.cells[0].tolist(), tr.cells.T.tolist())
    assert check.ok, check.summary()
    assert actor.stats.off_plan == 0 and actor.stats.replans >= 60 // actor.replan_every


def test_blocked_graph_routes_around_frozen_cells():
    lay = Layout.preset("small")
    base = plan_graph(lay)
    aisle = lay.cell(3, 4)  # the middle of the cross aisle
    graph = BlockedGraph(base, [aisle])
    assert graph.succ[aisle] == (aisle,)
    assert all(aisle not in graph.succ[c] for c in range(lay.n_cells) if c != aisle)
    west, east = lay.cell(3, 3), lay.cell(3, 5)
    assert base.dist(east)[west] == 2 and UNREACHABLE > graph.dist(east)[west] > 2  # around the shelves


def test_queue_goals_make_shared_goals_distinct():
    lay = Layout.preset("small")
    graph = plan_graph(lay)
    out = lay.cell(0, 0)  # an output point
    cells = [lay.cell(3, 0), lay.cell(0, 4), lay.cell(6, 8), lay.cell(3, 4)]
    goals = [out, out, out, lay.cell(3, 4)]  # the last one is idle on its cell
    queued = queue_goals(graph, cells, goals)
    field = graph.dist(out)
    assert queued[0] == out and queued[3] == cells[3]  # nearest keeps it; idle stays
    assert [field[q] for q in queued[1:3]] == [1, 2] and len(set(queued)) == 4
    on_the_way = zip(queued[1:3], cells[1:3], strict=True)
    assert all(graph.dist(q)[c] + field[q] == field[c] for q, c in on_the_way)


@pytest.mark.slow
def test_best_known_score_is_at_least_shortest_paths():
    lay = Layout.preset("paper")
    config = GridConfig(n_agvs=5)
    score, by_actor = best_known_score(lay, config, world_seed=4, time_limit=1.0)
    sp = make_actor("shortest-path", lay, config)
    baseline = run_episodes(make_world("grid", lay, config, 1), sp, 1, seed=0, task_seed=4).metrics[0]
    assert set(by_actor) == {"shortest-path", "pibt", "prioritised", "cbs"}
    assert score == max(by_actor.values()) >= by_actor["shortest-path"] >= baseline["reward"]


def test_best_command_prints_json(capsys):
    argv = ["best", "--layout", "small", "--n-agvs", "3", "--world-seed", "1", "--wall-seconds", "0.5"]
    assert main([*argv, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["score"] == max(data["by_actor"].values()) and data["actor"] in data["by_actor"]
    assert main(["best", "--wall-seconds", "0"]) == 2


@pytest.mark.slow
def test_compare_on_tiny_settings_writes_its_files(capsys, tmp_path):
    out = tmp_path / "compare"
    argv = ["compare", "--layout", "small", "--n-agvs", "3", "--policy", "shortest-path", "pibt", "cbs"]
    argv += ["--episodes", "2", "--max-steps", "40", "--lifelong-steps", "60", "--sweep-n-agvs", "2", "4"]
    argv += ["--sweep-steps", "30", "--out", str(out), "--quiet", "--json"]
    assert main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    names = ("results.csv", "sweep.csv", "results.md", "fleet_size.png", "cases.png")
    assert sorted(data["files"]) == sorted(str(out / name) for name in names)
    for name in ("fleet_size.png", "cases.png"):  # real images: PNG signature, a non-empty IHDR size
        head = (out / name).read_bytes()[:24]
        assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR", name
        assert int.from_bytes(head[16:20], "big") > 100 and int.from_bytes(head[20:24], "big") > 100, name
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert [r["actor"] for r in rows] == ["shortest-path", "pibt", "cbs"]
    assert {"throughput", "soc_ratio", "plan_ms", "makespan", "success"} <= set(rows[0])
    assert all(float(r["soc_ratio"]) >= 1.0 for r in rows)  # never below the lower bound
    sweep = list(csv.DictReader((out / "sweep.csv").open()))
    assert [(r["n_agvs"], r["actor"]) for r in sweep] == [
        (n, a) for n in "24" for a in ("shortest-path", "pibt")
    ]
    md = (out / "results.md").read_text()
    assert md.startswith("# Learned routing against classical planners\n")
    assert (
        "## small: episode mode" in md
        and "## small: lifelong" in md
        and "throughput (tasks/1000 steps)" in md
    )
    assert "![fleet size](fleet_size.png)" in md and "![cases](cases.png)" in md
    table_rows = [line.split(" | ") for line in md.splitlines() if line.startswith("| 3 | ")]
    assert [r[1] for r in table_rows] == ["shortest-path", "pibt", "cbs"] * 2  # episode, then lifelong
    for r, case in zip(table_rows[:3], rows, strict=True):  # the episode table shows the CSV's numbers
        assert float(r[3]) == float(case["tasks_done"]) and float(r[2]) == float(case["success"])
    sweep_rows = [
        line.split(" | ")[:2]
        for line in md.split("## Throughput")[1].splitlines()
        if line.startswith(("| 2 | ", "| 4 | "))
    ]
    assert sweep_rows == [["| " + n, a] for n, a in [(r["n_agvs"], r["actor"]) for r in sweep]]
    assert len(data["cases"]) == 3 and data["cases"][1]["throughput"] > 0
    assert [c["actor"] for c in data["cases"]] == [r["actor"] for r in rows]


@pytest.mark.slow
def test_compare_runs_a_checkpoint_beside_the_planners(capsys, tmp_path):
    config = tmp_path / "tiny.toml"
    config.write_text(
        'name = "tiny"\nlayout = "small"\nn_envs = 2\nepisodes = 2\n[grid]\nn_agvs = 2\nmax_steps = 10\n'
    )
    assert main(["train", "--config", str(config), "--runs-dir", str(tmp_path), "--quiet", "--json"]) == 0
    out = tmp_path / "compare"
    argv = ["compare", "--layout", "paper", "--n-agvs", "3", "--policy", "pibt", "--episodes", "1"]
    argv += ["--checkpoint", str(tmp_path / "tiny" / "checkpoint.pt"), "--max-steps", "20"]
    argv += ["--lifelong-steps", "20", "--sweep-n-agvs", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    rows = list(csv.DictReader((out / "results.csv").open()))
    # The checkpoint runs on its own layout and fleet (small, 2 AGVs), where the planners run too.
    assert [(r["layout"], r["n_agvs"], r["actor"]) for r in rows] == [
        ("paper", "3", "pibt"),
        ("small", "2", "pibt"),
        ("small", "2", "tiny (lstm)"),
    ]
    assert float(rows[2]["plan_ms"]) > 0 and rows[2]["throughput"] != ""


@pytest.mark.slow
def test_bench_plan_prints_json(capsys):
    assert main(["bench", "plan", "--wall-seconds", "0.01", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["bench"] == "plan"
    cases = {r["case"]: r for r in data["results"]}
    assert set(cases) == {
        "pibt step",
        "prioritised plan",
        "pibt actor",
        "prioritised actor",
        "local observation",
        "local policy step",
        "shield step",
    }
    assert cases["local policy step"]["n_agents"] == cases["pibt step"]["n_agents"]  # side by side
    assert cases["shield step"]["n_agents"] == cases["pibt step"]["n_agents"]
    assert cases["pibt step"]["n_agents"] == 200 and all(r["ms_mean"] > 0 for r in data["results"])


def test_rollout_and_render_take_planner_names(capsys, tmp_path, grid_render_argv):
    argv = ["rollout", "--layout", "small", "--n-agvs", "3", "--policy", "prioritised", "--json"]
    assert main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["policy"] == "prioritised" and data["mean"]["conflicts"] == 0
    argv = grid_render_argv
    argv += ["--policy", "pibt", "--steps", "3", "--out", str(tmp_path / "p.mp4"), "--quiet", "--json"]
    assert main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["frames"] == 4 and data["metrics"]["conflicts"] == 0
