"""One command-line vocabulary: the same flag names everywhere, --json on every command that prints
results, one default fleet size, readable tables in pipes, visible progress in logs, one-line
errors, clean help, and renders that stop when asked and leave nothing behind."""

from __future__ import annotations

import inspect
import io
import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from agvsim.cli import COMMANDS, main
from agvsim.cli.args import N_AGVS
from agvsim.grid import GridConfig
from agvsim.progress import Progress

ROOT = Path(__file__).resolve().parents[2]
TINY_TRAIN = (
    'name = "{name}"\nlayout = "small"\nn_envs = 2\nepisodes = 4\n[grid]\nn_agvs = 2\nmax_steps = 10\n'
)


def run(capsys, *argv) -> str:
    status = main(list(argv))
    captured = capsys.readouterr()
    assert status == 0, captured.err
    return captured.out


def run_json(capsys, *argv):
    return json.loads(run(capsys, *argv, "--json"))


def refused(capsys, *argv) -> str:
    """The command fails with exit status 2 and exactly one line on stderr, which it returns."""
    assert main(list(argv)) == 2
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("agvsim: error: "), err
    assert not set("╭│╰─") & set(err), err
    return lines[0]


def agvsim(*argv, **kwargs) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "COLUMNS"}
    return subprocess.run(
        [sys.executable, "-m", "agvsim.cli", *argv], capture_output=True, text=True, env=env, **kwargs
    )


def tiny_run(tmp_path, name="voc") -> Path:
    config = tmp_path / f"{name}.toml"
    config.write_text(TINY_TRAIN.format(name=name))
    return config


# ---------------------------------------------------------------------- one name per thing
@pytest.mark.parametrize(
    "argv",
    [
        ["layout", "show", "--preset", "small"],
        ["layout", "show", "--file", "x.toml"],
        ["layout", "show", "--format", "json"],
        ["layout", "save", "--preset", "small", "--out", "x.toml"],
        ["bench", "grid", "--seconds", "0.1"],
        ["bench", "grid", "--json-out"],
        ["bench", "physics", "--agvs", "1"],
        ["bench", "train", "--fleets", "2"],
        ["bench", "train", "--threads", "1"],
        ["bench", "render", "--seconds", "1"],
        ["render", "--seconds", "1"],
        ["experiment", "paper", "--fleets", "2"],
    ],
)
def test_old_flag_names_are_refused_in_one_line(capsys, argv):
    line = refused(capsys, *argv)
    old_flag = next(arg for arg in argv if arg.startswith("--"))
    assert old_flag in line, line  # the line names the flag it refuses, not just the command


def test_layout_takes_layout_for_presets_and_files(capsys, tmp_path):
    run(capsys, "layout", "save", "--layout", "depot", "--out", str(tmp_path / "d.toml"))
    assert run(capsys, "layout", "show", "--layout", str(tmp_path / "d.toml")).startswith("I")
    data = run_json(capsys, "layout", "show", "--layout", "small")
    assert data["summary"]["shelves"] > 0 and data["rows"][0] == "O.......O"


@pytest.mark.slow
def test_train_takes_n_agvs_json_config_resume_and_quiet(capsys, tmp_path):
    config = tiny_run(tmp_path)
    base = ["train", "--config", str(config), "--runs-dir", str(tmp_path), "--quiet"]
    summary = run_json(capsys, *base, "--n-agvs", "3")
    assert summary["n_agvs"] == 3 and summary["episodes"] == 4 and summary["name"] == "voc"
    summary = run_json(capsys, *base, "--grid.n-agvs=3", "--resume", "--episodes", "6")
    assert summary["episodes"] == 6
    out = run(capsys, "evaluate", "--checkpoint", str(tmp_path / "voc" / "checkpoint.pt"), "--episodes", "1")
    assert "greedy" in out
    data = run_json(
        capsys, "evaluate", "--checkpoint", str(tmp_path / "voc" / "checkpoint.pt"), "--episodes", "2"
    )
    assert data["n_agvs"] == 3 and len(data["runs"]["greedy"]) == 2 and "path_length" in data["sampled"]


@pytest.mark.slow
def test_every_result_printing_command_has_json(capsys, tmp_path, grid_render_argv):
    data = run_json(capsys, "rollout", "--layout", "small", "--episodes", "3", "--max-steps", "5")
    assert len(data["episodes"]) == 3 and set(data["mean"]) >= {"reward", "path_length"}
    data = run_json(capsys, "bench", "grid", "--wall-seconds", "0.01")
    assert data["bench"] == "grid" and data["results"]
    data = run_json(capsys, "bench", "train", "--n-agvs", "2", "--iterations", "1", "--n-envs", "2")
    assert [r["n_agvs"] for r in data["results"]] == [2]
    data = run_json(capsys, "bench", "physics", "--n-agvs", "1", "2", "--sim-seconds", "1", "--repeats", "1")
    assert [r["n_agvs"] for r in data["results"]] == [1, 2]
    data = run_json(capsys, *grid_render_argv, "--steps", "2", "--out", str(tmp_path / "g.mp4"), "--quiet")
    assert data["frames"] == 3 and data["path"] == str(tmp_path / "g.mp4")
    assert "NaN" not in json.dumps(data)  # strict JSON: NaN becomes null


