"""`agvsim evaluate`'s summary: throughput in lifelong mode (no episode succeeds there), titles kept whole."""

from __future__ import annotations

import json

from agvsim.actors import make_actor
from agvsim.cli import main
from agvsim.compare import measure_lifelong
from agvsim.grid import GridConfig
from agvsim.layout import Layout

ARGS = ("--policy", "pibt", "--layout", "small", "--n-agvs", "3", "--max-steps", "40", "--seed", "4")


def run(capsys, *argv) -> str:
    assert main(list(argv)) == 0
    return capsys.readouterr().out


def test_lifelong_table_prints_tasks_per_1000_steps_not_success(capsys):
    table = run(capsys, "evaluate", *ARGS, "--episodes", "2", "--lifelong")
    assert "throughput (tasks/1000 steps)" in table
    assert "success" not in table and "nan" not in table
    data = json.loads(run(capsys, "evaluate", *ARGS, "--episodes", "2", "--lifelong", "--json"))
    episodes = data["runs"]["pibt"]
    assert all(e["steps"] == 40 for e in episodes)
    for e in episodes:
        assert e["throughput"] == 1000.0 * e["tasks_done"] / 40
    assert data["pibt"]["throughput"] == sum(e["throughput"] for e in episodes) / 2
    assert data["pibt"]["throughput"] > 0
    assert "success" not in data["pibt"]


def test_the_figure_is_the_one_compare_reports(capsys):
    data = json.loads(run(capsys, "evaluate", *ARGS, "--episodes", "1", "--lifelong", "--json"))
    layout = Layout.preset("small")
    config = GridConfig(n_agvs=3, lifelong=True, max_steps=40)
    actor = make_actor("pibt", layout, config)
    measured = measure_lifelong(layout, config, actor, steps=40, seed=4, deadlock_window=250)
    assert data["pibt"]["throughput"] == measured["throughput"]


def test_episode_mode_still_reports_success(capsys):
    table = run(capsys, "evaluate", *ARGS, "--episodes", "2")
    assert "success" in table and "throughput" not in table


def test_a_long_title_wraps_between_words_not_inside_a_file_name(capsys):
    """In a pipe (80 columns) the title is wider than the table: it wraps, but the name stays whole."""
    name = "assets/checkpoints/generalist-5agv-lstm.pt"
    out = run(capsys, "evaluate", "--checkpoint", name, "--episodes", "1")
    assert any(name in line for line in out.splitlines())
    assert max(len(line) for line in out.splitlines()) <= 80
