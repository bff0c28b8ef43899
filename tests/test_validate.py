"""``agvsim validate``: the ladder report for a scripted policy, verdicts, scenarios and bad input."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from agvsim.grid import GridConfig
from agvsim.validate import RUNGS, SUMMARY, Thresholds, ValidateConfig, markdown, run_validation, verdict

SMALL = dict(policy="shortest-path", layout="small", n_agvs=3, episodes=2, workers=1, video=False)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("validate")
    return run_validation(ValidateConfig(**SMALL, rungs=("lockstep",), out_dir=str(out)))


@pytest.mark.slow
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
    # The markdown is the JSON's own rendering, and the JSON holds every figure of the report.
    assert md == markdown(saved)
    assert saved["rungs"] == json.loads(json.dumps(report["rungs"]))
    from PIL import Image

    with Image.open(out / "move_durations.png") as png:  # a real figure, 7 x 3.5 in at 100 dpi
        assert (png.format, png.size) == ("PNG", (700, 350))
        assert len(np.unique(np.asarray(png.convert("RGB")).reshape(-1, 3), axis=0)) > 2  # axes, histogram


def test_throughput_is_tasks_per_hour_of_simulated_time(report):
    """Throughput is the mean over episodes of tasks done per simulated hour (not per minute)."""
    for rung in report["rungs"].values():
        expected = [3600.0 * e["tasks_done"] / e["episode_s"] for e in rung["episodes"]]
        assert all(e["tasks_done"] > 0 and e["episode_s"] > 0 for e in rung["episodes"])
        assert rung["summary"]["throughput"] == pytest.approx(sum(expected) / len(expected), rel=1e-12)
    # The grid's clock is its estimate: steps x step time (cell size over speed).
    grid = report["rungs"]["grid"]["episodes"]
    step_time = GridConfig().cell_size / GridConfig().speed
    assert all(e["episode_s"] == pytest.approx(e["steps"] * step_time) for e in grid)


@pytest.mark.slow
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
    # Exactly the threshold transfers, though 92 - 90 is a hair above 2 in floating point.
    edge = {**ok, "completion": 90.0}
    assert verdict(edge, {"completion": 92.00000000000001}, Thresholds())[0]  # a mean of 10 episodes


@pytest.mark.slow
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
        ({"name": "../../etc"}, "field 'name'.*plain folder name"),
        ({"name": "/etc"}, "field 'name'.*plain folder name"),
        ({"name": ".."}, "field 'name'.*plain folder name"),
    ],
)
def test_bad_input_is_refused_before_anything_runs(tmp_path, changes, message):
    with pytest.raises(ValueError, match=message):
        run_validation(ValidateConfig(**{**SMALL, **changes}, out_dir=str(tmp_path)))
    assert not any(tmp_path.iterdir())


def test_an_unwritable_out_dir_is_refused_before_any_rung_runs(tmp_path, monkeypatch, capsys):
    """A report folder that cannot be made fails in one line, exit 2, before the first episode."""
    import agvsim.validate as validate_module
    from agvsim.cli import main

    def never(job):
        raise AssertionError("a rung ran before the output was checked")

    monkeypatch.setattr(validate_module, "rung_job", never)
    (tmp_path / "file.txt").write_text("")
    args = ["validate", "--policy", "shortest-path", "--layout", "small", "--n-agvs", "2", "--no-video"]
    assert main([*args, "--out-dir", str(tmp_path / "file.txt" / "sub")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out-dir" in err and "file.txt is a file, not a folder" in err
    assert main([*args, "--out-dir", str(tmp_path), "--name", "../../etc"]) == 2
    assert "'name'" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


def test_each_rung_builds_the_world_it_names():
    """Each rung adds to the one below: async adds no reservation, async-reserve does, and every
    noise rung runs on async-reserve with the rung's own seeded fidelity."""
    from agvsim.grid import GridCore
    from agvsim.grid.asynchronous import AsyncGridCore
    from agvsim.layout import Layout
    from agvsim.physics.asynchronous import AsyncPhysicsCore
    from agvsim.physics.fidelity import RUNGS as FIDELITY
    from agvsim.physics.world import PhysicsCore
    from agvsim.validate import build_world

    layout, config = Layout.preset("small"), GridConfig(n_agvs=2)
    worlds = {rung: build_world(rung, layout, config, 3, seed=7) for rung in RUNGS}
    assert type(worlds["grid"]) is GridCore and worlds["grid"].n_envs == 3
    assert type(worlds["async-grid"]) is AsyncGridCore and worlds["async-grid"].n_envs == 3
    assert type(worlds["lockstep"]) is PhysicsCore and worlds["lockstep"].traffic_control
    assert isinstance(worlds["async"], AsyncPhysicsCore) and worlds["async"].reservations is None
    for rung in ("async-reserve", "sensor-noise", "actuator-noise", "variation"):
        assert isinstance(worlds[rung], AsyncPhysicsCore) and worlds[rung].reservations is not None, rung
    assert not worlds["async-reserve"].physics.fidelity.sensing
    for rung in ("sensor-noise", "actuator-noise", "variation"):
        assert worlds[rung].physics.fidelity == replace(FIDELITY[rung], seed=7), rung
    with pytest.raises(ValueError, match="unknown rung"):
        build_world("warp", layout, config, 1, seed=0)


