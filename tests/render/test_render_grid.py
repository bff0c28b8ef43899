"""Grid rendering: palette and AGV states, the raster, trails, video files, the rollout renderer."""

from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np
import pytest

from agvsim.grid import GridConfig, GridCore
from agvsim.grid.core import IDLE, LEG1, LEG2, PARK
from agvsim.layout import Layout
from agvsim.policies import ShortestPath
from agvsim.render import (
    GridRasterizer,
    TrailRecorder,
    VideoWriter,
    read_video,
    render_grid_rollout,
    side_by_side,
)
from agvsim.render import palette as pal


def run_core(preset: str = "small", n_agvs: int = 4, steps: int = 8, seed: int = 0):
    """A world after ``steps`` shortest-path steps, with its trails and the last step's conflicts."""
    layout = Layout.preset(preset)
    core = GridCore(layout, GridConfig(n_agvs=n_agvs, max_steps=100))
    _, mask = core.reset(seed=seed)
    trails = TrailRecorder(8)
    trails.record(core)
    rng, planner = np.random.default_rng(seed), ShortestPath(layout)
    highlight = np.zeros(n_agvs, dtype=bool)
    for _ in range(steps):
        before = core.counters["conflicts"][0].copy()
        mask = core.step(planner(rng, mask, core.pos, core.target)).mask
        trails.record(core)
        highlight = core.counters["conflicts"][0] > before
    return layout, core, trails, highlight


def states(core, env: int = 0) -> np.ndarray:
    return pal.agv_states(core.phase[env], core.task["kind"][env], core.failed[env], core.done[env])


# ---------------------------------------------------------------------- palette
def test_agv_states_fold_phase_and_task_kind():
    phase = np.array([LEG1, LEG2, LEG1, LEG2, PARK, IDLE, LEG1, IDLE])
    kind = np.array([0, 0, 1, 1, 0, 0, 0, 1])
    failed = np.array([0, 0, 0, 0, 0, 0, 1, 0], dtype=bool)
    done = np.array([0, 0, 0, 0, 0, 0, 0, 1], dtype=bool)
    got = pal.agv_states(phase, kind, failed, done)
    want = [pal.TO_SHELF, pal.TO_IO, pal.TO_IO, pal.TO_SHELF, pal.PARKING, pal.IDLE, pal.FAILED, pal.IDLE]
    assert got.tolist() == want
    assert [pal.STATE_NAMES[s] for s in want[:5]] == ["to_shelf", "to_io", "to_io", "to_shelf", "parking"]
    batched = pal.agv_states(
        phase.reshape(2, 4), kind.reshape(2, 4), failed.reshape(2, 4), done.reshape(2, 4)
    )
    assert batched.reshape(-1).tolist() == want
    assert pal.rgb8((1.0, 0.5, 0.0)) == (255, 128, 0)
    assert len({tuple(c) for c in pal.STATE_COLORS_8}) == len(pal.STATE_NAMES)


# ---------------------------------------------------------------------- raster
def test_frames_are_rich_uint8_and_sized_in_multiples_of_16():
    layout, core, trails, hl = run_core()
    frame = GridRasterizer(layout).frame(core, highlight=hl, trails=trails)
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] % 16 == 0 and frame.shape[1] % 16 == 0
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 50
    ras = GridRasterizer(Layout.preset("paper"), width=640, height=480)
    assert ras.size == (480, 640) and ras.legend
    with pytest.raises(ValueError, match="multiple of 16"):
        GridRasterizer(layout, width=630)


def test_agvs_are_drawn_in_their_state_colour_where_they_stand():
    layout, core, trails, hl = run_core(n_agvs=4)
    core.fail_agv(0, 1)
    st = states(core)
    assert st[1] == pal.FAILED and len(set(st.tolist())) >= 2
    plain = GridRasterizer(layout, labels=False)
    frame = plain.frame(core, trails=trails)
    ys, xs = plain.cell_center(core.pos[0])
    for i in range(core.n_agvs):
        assert tuple(frame[ys[i], xs[i]]) == tuple(pal.STATE_COLORS_8[st[i]]), f"AGV {i}"
    # With index labels the disc is still mostly the state colour.
    labelled = GridRasterizer(layout)
    frame = labelled.frame(core, trails=trails)
    r = labelled.cell_px // 4
    for i in range(core.n_agvs):
        patch = frame[ys[i] - r : ys[i] + r + 1, xs[i] - r : xs[i] + r + 1].reshape(-1, 3)
        colours, counts = np.unique(patch, axis=0, return_counts=True)
        assert tuple(colours[counts.argmax()]) == tuple(pal.STATE_COLORS_8[st[i]]), f"AGV {i}"


