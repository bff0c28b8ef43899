"""``agvsim results``: every part writes its file with the command that regenerates it on the first
line, tables of the shape the docs include, the same bytes on a rerun (wall-clock columns aside),
and the training part reformats the committed experiment exactly as the experiment reported it."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from agvsim.cli import main
from agvsim.planners.solvers import SOLVERS
from agvsim.results import (
    LADDERS,
    PARTS,
    TIMING_LABELS,
    planners_markdown,
    run_results,
    shipped_checkpoints,
    training_markdown,
    validation_markdown,
)

ROOT = Path(__file__).resolve().parents[1]
TABLES = {
    "learned": "learned.md",
    "planners": "planners.md",
    "validation": "validation.md",
    "training": "training.md",
}


def tables(text: str) -> list[list[list[str]]]:
    """The Markdown tables of ``text``: each a list of rows (header first, separator left out) of cells."""
    found, current = [], None
    for line in text.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if current is None:
                current = [cells]
                found.append(current)
            elif not set("".join(cells)) <= set("-:"):
                current.append(cells)
        else:
            current = None
    return found


def without_timing(text: str) -> str:
    """``text`` with every wall-clock column of its Markdown tables (and CSV) left out."""
    out, keep = [], None
    for line in text.splitlines():
        if line.startswith("|"):
            cells = line.strip().strip("|").split("|")
            if keep is None:
                keep = [k for k, c in enumerate(cells) if c.strip() not in TIMING_LABELS]
            out.append("|".join(cells[k] for k in keep))
        else:
            keep = None
            out.append(line)
    return "\n".join(out)


def csv_without_timing(text: str) -> list[list[str]]:
    rows = list(csv.reader(text.splitlines()))
    keep = [k for k, name in enumerate(rows[0]) if not name.endswith("plan_ms")]
    return [[row[k] for k in keep] for row in rows]


def check_caption(text: str, part: str, quick: bool) -> None:
    first = text.splitlines()[0]
    command = f"`agvsim results --only {part}" + (" --quick`" if quick else "`")
    assert first.startswith(f"*Regenerate with {command}"), first


def test_training_reformats_the_committed_experiment_as_it_reported_itself():
    """From results.csv alone, the same table per fleet and method and the same claims as the
    experiment's own results.md (written from every episode's rewards when it ran)."""
    text = training_markdown(ROOT / "renders", quick=False)
    check_caption(text, "training", quick=False)
    reported = (ROOT / "renders/paper/results.md").read_text()
    body = text.split("\n", 2)[2]
    table, claims = body.split("\n\n", 1)
    assert table in reported
    assert claims.strip() in reported
    assert "**9/15**" in table  # 5 AGVs, PPO-LSTM: the figure the docs quote


def test_planners_table_has_every_solver_on_every_case():
    text = planners_markdown(quick=True, log=lambda line: None)
    check_caption(text, "planners", quick=True)
    [table] = tables(text)
    head, rows = table[0], table[1:]
    assert head[:3] == ["instances", "solver", "solved"]
    assert {row[1] for row in rows} == {name for name, entry in SOLVERS.items() if not entry.anytime}
    for row in rows:
        solved, total = map(int, row[2].split("/"))
        assert solved == total  # small instances: every solver plans them
        mean, worst = row[3].replace("(", "").replace(")", "").split()
        assert 1.0 <= float(mean) <= float(worst)  # never below the lower bound


def test_validation_table_from_committed_reports():
    text = validation_markdown(ROOT / "renders/validate", quick=False)
    [table] = tables(text)
    assert table[0][:3] == ["actor", "figure", "grid"]
    labels = [row[0] for row in table[1:] if row[0]]
    assert len(labels) == len(LADDERS)
    report = json.loads((ROOT / "renders/validate/generalist-5agv-lstm/report.json").read_text())
    async_column = table[0].index("async")
    assert table[1][async_column] == f"{report['rungs']['async']['summary']['completion']:g}"
    assert len({len(row) for row in table}) == 1  # ladders without the planar rung show "—" there
    assert table[1][table[0].index("planar")] == "—"


def test_bad_parts_and_inputs_are_one_line(capsys, tmp_path):
    assert main(["results", "--only", "figures", "--out", str(tmp_path)]) == 2
    assert "--only" in capsys.readouterr().err
    with pytest.raises(ValueError, match="training part's input not found"):
        run_results(["training"], False, tmp_path, log=lambda line: None, root=tmp_path / "nothing")
    assert not (tmp_path / "results").exists()


def test_training_part_through_the_command(capsys, tmp_path):
    assert main(["results", "--only", "training", "--out", str(tmp_path), "--quiet", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["files"] == [str(tmp_path / "results/training.md")]
    assert (tmp_path / "results/training.md").read_text() == training_markdown(ROOT / "renders", quick=False)


@pytest.fixture(scope="module")
def quick_twice(tmp_path_factory):
    outs = [tmp_path_factory.mktemp(f"quick{k}") for k in range(2)]
    for out in outs:
        assert main(["results", "--quick", "--out", str(out), "--quiet"]) == 0
    return outs


@pytest.mark.slow
def test_quick_run_writes_every_part(quick_twice):
    out = quick_twice[0]
    for part, name in TABLES.items():
        text = (out / "results" / name).read_text()
        check_caption(text, part, quick=part != "training")
        assert tables(text), name
        for table in tables(text):
            assert len({len(row) for row in table}) == 1, name  # every row as wide as the header
    learned = (out / "results/learned.md").read_text()
    for path in shipped_checkpoints(ROOT / "assets/checkpoints"):
        assert f"`{path.stem}`" in learned
    for ladder in LADDERS:
        assert (out / "validate" / ladder.name / "report.json").is_file()
    compared = (out / "compare/results.md").read_text()
    for path in shipped_checkpoints(ROOT / "assets/checkpoints"):
        assert path.stem in compared
    assert {"results.csv", "sweep.csv", "results.md", "cases.png", "fleet_size.png"} <= {
        p.name for p in (out / "compare").iterdir()
    }
    assert set(PARTS) == {*TABLES, "compare"}


@pytest.mark.slow
def test_quick_run_is_deterministic(quick_twice):
    first, second = quick_twice
    for name in TABLES.values():
        a, b = ((o / "results" / name).read_text() for o in quick_twice)
        assert without_timing(a) == without_timing(b), name
    assert without_timing((first / "compare/results.md").read_text()) == without_timing(
        (second / "compare/results.md").read_text()
    )
    for name in ("results.csv", "sweep.csv"):
        a, b = (csv_without_timing((o / "compare" / name).read_text()) for o in quick_twice)
        assert a == b, name
