"""Smoke tests of every command: each runs on tiny settings and prints what it promises."""

from __future__ import annotations

import json

import pytest

from agvsim.cli import main


def run(capsys, *argv) -> str:
    assert main(list(argv)) == 0
    return capsys.readouterr().out


def test_layout_show_and_save(capsys, tmp_path):
    out = run(capsys, "layout", "show", "--layout", "small")
    assert out.splitlines()[0] == "O.......O"
    data = json.loads(run(capsys, "layout", "show", "--layout", "paper", "--json"))
    assert data["summary"]["shelves"] == 180
    run(capsys, "layout", "save", "--layout", "depot", "--out", str(tmp_path / "d.toml"))
    out = run(capsys, "layout", "show", "--layout", str(tmp_path / "d.toml"))
    assert out.startswith("I")


def test_errors_are_one_line_with_status_2(capsys):
    assert main(["layout", "show", "--layout", "nope"]) == 2
    err = capsys.readouterr().err
    assert "neither a preset" in err and "Traceback" not in err
    assert main(["frobnicate"]) == 2


def test_rollout_and_bench_grid(capsys):
    out = run(
        capsys,
        "rollout",
        "--layout",
        "small",
        "--n-agvs",
        "3",
        "--episodes",
        "2",
        "--policy",
        "shortest-path",
    )
    assert "sum of rewards" in out and "delivery time" in out
    data = json.loads(run(capsys, "bench", "grid", "--wall-seconds", "0.05", "--json"))
    cases = {(r["layout"], r["n_envs"], r["n_agvs"]) for r in data["results"]}
    assert cases == {("paper", *c) for c in [(1, 5), (1, 10), (256, 10), (64, 50)]} | {
        ("warehouse-10-20-10-2-1", 1, 100)  # the large-map case
    }


@pytest.mark.slow
def test_train_evaluate_and_bench_train(capsys, tmp_path):
    config = tmp_path / "c.toml"
    config.write_text(
        'name = "cli"\nlayout = "small"\nn_envs = 2\nepisodes = 4\n[grid]\nn_agvs = 2\nmax_steps = 10\n'
    )
    out = run(capsys, "train", "--config", str(config), "--runs-dir", str(tmp_path), "--quiet", "--seed", "3")
    assert "episodes" in out
    run_dir = tmp_path / "cli"
    assert {p.name for p in run_dir.iterdir()} >= {
        "config.toml",
        "metrics.csv",
        "progress.json",
        "checkpoint.pt",
        "tb",
    }
    assert "seed = 3" in (run_dir / "config.toml").read_text()
    out = run(
        capsys,
        "train",
        "--config",
        str(config),
        "--runs-dir",
        str(tmp_path),
        "--quiet",
        "--resume",
        "--seed",
        "3",
        "--episodes",
        "6",
    )
    assert len((run_dir / "metrics.csv").read_text().splitlines()) == 7
    out = run(capsys, "evaluate", "--checkpoint", str(run_dir / "checkpoint.pt"), "--episodes", "2")
    assert "greedy" in out and "sampled" in out and "path length (m)" in out  # labels: agvsim.metrics
    out = run(capsys, "bench", "train", "--n-agvs", "2", "--iterations", "1", "--n-envs", "2")
    assert "agent-steps/s" in out


def test_train_names_a_bad_config_field(capsys, tmp_path):
    config = tmp_path / "c.toml"
    config.write_text("[grid]\nn_agv = 2\n")
    assert main(["train", "--config", str(config)]) == 2
    err = capsys.readouterr().err
    assert "unknown field" in err and "n_agv'" in err


@pytest.mark.slow
@pytest.mark.parametrize("executor", ["local", "ray"])
def test_experiment_paper_on_tiny_settings(capsys, tmp_path, executor):
    pytest.importorskip("ray") if executor == "ray" else None
    out_dir = tmp_path / "out"
    argv = ["experiment", "paper", "--layout", "small", "--n-agvs", "2", "--groups", "1", "--seeds", "1"]
    argv += [
        "--episodes",
        "4",
        "--n-envs",
        "2",
        "--eval-episodes",
        "1",
        "--workers",
        "2",
        "--executor",
        executor,
    ]
    argv += ["--runs-dir", str(tmp_path / "runs"), "--out-dir", str(out_dir)]
    out = run(capsys, *argv)
    assert "PPO-LSTM" in out
    assert {p.name for p in out_dir.iterdir()} == {
        "fig3_rewards.png",
        "fig4_convergence.png",
        "results.csv",
        "results.md",
    }
    rows = (out_dir / "results.csv").read_text().splitlines()
    assert len(rows) == 3  # header + lstm + mlp
    assert (out_dir / "fig3_rewards.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bench_physics(capsys):
    data = json.loads(
        run(capsys, "bench", "physics", "--n-agvs", "2", "--sim-seconds", "1", "--repeats", "1", "--json")
    )
    row = data["results"][0]
    assert row["n_agvs"] == 2 and row["bare_rtf"] > 0 and row["controller_rtf"] > 0


@pytest.mark.slow
def test_render_grid_and_physics_and_bench_render(capsys, tmp_path, grid_render_argv):
    from agvsim.render import read_video

    out = tmp_path / "grid.mp4"
    run(capsys, *grid_render_argv, "--steps", "3", "--out", str(out), "--quiet")
    frames, size, _ = read_video(out)
    assert frames == 4 and size == (160, 160)
    out = tmp_path / "physics.mp4"
    run(
        capsys,
        "render",
        "--layout",
        "small",
        "--n-agvs",
        "2",
        "--steps",
        "2",
        "--fps",
        "5",
        "--out",
        str(out),
        "--quiet",
        "--width",
        "320",
        "--height",
        "240",
    )
    frames, size, _ = read_video(out)
    assert frames > 2 and size == (240, 320)
    assert main(["render", "--width", "100"]) == 2  # not a multiple of 16
    assert "multiples of 16" in capsys.readouterr().err
    data = json.loads(
        run(
            capsys,
            "bench",
            "render",
            "--wall-seconds",
            "0.3",
            "--width",
            "320",
            "--height",
            "240",
            "--n-agvs",
            "2",
            "--json",
        )
    )
    assert data["results"]["physics_top"]["fps"] > 0 and data["results"]["grid"]["fps"] > 0