@pytest.mark.slow
def test_experiment_json_and_progress_lines(capsys, tmp_path):
    argv = ["experiment", "paper", "--layout", "small", "--n-agvs", "2", "--methods", "mlp", "--groups", "1"]
    argv += ["--seeds", "1", "--episodes", "2", "--n-envs", "2", "--eval-episodes", "1", "--workers", "1"]
    argv += ["--runs-dir", str(tmp_path / "runs"), "--out-dir", str(tmp_path / "out"), "--json"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert len(data["runs"]) == 1 and data["runs"][0]["summary"]["episodes"] == 2
    assert "experiment run 1/1" in captured.err and "done" in captured.err  # progress goes to stderr


def test_experiment_prints_its_markdown_unwrapped(capsys, tmp_path, monkeypatch):
    import agvsim.rl.experiment as experiment

    long_row = "| " + " | ".join(f"column {k}" for k in range(20)) + " |"

    def fake_run(cfg):
        Path(cfg.out_dir).mkdir(parents=True)
        Path(cfg.out_dir, "results.md").write_text(f"# Experiment\n\n{long_row}\n")
        return []

    monkeypatch.setattr(experiment, "run_experiment", fake_run)
    out = run(capsys, "experiment", "paper", "--out-dir", str(tmp_path / "md"))
    assert long_row in out.splitlines()


def test_one_default_fleet_size(capsys):
    assert N_AGVS == GridConfig().n_agvs == 5
    assert run_json(capsys, "rollout", "--layout", "small", "--max-steps", "2")["n_agvs"] == N_AGVS
    for command in (COMMANDS["rollout"], COMMANDS["render"], COMMANDS["bench"]["render"]):
        assert inspect.signature(command).parameters["n_agvs"].default == N_AGVS


# ---------------------------------------------------------------------- output in pipes
def test_rollout_table_in_a_pipe_fits_80_columns_without_ellipsis():
    result = agvsim("rollout", "--episodes", "20", "--layout", "small", check=True)
    lines = result.stdout.splitlines()
    assert "…" not in result.stdout and max(map(len, lines)) <= 80
    assert any("sum of rewards" in line and "-" in line for line in lines)  # numbers, not ellipses
    assert "mean" in result.stdout and "20 episodes" in result.stdout


def test_few_episodes_still_show_one_column_each(capsys):
    out = run(capsys, "rollout", "--layout", "small", "--episodes", "3", "--max-steps", "5")
    assert all(f"ep {e}" in out for e in range(3)) and "…" not in out


@pytest.mark.slow
def test_closed_pipe_ends_quietly(tmp_path):
    err = tmp_path / "err.txt"
    cmd = f"'{sys.executable}' -m agvsim.cli rollout --layout small --episodes 600 --max-steps 3 --json"
    subprocess.run(f"{cmd} 2> '{err}' | head -1", shell=True, check=True, capture_output=True)
    assert err.read_text() == ""


def test_progress_is_plain_lines_when_not_a_terminal(capsys, tmp_path, grid_render_argv):
    config = tiny_run(tmp_path, "prog")
    assert main(["train", "--config", str(config), "--runs-dir", str(tmp_path), "--json"]) == 0
    assert main([*grid_render_argv, "--steps", "3", "--out", str(tmp_path / "p.mp4")]) == 0
    err = capsys.readouterr().err
    assert "train prog: " in err and "episodes" in err and "done in" in err
    assert "render p.mp4: 4 frames, done in" in err
    assert "\r" not in err and "\x1b[" not in err  # no live bar, no colour codes


def test_progress_lines_are_throttled_and_end_with_a_summary():
    stream = io.StringIO()
    bar = Progress(10, "work", "items", interval=1e9, stream=stream)
    for _ in range(10):
        bar.advance(note="fine")
    bar.close()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2 and lines[0].startswith("work: 1/10 items (10%), fine, ")
    assert lines[1].startswith("work: 10 items, fine, done in ")
    stream = io.StringIO()
    bar = Progress(3, "work", "items", interval=0, stream=stream)
    for _ in range(3):
        bar.advance()
    assert len(stream.getvalue().splitlines()) == 3
    stream = io.StringIO()
    Progress(3, "work", show=False, stream=stream).close()
    assert stream.getvalue() == ""


# ---------------------------------------------------------------------- bad input, one line
@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["bench", "grid", "--wall-seconds", "0"], "--wall-seconds"),
        (["bench", "render", "--wall-seconds", "-1"], "--wall-seconds"),
        (["bench", "physics", "--sim-seconds", "0"], "--sim-seconds"),
        (["bench", "physics", "--repeats", "0"], "--repeats"),
        (["bench", "physics", "--n-agvs", "5", "-1"], "--n-agvs"),
        (["bench", "train", "--iterations", "0"], "--iterations"),
        (["bench", "train", "--n-agvs", "0"], "--n-agvs"),
        (["render", "--tasks", "-1"], "--tasks"),
        (["render", "--video-seconds", "-1"], "--video-seconds"),
        (["render", "--steps", "0"], "--steps"),
        (["rollout", "--n-agvs", "0"], "--n-agvs"),
        (["rollout", "--episodes", "0"], "--episodes"),
    ],
)
def test_bad_numbers_are_refused_in_one_line(capsys, argv, flag):
    assert flag in refused(capsys, *argv)


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["rollout", "--bogus"], "--bogus"),
        (["rollout", "--n-agvs", "many"], "many"),
        (["rollout", "--policy", "clever"], "clever"),
        (["evaluate"], "--checkpoint"),
        (["train", "--ppo.lr", "fast"], "fast"),
        (["train", "--config"], "--config"),
    ],
)
def test_parse_errors_are_one_line_with_status_2(capsys, argv, says):
    assert says in refused(capsys, *argv)