def test_targets_trails_and_conflict_rings_are_drawn():
    layout, core, trails, _ = run_core(n_agvs=4, steps=6)
    ras = GridRasterizer(layout, labels=False)
    frame = ras.frame(core, trails=trails)
    st = states(core)
    cp, inset = ras.cell_px, ras._target_inset
    on_duty = np.flatnonzero(np.isin(st, (pal.TO_SHELF, pal.TO_IO, pal.PARKING)))
    assert len(on_duty)
    for i in on_duty:  # the outline square's corner, in the colour of an AGV heading there
        r, c = divmod(int(core.target[0, i]), layout.width)
        corner = frame[ras.oy + r * cp + inset, ras.ox + c * cp + inset]
        heading_there = core.target[0] == core.target[0, i]
        assert tuple(corner) in {
            tuple(pal.STATE_COLORS_8[s])
            for s in st[heading_there & np.isin(st, (pal.TO_SHELF, pal.TO_IO, pal.PARKING))]
        }
    # Trails: the cell an AGV came from is no longer plain floor.
    cells, valid = trails.trail(0)
    floor = pal.rgb8(pal.FLOOR)
    checked = 0
    for i in range(core.n_agvs):
        if valid[i, 1] and cells[i, 1] not in core.pos[0]:
            y, x = ras.cell_center(cells[i, 1])
            assert tuple(frame[y, x]) != floor
            checked += 1
    assert checked
    assert not np.array_equal(frame, ras.frame(core))  # without trails
    # Conflict ring: red just outside the disc, only when highlighted.
    hl = np.zeros(core.n_agvs, dtype=bool)
    hl[2] = True
    y, x = ras.cell_center(core.pos[0, 2])
    probe = (y - (cp // 2 - 1), x)  # a pixel row inside the ring, clear of its anti-aliased edges
    ringed = ras.frame(core, highlight=hl)
    assert tuple(ringed[probe]) == pal.rgb8(pal.CONFLICT)
    assert tuple(ras.frame(core)[probe]) != pal.rgb8(pal.CONFLICT)


def test_closed_io_points_change_colour():
    layout, core, _, _ = run_core(steps=0)
    ras = GridRasterizer(layout)
    p = layout.io_points[0]
    px = (ras.oy + p.row * ras.cell_px + 3, ras.ox + p.col * ras.cell_px + 3)
    assert tuple(ras.frame(core)[px]) == pal.rgb8(pal.OUTPUT_POINT)
    core.set_io(0, 0, False)
    assert tuple(ras.frame(core)[px]) == pal.rgb8(pal.CLOSED_IO)


def test_trail_recorder_keeps_the_last_distinct_cells_and_restarts_on_reset():
    world = SimpleNamespace(pos=np.array([[5, 9]]), t=np.array([0]))
    rec = TrailRecorder(3)
    rec.record(world)
    for t, cells in enumerate(([6, 9], [7, 9], [7, 9], [8, 10]), start=1):
        world.pos, world.t = np.array([cells]), np.array([t])
        rec.record(world)
    cells, valid = rec.trail(0)
    assert cells[0].tolist() == [8, 7, 6] and valid[0].all()  # the wait added nothing; 5 fell out
    assert cells[1, :2].tolist() == [10, 9] and valid[1].tolist() == [True, True, False]
    world.pos, world.t = np.array([[1, 2]]), np.array([0])  # reset
    rec.record(world)
    cells, valid = rec.trail(0)
    assert cells[:, 0].tolist() == [1, 2] and valid.sum() == 2


def test_side_by_side_pads_and_separates():
    left = np.full((48, 64, 3), 10, dtype=np.uint8)
    right = np.full((80, 32, 3), 200, dtype=np.uint8)
    both = side_by_side(left, right)
    assert both.shape == (80, 64 + 16 + 32, 3)
    assert (both[16:64, :64] == 10).all() and (both[:, 80:] == 200).all()
    assert tuple(both[0, 70]) == pal.rgb8(pal.BACKGROUND)


# ---------------------------------------------------------------------- video files
def frames(n: int, h: int = 96, w: int = 128) -> list[np.ndarray]:
    out = []
    for k in range(n):
        f = np.zeros((h, w, 3), dtype=np.uint8)
        f[:, : (k + 1) * w // n] = (40 * k % 255, 120, 200)
        out.append(f)
    return out


def test_mp4_and_gif_decode_with_the_expected_frames_size_and_rate(tmp_path):
    with VideoWriter(tmp_path / "v.mp4", fps=8) as w:
        for f in frames(12):
            w.append(f)
    assert read_video(tmp_path / "v.mp4") == (12, (96, 128), 8.0)
    with VideoWriter(tmp_path / "v.gif", fps=10, stride=2, scale=0.5) as w:
        for f in frames(12):
            w.append(f)
    n, size, fps = read_video(tmp_path / "v.gif")
    assert (n, size) == (6, (48, 64)) and fps == pytest.approx(5, rel=0.05)
    assert sorted(os.listdir(tmp_path)) == ["v.gif", "v.mp4"]
    with VideoWriter(tmp_path / "odd.mp4", fps=8) as w:  # padded, not rescaled, to multiples of 16
        w.append(np.zeros((50, 70, 3), dtype=np.uint8))
    assert read_video(tmp_path / "odd.mp4")[1] == (64, 80)


@pytest.mark.parametrize("name", ["v.mp4", "v.gif"])
def test_a_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(b"old video")
    with pytest.raises(RuntimeError, match="boom"), VideoWriter(path, fps=8) as w:
        for f in frames(4):
            w.append(f)
        raise RuntimeError("boom")
    assert path.read_bytes() == b"old video"
    assert os.listdir(tmp_path) == [name]
    with pytest.raises(ValueError, match="differs"), VideoWriter(path, fps=8) as w:
        w.append(frames(1)[0])
        w.append(np.zeros((32, 32, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match="no frames"), VideoWriter(path, fps=8):
        pass
    assert path.read_bytes() == b"old video" and os.listdir(tmp_path) == [name]


# ---------------------------------------------------------------------- rollouts
def test_render_grid_rollout_end_to_end(tmp_path):
    out = tmp_path / "renders" / "small.mp4"
    info = render_grid_rollout(
        "small",
        GridConfig(n_agvs=3, lifelong=True),
        policy="shortest-path",
        steps=20,
        out=out,
        gif=True,
        progress=False,
    )
    assert info["frames"] == 21 and info["path"] == out and info["gif"] == out.with_suffix(".gif")
    assert read_video(out) == (21, info["size"], 8.0)
    n, (h, w), _ = read_video(info["gif"])
    assert n == 21 and h % 16 == 0 and w % 16 == 0
    assert info["render_fps"] > 0 and info["metrics"]["steps"] == 20
    assert sorted(os.listdir(out.parent)) == ["small.gif", "small.mp4"]


def test_same_seed_renders_the_same_frames(tmp_path):
    def render(name: str, seed: int) -> bytes:
        path = tmp_path / name
        render_grid_rollout("small", GridConfig(n_agvs=3), steps=10, seed=seed, out=path, progress=False)
        return path.read_bytes()

    a = render("a.gif", 3)
    assert a == render("b.gif", 3)
    assert a != render("c.gif", 4)


def test_a_checkpoint_policy_renders_greedily(tmp_path, tiny_checkpoint):
    ckpt = tiny_checkpoint(n_agvs=3, max_steps=10)
    info = render_grid_rollout(checkpoint=ckpt, out=tmp_path / "p.mp4", progress=False)
    assert info["frames"] == 11 and read_video(tmp_path / "p.mp4")[0] == 11
    with pytest.raises(ValueError, match="trained on layout"):
        render_grid_rollout("paper", checkpoint=ckpt, out=tmp_path / "q.mp4", progress=False)


@pytest.mark.parametrize(("width", "height"), [(640, 480), (320, 320), (800, 160)])
def test_a_grid_gif_follows_the_frame_size_asked_for(tmp_path, capsys, width, height):
    """The GIF is the video's frame at half size, whatever --width and --height say (the aspect too)."""
    from agvsim.cli import main

    out = tmp_path / "v.mp4"
    args = [
        "render",
        "--world",
        "grid",
        "--layout",
        "small",
        "--n-agvs",
        "2",
        "--steps",
        "2",
        "--gif",
        "--quiet",
    ]
    assert main([*args, "--width", str(width), "--height", str(height), "--out", str(out)]) == 0
    assert read_video(out)[1] == (height, width)
    assert read_video(out.with_suffix(".gif"))[1] == (height // 2, width // 2)
    assert (
        main([*args, "--width", str(width), "--height", str(height), "--out", str(tmp_path / "g.gif")]) == 0
    )
    assert read_video(tmp_path / "g.gif")[1] == (height // 2, width // 2)  # a GIF alone: the same


def test_the_film_rings_the_agvs_of_the_steps_conflict_events():
    """GridFrames reads each step's ``conflict`` events (agvsim.worlds.StepEvents), not counters."""
    from agvsim.actors import resolve_actor
    from agvsim.episode import Hook, run_episodes
    from agvsim.render.grid_film import GridFrames
    from agvsim.worlds import make_world

    actor, layout, config = resolve_actor("shortest-path", None, "small", GridConfig(n_agvs=6, max_steps=25))
    rings, events = [], []

    class Events(Hook):
        def on_step(self, world, actions, result, running):
            events.append(result.events.conflict.copy())

    def emit(world, highlight=None):
        rings.append(None if highlight is None else highlight.copy())

    run_episodes(make_world("grid", layout, config), actor, 1, seed=1, hooks=[GridFrames(emit), Events()])
    assert rings[0] is None and len(rings) == len(events) + 1
    assert all(np.array_equal(r, e) for r, e in zip(rings[1:], events, strict=True))
    assert any(e.any() for e in events)  # there were rings to draw


def test_render_draws_an_async_grid_episode_with_the_raster(tmp_path, capsys):
    """``render --world async-grid`` plays episode 0 of the seed in that world, as rollout does."""
    import json

    from agvsim.cli import main

    run_argv = ["--policy", "shortest-path", "--layout", "small", "--n-agvs", "4", "--max-steps", "15"]
    out = tmp_path / "a.mp4"
    argv = ["render", "--world", "async-grid", *run_argv, "--seed", "2", "--width", "160", "--height", "160"]
    assert main([*argv, "--quiet", "--json", "--out", str(out)]) == 0
    film = json.loads(capsys.readouterr().out)
    assert (
        main(["rollout", "--world", "async-grid", *run_argv, "--seed", "2", "--episodes", "1", "--json"]) == 0
    )
    played = json.loads(capsys.readouterr().out)["episodes"][0]
    assert film["metrics"] == played
    assert read_video(out) == (film["steps"] + 1, (160, 160), 8.0)
    assert main(["rollout", "--world", "grid", *run_argv, "--seed", "2", "--episodes", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"][0] != played  # another world, not the grid


def test_render_execution_adg_films_the_episode_rollout_plays(tmp_path, capsys):
    """``render --execution adg`` films the actor under ADG execution: the episode ``rollout
    --execution adg`` plays (not the bare actor's), with its planned against executed makespan;
    a bad name or window is refused in one line before any file exists."""
    import json

    from agvsim.cli import main

    run_argv = ["--policy", "shortest-path", "--layout", "small", "--n-agvs", "4", "--max-steps", "15"]
    run_argv += ["--seed", "2"]
    adg = ["--execution", "adg", "--execution-window", "4"]
    out = tmp_path / "a.mp4"
    argv = ["render", "--world", "async-grid", *run_argv, "--width", "160", "--height", "160", "--quiet"]
    assert main([*argv, *adg, "--json", "--out", str(out)]) == 0
    film = json.loads(capsys.readouterr().out)
    rollout = ["rollout", "--world", "async-grid", *run_argv, "--episodes", "1", "--json"]
    assert main([*rollout, *adg]) == 0
    played = json.loads(capsys.readouterr().out)
    assert film["metrics"] == played["episodes"][0] and film["adg_makespan"] == played["adg_makespan_env0"]
    assert main(rollout) == 0
    assert json.loads(capsys.readouterr().out)["episodes"][0] != played["episodes"][0]  # the rule changed it
    assert read_video(out) == (film["steps"] + 1, (160, 160), 8.0)
    bad_out = tmp_path / "b.mp4"
    for bad in (["--execution", "fast"], ["--execution-window", "2"], [*adg[:2], "--execution-window", "0"]):
        assert main([*argv, *bad, "--out", str(bad_out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--execution" in err[0] and not bad_out.exists(), err
