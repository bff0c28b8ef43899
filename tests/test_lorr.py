"""League of Robot Runners problems in and out: a problem written here is loaded, played with
pibt, written as LoRR's output JSON, and its paths replay to valid moves; bad problems fail in
one line naming the file and the field."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agvsim.cli import main
from agvsim.layout import resolve_layout
from agvsim.lorr import LorrError, load_lorr
from agvsim.lorr_out import PathError, check_paths, parse_path

MAP = """type octile
height 7
width 9
map
E.......S
.@@.@@.@.
.........
.@@.@@.T.
.........
.@@.@@.@.
S.......E
"""
CHECKPOINTS = Path(__file__).resolve().parents[1] / "assets" / "checkpoints"
DELAYS = {"seed": 3, "minDelay": 1, "maxDelay": 3, "eventModel": "poisson", "pDelay": 0.05}
DOCUMENTED = (
    "actionModel", "teamSize", "agentMaxCounter", "outputSegmentSize", "delayIntervals", "start",
    "numTaskFinished", "sumOfCost", "makespan", "actualPaths", "plannerPaths", "plannerTimes",
    "errors", "actualSchedule", "plannerSchedule", "events", "scheduleErrors", "tasks",
    "numPlannerErrors", "numScheduleErrors", "numEntryTimeouts",
)  # fmt: skip


def write_problem(tmp_path, agents="4\n9\n20\n38\n44\n", tasks="5\n0,8\n56,62,2\n26\n9,48\n62\n", **fields):
    (tmp_path / "maps").mkdir(exist_ok=True)
    (tmp_path / "maps" / "m.map").write_text(MAP)
    (tmp_path / "a.agents").write_text("# version for LoRR 2026\n" + agents)
    (tmp_path / "t.tasks").write_text("# version for LoRR 2026\n" + tasks)
    problem = {
        "mapFile": "maps/m.map", "agentFile": "a.agents", "teamSize": 4, "taskFile": "t.tasks",
        "numTasksReveal": 1.5, "version": "2026 LoRR", "agentCounter": 2, "agentSize": 1.0,
        "delayConfig": DELAYS,
    }  # fmt: skip
    problem.update(fields)
    path = tmp_path / "p.json"
    path.write_text(json.dumps(problem))
    return path


def play(capsys, path, out, *flags):
    assert (
        main(["lorr", "run", str(path), "--max-steps", "150", "--lorr-out", str(out), "--json", *flags]) == 0
    )
    return json.loads(capsys.readouterr().out), json.loads(out.read_text())


def test_load_maps_the_problem(tmp_path):
    problem = load_lorr(write_problem(tmp_path))
    lay = problem.layout
    assert (lay.height, lay.width) == (7, 9)
    assert {(p.row, p.col, p.role) for p in lay.io_points} == {
        (0, 0, "output"),
        (6, 8, "output"),
        (0, 8, "input"),
        (6, 0, "input"),
    }  # E -> output, S -> input; no corner points added
    assert not lay.passable[lay.cell(3, 7)] and not lay.passable[lay.cell(1, 1)]  # T and @
    assert problem.starts == (9, 20, 38, 44)
    assert problem.tasks[1] == (56, 62, 2)  # a multi-errand task, in order
    assert problem.reveal == 6 and problem.agent_counter == 2
    assert problem.delay.event_model == "poisson" and problem.delay.p_delay == 0.05
    assert resolve_layout(str(tmp_path / "p.json")) == lay  # --layout problem.json: its map


def test_run_writes_lorr_output_that_replays(tmp_path, capsys):
    path = write_problem(tmp_path)
    summary, out = play(capsys, path, tmp_path / "out.json")
    assert set(DOCUMENTED) <= set(out)
    assert out["actionModel"] == "MAPF_T" and out["teamSize"] == 4 and out["makespan"] == 150
    assert out["numTaskFinished"] == summary["tasks_finished"] > 0
    assert out["start"] == [[1, 0, "E"], [2, 2, "E"], [4, 2, "E"], [4, 8, "E"]]
    assert sum(map(len, out["delayIntervals"])) > 0  # pDelay 0.05 over 150 ticks
    for d in (b - a for robot in out["delayIntervals"] for a, b in robot):
        assert 1 <= d <= 3
    states = check_paths(load_lorr(path), out)  # valid moves, no shared cells, no swaps
    assert all(len(s) == 150 for s in states)
    lay = load_lorr(path).layout
    # Every event's errand is where its robot stands at that tick; a task's last errand finishes it.
    tasks = {t[0]: t[2] for t in out["tasks"]}
    for tick, robot, task, done in out["events"]:
        row, col = tasks[task][2 * (done - 1)], tasks[task][2 * done - 1]
        assert states[robot][tick - 1].cell == lay.cell(row, col)
    finished = [e for e in out["events"] if 2 * e[3] == len(tasks[e[2]])]
    assert len(finished) == out["numTaskFinished"]
    assert len(out["tasks"]) == 6 + out["numTaskFinished"]  # int(1.5 x 4) open, one more per finish
    assert out["sumOfCost"] == sum(a != "W" for p in out["actualPaths"] for s in parse_path(p) for a in s[5])
    again = play(capsys, path, tmp_path / "again.json")[1]
    assert again == out  # deterministic, bit for bit


def test_a_local_observation_checkpoint_plays_the_problem(tmp_path, capsys):
    """A checkpoint with no fleet-size or layout dimension runs the problem's own map and team,
    with and without the shield, and it is the checkpoint that moves the robots, not pibt."""
    path = write_problem(tmp_path)
    problem = load_lorr(path)
    flags = ["--checkpoint", str(CHECKPOINTS / "fleet-shielded-lstm.pt")]
    paths = {"pibt": play(capsys, path, tmp_path / "pibt.json")[1]["actualPaths"]}
    for name, extra in (("learned", []), ("shielded", ["--shield", "pibt"])):
        summary, out = play(capsys, path, tmp_path / f"{name}.json", *flags, *extra)
        assert summary["policy"].endswith("fleet-shielded-lstm.pt") and summary["team_size"] == 4
        assert out["numTaskFinished"] == summary["tasks_finished"] > 0
        assert all(len(s) == 150 for s in check_paths(problem, out))  # valid moves, no conflicts
        assert play(capsys, path, tmp_path / "again.json", *flags, *extra)[1] == out  # deterministic
        paths[name] = out["actualPaths"]
    assert len({json.dumps(p) for p in paths.values()}) == 3  # three different fleets


def test_checkpoints_the_problem_cannot_take_are_refused(tmp_path, capsys):
    path = write_problem(tmp_path)
    paper = str(CHECKPOINTS / "generalist-5agv-lstm.pt")
    for flags, needle in [
        (["--checkpoint", paper], "reads the paper observation, tied to layout 'paper' and 5 AGVs"),
        (["--checkpoint", paper, "--policy", "pibt"], "--policy and --checkpoint exclude each other"),
        (["--shield", "pibt"], "--shield"),
    ]:
        assert main(["lorr", "run", str(path), "--max-steps", "5", *flags]) == 2
        lines = capsys.readouterr().err.splitlines()
        assert len(lines) == 1 and needle in lines[0], lines


def test_segments_and_replay_refusals(tmp_path, capsys):
    path = write_problem(tmp_path, delayConfig={"pDelay": 0.0})
    out = play(capsys, path, tmp_path / "out.json")[1]
    assert out["delayIntervals"] == [[], [], [], []]
    text = out["actualPaths"][0]
    segments = parse_path(text)
    assert segments[0][:5] == (0, 1, 0, 0, 0) and len(segments[0][5]) == 150
    problem = load_lorr(path)
    bad = dict(out, actualPaths=["[(0,1,0,2,0):(F 2)]", *out["actualPaths"][1:]])  # west off the map
    with pytest.raises(PathError, match="robot 0"):
        check_paths(problem, {**bad, "start": [[1, 0, "W"], *out["start"][1:]]})
    with pytest.raises(PathError, match="expected"):
        parse_path("[(0,1,0,0,0):(F 2)] junk")


@pytest.mark.parametrize(
    "change, needle",
    [
        ({"mapFile": "maps/none.map"}, "field 'mapFile': "),
        ({"agentFile": "none.agents"}, "field 'agentFile': "),
        (
            {"delayConfig": dict(DELAYS, eventModel="weibull")},
            "field 'delayConfig.eventModel': unknown model",
        ),
        ({"teamSize": 9}, "field 'teamSize' is 9"),
        ({"numTasksReveal": 0}, "field 'numTasksReveal': must be > 0"),
    ],
)
def test_bad_problem_fields(tmp_path, capsys, change, needle):
    path = write_problem(tmp_path, **change)
    assert main(["lorr", "run", str(path), "--max-steps", "5"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"agvsim: error: {path}: ") and needle in lines[0], lines


def test_bad_problem_files(tmp_path, capsys):
    def refused(path) -> str:
        assert main(["lorr", "run", str(path)]) == 2
        lines = capsys.readouterr().err.splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"agvsim: error: {path}"), lines
        return lines[0]

    assert "problem file not found" in refused(tmp_path / "missing.json")
    path = write_problem(tmp_path)
    (tmp_path / "maps" / "m.map").write_text(MAP.replace("height 7", "height 8"))
    assert "field 'mapFile'" in refused(path) and "header says height 8" in refused(path)
    path = write_problem(tmp_path, agents="4\n9\n10\n38\n44\n")  # cell 10 = (row 1, col 1) is '@'
    assert (
        "field 'agentFile'" in (line := refused(path)) and "line 4: start 10" in line and "obstacle" in line
    )
    path = write_problem(tmp_path, tasks="2\n0,8\n5,63\n")  # 63 cells: 0..62
    line = refused(path)
    assert "field 'taskFile'" in line and "line 4: errand 63 is outside the 7x9 map" in line
    # --layout problem.json gives the same one-line errors.
    assert main(["layout", "show", "--layout", str(tmp_path / "none.json")]) == 2
    capsys.readouterr()


def test_two_robots_on_one_start_refused(tmp_path):
    with pytest.raises(LorrError, match="robots 0 and 1 both start"):
        load_lorr(write_problem(tmp_path, agents="4\n9\n9\n38\n44\n"))