def _all_commands():
    for name, entry in COMMANDS.items():
        if callable(entry):
            yield [name]
        else:
            yield from ([name, sub] for sub in entry)


@pytest.mark.parametrize("argv", list(_all_commands()), ids=" ".join)
def test_help_has_no_markup_and_no_class_docstrings(capsys, argv):
    from agvsim.rl.config import PPOConfig, TrainConfig
    from agvsim.rl.experiment import ExperimentConfig

    out = run(capsys, *argv, "--help")
    assert "--help" in out and "``" not in out
    assert not any(role in out for role in (":class:", ":func:", ":meth:", ":mod:"))
    for cls in (TrainConfig, PPOConfig, GridConfig, ExperimentConfig):
        assert cls.__doc__.splitlines()[0] not in out
    if argv[0] == "train":
        assert "--config" in out and "--resume" in out and "--json" in out
    if argv == ["experiment", "paper"]:
        assert "--n-agvs" in out and "--fleets" not in out


# ---------------------------------------------------------------------- renders
def test_grid_render_honours_tasks_and_video_seconds(capsys, tmp_path, grid_render_argv):
    from agvsim.render import read_video

    out = tmp_path / "tasks.mp4"
    data = run_json(
        capsys,
        *grid_render_argv,
        "--lifelong",
        "--policy",
        "shortest-path",
        "--tasks",
        "1",
        "--out",
        str(out),
    )
    assert data["metrics"]["tasks_done"] >= 1 and data["steps"] < 50
    assert read_video(out)[0] == data["frames"] == data["steps"] + 1
    out = tmp_path / "seconds.mp4"
    data = run_json(
        capsys, *grid_render_argv, "--video-seconds", "1.5", "--fps", "4", "--out", str(out), "--quiet"
    )
    assert data["frames"] == 6 and read_video(out)[0] == 6


@pytest.mark.slow
def test_physics_render_honours_video_seconds(capsys, tmp_path):
    from agvsim.render import RenderUnavailable, check_egl, read_video

    try:
        check_egl()
    except RenderUnavailable as err:
        pytest.skip(f"EGL unavailable: {str(err).splitlines()[0]}")

    out = tmp_path / "physics.mp4"
    argv = ["render", "--layout", "small", "--n-agvs", "2", "--width", "160", "--height", "128", "--fps", "4"]
    data = run_json(capsys, *argv, "--speed", "1", "--video-seconds", "1", "--out", str(out), "--quiet")
    assert data["frames"] == 4 and read_video(out)[0] == 4


@pytest.mark.parametrize("error", [KeyboardInterrupt, RuntimeError])
def test_an_interrupted_render_leaves_no_temp_file(capsys, tmp_path, monkeypatch, error, grid_render_argv):
    from agvsim.render import grid_raster

    frame, drawn = grid_raster.GridRasterizer.frame, []

    def failing_frame(self, *args, **kwargs):
        drawn.append(1)
        if len(drawn) == 5:
            raise error("stop")
        return frame(self, *args, **kwargs)

    monkeypatch.setattr(grid_raster.GridRasterizer, "frame", failing_frame)
    folder = tmp_path / "videos"
    argv = [*grid_render_argv, "--steps", "10", "--gif", "--out", str(folder / "cut.mp4")]
    if error is KeyboardInterrupt:
        assert main(argv) == 130
        assert capsys.readouterr().err.splitlines()[-1] == "agvsim: interrupted"
    else:
        with pytest.raises(RuntimeError):
            main(argv)
    assert len(drawn) == 5 and list(folder.iterdir()) == []


# ---------------------------------------------------------------------- packaging
def test_package_data_names_only_files_that_exist():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    package_data = config["tool"].get("setuptools", {}).get("package-data", {})
    for package, patterns in package_data.items():
        for pattern in patterns:
            assert list((ROOT / package.replace(".", "/")).glob(pattern)), (
                f"{package}: {pattern} matches nothing"
            )
