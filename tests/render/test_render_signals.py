"""A render killed with SIGTERM (or SIGHUP) cleans up as Ctrl-C does: no temp video files left."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_a_terminated_render_leaves_no_temp_files(tmp_path, signum):
    out = tmp_path / "v.mp4"
    command = [sys.executable, "-m", "agvsim.cli", "render", "--world", "grid", "--layout", "small"]
    command += ["--n-agvs", "2", "--lifelong", "--max-steps", "100000", "--gif", "--out", str(out), "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(command, cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        # Both temp files exist once the first frame is written: the video is under way.
        while len(list(tmp_path.glob(".v.*.tmp.*"))) < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.stderr.read()
            time.sleep(0.05)
        assert sorted(p.suffix for p in tmp_path.glob(".v.*.tmp.*")) == [".gif", ".mp4"]
        time.sleep(0.3)  # a few frames into ffmpeg
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signum
    assert f"agvsim: terminated ({signal.Signals(signum).name})" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no temp files, and no half video
