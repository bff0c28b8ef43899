"""The edges of ``agvsim train``: checks before any run folder exists, paths in config files,
resume from the run's own config, TensorBoard after a kill, Ctrl-C before the first checkpoint,
values that were accepted in silence, and physics workers that die with their parent."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from agvsim.cli import main
from agvsim.grid import GridConfig
from agvsim.rl import TrainConfig, Trainer
from agvsim.rl.checkpoint import CheckpointError
from agvsim.rl.policy import load_trained

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["--layout", "small", "--n-envs", "2", "--episodes", "2", "--quiet"]


def refused(capsys, *argv) -> str:
    assert main(list(argv)) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("agvsim: error: "), lines
    return lines[0]


def _tiny(tmp_path, **fields) -> TrainConfig:
    settings = {"name": "t", "layout": "small", "n_envs": 2, "episodes": 4, "runs_dir": str(tmp_path)}
    return TrainConfig(**{**settings, "grid": GridConfig(n_agvs=2, max_steps=4), **fields})


# ---------------------------------------------------------------------- failed starts
@pytest.mark.parametrize(
    ("flags", "says"),
    [
        (["--n-agvs", "100000"], "n_agvs=100000"),
        (["--grid.tasks.csv", "missing.csv"], "missing.csv"),
        (["--init", "missing.pt"], "missing.pt"),
    ],
)
def test_a_failed_start_leaves_no_run_folder(capsys, tmp_path, flags, says):
    line = refused(capsys, "train", "--name", "x", "--runs-dir", str(tmp_path / "runs"), *SMALL, *flags)
    assert says in line
    assert not (tmp_path / "runs").exists()


def test_a_mismatched_init_leaves_no_run_folder(capsys, tmp_path, tiny_checkpoint):
    init = tiny_checkpoint(n_agvs=2)
    runs = tmp_path / "runs"
    line = refused(
        capsys, "train", "--name", "x", "--runs-dir", str(runs), *SMALL, "--n-agvs", "3", "--init", str(init)
    )
    assert "2 AGVs" in line and not runs.exists()


# ---------------------------------------------------------------------- config files
def test_paths_in_a_config_file_are_read_against_its_folder(capsys, tmp_path, tiny_checkpoint, monkeypatch):
    init = tiny_checkpoint(n_agvs=2)
    folder = tmp_path / "configs"
    folder.mkdir()
    shutil.copy(init, folder / "start.pt")
    (folder / "run.toml").write_text(
        f'name = "fine"\nlayout = "small"\nn_envs = 2\nepisodes = 2\nruns_dir = "{tmp_path / "runs"}"\n'
        'init = "start.pt"\n[grid]\nn_agvs = 2\nmax_steps = 4\n'
    )
    monkeypatch.chdir(tmp_path)  # not the config's folder: "start.pt" is not here
    assert main(["train", "--config", str(folder / "run.toml"), "--quiet"]) == 0, capsys.readouterr().err
    assert (tmp_path / "runs" / "fine" / "checkpoint.pt").is_file()


def test_resume_takes_the_runs_own_config(capsys, tmp_path):
    runs = str(tmp_path / "runs")
    start = [
        "train",
        "--name",
        "ten",
        "--runs-dir",
        runs,
        *SMALL,
        "--grid.n-agvs",
        "3",
        "--grid.max-steps",
        "4",
    ]
    assert main(start) == 0
    capsys.readouterr()
    assert main(["train", "--name", "ten", "--runs-dir", runs, "--resume", "--episodes", "4", "--quiet"]) == 0
    capsys.readouterr()
    assert load_trained(Path(runs, "ten", "checkpoint.pt")).cfg.grid.n_agvs == 3
    line = refused(capsys, "train", "--name", "ten", "--runs-dir", runs, "--resume", "--n-agvs", "4")
    assert "3 AGVs" in line and "4" in line


# ---------------------------------------------------------------------- values accepted in silence
@pytest.mark.parametrize(
    ("flags", "says"),
    [
        (["--seed", "-1"], "--seed -1"),
        (["--ppo.minibatches", "100"], "--ppo.minibatches 100"),
        (["--grid.reward.step", "1e308"], "--grid.reward.step"),
        (["--grid.reward.reach", "nan"], "--grid.reward.reach"),
        (["--layout", "foo.toml"], "foo.toml: layout file not found"),
    ],
)
def test_bad_values_are_refused_naming_the_flag(capsys, tmp_path, flags, says):
    runs = tmp_path / "runs"
    line = refused(
        capsys, "train", "--name", "x", "--runs-dir", str(runs), "--n-envs", "2", "--quiet", *flags
    )
    assert says in line and not runs.exists()


def test_a_config_file_with_too_many_minibatches_or_an_absurd_reward_is_refused(capsys, tmp_path):
    for body, field in (
        ("[ppo]\nminibatches = 100\n", "ppo.minibatches"),
        ("[grid.reward]\nstep = 1e308\n", "step"),
    ):
        path = tmp_path / "c.toml"
        path.write_text(body)
        line = refused(capsys, "train", "--config", str(path), "--runs-dir", str(tmp_path / "runs"))
        assert str(path) in line and field in line


def test_a_checkpoint_with_a_nan_weight_is_refused_on_load(tmp_path, tiny_checkpoint):
    path = tiny_checkpoint()
    data = torch.load(path, weights_only=True)
    name = next(iter(data["model"]))
    data["model"][name] = data["model"][name].clone().fill_(float("nan"))
    bad = tmp_path / "nan.pt"
    torch.save(data, bad)
    with pytest.raises(CheckpointError, match="NaN or infinite") as err:
        load_trained(bad)
    assert name in str(err.value) and "\n" not in str(err.value)


# ---------------------------------------------------------------------- interrupted runs
def test_resume_after_a_kill_leaves_no_step_twice_in_tensorboard(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cfg = _tiny(tmp_path, episodes=10)
    Trainer(cfg).run(progress=False, stop_after=2)  # a checkpoint at iteration 2
    saved = tmp_path / "saved.pt"
    shutil.copy(tmp_path / "t" / "checkpoint.pt", saved)
    Trainer(cfg, resume=True).run(progress=False, stop_after=1)  # logs iteration 3 ...
    shutil.copy(saved, tmp_path / "t" / "checkpoint.pt")  # ... and is killed before checkpointing it
    Trainer(cfg, resume=True).run(progress=False, stop_after=2)  # iterations 3 and 4 again
    events = EventAccumulator(str(tmp_path / "t" / "tb"))
    events.Reload()
    for tag in events.Tags()["scalars"]:
        steps = [e.step for e in events.Scalars(tag)]
        if tag.startswith("train/"):
            assert len(steps) == len(set(steps)) == 4, tag
        assert steps == sorted(steps), tag


def test_ctrl_c_before_the_first_checkpoint_saves_one_that_resumes_bit_for_bit(tmp_path, monkeypatch):
    whole = _tiny(tmp_path / "a", episodes=6, checkpoint_every=100)
    Trainer(whole).run(progress=False)
    expected = (tmp_path / "a" / "t" / "metrics.csv").read_text()

    cfg = _tiny(tmp_path / "b", episodes=6, checkpoint_every=100)
    original = Trainer.iterate

    def pressed_once(self):
        stats = original(self)
        if self.iteration == 1:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C in the middle of the run
        return stats

    monkeypatch.setattr(Trainer, "iterate", pressed_once)
    with pytest.raises(KeyboardInterrupt):
        Trainer(cfg).run(progress=False)
    monkeypatch.setattr(Trainer, "iterate", original)
    assert load_trained(tmp_path / "b" / "t" / "checkpoint.pt")  # something to resume from
    Trainer(cfg, resume=True).run(progress=False)
    assert (tmp_path / "b" / "t" / "metrics.csv").read_text() == expected


# ---------------------------------------------------------------------- physics workers
def _children(pid: int) -> set[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return {int(p) for p in out.split()}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.exists() and stat.read_text().split(")")[-1].split()[0] == "Z")


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process tree read from ps and /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_physics_workers_die_with_the_training_process(tmp_path, sig):
    argv = [
        sys.executable,
        "-m",
        "agvsim.cli",
        "train",
        "--world",
        "physics",
        "--workers",
        "2",
        "--name",
        "p",
    ]
    argv += ["--runs-dir", str(tmp_path), "--layout", "small", "--n-envs", "2", "--n-agvs", "2", "--quiet"]
    train = subprocess.Popen([*argv, "--grid.max-steps", "400", "--episodes", "100"], cwd=ROOT)
    try:
        deadline = time.monotonic() + 60
        workers: set[int] = set()
        while time.monotonic() < deadline and len(workers) < 2:
            time.sleep(0.5)
            workers = _children(train.pid)
        assert len(workers) >= 2, "the pool's workers never started"
        time.sleep(1.0)
        workers = _children(train.pid)
        train.send_signal(sig)
        train.wait(timeout=30)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and any(_alive(p) for p in workers):
            time.sleep(0.2)
        assert not [p for p in workers if _alive(p)], "workers outlived the training process"
    finally:
        if train.poll() is None:
            train.kill()