@pytest.mark.slow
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


@pytest.mark.slow
def test_chunked_episodes_give_the_unchunked_report_byte_for_byte(tmp_path):
    """Episode k is episode k of the seed in whichever job plays it: chunks of one episode (the
    noise rung's fidelity reseeded per episode) merge back into the very report that one job
    per rung writes."""
    from pathlib import Path

    from agvsim.validate import chunk_size, plan_jobs

    runs = {}
    for chunk in (2, 1):
        cfg = ValidateConfig(
            **{**SMALL, "n_agvs": 2, "seed": 1},  # seed 1: two short episodes
            rungs=("actuator-noise",),
            chunk=chunk,
            name=f"chunk{chunk}",
            out_dir=str(tmp_path),
        )
        rep = run_validation(cfg)
        runs[chunk] = (rep, Path(rep.pop("out")))
    (whole, a), (split, b) = runs[2], runs[1]
    assert len(split["rungs"]["actuator-noise"]["episodes"]) == 2
    assert json.dumps(split, sort_keys=True) == json.dumps(whole, sort_keys=True)
    for name in ("report.json", "report.md"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    # The plan: physics chunks first (highest rung first), the batched grid one job.
    jobs = plan_jobs({"episodes": 5}, ("grid", "async", "variation"), chunk_size(5, workers=2))
    assert [(j["rung"], j["first"], j["episodes"]) for j in jobs] == [
        ("variation", 0, 2),
        ("variation", 2, 2),
        ("variation", 4, 1),
        ("async", 0, 2),
        ("async", 2, 2),
        ("async", 4, 1),
        ("grid", 0, 5),
    ]


@pytest.mark.slow
@pytest.mark.parametrize("world", ["grid", "async"])
def test_run_episodes_from_a_first_episode_replays_the_tail_of_a_full_run(world):
    """Episode 1 played on its own is episode 1 of the full run: the same
    metrics, moves and cells, and hooks (a timeline, a scenario) see the full run's numbers."""
    import numpy as np

    from agvsim.actors import resolve_actor
    from agvsim.episode import run_episodes
    from agvsim.layout import Layout
    from agvsim.scenarios import ScenarioHook
    from agvsim.validate import Timeline, build_world

    layout, config = Layout.preset("small"), GridConfig(n_agvs=2, max_steps=20)
    act, layout, config = resolve_actor("random", None, layout, config)

    def play(episodes, first):
        hooks = [Timeline(), ScenarioHook("training/scenarios/combined.toml")]
        w = build_world(world, layout, config, episodes, seed=3)
        out = run_episodes(w, act, episodes, seed=3, hooks=hooks, first_episode=first, trace=True)
        return out, hooks[0].episodes, hooks[1].reports

    full, full_times, full_reports = play(2, 0)
    tail, tail_times, tail_reports = play(1, 1)
    assert json.dumps(tail.metrics) == json.dumps(full.metrics[1:])  # NaN-safe equality
    assert json.dumps(tail_times) == json.dumps({1: full_times[1]})
    assert tail_reports == {1: full_reports[1]}
    for a, b in zip(tail.traces, full.traces[1:], strict=True):
        assert np.array_equal(a.moves, b.moves) and np.array_equal(a.cells, b.cells)
    assert not np.array_equal(full.traces[0].moves, full.traces[1].moves)  # the episodes differ
    with pytest.raises(ValueError, match="first_episode must be an integer >= 0"):
        run_episodes(build_world(world, layout, config, 1, seed=3), act, 1, first_episode=-1)


def test_the_asynchronous_grid_rung_counts_deadlocks_and_films_nothing(tmp_path):
    asked = {**SMALL, "video": True}  # asked for, but there is no physics rung to film
    report = run_validation(ValidateConfig(**asked, rungs=("async-grid",), out_dir=str(tmp_path)))
    assert list(report["rungs"]) == ["grid", "async-grid"]
    summary = report["rungs"]["async-grid"]["summary"]
    assert summary["deadlocks"] >= 0 and summary["completion"] >= 0  # measured, not NaN
    assert "video" not in report and not (Path(report["out"]) / "episode.mp4").exists()


def test_lifelong_verdicts_judge_throughput_against_the_asynchronous_grid_not_completion():
    ok = {"contacts_agv": 0.0, "contacts_static": 0.0, "deadlocks": 0.0, "tasks_lost": 0.0}
    grid, timed = {"completion": 100.0}, {"throughput": 200.0}
    close = {**ok, "completion": 50.0, "throughput": 185.0}  # 7.5 % below: completion not judged
    assert verdict(close, grid, Thresholds(), timed) == (True, "transfers")
    far = {**close, "throughput": 250.0}
    transfers, why = verdict(far, grid, Thresholds(), timed)
    assert not transfers and "throughput +25 % against the asynchronous grid" in why
    assert verdict(far, grid, Thresholds(throughput_ratio=0.3), timed)[0]
    assert verdict(far, grid, Thresholds(), {})[0]  # nothing to compare with: the grid rungs


def test_lifelong_validation_says_so_and_a_paper_checkpoint_keeps_its_own_mode(tmp_path, capsys):
    from agvsim.cli import main

    report = run_validation(
        ValidateConfig(**{**SMALL, "lifelong": True}, rungs=("async-grid",), out_dir=str(tmp_path))
    )
    assert report["lifelong"] and "lifelong mode" in (Path(report["out"]) / "report.md").read_text()
    rung = report["rungs"]["async-grid"]
    assert rung["transfers"] == (rung["summary"]["deadlocks"] == 0)  # no completion verdict
    ck = "assets/checkpoints/generalist-5agv-lstm.pt"
    assert main(["validate", "--checkpoint", ck, "--lifelong", "--out-dir", str(tmp_path / "x")]) == 2
    assert "--lifelong" in capsys.readouterr().err and not (tmp_path / "x").exists()
    with pytest.raises(ValueError, match="--lifelong"):
        run_validation(ValidateConfig(checkpoint=ck, lifelong=True, out_dir=str(tmp_path / "y")))
    assert not (tmp_path / "y").exists()


def test_backoff_wraps_the_actor_in_every_rung_and_is_named(tmp_path):
    plain = run_validation(ValidateConfig(**SMALL, rungs=("async-grid",), out_dir=str(tmp_path / "a")))
    backed = run_validation(
        ValidateConfig(**SMALL, rungs=("async-grid",), backoff=1, out_dir=str(tmp_path / "b"))
    )
    assert backed["actor"] == "shortest-path with random back-off after 1 waits"
    waits = [r["rungs"]["async-grid"]["summary"]["waits"] for r in (plain, backed)]
    assert waits[1] < waits[0]  # no AGV that could move waits twice in a row
    with pytest.raises(ValueError, match="backoff"):
        ValidateConfig(**SMALL, backoff=0)
