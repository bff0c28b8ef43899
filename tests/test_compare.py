"""``agvsim compare``: every case and output checked before the first case runs."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

import agvsim.compare as compare_module
from agvsim.cli import main

QUICK = ["compare", "--layout", "small", "--episodes", "1", "--max-steps", "10", "--lifelong-steps", "10"]


@pytest.fixture
def nothing_runs(monkeypatch):
    """Fail the test if any case is measured."""

    def never(*args, **kwargs):
        raise AssertionError("a case ran before every input was checked")

    monkeypatch.setattr(compare_module, "measure_episodes", never)
    monkeypatch.setattr(compare_module, "measure_lifelong", never)


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (
            ["--n-agvs", "2", "300", "--sweep-n-agvs"],
            "--n-agvs=300 exceeds the 35 free non-I/O cells of layout 'small'",
        ),
        (["--n-agvs", "2", "--sweep-n-agvs", "10", "5000"], "--sweep-n-agvs=5000 exceeds the 667 free"),
        (["--n-agvs", "2", "--policy"], "--policy needs at least one actor name"),
    ],
)
def test_a_case_that_cannot_run_is_refused_before_any_case_runs(
    tmp_path, capsys, nothing_runs, flags, message
):
    out = tmp_path / "out"
    assert main([*QUICK, *flags, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not out.exists()


def test_an_unwritable_out_is_refused_before_any_case_runs(tmp_path, capsys, nothing_runs):
    (tmp_path / "file.txt").write_text("")
    assert main([*QUICK, "--n-agvs", "2", "--out", str(tmp_path / "file.txt" / "sub")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and "file.txt is a file, not a folder" in err


@pytest.mark.slow
def test_a_fleet_free_checkpoint_runs_in_every_case_and_the_sweep_greedy_and_shielded(tmp_path):
    # the shipped local-observation checkpoint: no layout or fleet of its own, so every row
    fleet = Path(__file__).resolve().parents[1] / "assets" / "checkpoints" / "fleet-local-lstm.pt"
    out = tmp_path / "out"
    flags = ["--n-agvs", "2", "3", "--policy", "pibt", "--checkpoint", str(fleet), "--out", str(out)]
    sweep = ["--sweep-layout", "small", "--sweep-n-agvs", "2", "--sweep-steps", "10", "--quiet"]
    assert main([*QUICK, *flags, *sweep]) == 0
    results = list(csv.DictReader((out / "results.csv").open()))
    cases = {(r["n_agvs"], r["actor"]) for r in results}
    assert all(float(r["conflicts"]) == 0 for r in results if r["actor"].endswith("+ shield"))  # shielded
    rows = {"pibt", "fleet-local-lstm (lstm)", "fleet-local-lstm (lstm) + shield"}
    assert cases == {(n, actor) for n in ("2", "3") for actor in rows}
    swept = {r["actor"] for r in csv.DictReader((out / "sweep.csv").open())}
    assert swept == rows
