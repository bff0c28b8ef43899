"""Saved traces: a file that round-trips, the same bytes every time, one-line errors, and replays
that draw exactly what was recorded (``agvsim render --trace``)."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from agvsim.actors import resolve_actor
from agvsim.cli import main
from agvsim.episode import make_world, run_episodes
from agvsim.grid import GridConfig
from agvsim.render.grid_film import GridFrames
from agvsim.render.grid_raster import GridRasterizer, TrailRecorder
from agvsim.render.trace_replay import TraceWorld, _pose_at, grid_trace_frames
from agvsim.render.video import read_video
from agvsim.traces import TraceError, load_trace, save_trace

ARRAYS = ("cells", "moves", "targets", "phases", "kinds", "failed", "done", "io_open")


def recorded(policy="shortest-path", n_agvs=3, max_steps=20, seed=0, world="grid"):
    """``(trace, metrics, layout, config, actor)`` of episode 0 of ``seed`` on the small layout."""
    actor, layout, config = resolve_actor(
        policy, None, "small", GridConfig(n_agvs=n_agvs, max_steps=max_steps)
    )
    played = run_episodes(make_world(world, layout, config), actor, 1, seed=seed, trace=True)
    return played.traces[0], played.metrics[0], layout, config, actor


def saved(path, policy="shortest-path", **kwargs):
    """Record episode 0 (see :func:`recorded`) and save it to ``path``; ``(trace, metrics, layout, config)``."""
    trace, metrics, layout, config, actor = recorded(policy, **kwargs)
    world = kwargs.get("world", "grid")
    save_trace(
        path, trace, layout=layout, config=config, world=world, actor=actor.name, seed=0, metrics=metrics
    )
    return trace, metrics, layout, config


def decoded(path) -> np.ndarray:
    import imageio.v2 as iio

    reader = iio.get_reader(str(path), format="FFMPEG")
    try:
        return np.stack([frame for frame in reader])  # noqa: C416 - list() trusts the reader's length hint
    finally:
        reader.close()


def refused(capsys, *argv) -> str:
    assert main(list(argv)) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("agvsim: error: "), lines
    return lines[0]


# ---------------------------------------------------------------------- the file
def test_a_saved_trace_loads_back_equal(tmp_path):
    trace, metrics, layout, config = saved(tmp_path / "t.npz")
    back = load_trace(tmp_path / "t.npz")
    assert back.trace.events == trace.events and len(trace.events) > 0
    for name in ARRAYS:
        got, want = getattr(back.trace, name), getattr(trace, name)
        assert got.dtype == want.dtype and np.array_equal(got, want), name
    assert back.trace.poses is None and back.trace.times is None
    assert (back.layout, back.config, back.world, back.actor, back.seed, back.episode) == (
        layout, config, "grid", "shortest-path", 0, 0,
    )  # fmt: skip
    assert back.step_time == config.cell_size / config.speed and back.steps == len(trace.moves)
    assert back.metrics.keys() == metrics.keys() and back.metrics["tasks_done"] >= 1
    assert all(
        back.metrics[k] == v or (v != v and back.metrics[k] != back.metrics[k]) for k, v in metrics.items()
    )


def test_the_same_trace_gives_the_same_bytes(tmp_path):
    trace, metrics, layout, config, actor = recorded()
    kwargs = dict(layout=layout, config=config, world="grid", actor=actor.name, seed=0, metrics=metrics)
    first = save_trace(tmp_path / "a.npz", trace, **kwargs).read_bytes()
    again = recorded()[0]  # recorded afresh: the seed rule makes it the same episode
    assert save_trace(tmp_path / "b.npz", again, **kwargs).read_bytes() == first
    other = recorded(seed=1)[0]
    assert save_trace(tmp_path / "c.npz", other, **kwargs).read_bytes() != first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz", "b.npz", "c.npz"]  # no temp files


def rewrite(path, change) -> None:
    """Rewrite trace ``path`` with ``change(members, header)`` applied (a foreign or damaged file)."""
    with np.load(path) as npz:
        members = {name: npz[name] for name in npz.files}
    header = json.loads(members.pop("header").tobytes())
    change(members, header)
    buffer = io.BytesIO()
    np.savez(buffer, header=np.frombuffer(json.dumps(header).encode(), np.uint8), **members)
    path.write_bytes(buffer.getvalue())


@pytest.mark.parametrize(
    ("damage", "says"),
    [
        ("missing", "trace file not found"),
        ("random", "not an agvsim trace (not an .npz file)"),
        ("foreign", "not an agvsim trace (no 'agvsim-trace' header)"),
        ("version", "trace version 7 is not 1"),
        ("no targets", "trace has no 'targets' array"),
        ("short moves", "trace 'moves' has shape (17, 3), expected [18, 3] (18 steps)"),
        ("bad cell", "trace 'cells' at step 4, AGV 1 holds cell 9999, outside the layout's 0..62"),
        ("edited layout", "embedded layout does not match its sha256"),
    ],
)
def test_bad_trace_files_are_one_line_errors_naming_the_file(tmp_path, damage, says):
    path = tmp_path / "t.npz"
    saved(path)
    if damage == "missing":
        path.unlink()
    elif damage == "random":
        path.write_bytes(np.random.default_rng(0).bytes(500))
    elif damage == "foreign":
        buffer = io.BytesIO()
        np.savez(buffer, cells=np.zeros((3, 2), np.int64))
        path.write_bytes(buffer.getvalue())
    else:
        changes = {
            "version": lambda m, h: h.update(version=7),
            "no targets": lambda m, h: m.pop("targets"),
            "short moves": lambda m, h: m.update(moves=m["moves"][1:]),
            "bad cell": lambda m, h: m["cells"].__setitem__((4, 1), 9999),
            "edited layout": lambda m, h: h["layout"]["data"].update(name="elsewhere"),
        }
        rewrite(path, changes[damage])
    with pytest.raises(TraceError) as err:
        load_trace(path)
    message = str(err.value)
    assert message.startswith(str(path)) and says in message and "\n" not in message, message


def test_a_file_written_by_save_trace_is_a_plain_npz(tmp_path):
    saved(tmp_path / "t.npz")
    with zipfile.ZipFile(tmp_path / "t.npz") as archive:
        assert {info.date_time for info in archive.infolist()} == {(1980, 1, 1, 0, 0, 0)}  # no clock
    with np.load(tmp_path / "t.npz", allow_pickle=False) as npz:
        assert {"header", "cells", "events", "io_open"} <= set(npz.files)


# ---------------------------------------------------------------------- grid replay
def test_grid_replay_draws_the_frames_the_live_render_drew(tmp_path):
    trace, metrics, layout, config, actor = recorded("shortest-path", n_agvs=6, max_steps=25, seed=1)
    assert {"conflict", "task_done"} <= {kind for _, _, kind in trace.events}  # rings, counts drawn
    save_trace(
        tmp_path / "t.npz", trace, layout=layout, config=config, world="grid", actor=actor.name, seed=1
    )
    raster = GridRasterizer(layout, width=160, height=160)
    live, trails = [], TrailRecorder(16)

    def emit(world, highlight=None):
        trails.record(world)
        live.append(raster.frame(world, highlight=highlight, trails=trails))

    run_episodes(make_world("grid", layout, config), actor, 1, seed=1, hooks=[GridFrames(emit)])
    replayed = list(grid_trace_frames(TraceWorld(load_trace(tmp_path / "t.npz")), raster))
    assert len(replayed) == len(live) == len(trace.moves) + 1
    assert all(np.array_equal(a, b) for a, b in zip(replayed, live, strict=True))


def test_render_trace_writes_the_video_render_writes_for_that_seed(capsys, tmp_path):
    run_argv = ["--policy", "shortest-path", "--layout", "small", "--n-agvs", "3", "--max-steps", "20"]
    size = ["--width", "160", "--height", "160", "--quiet"]
    trace_file = tmp_path / "ep0.npz"
    assert main(["evaluate", *run_argv, "--episodes", "2", "--save-trace", str(trace_file), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["trace"] == str(trace_file)
    assert main(["render", "--world", "grid", *run_argv, *size, "--out", str(tmp_path / "live.mp4")]) == 0
    assert main(["render", "--trace", str(trace_file), *size, "--out", str(tmp_path / "replay.mp4")]) == 0
    steps = len(load_trace(trace_file).trace.moves)
    assert read_video(tmp_path / "replay.mp4") == (steps + 1, (160, 160), 8.0)
    assert np.array_equal(decoded(tmp_path / "replay.mp4"), decoded(tmp_path / "live.mp4"))
    assert (
        main(["render", "--trace", str(trace_file), *size, "--steps", "5", "--out", str(tmp_path / "s.mp4")])
        == 0
    )
    assert read_video(tmp_path / "s.mp4")[0] == 6


RUN_FLAGS = [
    ["--policy", "random"], ["--seed", "3"], ["--n-agvs", "4"], ["--lifelong"], ["--layout", "small"],
    ["--max-steps", "20"], ["--checkpoint", "assets/checkpoints/generalist-5agv-lstm.pt"],
    # the default values, typed: a trace cannot honour them either (they choose another episode)
    ["--seed", "0"], ["--n-agvs", "5"], ["--layout", "paper"], ["--max-steps", "50"],
]  # fmt: skip


@pytest.mark.parametrize("flag", RUN_FLAGS, ids=" ".join)
def test_run_flags_with_trace_are_refused(capsys, tmp_path, flag):
    saved(tmp_path / "t.npz")
    line = refused(
        capsys, "render", "--trace", str(tmp_path / "t.npz"), *flag, "--out", str(tmp_path / "x.mp4")
    )
    assert flag[0] in line and "--trace" in line
    assert not (tmp_path / "x.mp4").exists()


PHYSICS_FLAGS = [
    ["--camera", "top"],
    ["--camera", "follow"],
    ["--follow-agv", "0"],
    ["--speed", "2"],
    ["--shadows"],
]


@pytest.mark.parametrize("flag", PHYSICS_FLAGS, ids=" ".join)
def test_physics_flags_with_a_grid_trace_are_refused(capsys, tmp_path, flag):
    """The raster has no camera, speed or shadows: typed (default value or not), they are refused."""
    saved(tmp_path / "t.npz")
    line = refused(
        capsys, "render", "--trace", str(tmp_path / "t.npz"), *flag, "--out", str(tmp_path / "x.mp4")
    )
    assert flag[0] in line and "grid raster (a grid trace)" in line
    assert not (tmp_path / "x.mp4").exists()


@pytest.mark.parametrize("world", ["physics", "side-by-side"])
def test_a_grid_trace_refuses_a_physics_film_asked_for(capsys, tmp_path, world):
    saved(tmp_path / "t.npz")
    line = refused(capsys, "render", "--trace", str(tmp_path / "t.npz"), "--world", world)
    assert "a grid trace has no" in line and "drop --world" in line


@pytest.mark.parametrize("flag", PHYSICS_FLAGS, ids=" ".join)
def test_physics_flags_with_a_grid_rollout_are_refused(capsys, tmp_path, flag):
    for world in ("grid", "async-grid"):
        line = refused(capsys, "render", "--world", world, *flag, "--out", str(tmp_path / "x.mp4"))
        assert flag[0] in line and f"--world {world} draws the grid as a raster" in line
    assert not (tmp_path / "x.mp4").exists()


def test_render_of_a_bad_trace_is_one_line(capsys, tmp_path):
    (tmp_path / "t.npz").write_text("not a trace")
    assert "not an agvsim trace" in refused(
        capsys, "render", "--trace", str(tmp_path / "t.npz"), "--world", "grid"
    )


# ---------------------------------------------------------------------- physics replay
def test_poses_are_interpolated_linearly_and_yaw_the_short_way():
    times = np.array([0.0, 2.0, 4.0])
    poses = np.zeros((3, 1, 3))
    poses[1] = [1.0, 0.0, 3.0]
    poses[2] = [1.0, 2.0, -3.0]  # 3 rad to -3 rad: 0.28 rad through pi, not 6 rad back
    xy, yaw = _pose_at(times, poses, 1.0, last=2)
    assert np.allclose(xy, [[0.5, 0.0]]) and np.allclose(yaw, [1.5])
    xy, yaw = _pose_at(times, poses, 3.0, last=2)
    assert np.allclose(xy, [[1.0, 1.0]]) and np.allclose(np.cos(yaw), np.cos(np.pi))
    xy, _ = _pose_at(times, poses, 4.0, last=2)
    assert np.allclose(xy, [[1.0, 2.0]])


def test_physics_trace_replays_in_mujoco_with_the_recorded_poses(capsys, tmp_path, monkeypatch):
    from agvsim.render import RenderUnavailable, check_egl

    monkeypatch.setenv("MUJOCO_GL", "egl")
    try:
        check_egl()
    except RenderUnavailable as err:
        pytest.skip(f"EGL unavailable: {str(err).splitlines()[0]}")
    from agvsim.render import physics_view

    trace = saved(tmp_path / "p.npz", n_agvs=2, max_steps=2, world="physics")[0]
    shown = []
    frame = physics_view.PhysicsView.frame

    def spy(self, *args, **kwargs):  # where the AGVs stand in each frame drawn
        shown.append(self.data.xpos[self._chassis_body, :2].copy())
        return frame(self, *args, **kwargs)

    monkeypatch.setattr(physics_view.PhysicsView, "frame", spy)
    out = tmp_path / "p.mp4"
    argv = ["render", "--trace", str(tmp_path / "p.npz"), "--width", "160", "--height", "128", "--fps", "2"]
    assert main([*argv, "--speed", "2", "--quiet", "--out", str(out)]) == 0
    frames = 1 + int(np.floor(trace.times[-1] - trace.times[0] + 1e-9))  # one per simulated second
    assert read_video(out) == (frames, (128, 160), 2.0) and len(shown) == frames
    for j, xy in enumerate(shown):  # frame j is at j simulated seconds: the poses between the steps'
        t = trace.times[0] + j
        for i in range(2):
            want = [np.interp(t, trace.times, trace.poses[:, i, axis]) for axis in (0, 1)]
            assert np.allclose(xy[i], want, atol=1e-6), (j, i)
    capsys.readouterr()


def test_evaluate_saves_the_greedy_episode_0_of_a_checkpoint(tmp_path, tiny_checkpoint, capsys):
    checkpoint = tiny_checkpoint(n_agvs=2, max_steps=6)
    trace_file = tmp_path / "ck.npz"
    argv = ["evaluate", "--checkpoint", str(checkpoint), "--episodes", "2", "--seed", "4"]
    assert main([*argv, "--save-trace", str(trace_file), "--json"]) == 0
    evaluated = json.loads(capsys.readouterr().out)["runs"]["greedy"][0]
    saved = load_trace(trace_file)
    assert "greedy" in saved.actor and (saved.seed, saved.episode) == (4, 0)
    plain = {k: None if v != v else v for k, v in saved.metrics.items()}  # --json writes NaN as null
    assert plain == evaluated  # the episode evaluated, not another one


# ---------------------------------------------------------------------- impossible states
@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    """``{world: trace file}`` written by ``agvsim evaluate --save-trace`` (small layout, 3 AGVs)."""
    folder = tmp_path_factory.mktemp("evaluated")
    argv = ["--policy", "shortest-path", "--layout", "small", "--n-agvs", "3", "--episodes", "1"]
    files = {}
    for world, steps in (("grid", "20"), ("physics", "4")):
        files[world] = folder / f"{world}.npz"
        run = ["evaluate", *argv, "--world", world, "--max-steps", steps, "--save-trace", str(files[world])]
        assert main([*run, "--json"]) == 0
    return files


def shelf_cell(layout) -> int:
    return int(np.flatnonzero(~layout.passable)[0])


def set_at(name, index, value):
    """A change for :func:`rewrite`: member ``name`` holds ``value`` at ``index``."""

    def change(members, header):
        members[name] = members[name].copy()
        members[name][index] = value(members) if callable(value) else value

    return change


STATES = {
    "on a shelf": (
        "grid", lambda lay: set_at("cells", (3, 1), shelf_cell(lay)),
        "trace 'cells' at step 3, AGV 1 holds cell {shelf} (row 1, col 1), a shelf or obstacle",
    ),
    "heading into a shelf": (
        "grid", lambda lay: set_at("targets", (2, 0), shelf_cell(lay)),
        "trace 'targets' at step 2, AGV 0 holds cell {shelf} (row 1, col 1), a shelf or obstacle",
    ),
    "two in one cell": (
        "grid", lambda lay: set_at("cells", (2, 2), lambda m: m["cells"][2, 0]),
        "trace 'cells' at step 2, AGV 0 shares cell",
    ),
    "off the layout": (
        "grid", lambda lay: set_at("cells", (5, 2), -3),
        "trace 'cells' at step 5, AGV 2 holds cell -3, outside the layout's 0..62",
    ),
    "phase 99": ("grid", lambda lay: set_at("phases", (4, 2), 99), "trace 'phases' at step 4, AGV 2 holds 99, outside 0..3"),
    "kind 7": ("grid", lambda lay: set_at("kinds", (0, 1), 7), "trace 'kinds' at step 0, AGV 1 holds 7, outside 0..1"),
    "move 5": ("grid", lambda lay: set_at("moves", (0, 1), 5), "trace 'moves' at step 1, AGV 1 holds 5, outside 0..4"),
    "move -1": ("grid", lambda lay: set_at("moves", (6, 0), -1), "trace 'moves' at step 7, AGV 0 holds -1, outside 0..4"),
    "event of AGV 9": (
        "grid", lambda lay: set_at("events", (0, 1), 9), "trace 'events' at step", "names AGV 9, outside 0..2",
    ),
    "NaN pose": (
        "physics", lambda lay: set_at("poses", (2, 1, 0), np.nan), "trace 'poses' at step 2, AGV 1 holds (nan, ",
    ),
    "pose at 1e9": (
        "physics", lambda lay: set_at("poses", (1, 2, 1), 1e9),
        "trace 'poses' at step 1, AGV 2 holds y = 1e+09 m, off the 7 m floor",
    ),
    "yaw of 100 rad": (
        "physics", lambda lay: set_at("poses", (3, 0, 2), 100.0),
        "trace 'poses' at step 3, AGV 0 holds yaw 100 rad, beyond +-2 pi",
    ),
    "negative time": ("physics", lambda lay: set_at("times", 0, -1.0), "trace 'times' at step 0 holds -1 s"),
    "time going back": (
        "physics", lambda lay: set_at("times", 3, lambda m: m["times"][2] - 0.5), "trace 'times' at step 3 goes back",
    ),
    "infinite time": ("physics", lambda lay: set_at("times", 2, np.inf), "trace 'times' at step 2 holds inf s"),
    "negative contacts": (
        "physics", lambda lay: set_at("contacts", (1, 2, 0), -4), "trace 'contacts' at step 2, AGV 2 holds negative",
    ),
}  # fmt: skip


def test_traces_written_by_evaluate_hold_only_possible_states(evaluated):
    for world, path in evaluated.items():
        saved_trace = load_trace(path)
        assert saved_trace.world == world and saved_trace.steps >= 2


@pytest.mark.parametrize("case", sorted(STATES))
def test_an_impossible_state_is_one_line_naming_the_array_the_step_and_the_agv(
    capsys, tmp_path, evaluated, case
):
    world, change, *says = STATES[case]
    path = tmp_path / "t.npz"
    path.write_bytes(evaluated[world].read_bytes())
    layout = load_trace(path).layout
    rewrite(path, change(layout))
    with pytest.raises(TraceError) as err:
        load_trace(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and "\n" not in message, message
    for part in says:
        assert part.format(shelf=shelf_cell(layout)) in message, message
    line = refused(
        capsys, "render", "--trace", str(path), "--world", "grid", "--out", str(tmp_path / "x.mp4")
    )
    assert message in line and not (tmp_path / "x.mp4").exists()


def test_two_agvs_may_share_a_cell_only_where_physics_runs_out_of_step(tmp_path):
    """Asynchronous physics records the cell an AGV's centre is in: two small AGVs can be in one."""
    trace, metrics, layout, config, actor = recorded(n_agvs=3, max_steps=6)
    trace.cells[2, 1] = trace.cells[2, 0]
    with pytest.raises(ValueError, match="trace 'cells' at step 2, AGV 0 shares cell"):
        save_trace(tmp_path / "t.npz", trace, layout=layout, config=config, world="grid", actor="x", seed=0)
    from agvsim.traces import check_states

    arrays = {name: getattr(trace, name) for name in ("cells", "targets", "moves", "phases", "kinds")}
    arrays["events"] = np.zeros((0, 3), np.int64)
    check_states(arrays, layout, world="physics", execution="async")
    with pytest.raises(TraceError, match="shares cell"):
        check_states(arrays, layout, world="physics", execution="lockstep")
