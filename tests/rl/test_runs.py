"""Run folders and checkpoints: one writer per folder, checkpoints that carry their layout, and
one-line errors for every checkpoint that cannot be used."""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import sys

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agvsim.grid import GridConfig
from agvsim.layout import Layout, save_layout
from agvsim.rl import PPOConfig, TrainConfig, Trainer
from agvsim.rl.checkpoint import FIELDS, CheckpointError, load_checkpoint, save_checkpoint
from agvsim.rl.evaluate import evaluate_policy, load_trained
from agvsim.rl.runlock import LOCK_FILE, RunLock, RunLockError


def tiny(tmp_path, **kw) -> TrainConfig:
    defaults = dict(
        name="t",
        layout="small",
        n_envs=2,
        episodes=2,
        runs_dir=str(tmp_path / "runs"),
        grid=GridConfig(n_agvs=2, max_steps=10),
        ppo=PPOConfig(epochs=1, minibatches=1),
    )
    defaults.update(kw)
    return TrainConfig(**defaults)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One finished tiny run: its config, checkpoint path, bytes and raw (unchecked) payload."""
    root = tmp_path_factory.mktemp("trained")
    cfg = tiny(root)
    Trainer(cfg).run(progress=False)
    path = root / "runs" / "t" / "checkpoint.pt"
    raw = path.read_bytes()
    return cfg, path, raw, torch.load(io.BytesIO(raw), weights_only=True)


def assert_one_line(err: pytest.ExceptionInfo, path, *words: str) -> None:
    message = str(err.value)
    assert "\n" not in message and message.startswith(str(path)), message
    for word in words:
        assert word in message, message


# ---------------------------------------------------------------------- the run folder lock
def test_a_held_run_folder_refuses_a_second_run_until_the_first_finishes(tmp_path):
    cfg = tiny(tmp_path)
    first = Trainer(cfg)
    run_dir = tmp_path / "runs" / "t"
    for resume in (False, True):  # flock is per open file description: the same process conflicts too
        with pytest.raises(RunLockError) as err:
            Trainer(cfg, resume=resume)
        assert_one_line(err, run_dir, "in use by another run", f"pid {os.getpid()}")
    first.run(progress=False)
    with pytest.raises(ValueError, match="already holds a run; pass --resume"):  # checked under the lock
        Trainer(cfg)
    resumed = Trainer(tiny(tmp_path, episodes=4), resume=True)
    assert resumed.episodes == 2
    resumed.run(progress=False)
    assert len((run_dir / "metrics.csv").read_text().splitlines()) == 5


def test_a_run_that_raises_releases_its_folder(tmp_path, monkeypatch):
    cfg = tiny(tmp_path)
    trainer = Trainer(cfg)

    def crash(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr("agvsim.rl.train.update", crash)
    with pytest.raises(RuntimeError, match="boom"):
        trainer.run(progress=False)
    monkeypatch.undo()
    assert (tmp_path / "runs" / "t" / LOCK_FILE).read_text() == ""  # the pid went with the lock
    Trainer(cfg).run(progress=False)  # trainer (still referenced) no longer holds the folder


@pytest.mark.slow
def test_another_process_holding_the_folder_is_named_and_its_crash_frees_it(tmp_path):
    run_dir = tmp_path / "runs" / "t"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(run_dir)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RunLockError) as err:
            Trainer(tiny(tmp_path))
        assert_one_line(err, run_dir, f"pid {holder.pid}")
    finally:
        holder.kill()  # a crash: the OS drops the flock
        holder.wait()
    Trainer(tiny(tmp_path)).close()


HOLD = "import sys; from agvsim.rl.runlock import RunLock; lock = RunLock(sys.argv[1]); print('held', flush=True); sys.stdin.read()"


def test_run_lock_is_reentrant_for_its_holder_and_released_once(tmp_path):
    lock = RunLock(tmp_path / "r")
    lock.acquire()  # no-op while held
    with pytest.raises(RunLockError):
        RunLock(tmp_path / "r")
    lock.release()
    lock.release()
    assert not lock.held
    again = RunLock(tmp_path / "r")
    assert again.held and (tmp_path / "r" / LOCK_FILE).read_text() == f"{os.getpid()}\n"
    again.release()


def test_an_unwritable_runs_folder_is_one_line(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(RunLockError) as err:
        RunLock(tmp_path / "file" / "r")
    assert_one_line(err, tmp_path / "file" / "r", "cannot lock the run folder")


# ---------------------------------------------------------------------- checkpoints carry their layout
def test_a_checkpoint_evaluates_and_resumes_anywhere_after_its_layout_file_is_gone(tmp_path, monkeypatch):
    work, elsewhere = tmp_path / "work", tmp_path / "elsewhere"
    work.mkdir(), elsewhere.mkdir()
    monkeypatch.chdir(work)
    layout = Layout.preset("small")
    save_layout(layout, "w.toml")
    cfg = tiny(tmp_path, layout="w.toml")  # a relative path, as users type it
    first = Trainer(cfg).run(progress=False)
    (work / "w.toml").unlink()
    monkeypatch.chdir(elsewhere)
    checkpoint = tmp_path / "runs" / "t" / "checkpoint.pt"
    policy = load_trained(checkpoint)
    assert policy.layout == layout and policy.cfg.layout == "w.toml"
    results = evaluate_policy(policy.cfg, policy.net, episodes=2, layout=policy.layout)
    assert len(results["greedy"]) == len(results["sampled"]) == 2
    resumed = Trainer(tiny(tmp_path, layout="w.toml", episodes=4), resume=True)
    assert resumed.layout == layout
    assert resumed.episodes == first["episodes"] > 0  # it picked up the run, not a fresh start
    assert resumed.run(progress=False)["episodes"] >= 4
    assert load_trained(checkpoint).layout == layout


def test_an_edited_layout_file_is_refused_on_resume(tmp_path):
    path = tmp_path / "w.toml"
    save_layout(Layout.preset("small"), path)
    cfg = tiny(tmp_path, layout=str(path))
    Trainer(cfg).run(progress=False)
    rows = list(Layout.preset("small").rows)
    rows[1] = ".SS..SSS."  # one shelf fewer, same name: another warehouse under the same file
    save_layout(Layout(rows, name="small"), path)
    with pytest.raises(CheckpointError) as err:
        Trainer(tiny(tmp_path, layout=str(path), episodes=4), resume=True)
    assert_one_line(err, tmp_path / "runs" / "t" / "checkpoint.pt", "changed since the run started")
    with pytest.raises(CheckpointError, match="is not the run's"):
        Trainer(tiny(tmp_path, layout="paper", episodes=4), resume=True)


# ---------------------------------------------------------------------- one line for every bad checkpoint
def write_payload(path, payload: dict) -> None:
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    path.write_bytes(buffer.getvalue())


def test_a_checkpoint_for_another_method_and_fleet_is_named(tmp_path, trained):
    cfg, path, _, _ = trained
    run_dir = tmp_path / "runs" / "t"
    shutil.copytree(path.parent, run_dir)
    with pytest.raises(CheckpointError) as err:
        Trainer(tiny(tmp_path, method="mlp", grid=GridConfig(n_agvs=3, max_steps=10)), resume=True)
    assert_one_line(
        err,
        run_dir / "checkpoint.pt",
        "checkpoint is for method 'lstm' with 2 AGVs (observation 'paper'), but the run uses 'mlp' with 3 (observation 'paper')",
    )
    Trainer(tiny(tmp_path, episodes=4), resume=True).close()  # moved folders resume (runs_dir may differ)


def test_weights_of_another_network_are_named(tmp_path, trained):
    _, path, _, payload = trained
    other = tiny(tmp_path, name="m", method="mlp")
    Trainer(other).run(progress=False)
    mlp = torch.load(tmp_path / "runs" / "m" / "checkpoint.pt", weights_only=True)
    bad = tmp_path / "x.pt"
    write_payload(bad, {**payload, "model": mlp["model"]})
    with pytest.raises(CheckpointError) as err:
        load_trained(bad)
    assert_one_line(err, bad, "weights do not fit the network", "missing", "unexpected")


@pytest.mark.parametrize(
    ("damage", "words"),
    [
        (
            lambda p: {k: v for k, v in p.items() if k != "model"},
            "checkpoint has no 'model' (incomplete or foreign)",
        ),
        (lambda p: {**p, "iteration": "7"}, "field 'iteration' is str, expected int"),
        (lambda p: {**p, "version": 1}, "version 1 is from an older agvsim"),
        (lambda p: {**p, "format": "other"}, "not an agvsim checkpoint"),
        (lambda p: {**p, "layout": {**p["layout"], "sha256": "0" * 64}}, "does not match its sha256"),
        (lambda p: {**p, "config": {**p["config"], "colour": 1}}, "colour"),
        (lambda p: {**p, "model": {**p["model"], "x": [1]}}, "expected tensors"),
        (lambda p: {**p, "convergence": {}}, "'convergence' has keys"),
    ],
)
def test_a_damaged_payload_gives_one_line(tmp_path, trained, damage, words):
    bad = tmp_path / "x.pt"
    write_payload(bad, damage(trained[3]))
    with pytest.raises(CheckpointError) as err:
        load_trained(bad)
    assert_one_line(err, bad, words)


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (lambda raw: b"", "empty file (0 bytes)"),
        (lambda raw: raw[: len(raw) // 2], "truncated or damaged checkpoint"),
        (lambda raw: bytes(range(256)) * 4, "not a torch checkpoint (random or damaged bytes)"),
    ],
)
def test_damaged_bytes_give_one_line(tmp_path, trained, content, words):
    bad = tmp_path / "x.pt"
    bad.write_bytes(content(trained[2]))
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(bad)
    assert_one_line(err, bad, words)


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("optimizer", {"state": {}, "param_groups": []}, "field 'optimizer' cannot be restored"),
        ("rng", {"bit_generator": "MT19937", "state": {}}, "field 'rng' cannot be restored"),
    ],
)
def test_state_that_cannot_be_restored_on_resume_gives_one_line(tmp_path, trained, field, value, words):
    run_dir = tmp_path / "runs" / "t"
    run_dir.mkdir(parents=True)
    save_checkpoint(run_dir / "checkpoint.pt", {**trained[3], field: value})
    with pytest.raises(CheckpointError) as err:
        Trainer(tiny(tmp_path, episodes=4), resume=True)
    assert_one_line(err, run_dir / "checkpoint.pt", words)


# ---------------------------------------------------------------------- fuzz
WRONG_FOR = {  # values of a type each kind of field must not accept
    dict: st.one_of(st.none(), st.integers(), st.text(max_size=4), st.lists(st.integers(), max_size=2)),
    int: st.one_of(st.none(), st.booleans(), st.floats(allow_nan=False), st.text(max_size=4), st.just([1])),
    list: st.one_of(st.none(), st.integers(), st.text(max_size=4), st.just({"a": 1}), st.just([1, "x"])),
    float: st.one_of(st.none(), st.booleans(), st.text(max_size=4), st.just([0.5])),
}


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzzed_checkpoints_give_one_line_checkpoint_errors(tmp_path_factory, trained, data):
    _, _, raw, payload = trained
    kind = data.draw(st.sampled_from(["truncate", "random", "missing", "mistyped"]))
    if kind == "truncate":
        content = raw[: data.draw(st.integers(0, len(raw) - 1))]
    elif kind == "random":
        content = data.draw(st.binary(max_size=4096))
    else:
        key = data.draw(st.sampled_from(sorted(FIELDS)))
        damaged = dict(payload)
        if kind == "missing":
            del damaged[key]
        else:
            expected = FIELDS[key][-1]  # int for ints, float for numbers, else the container type
            damaged[key] = data.draw(WRONG_FOR[expected])
        buffer = io.BytesIO()
        torch.save(damaged, buffer)
        content = buffer.getvalue()
    bad = tmp_path_factory.mktemp("fuzz") / "x.pt"
    bad.write_bytes(content)
    with pytest.raises(CheckpointError) as err:
        load_trained(bad)
    assert_one_line(err, bad)
