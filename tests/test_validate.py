"""``agvsim validate``: the ladder report for a scripted policy, verdicts, scenarios and bad input."""

from __future__ import annotations

import json
import math

import pytest

from agvsim.validate import RUNGS, SUMMARY, Thresholds, ValidateConfig, run_validation, verdict

SMALL = dict(policy="shortest-path", layout="small", n_agvs=3, episodes=2, workers=1, video=False)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("validate")
    return run_validation(ValidateConfig(**SMALL, rungs=("lockstep",), out_dir=str(out)))


def test_every_report_field_is_present_for_a_scripted_policy(report):
    assert list(report["rungs"]) == ["grid", "lockstep"]
    for rung in report["rungs"].values():
        assert set(rung["summary"]) == {key for key, _, _ in SUMMARY}
        assert set(rung["difference"]) == set(rung["summary"])
        assert len(rung["episodes"]) == 2
    grid, lock = report["rungs"]["grid"]["summary"], report["rungs"]["lockstep"]["summary"]
    # The referee keeps lock-step physics on the grid's cells: the same route, a measured clock.
    for key in ("completion", "path_length", "waits", "turns", "conflicts"):
        assert lock[key] == grid[key], key
    assert lock["contacts_agv"] == 0 and lock["min_clearance"] > 0
    assert lock["delivery_time_measured"] > 0 and lock["makespan_s"] > 0
    assert math.isnan(grid["contacts_agv"])  # the grid has no contacts to count, not zero of them


def test_report_files_are_written_and_agree(report):
    from pathlib import Path

    out = Path(report["out"])
    saved = json.loads((out / "report.json").read_text())
    assert saved["rungs"]["lockstep"]["verdict"] == report["rungs"]["lockstep"]["verdict"]
    md = (out / "report.md").read_text()
    assert "| task completion (%) |" in md and "**lockstep**" in md
    assert (out / "move_durations.png").stat().st_size > 0


def test_same_seed_gives_the_same_report(report, tmp_path):
    again = run_validation(ValidateConfig(**SMALL, rungs=("lockstep",), out_dir=str(tmp_path)))
    from pathlib import Path

    assert (Path(again["out"]) / "report.json").read_bytes() == (
        Path(report["out"]) / "report.json"
    ).read_bytes()


def test_verdicts_follow_the_thresholds():
    grid = {"completion": 100.0}
    ok = {
        "contacts_agv": 0.0,
        "contacts_static": 0.0,
        "deadlocks": 0.0,
        "completion": 99.0,
        "tasks_lost": 0.0,
    }
    assert verdict(ok, grid, Thresholds()) == (True, "transfers")
    bad = {**ok, "contacts_agv": 3.0, "completion": 90.0}
    transfers, why = verdict(bad, grid, Thresholds())
    assert not transfers and "AGV-AGV" in why and "10.0 points" in why
    assert verdict(bad, grid, Thresholds(agv_contacts=5, completion_points=20))[0]
    assert not verdict({**ok, "tasks_lost": 1.0}, grid, Thresholds())[0]


def test_a_scenario_is_replayed_in_every_rung(tmp_path):
    rep = run_validation(
        ValidateConfig(
            **{**SMALL, "episodes": 1},
            rungs=("lockstep",),
            out_dir=str(tmp_path),
            scenario="training/scenarios/combined.toml",
        )
    )
    for rung in ("grid", "lockstep"):
        s = rep["rungs"][rung]["summary"]
        assert s["tasks_lost"] == 0
        assert 0 <= s["completion"] <= 100  # inserted tasks count in what there was to do
        assert rep["rungs"][rung]["episodes"][0]["scenario"]["applied"]


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"rungs": ("warp",)}, "unknown rung 'warp'"),
        ({"scenario": "nope.toml"}, "nope.toml"),
    ],
)
def test_bad_input_is_refused_before_anything_runs(tmp_path, changes, message):
    with pytest.raises(ValueError, match=message):
        run_validation(ValidateConfig(**{**SMALL, **changes}, out_dir=str(tmp_path)))
    assert not any(tmp_path.iterdir())


def test_the_ladder_is_in_order():
    assert RUNGS[0] == "grid" and RUNGS.index("async") < RUNGS.index("async-reserve") < RUNGS.index(
        "variation"
    )


def test_asynchronous_rungs_report_their_own_figures(tmp_path):
    rep = run_validation(
        ValidateConfig(
            **{**SMALL, "episodes": 1}, rungs=("async-reserve", "actuator-noise"), out_dir=str(tmp_path)
        )
    )
    assert list(rep["rungs"]) == ["grid", "async-reserve", "actuator-noise"]
    for rung in ("async-reserve", "actuator-noise"):
        s = rep["rungs"][rung]["summary"]
        assert rep["rungs"][rung]["move_durations"] and s["move_s_median"] > 0
        assert s["deadlocks"] == s["deadlocks"] and s["reservation_waits"] == s["reservation_waits"]
    # Noise and latency change the physics: the same seeded episode, other move durations.
    assert rep["rungs"]["async-reserve"]["move_durations"] != rep["rungs"]["actuator-noise"]["move_durations"]


def test_the_command_needs_an_actor(capsys):
    from agvsim.cli import main

    assert main(["validate"]) == 2
    assert "validate needs --checkpoint F" in capsys.readouterr().err
