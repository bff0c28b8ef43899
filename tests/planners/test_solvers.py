"""The one-shot solver registry and ``agvsim plan``: every solver behind one signature, each plan
checked by the independent plan checker, and the command's output and one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agvsim.cli import main
from agvsim.layout import Layout, load_movingai
from agvsim.planners import (
    SOLVERS,
    PlanError,
    cbs,
    fits,
    lower_bound,
    pbs,
    pibt_solve,
    prioritised_plan,
    random_instance,
    solver,
    validate_plan,
)

MAP = "type octile\nheight 5\nwidth 7\nmap\n.......\n.@@.@@.\n.......\n.@@.@@.\n.......\n"
AGENTS = [((0, 0), (6, 4)), ((6, 0), (0, 4)), ((3, 0), (3, 4)), ((0, 2), (6, 2))]
"""(start, goal) as (x, y) of each agent of the test's .scen file."""


@pytest.fixture
def instance(tmp_path):
    """A small MovingAI map with a .scen file of four crossing agents: ``(map, scen)`` paths."""
    map_path, scen_path = tmp_path / "tiny.map", tmp_path / "tiny.scen"
    map_path.write_text(MAP)
    lines = ["version 1"]
    for (sx, sy), (gx, gy) in AGENTS:
        lines.append("\t".join(map(str, (0, "tiny.map", 7, 5, sx, sy, gx, gy, 6.0))))
    scen_path.write_text("\n".join(lines) + "\n")
    return map_path, scen_path


def test_the_registry_holds_every_solver_behind_one_signature():
    assert list(SOLVERS) == ["prioritised", "pbs", "pibt", "lacam", "lns", "cbs"]
    assert all(name == entry.name and entry.summary for name, entry in SOLVERS.items())
    with pytest.raises(PlanError, match="unknown solver 'astar': expected one of prioritised, pbs"):
        solver("astar")
    assert fits("cbs", 10) and not fits("cbs", 11) and fits("pibt", 500) and fits("shortest-path", 500)


@pytest.mark.parametrize("name", list(SOLVERS))
def test_every_solver_returns_a_valid_plan_on_a_small_instance(name):
    lay = Layout.preset("small")
    starts, goals = random_instance(lay, 4, np.random.default_rng(1))
    result = SOLVERS[name].solve(lay, starts, goals, time_limit=2.0, seed=0)
    assert result.solved, result.reason
    check = validate_plan(lay, starts, result.paths, goals=goals)
    assert check.ok, check.summary()
    assert check.sum_of_costs == result.sum_of_costs >= lower_bound(lay, starts, goals)


def test_the_registry_gives_the_plans_of_the_solvers_own_functions():
    lay = Layout.preset("paper")
    starts, goals = random_instance(lay, 8, np.random.default_rng(4))
    own = {
        "prioritised": prioritised_plan(lay, starts, goals, time_limit=5.0, rng=np.random.default_rng(3)),
        "pbs": pbs(lay, starts, goals, time_limit=5.0),
        "pibt": pibt_solve(lay, starts, goals, time_limit=5.0, rng=3),
        "cbs": cbs(lay, starts, goals, time_limit=5.0),
    }
    for name, result in own.items():
        assert result.solved, (name, result.reason)
        assert SOLVERS[name].solve(lay, starts, goals, time_limit=5.0, seed=3).paths == result.paths, name


def test_plan_prints_json_and_writes_one_line_per_agent(capsys, instance, tmp_path):
    map_path, scen_path = instance
    out = tmp_path / "plans" / "lacam.txt"
    argv = ["plan", "--solver", "lacam", "--layout", str(map_path), "--scen", str(scen_path)]
    assert main([*argv, "--wall-seconds", "5", "--seed", "2", "--json", "--out", str(out)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["solver"] == "lacam" and data["agents"] == 4 and data["seed"] == 2
    assert data["solved"] is True and data["valid"] is True and data["reason"] == ""
    assert data["sum_of_costs"] >= data["lower_bound"] > 0 and data["makespan"] >= 6
    assert data["seconds"] > 0 and data["out"] == str(out) and "nodes" in data["stats"]
    lines = out.read_text().splitlines()
    assert len(lines) == len(AGENTS)
    layout = load_movingai(map_path)
    paths = []
    for line, (start, goal) in zip(lines, AGENTS, strict=True):
        steps = [tuple(int(v) for v in pair.split(",")) for pair in line.split()]
        assert steps[0] == start and steps[-1] == goal
        paths.append([y * layout.width + x for x, y in steps])
    assert sum(len(p) - 1 for p in paths) == data["sum_of_costs"]
    starts = [p[0] for p in paths]
    assert validate_plan(layout, starts, paths, goals=[[p[-1]] for p in paths]).ok


def test_plan_takes_the_first_agents_and_prints_a_table(capsys, instance):
    map_path, scen_path = instance
    argv = ["plan", "--solver", "cbs", "--layout", str(map_path), "--scen", str(scen_path), "--agents", "2"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    for word in ("solved", "sum_of_costs", "lower_bound", "makespan", "seconds", "True"):
        assert word in text, word


def test_plan_help_lists_every_solver(capsys):
    assert main(["plan", "--help"]) == 0
    text = capsys.readouterr().out
    assert all(name in text for name in SOLVERS) and "--wall-seconds" in text and "--out" in text


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        (["--solver", "astar"], "unknown solver 'astar'"),
        (["--scen", "missing.scen"], "missing.scen: scenario file not found"),
        (["--agents", "5"], "asked for 5 agents but the file has 4"),
        (["--agents", "0"], "--agents must be > 0"),
        (["--wall-seconds", "0"], "--wall-seconds must be > 0"),
        (["--wall-seconds", "-1"], "--wall-seconds must be > 0"),
        (["--seed", "-1"], "--seed must be >= 0"),
        (["--layout", "nowhere.map"], "nowhere.map"),
    ],
)
def test_plan_refuses_bad_input_in_one_line(capsys, instance, tmp_path, extra, says):
    map_path, scen_path = instance
    flags = {"--solver": "pibt", "--layout": str(map_path), "--scen": str(scen_path)}
    for flag, value in zip(extra[::2], extra[1::2], strict=True):
        flags[flag] = str(tmp_path / value) if value.endswith((".scen", ".map")) else value
    argv = ["plan", *(item for pair in flags.items() for item in pair)]
    out = tmp_path / "never.txt"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("agvsim: error: ") and says in err[0], err
    assert not out.exists()
