"""Physics rendering: EGL set-up, MuJoCo frames with in-scene overlays, the frame tap, videos."""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

from agvsim.grid import GridConfig
from agvsim.layout import Cell, Layout
from agvsim.moves import Move
from agvsim.physics.frames import cell_to_xy
from agvsim.physics.world import PhysicsCore
from agvsim.policies import ShortestPath
from agvsim.render import palette as pal
from agvsim.render import read_video
from agvsim.render.egl import RenderUnavailable, check_egl, ensure_egl
from agvsim.render.physics_film import FrameTap, bench_render, render_physics_rollout, side_by_side_size
from agvsim.render.physics_view import PhysicsView


@pytest.fixture(scope="module")
def egl() -> str:
    """The OpenGL renderer behind EGL; skips the test when EGL is unavailable (CI installs the
    packages, so there it runs). Checked lazily: collecting this file creates no GL context."""
    try:
        return check_egl()
    except RenderUnavailable as err:
        pytest.skip(f"EGL unavailable: {str(err).splitlines()[0]}")


needs_egl = pytest.mark.usefixtures("egl")


def drive(core: PhysicsCore, view: PhysicsView | None, steps: int, seed: int = 0, interval: float = 0.1):
    """``steps`` shortest-path steps, recording the view (trails, contacts) along the way."""
    rng, planner = np.random.default_rng(seed), ShortestPath(core.layout)
    mask = core.observe()[1]
    on_frame = (lambda copies: view.frame()) if view is not None else (lambda copies: None)
    with FrameTap(core, interval, on_frame, None if view is None else view.observe) as tap:
        tap.poll()
        for _ in range(steps):
            mask = core.step(planner(rng, mask, core.pos, core.target)).mask
    return tap


def small_core(n_agvs: int = 4, seed: int = 0, **kwargs) -> PhysicsCore:
    core = PhysicsCore(Layout.preset("small"), GridConfig(n_agvs=n_agvs, max_steps=50), **kwargs)
    core.reset(seed=seed)
    return core


def states(core) -> np.ndarray:
    return pal.agv_states(core.phase[0], core.task["kind"][0], core.failed[0], core.done[0])


