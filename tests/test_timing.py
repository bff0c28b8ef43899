"""Calibrated timing tables (agvsim.timing): the fit, the file, the async grid and validate taking one."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from agvsim.episode import run_episodes
from agvsim.grid import GridConfig
from agvsim.grid.asynchronous import AsyncGridConfig, AsyncGridCore
from agvsim.layout import resolve_layout
from agvsim.moves import Move
from agvsim.timing import (
    KINDS,
    MoveTime,
    TimingError,
    TimingTable,
    fit_move,
    fit_table,
    load_table,
    table_text,
)
from agvsim.validate import ValidateConfig, run_validation

SHIPPED = Path(__file__).resolve().parents[1] / "assets" / "timing"


def _table(path: Path, **moves) -> Path:
    kinds = {"straight": MoveTime(3), "quarter": MoveTime(5), "half": MoveTime(7), "wait": MoveTime(2)}
    table = TimingTable(tick_s=0.5, step_s=1.5, turn_time=1.0, **{**kinds, **moves})
    path.write_text(table_text(table, "test"))
    return path


def test_a_fit_keeps_the_measured_mean_and_the_short_moves():
    seconds = [1.98] * 8 + [2.12, 3.5]
    move = fit_move(seconds, tick_s=0.5)
    assert move.ticks == 4  # 1.98 s is 3.96 ticks: the 10th percentile, rounded
    assert move.mean_ticks() * 0.5 == pytest.approx(np.mean(seconds))
    assert fit_move([1.0, 1.0], 1.0) == MoveTime(1, 0.0)  # exact: no tail
    # The base never rises above the mean (the tail cannot be negative).
    skewed = fit_move([0.9, 1.1, 1.1, 1.1], 1.0)
    assert skewed.ticks == 1 and skewed.mean_ticks() == pytest.approx(1.05)
    with pytest.raises(ValueError, match="no half move was measured"):
        fit_move([], 0.5, "half")


def test_a_table_is_fitted_per_kind_and_gives_the_grid_its_step_and_turn():
    by_kind = {"straight": [2.0, 2.0], "quarter": [3.5, 3.6], "half": [4.6], "wait": [1.0, 1.0]}
    table = fit_table(by_kind, "planar", 0.5)
    means = table.mean_seconds()
    for kind in KINDS:
        assert means[kind] == pytest.approx(np.mean(by_kind[kind])), kind
    assert table.step_s == 2.0 and table.turn_time == pytest.approx(1.55)
    grid = table.grid_config(GridConfig())
    assert grid.cell_size / grid.speed == pytest.approx(2.0) and grid.turn_time == pytest.approx(1.55)


def test_a_table_file_round_trips_and_bad_ones_are_one_line(tmp_path):
    path = _table(tmp_path / "t.toml")
    table = load_table(path)
    assert (table.straight, table.wait, table.tick_s) == (MoveTime(3), MoveTime(2), 0.5)
    assert load_table(path) == TimingTable(**{**table.__dict__})
    bad = tmp_path / "bad.toml"
    bad.write_text(path.read_text().replace("tail = 0.0", "tail = 1.5", 1))
    with pytest.raises(TimingError) as err:
        load_table(bad)
    assert str(err.value).count("\n") == 0 and "bad.toml" in str(err.value) and ".tail" in str(err.value)
    with pytest.raises(TimingError, match="nope.toml: timing table not found"):
        load_table(tmp_path / "nope.toml")
    (tmp_path / "broken.toml").write_text("tick_s = [")
    with pytest.raises(TimingError, match="broken.toml: invalid TOML"):
        load_table(tmp_path / "broken.toml")


@pytest.mark.parametrize("name", ["wheeled", "planar"])
def test_the_shipped_tables_load_and_match_what_they_measured(name):
    table = load_table(SHIPPED / f"{name}.toml")
    assert table.agv_model == name and table.measured is not None
    means = table.mean_seconds()
    for kind in KINDS:
        got = getattr(table.measured, kind)
        assert got.count > 0, kind
        assert means[kind] == pytest.approx(got.mean_s, rel=1e-9), kind
    # Physics: turning takes longer than driving straight on, a reversal longest.
    assert means["wait"] < means["straight"] < means["quarter"] < means["half"]


def _world(table: Path, n_agvs=1, n_envs=1) -> AsyncGridCore:
    layout = resolve_layout("small")
    return AsyncGridCore(layout, GridConfig(n_agvs=n_agvs), n_envs, AsyncGridConfig(table=str(table)))


def test_the_async_grid_takes_each_kind_of_move_as_long_as_the_table_says(tmp_path):
    """With no tails every move lasts its kind's ticks: 3 straight on, 5 a quarter turn, 7 a
    reversal, 2 a wait; the clock counts ticks of 0.5 s and ``t`` grid steps (1 s) of that time."""
    world = _world(_table(tmp_path / "t.toml"))
    _, mask = world.reset(seed=0)
    plan = [Move.EAST, Move.WEST, Move.WAIT, Move.NORTH, Move.SOUTH, Move.EAST, Move.NORTH]
    durations = []
    for _ in range(400):
        if world.ready[0, 0] and plan:
            allowed = [m for m in plan if mask[0, 0, int(m)]]
            move = allowed[0] if allowed else Move.WAIT
            if move in plan:
                plan.remove(move)
            start, last = int(world.ticks[0]), int(world.last_dir[0, 0])
            result = world.step(np.array([[int(move)]]))
            mask = result.mask
            durations.append((move, last, int(world.ends_at[0, 0]) - start))
        else:
            mask = world.step(np.array([[int(Move.WAIT)]])).mask
        if not plan or world.ended.all():
            break
    from agvsim.moves import QUARTER_TURNS

    expect = {0: 3, 1: 5, 2: 7}
    for move, last, ticks in durations:
        if move == Move.WAIT:
            assert ticks == 2
        else:  # a move the mask allowed drives: its kind is its quarter turns from the last direction
            assert ticks == expect[int(QUARTER_TURNS[last, int(move)])], (move, last)
    assert {3, 2} <= {d[-1] for d in durations} and len(durations) >= 4
    assert world.clock()[0] == world.ticks[0] * 0.5
    assert world.t[0] == int(world.ticks[0] * 0.5)


def test_a_timed_async_grid_keeps_the_seed_rule(tmp_path):
    """Episode k of a seed is the same alone or in a batch, with per-kind tails drawn per env."""
    path = _table(tmp_path / "t.toml", straight=MoveTime(3, 0.3), quarter=MoveTime(5, 0.2))
    from agvsim.actors import make_actor

    layout = resolve_layout("small")
    config = GridConfig(n_agvs=3)

    def episodes(n_envs, first):
        world = AsyncGridCore(layout, config, n_envs, AsyncGridConfig(table=str(path)))
        return run_episodes(
            world, make_actor("shortest-path", layout, config), n_envs, seed=4, first_episode=first
        ).metrics

    both = episodes(2, 0)
    alone = episodes(1, 1)
    assert json.dumps(both[1], sort_keys=True, default=float) == json.dumps(
        alone[0], sort_keys=True, default=float
    )


SMALL = dict(policy="shortest-path", layout="small", n_agvs=3, episodes=2, workers=1, video=False)


def test_validate_times_the_grid_rungs_and_reports_their_predictions(tmp_path):
    path = _table(tmp_path / "t.toml")
    plain = run_validation(
        ValidateConfig(**SMALL, rungs=("async-grid",), out_dir=str(tmp_path), name="plain")
    )
    timed = run_validation(
        ValidateConfig(**SMALL, rungs=("async-grid",), out_dir=str(tmp_path), name="timed", timing=str(path))
    )
    assert "timing" not in plain and "Calibrated timing" not in (tmp_path / "plain" / "report.md").read_text()
    grid, timed_grid = plain["rungs"]["grid"], timed["rungs"]["grid"]
    # The same grid episodes, on a clock of 1.5 s a step instead of 1 s.
    for a, b in zip(grid["episodes"], timed_grid["episodes"], strict=True):
        assert b["tasks_done"] == a["tasks_done"] and b["episode_s"] == pytest.approx(1.5 * a["episode_s"])
    assert timed_grid["summary"]["throughput"] == pytest.approx(grid["summary"]["throughput"] / 1.5)
    # The async grid's moves last the table's ticks of 0.5 s: 1.5 s straight on instead of 2 s (and a tail).
    assert (
        timed["rungs"]["async-grid"]["summary"]["makespan_s"]
        != plain["rungs"]["async-grid"]["summary"]["makespan_s"]
    )
    predictions = timed["timing"]["predictions"]
    assert set(predictions) == {"grid", "async-grid"} and all(not p["error"] for p in predictions.values())
    assert predictions["async-grid"]["throughput"] == timed["rungs"]["async-grid"]["summary"]["throughput"]
    assert "## Calibrated timing" in (tmp_path / "timed" / "report.md").read_text()


def test_a_bad_table_is_refused_before_the_report_folder_exists(tmp_path, capsys):
    from agvsim.cli import main

    out = tmp_path / "out"
    args = ["validate", "--policy", "shortest-path", "--layout", "small", "--no-video", "--out-dir", str(out)]
    assert main([*args, "--timing", str(tmp_path / "missing.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "missing.toml: timing table not found" in err
    assert not out.exists()


def test_calibrate_refuses_bad_input_before_playing(tmp_path, capsys, monkeypatch):
    import agvsim.validate as validate_module
    from agvsim.cli import main

    def never(job):
        raise AssertionError("an episode ran before the input was checked")

    monkeypatch.setattr(validate_module, "rung_job", never)
    (tmp_path / "file.txt").write_text("")
    assert main(["calibrate", "--tick", "0", "--out", str(tmp_path / "t.toml")]) == 2
    assert "--tick must be > 0" in capsys.readouterr().err
    assert main(["calibrate", "--out", str(tmp_path / "file.txt" / "t.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err
    assert main(["calibrate", "--agv-model", "tracked", "--out", str(tmp_path / "t.toml")]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


@pytest.mark.slow
def test_calibrate_measures_physics_and_writes_a_table_that_loads(tmp_path, capsys):
    from agvsim.cli import main

    out = tmp_path / "planar.toml"
    args = ["calibrate", "--agv-model", "planar", "--layout", "small", "--n-agvs", "2", "--seed", "1"]
    assert main([*args, "--episodes", "1", "--out", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    table = load_table(out)
    assert printed["agv_model"] == "planar" == table.agv_model
    assert out.read_text().startswith("# Calibrated move durations of the planar AGV model")
    assert "agvsim calibrate --agv-model planar" in out.read_text()
    assert table.measured.episodes == 1 and table.measured.rung == "planar"
    assert table.measured.straight.count > 0 and table.measured.throughput > 0
    assert table.mean_seconds()["straight"] == pytest.approx(table.measured.straight.mean_s)
    assert replace(table, measured=None).step_s == pytest.approx(table.measured.straight.mean_s)
