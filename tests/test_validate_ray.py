"""``agvsim validate --executor ray``: rung chunks on a Ray cluster, the same report as the process pool."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest

from agvsim.validate import ValidateConfig, run_validation

ARGS = ["validate", "--policy", "shortest-path", "--layout", "small", "--n-agvs", "2", "--no-video"]


def _dead_address() -> str:
    """A local port nothing listens on (bound, then closed)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"127.0.0.1:{s.getsockname()[1]}"


def test_a_ray_address_that_does_not_answer_is_one_line_and_no_report(tmp_path, capsys, monkeypatch):
    import agvsim.validate as validate_module
    from agvsim.cli import main

    def never(job):
        raise AssertionError("a rung ran although no cluster answers")

    monkeypatch.setattr(validate_module, "rung_job", never)
    out = tmp_path / "out"
    address = _dead_address()
    assert main([*ARGS, "--out-dir", str(out), "--executor", "ray", "--address", address]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--address {address}: no Ray cluster answers there" in err
    assert main([*ARGS, "--out-dir", str(out), "--executor", "ray", "--address", "nowhere"]) == 2
    assert "expected host:port" in capsys.readouterr().err
    assert main([*ARGS, "--out-dir", str(out), "--address", address]) == 2  # the pool has no address
    assert "--address needs --executor ray" in capsys.readouterr().err
    assert main([*ARGS, "--out-dir", str(out), "--executor", "slurm"]) == 2
    assert not out.exists()


@pytest.mark.slow
def test_ray_chunks_merge_into_the_process_pools_report_byte_for_byte(tmp_path):
    """A local Ray cluster of 2 CPUs plays the physics chunks (one episode each) and the batched
    grid rungs; report.json and report.md are the very bytes of the local pool's."""
    pytest.importorskip("ray")
    small = dict(policy="shortest-path", layout="small", n_agvs=2, seed=1, episodes=2, video=False)
    rungs = ("async-grid", "async")
    reports = {}
    for executor in ("local", "ray"):
        cfg = ValidateConfig(
            **small, rungs=rungs, chunk=1, workers=2, executor=executor, name=executor, out_dir=str(tmp_path)
        )
        rep = run_validation(cfg)
        reports[executor] = (rep, Path(rep.pop("out")))
    (local, a), (ray, b) = reports["local"], reports["ray"]
    assert len(ray["rungs"]["async"]["episodes"]) == 2 and ray["rungs"]["async"]["move_durations"]
    assert json.dumps(ray, sort_keys=True) == json.dumps(local, sort_keys=True)
    for name in ("report.json", "report.md"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
