"""Disruption scenarios: shipped files replay in the grid world and in physics, lose no task, and
bad files name the file, the line and the field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agvsim.actors import make_actor
from agvsim.episode import make_world, run_episodes
from agvsim.grid import GridConfig
from agvsim.layout import Layout
from agvsim.scenarios import ScenarioError, ScenarioHook, load, loads, recovery_steps

SHIPPED = sorted((Path(__file__).parent.parent / "training" / "scenarios").glob("*.toml"))
LAYOUT = Layout.preset("small")
CONFIG = GridConfig(n_agvs=3, max_steps=20, lifelong=True)


def replay(path, world: str, episodes: int = 1, config: GridConfig = CONFIG) -> ScenarioHook:
    hook = ScenarioHook(path)
    core = make_world(world, LAYOUT, config, episodes=episodes)
    run_episodes(core, make_actor("shortest-path", LAYOUT, config), episodes=episodes, hooks=[hook])
    return hook


def test_the_four_scenarios_ship():
    assert {p.stem for p in SHIPPED} >= {"agv-failure", "task-burst", "output-closure", "combined"}


@pytest.mark.slow
@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
@pytest.mark.parametrize("world", ["grid", "physics"])
def test_each_shipped_scenario_runs_every_event_and_loses_no_task(path, world):
    scenario = load(path).scenario
    hook = replay(path, world, episodes=2 if world == "grid" else 1)
    for report in hook.report():
        assert report["tasks_lost"] == 0
        assert len(report["applied"]) == len(scenario.events())  # all fall inside a 20-step episode
        assert report["tasks_created"] >= CONFIG.n_agvs + sum(e.count for e in scenario.insert_task)
        assert {r["step"] for r in report["recovery"]} == {s for s, *_ in scenario.events()}
        seconds = [r["recovery_s"] for r in report["recovery"] if r["recovery_steps"] is not None]
        assert all((s is None) == (world == "grid") for s in seconds)  # seconds only with a clock


def test_a_failed_agvs_task_is_reassigned_and_the_fleet_recovers():
    report = replay(SHIPPED[[p.stem for p in SHIPPED].index("agv-failure")], "grid").report()[0]
    assert report["tasks_returned"] == 1 and report["tasks_reassigned"] == 1
    (recovery,) = report["recovery"]  # one disruption: AGV 1 fails at step 6
    done = np.array(replay_done(report))
    assert recovery["step"] == 6 and recovery["events"] == ["fail_agv"]
    assert recovery["recovery_steps"] == recovery_steps(done, 6, load(AGV_FAILURE).scenario.window)
    assert 1 <= recovery["recovery_steps"] < CONFIG.max_steps - 6  # back within the episode


AGV_FAILURE = SHIPPED[[p.stem for p in SHIPPED].index("agv-failure")]


def replay_done(report) -> list[int]:
    """Deliveries so far after reset and after every step of the reported episode, played again."""
    hook = replay(AGV_FAILURE, "grid")
    return hook._done[0]


def test_closing_every_output_for_good_never_recovers_and_fails_the_rung():
    text = "window = 5\n" + "".join(f"[[set_io]]\nstep = 6\nio = {i}\nopen = false\n" for i in range(4))
    hook = ScenarioHook(loads(text, "closed.toml"))
    core = make_world("grid", LAYOUT, CONFIG)
    run_episodes(core, make_actor("shortest-path", LAYOUT, CONFIG), hooks=[hook])
    (recovery,) = hook.report()[0]["recovery"]
    assert recovery["recovery_steps"] is None


def test_failing_an_agv_twice_is_one_disruption():
    text = "[[fail_agv]]\nstep = 2\nagv = 1\n[[fail_agv]]\nstep = 5\nagv = 1\n"
    assert [(s, kind) for s, kind, *_ in loads(text, "twice.toml").scenario.events()] == [(2, "fail_agv")]
    hook = ScenarioHook(loads(text, "twice.toml"))
    run_episodes(
        make_world("grid", LAYOUT, CONFIG), make_actor("shortest-path", LAYOUT, CONFIG), hooks=[hook]
    )
    assert [r["step"] for r in hook.report()[0]["recovery"]] == [2]


def test_a_rung_that_completes_nothing_or_never_recovers_does_not_transfer():
    from agvsim.validate import Thresholds, verdict

    ok = {"contacts_agv": 0.0, "contacts_static": 0.0, "deadlocks": 0.0, "tasks_lost": 0.0}
    dead = {**ok, "completion": 0.0, "not_recovered": 1.0}
    assert verdict(dead, {"completion": 0.0, "not_recovered": 1.0}, Thresholds()) == (
        False,
        "fails: no task completed",
    )
    worse = {**ok, "completion": 80.0, "not_recovered": 1.0}
    transfers, why = verdict(worse, {"completion": 80.0, "not_recovered": 0.0}, Thresholds())
    assert not transfers and "1 disruptions never recovered from" in why


@pytest.mark.slow
def test_a_scenario_replayed_twice_gives_identical_bytes_in_both_worlds():
    combined = SHIPPED[[p.stem for p in SHIPPED].index("combined")]
    for world in ("grid", "physics"):
        assert replay(combined, world).to_json() == replay(combined, world).to_json()


def test_inserted_shelves_come_from_the_scenario_seed_not_the_world():
    text = "seed = {}\n[[insert_task]]\nstep = 1\ncount = 5\n"
    shelves = []
    for seed in (0, 0, 1):
        hook = ScenarioHook(loads(text.format(seed), "s.toml"))
        core = make_world("grid", LAYOUT, CONFIG)
        run_episodes(core, make_actor("shortest-path", LAYOUT, CONFIG), hooks=[hook])
        shelves.append(hook._shelves[0].tolist())
    assert shelves[0] == shelves[1] != shelves[2]


def test_recovery_is_the_end_of_the_first_window_after_the_disruption_delivering_as_before():
    done = np.array([0, 1, 2, 3, 4, 4, 4, 4, 5, 6, 7, 8, 9])  # one a step, a 3-step stall after step 4
    assert recovery_steps(done, 4, window=2) == 5  # steps 8-9 deliver 2 again, as steps 3-4 did
    assert recovery_steps(done, 4, window=10) == 7  # window 4 (all there was): steps 8-11 deliver 4
    assert recovery_steps(done, 0, window=3) == 1  # nothing before: the first delivery after it
    closed = np.array([0, 1, 2, 2, 2, 2])  # every output closed for good at step 2
    assert recovery_steps(closed, 2, window=2) is None
    assert recovery_steps(np.zeros(6, dtype=int), 0, window=3) is None  # nothing ever delivered
    assert recovery_steps(np.array([0, 1, 2, 2, 2]), 2, window=2) is None  # never within the episode


BAD = [
    ("seed = 0\n\n[[fail_agv]]\nstep = 2\nagv = 1\nwhen = 3\n", 6, "unknown field 'fail_agv[0].when'"),
    (
        '[[set_io]]\nstep = 2\nio = 0\nopen = "no"\n',
        4,
        "field 'set_io[0].open' = \"no\": expected true or false",
    ),
    ("window = 0\n", 1, "field 'window' = 0: expected an integer >= 1"),
    ("[[fail_agv]]\nstep = 2\n", 1, "field 'fail_agv[0].agv' is missing"),
    (
        "[[fail_agv]]\nstep = 1\nagv = 0\n\n[[fail_agv]]\nstep = -2\nagv = 0\n",
        6,
        "field 'fail_agv[1].step' = -2",
    ),
    ('[[insert_task]]\nstep = 1\n  kind = "sideways"\n', 3, "field 'insert_task[0].kind' = \"sideways\""),
    ("[[fail_agv]]\nstep = 2\nagv = = 1\n", 3, "invalid TOML: Invalid value (at line 3"),
]


@pytest.mark.parametrize(
    ("text", "line", "says"), BAD, ids=[b[2].split("'")[1] if "'" in b[2] else "toml" for b in BAD]
)
def test_bad_content_names_the_file_the_line_and_the_field(tmp_path, text, line, says):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load(path)
    message = str(err.value)
    assert message.startswith(f"{path}: line {line}: "), message
    assert says in message and "\n" not in message


WORLD_BAD = [
    ("[[fail_agv]]\nstep = 2\nagv = 3\n", 3, "field 'fail_agv[0].agv' = 3: expected an AGV index in 0..2"),
    (
        "[[set_io]]\nstep = 20\nio = 0\nopen = false\n",
        2,
        "field 'set_io[0].step' = 20: expected a step in 0..19",
    ),
    (
        "[[set_io]]\nstep = 2\nio = 4\nopen = false\n",
        3,
        "field 'set_io[0].io' = 4: expected an I/O point in 0..3",
    ),
    (
        "[[insert_task]]\nstep = 2\nshelf = 99\n",
        3,
        "field 'insert_task[0].shelf' = 99: expected -1 or a shelf",
    ),
    ('[[insert_task]]\nstep = 2\nkind = "inbound"\n', 3, "field 'insert_task[0].kind' = \"inbound\""),
]


@pytest.mark.parametrize(("text", "line", "says"), WORLD_BAD, ids=[b[2].split("'")[1] for b in WORLD_BAD])
def test_events_the_world_cannot_take_name_the_file_the_line_and_the_field(tmp_path, text, line, says):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    hook = ScenarioHook(path)  # the file itself is well formed
    with pytest.raises(ScenarioError) as err:
        run_episodes(
            make_world("grid", LAYOUT, CONFIG), make_actor("shortest-path", LAYOUT, CONFIG), hooks=[hook]
        )
    message = str(err.value)
    assert message.startswith(f"{path}: line {line}: "), message
    assert says in message