def top_camera_pixels(view: PhysicsView, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of world points in the top view, from MuJoCo's own camera of the last frame: it
    is orthographic, so metres map to pixels by the viewport height over the frustum height."""
    cam = view.scene.camera[0]
    assert cam.orthographic
    vp = view.viewport
    scale = vp.height / (cam.frustum_top - cam.frustum_bottom)
    col = vp.left + vp.width / 2 + (xy[:, 0] - cam.pos[0]) * scale
    row = view.height - (vp.bottom + vp.height / 2 + (xy[:, 1] - cam.pos[1]) * scale)
    return row, col


def pixel(frame: np.ndarray, row, col) -> np.ndarray:
    return frame[int(round(float(row))), int(round(float(col)))].astype(np.int64)


def nearest_state(rgb: np.ndarray) -> int:
    return int(np.argmin(np.abs(pal.STATE_COLORS_8.astype(np.int64) - rgb).sum(axis=1)))


# ---------------------------------------------------------------------- EGL
def test_ensure_egl_sets_the_backend_and_refuses_others(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    ensure_egl()
    assert os.environ["MUJOCO_GL"] == "egl"
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    with pytest.raises(RuntimeError, match="EGL only"):
        ensure_egl()
    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.setenv("PYOPENGL_PLATFORM", "glx")
    with pytest.raises(RuntimeError, match="PYOPENGL_PLATFORM"):
        ensure_egl()


def test_missing_egl_says_which_packages_to_install(monkeypatch):
    core = small_core(2)
    monkeypatch.setitem(sys.modules, "mujoco.egl", None)  # as if libEGL could not be loaded
    for attempt in (check_egl.__wrapped__, lambda: PhysicsView(core)):
        with pytest.raises(RenderUnavailable) as info:
            attempt()
        message = str(info.value)
        assert "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri" in message
        assert "OSMesa" in message and "not supported" in message


# ---------------------------------------------------------------------- frames
@pytest.mark.slow
@needs_egl
def test_frames_are_rich_for_every_camera():
    core = PhysicsCore(Layout.preset("paper"), GridConfig(n_agvs=10))
    core.reset(seed=0)
    for camera in ("top", "perspective", "follow"):
        with PhysicsView(core, 320, 240, camera=camera) as view:
            frame = view.frame()
        assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
        assert frame.std() > 20, camera
        assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 100, camera
    with pytest.raises(ValueError, match="multiple of 16"):
        PhysicsView(core, 630, 480)
    with pytest.raises(ValueError, match="camera"):
        PhysicsView(core, camera="side")


@needs_egl
def test_agvs_show_their_state_colour_where_their_poses_project():
    core = small_core(4)
    drive(core, None, 2)
    core.fail_agv(0, 1)
    with PhysicsView(core) as view:
        frame = view.frame()
        xy, _ = core.driver.poses()
        row, col = top_camera_pixels(view, xy)
        lid_z = np.full(len(xy), view._top_z - 0.01)
        p_row, p_col = view.project(np.column_stack([xy, lid_z]))
    np.testing.assert_allclose(p_row, row, atol=0.5)  # the view's projection agrees with MuJoCo's camera
    np.testing.assert_allclose(p_col, col, atol=0.5)
    want = states(core)
    assert want[1] == pal.FAILED and len(set(want.tolist())) >= 2
    for i in range(core.n_agvs):
        rgb = pixel(frame, row[i], col[i])
        assert np.abs(rgb - pal.STATE_COLORS_8[want[i]]).max() <= 40, (i, rgb)
        assert nearest_state(rgb) == want[i]


@pytest.mark.slow
@needs_egl
def test_target_rings_and_trails_are_drawn_in_the_agv_colour():
    core = small_core(4)
    view = PhysicsView(core)
    drive(core, view, 3)
    frame = view.frame()
    bare = PhysicsView(core, trail=0).frame()
    want = states(core)
    colors = pal.STATE_COLORS_8.astype(np.int64)
    # Target rings: the middle of the ring's edges on the target cell.
    xy, _ = core.driver.poses()
    occupied = set(core.pos[0].tolist())
    checked = 0
    for i in np.flatnonzero(np.isin(want, (pal.TO_SHELF, pal.TO_IO, pal.PARKING))):
        target = int(core.target[0, i])
        if target in occupied:
            continue
        centre = cell_to_xy(core.layout, target)
        edge = view._ring_half - view._ring_w / 2
        points = centre + np.array([[0, edge], [0, -edge], [edge, 0], [-edge, 0]])
        row, col = top_camera_pixels(view, points)
        hits = [
            np.abs(pixel(frame, r, c) - colors[want[i]]).max() <= 45 for r, c in zip(row, col, strict=True)
        ]
        assert sum(hits) >= 3, (i, target)
        checked += 1
    assert checked >= 1
    # Trails: half a metre behind each AGV that drove, the strip tints the floor towards its colour.
    tinted = 0
    for i in range(core.n_agvs):
        if view._trail_count[i] < 3:
            continue
        slot = (view._trail_head[i] - 2) % view.trail_len
        row, col = top_camera_pixels(view, view._trail[i, slot][None])
        with_trail, without = pixel(frame, row[0], col[0]), pixel(bare, row[0], col[0])
        if np.hypot(*(view._trail[i, slot] - xy).T).min() < 0.5:  # an AGV stands on it
            continue
        target = colors[want[i]]
        assert np.abs(with_trail - target).sum() < np.abs(without - target).sum(), i
        tinted += 1
    assert tinted >= 1
    view.close()


@needs_egl
def test_contacts_are_counted_and_highlighted_in_red():
    core = small_core(2, traffic_control=False)
    layout = core.layout
    free = set(np.flatnonzero(layout.kind.reshape(-1) == Cell.FREE).tolist())
    a = next(c for c in sorted(free) if c + 1 in free and (c + 1) % layout.width)
    core.driver.reset(np.array([a, a + 1]), np.array([0.0, np.pi]))  # nose to nose
    view = PhysicsView(core, labels=False)
    quiet = view.frame()
    with FrameTap(core, 0.1, lambda copies: None, view.observe):
        report = core.driver.macro_step(np.array([Move.EAST, Move.WEST]), 1.0, np.array([a, a + 1]))
    assert report.contact_ticks[:, -1].min() > 0  # the physics saw the AGVs touch
    assert view.contact_events == 2  # one contact each, however often it chattered
    frame = view.frame()
    view.close()
    xy, _ = core.driver.poses()
    row, col = top_camera_pixels(view, xy.mean(axis=0, keepdims=True))
    r, c = int(row[0]), int(col[0])
    near = (slice(max(r - 30, 0), r + 30), slice(max(c - 40, 0), c + 40))

    def red(img):
        return (np.abs(img[near].astype(np.int64) - pal.rgb8(pal.CONFLICT)).max(axis=-1) <= 40).sum()

    assert red(frame) > 30 and red(quiet) == 0
    assert "contacts 2" in view.status_text()


# ---------------------------------------------------------------------- the tap
@needs_egl
def test_frame_tap_follows_simulated_time_and_restores_the_stepper():
    core = small_core(3)
    stepper = core.driver._stepper
    copies = []
    tap = drive(core, None, 1, interval=0.5)
    assert "step" not in vars(stepper)
    assert tap.emitted == 1 + math.floor(core.data.time / 0.5 + 1e-9)
    t0 = core.data.time
    with FrameTap(core, 0.005, copies.append) as fine:  # 4 frames per 20 ms control tick
        fine.poll()
        mask = core.observe()[1]
        rng, planner = np.random.default_rng(1), ShortestPath(core.layout)
        core.step(planner(rng, mask, core.pos, core.target))
    assert sum(copies) == fine.emitted == 1 + math.floor((core.data.time - t0) / 0.005 + 1e-9)
    assert max(copies) == 4
    with pytest.raises(ZeroDivisionError), FrameTap(core, 0.1, lambda n: 1 / 0) as failing:
        failing.poll()  # a renderer error inside the tap still gives the stepper back
    assert "step" not in vars(stepper)


# ---------------------------------------------------------------------- videos
@pytest.mark.slow
@needs_egl
def test_render_physics_rollout_writes_videos_with_the_expected_frames(tmp_path):
    out = tmp_path / "physics.mp4"
    info = render_physics_rollout(
        "small",
        GridConfig(n_agvs=3, max_steps=20),
        policy="shortest-path",
        steps=3,
        fps=10,
        width=320,
        height=240,
        out=out,
        gif=True,
        progress=False,
    )
    frames = info["frames"]
    assert info["steps"] == 3 and info["sim_time"] > 1.0
    assert frames == 1 + math.floor(info["sim_time"] * 10 + 1e-9)
    assert read_video(out) == (frames, (240, 320), 10.0)
    n_gif, size_gif, fps_gif = read_video(tmp_path / "physics.gif")
    assert n_gif == math.ceil(frames / 2) and size_gif == (120, 160) and fps_gif == pytest.approx(5.0)
    assert info["metrics"]["sim_time"] == pytest.approx(info["sim_time"])
    assert info["dropped"] == 0


@pytest.mark.slow
@needs_egl
def test_side_by_side_rollout_shows_grid_and_physics(tmp_path):
    out = tmp_path / "both.mp4"
    info = render_physics_rollout(
        "small", GridConfig(n_agvs=2, max_steps=20), steps=2, fps=5, width=320, height=240,
        out=out, side_by_side=True, progress=False, speed=2.0,
    )  # fmt: skip
    size = side_by_side_size(Layout.preset("small"), 320, 240)
    assert info["size"] == size and size[0] == 240 and size[1] > 320 + 16
    assert info["frames"] == 1 + math.floor(info["sim_time"] * 5 / 2.0 + 1e-9)
    assert read_video(out) == (info["frames"], size, 5.0)


@pytest.mark.slow
@needs_egl
def test_a_film_of_asynchronous_physics_runs_to_the_episodes_end(tmp_path):
    """Out of step a step counts simulated time, not decisions: the film used to stop after
    ``max_steps`` of them (the 112 s episode of a validate report was shown for its first 45 %)."""
    from agvsim.actors import make_actor
    from agvsim.episode import run_episodes
    from agvsim.physics.asynchronous import AsyncPhysicsCore

    lay, config = Layout.preset("small"), GridConfig(n_agvs=2, max_steps=6)
    info = render_physics_rollout(
        lay, config, policy="shortest-path", fps=2, width=160, height=128, out=tmp_path / "a.mp4",
        progress=False, speed=4.0, world=AsyncPhysicsCore(lay, config),
    )  # fmt: skip
    actor = make_actor("shortest-path", lay, config)
    unfilmed = run_episodes(AsyncPhysicsCore(lay, config), actor, 1, seed=0).metrics[0]
    assert info["steps"] > config.max_steps and info["metrics"] == pytest.approx(unfilmed, nan_ok=True)
    assert info["sim_time"] == pytest.approx(unfilmed["sim_time"])
    assert info["frames"] == 1 + math.floor(info["sim_time"] * 2 / 4.0 + 1e-9)


@needs_egl
def test_a_checkpoint_policy_drives_the_physics_rollout(tmp_path):
    from agvsim.rl.config import TrainConfig
    from agvsim.rl.train import Trainer

    cfg = TrainConfig(
        name="t", layout="small", n_envs=2, episodes=2, runs_dir=str(tmp_path),
        grid=GridConfig(n_agvs=2, max_steps=6),
    )  # fmt: skip
    Trainer(cfg).run(progress=False)
    ckpt = tmp_path / "t" / "checkpoint.pt"
    info = render_physics_rollout(
        checkpoint=ckpt, steps=2, fps=4, width=160, height=128, out=tmp_path / "c.gif", progress=False
    )
    assert info["steps"] == 2 and info["path"] == tmp_path / "c.gif"
    assert read_video(tmp_path / "c.gif")[0] == math.ceil(info["frames"] / 2)
    with pytest.raises(ValueError, match="trained on layout"):
        render_physics_rollout("paper", checkpoint=ckpt, out=tmp_path / "q.mp4", progress=False)


@pytest.mark.slow
@needs_egl
def test_bench_render_reports_physics_and_grid_rates():
    result = bench_render(320, 240, wall_seconds=0.5, layout="small", n_agvs=3)
    for key in ("physics_top", "grid"):
        assert result[key]["frames"] > 0 and result[key]["fps"] > 0
    assert result["physics_top"]["fps_with_sim"] <= result["physics_top"]["fps"]
