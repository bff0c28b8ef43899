"""Edges of the command line: unknown subcommands named, outputs checked before any work."""

from __future__ import annotations

import pytest

from agvsim.cli import main


def test_an_unknown_or_missing_subcommand_is_named(capsys):
    assert main(["layout", "frob"]) == 2
    first = capsys.readouterr().err.splitlines()[0]
    assert first == "agvsim layout: unknown subcommand 'frob' (one of: show, save)"
    assert main(["bench"]) == 2
    assert capsys.readouterr().err.startswith("agvsim bench: missing subcommand (one of: grid, train,")


def test_a_video_suffix_that_is_no_format_names_the_accepted_ones(tmp_path, capsys):
    assert main(["render", "--world", "grid", "--out", str(tmp_path / "x.avi")]) == 2
    err = capsys.readouterr().err
    assert err == f"agvsim: error: --out {tmp_path / 'x.avi'}: a video file ends in .mp4 or .gif\n"
    assert "fmt" not in err and not any(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["render", "--world", "grid", "--out", "{bad}/v.mp4"], "--out"),
        (["render", "--world", "grid", "--gif", "--out", "{dir}/v.mp4"], "--out"),
        (["layout", "save", "--out", "{bad}/x.toml"], "--out"),
        (
            ["evaluate", "--policy", "shortest-path", "--episodes", "1", "--save-trace", "{bad}/t.npz"],
            "--save-trace",
        ),
        (
            ["evaluate", "--policy", "shortest-path", "--episodes", "1", "--save-trace", "{dir}"],
            "--save-trace",
        ),
    ],
)
def test_an_unwritable_output_is_one_line_before_any_work(tmp_path, capsys, args, flag):
    """A path under a regular file (unwritable even for root) or a folder where a file is wanted."""
    (tmp_path / "file.txt").write_text("")
    (tmp_path / "d").mkdir()
    if "{dir}/v.mp4" in args:  # the GIF beside the video is a folder
        (tmp_path / "d" / "v.gif").mkdir()
    args = [a.format(bad=tmp_path / "file.txt", dir=tmp_path / "d") for a in args]
    assert main(args) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and captured.err.startswith(f"agvsim: error: {flag}: cannot write")
    assert "Traceback" not in captured.err and captured.out == ""
    assert sorted(p.name for p in tmp_path.rglob("*")) == sorted(
        ["file.txt", "d", *(["v.gif"] if "v.gif" in str(list((tmp_path / "d").iterdir())) else [])]
    )
