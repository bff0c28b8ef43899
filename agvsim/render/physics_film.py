"""Physics rollout videos and the render benchmark.

Rollout videos (:func:`render_physics_rollout`) must show the AGVs *moving*, yet one env step is a
whole macro-step (1-2 s of simulated time) run inside
:meth:`~agvsim.physics.driver.PhysicsDriver.macro_step`. So :class:`FrameTap` — the one place where
rendering taps the simulation loop — wraps the ``step`` method of the driver's
``CheckedStepper`` *on that instance* for the duration of the video: after every block of
``control_decimation`` physics steps a cheap check compares ``data.time`` with the next frame time
(one frame every ``speed / fps`` simulated seconds) and renders only when a frame is due. Physics
is not re-implemented, not reordered and not changed: the wrapped method runs first, unchanged.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from ..episode import Hook
from ..grid import GridConfig
from ..layout import Layout
from ..physics.config import PhysicsConfig
from .compose import side_by_side as compose_side_by_side
from .grid_raster import GridRasterizer, TrailRecorder
from .physics_view import PhysicsView
from .video import VideoWriter


# ---------------------------------------------------------------------- the simulation tap
class FrameTap:
    """Calls ``on_frame(copies)`` whenever simulated time passes a frame time, and
    ``on_tick()`` after every control tick, by wrapping ``core.driver._stepper.step``.

    Frame ``k`` is due at ``t0 + k * interval`` (``t0``: ``data.time`` when the tap is attached).
    The check runs after every block of physics steps the driver takes; when one block crosses
    several frame times (``interval`` shorter than a control tick) the frame is drawn once and
    ``copies`` says how often to repeat it, so the video keeps real time. Use as a context
    manager: the stepper's own method is restored on exit, even after an error.
    """

    def __init__(self, core, interval: float, on_frame, on_tick=None):
        if interval <= 0:
            raise ValueError(f"frame interval must be > 0 s, got {interval}")
        self.core, self.interval = core, float(interval)
        self.on_frame, self.on_tick = on_frame, on_tick
        self.stepper = core.driver._stepper
        self.t0 = float(core.data.time)
        self.emitted = 0
        self._next = self.t0
        self._original = None

    def __enter__(self) -> FrameTap:
        original = self.stepper.step
        data, on_tick = self.core.data, self.on_tick

        def step(nstep: int) -> None:
            original(nstep)
            if on_tick is not None:
                on_tick()
            if data.time >= self._next - 1e-9:
                self.poll()

        self._original = original
        self.stepper.step = step
        return self

    def __exit__(self, *exc) -> None:
        if self._original is not None:
            vars(self.stepper).pop("step", None)  # back to the class's method
            self._original = None

    def poll(self) -> int:
        """Emit the frames due by now (also right after attaching: frame 0); returns how many."""
        t = float(self.core.data.time)
        due = math.floor((t - self.t0) / self.interval + 1e-9) + 1 - self.emitted
        if due > 0:
            self.on_frame(due)
            self.emitted += due
            self._next = self.t0 + self.emitted * self.interval
        return max(due, 0)


# ---------------------------------------------------------------------- rollout videos
def render_physics_rollout(
    layout: Layout | str | None = None,
    config: GridConfig | None = None,
    policy: str = "random",
    steps: int | None = None,
    seed: int = 0,
    out: str | Path = "renders/physics-rollout.mp4",
    fps: float = 20,
    width: int = 640,
    height: int = 480,
    camera: str = "top",
    gif: bool = False,
    progress: bool = True,
    checkpoint: str | Path | None = None,
    side_by_side: bool = False,
    physics: PhysicsConfig | None = None,
    speed: float = 1.0,
    video_seconds: float | None = None,
    tasks: int | None = None,
    follow_agv: int = 0,
    shadows: bool = False,
    trail: int = 64,
    gif_scale: float = 0.5,
    gif_stride: int = 2,
    actor=None,
    world=None,
) -> dict:
    """Run one seeded physics episode and write its video; returns what was written and how fast.

    The episode is :func:`~agvsim.render.grid_film.render_grid_rollout`'s (the same actor from
    :mod:`agvsim.actors`, episode 0 of ``seed`` by the seed rule, so the same start cells, tasks
    and assignment) played by the episode runner with every move driven in MuJoCo by a
    :class:`~agvsim.physics.world.PhysicsCore`. Filming is a hook: frames come from simulated
    time, not steps: one every ``speed / fps`` simulated seconds, drawn *during* the macro-steps
    through a :class:`FrameTap`, so a video at ``speed=1`` plays in real time and the AGVs move
    smoothly. A video of ``T`` simulated seconds has ``1 + floor(T * fps / speed)`` frames.

    Args:
        layout, config, policy, seed, checkpoint, actor: as :func:`render_grid_rollout`.
        steps: most env steps to run (default: until the episode ends; lock-step physics ends after
            ``config.max_steps`` macro-steps, asynchronous physics, whose steps count simulated
            time, once every AGV has used its ``max_steps`` decisions).
        out: ``.mp4`` (plus a ``.gif`` beside it with ``gif``) or ``.gif`` (GIF only).
        fps: frames per second of video.
        width, height: size of the physics frame (multiples of 16).
        camera: ``top``, ``perspective``, ``follow`` (AGV ``follow_agv``) or ``track``.
        side_by_side: each frame is the grid raster of the same core (left, same height) next
            to the physics frame (right).
        physics: the physics config (default ``PhysicsConfig()``).
        speed: simulated seconds per second of video.
        video_seconds: stop once the video lasts this long (``ceil(video_seconds * fps)``
            frames, ``video_seconds * speed`` simulated seconds: a ``sim_seconds`` stop of the
            runner); the macro-step under way then finishes unfilmed.
        tasks: stop once this many tasks are done (more than an episode has is refused).
        shadows, trail: see :class:`PhysicsView`.
        gif_scale, gif_stride: the GIF is the video downscaled by ``gif_scale`` keeping every
            ``gif_stride``-th frame (smaller files for READMEs).
        progress: show progress over env steps (see :mod:`agvsim.progress`).
        world: a physics world built by the caller for ``layout`` and ``config`` (for example an
            asynchronous one, or one with noise); ``physics`` is then ignored.

    Returns:
        ``frames``, ``seconds`` (wall time of everything), ``render_seconds`` (drawing and
        encoding only), ``render_fps`` (frames per render second), ``path``, ``gif``, ``fps``,
        ``size`` ``(h, w)`` (of the MP4; of the GIF when only a GIF is written), ``steps``,
        ``sim_time`` (simulated seconds), ``metrics`` (the episode's metrics, as the runner
        reports them) and ``dropped`` (overlay geoms that did not fit the scene).
    """
    from ..actors import resolve_actor
    from ..episode import Stop, run_episodes
    from ..physics.world import PhysicsCore
    from ..progress import progress as show_progress
    from .grid_film import check_duration, check_gif_scale, frame_limit, gif_writer, video_outputs

    if fps <= 0 or speed <= 0:
        raise ValueError(f"fps and speed must be > 0, got fps={fps}, speed={speed}")
    act, layout, config = resolve_actor(policy, checkpoint, layout, config, actor=actor)
    check_duration(steps, video_seconds, tasks)
    check_gif_scale(gif_scale)
    out, gif_path, only_gif = video_outputs(out, gif)
    limit = frame_limit(video_seconds, fps)
    # The last frame is due at (limit - 1) frame intervals of simulated time: stop there.
    sim_seconds = None if limit is None else (limit - 1) * speed / fps
    stop = Stop(steps=steps, tasks=tasks, sim_seconds=sim_seconds)
    core = PhysicsCore(layout, config, physics) if world is None else world
    stop.check(core)  # before any file is opened
    start = time.perf_counter()
    with contextlib.ExitStack() as stack:
        view = stack.enter_context(
            PhysicsView(
                core, width, height, camera=camera, follow_agv=follow_agv, shadows=shadows, trail=trail
            )
        )
        raster = GridRasterizer(layout, height=height) if side_by_side else None
        trails = TrailRecorder(max(1, trail // 4)) if side_by_side and trail > 0 else None
        mp4 = None if only_gif else stack.enter_context(VideoWriter(out, fps))
        gif_out = None
        if gif_path is not None:
            gif_out = stack.enter_context(gif_writer(gif_path, fps, gif_stride, scale=gif_scale))
        bar = stack.enter_context(show_progress(steps, f"render {out.name}", "steps", progress))
        film = PhysicsFilm(
            stack, view, speed / fps, [w for w in (mp4, gif_out) if w is not None], raster, trails, limit, bar
        )
        metrics = run_episodes(core, act, 1, seed=seed, stop=stop, hooks=[film]).metrics[0]
        t = time.perf_counter()
        stack.close()  # finish the videos (counted as rendering: the encoder catches up here)
        film.render_s += time.perf_counter() - t
        dropped = view.dropped
    wall = time.perf_counter() - start
    size = (height, width)
    if side_by_side:
        size = side_by_side_size(layout, width, height)
    if only_gif:
        size = (round(size[0] * gif_scale), round(size[1] * gif_scale))
    return {
        "frames": film.written,
        "seconds": wall,
        "render_seconds": film.render_s,
        "render_fps": film.written / film.render_s if film.render_s > 0 else float("inf"),
        "path": gif_path if only_gif else out,
        "gif": gif_path,
        "fps": fps,
        "size": size,
        "steps": int(core.t[0]),
        "sim_time": film.sim_time,
        "metrics": metrics,
        "dropped": dropped,
    }


class PhysicsFilm(Hook):
    """The hook that films a physics episode: a :class:`FrameTap` attached after the reset (frame
    0), the grid raster redrawn after every step (side by side), at most ``limit`` frames.

    ``writers`` get every frame; ``stack`` (an ``ExitStack``) detaches the tap however the run
    ends. ``render_s`` is the time spent drawing and encoding, ``written`` the frames written.
    """

    def __init__(self, stack, view, interval, writers, raster=None, trails=None, limit=None, bar=None):
        self.stack, self.view, self.interval, self.writers = stack, view, interval, writers
        self.raster, self.trails, self.limit, self.bar = raster, trails, limit, bar
        self.render_s, self.written, self.sim_time = 0.0, 0, 0.0
        self.tap: FrameTap | None = None
        self._grid_frame = None

    def _redraw_grid(self, world, highlight=None) -> None:
        if self.raster is not None:
            if self.trails is not None:
                self.trails.record(world)
            self._grid_frame = self.raster.frame(world, highlight=highlight, trails=self.trails)

    def _emit(self, copies: int) -> None:
        if self.limit is not None:  # the video is long enough: the macro-step finishes unfilmed
            copies = min(copies, self.limit - self.written)
            if copies <= 0:
                return
        self.written += copies
        t = time.perf_counter()
        frame = self.view.frame()
        if self.raster is not None:
            frame = compose_side_by_side(self._grid_frame, frame)
        for _ in range(copies):
            for writer in self.writers:
                writer.append(frame)
        self.render_s += time.perf_counter() - t

    def on_reset(self, world, episodes) -> None:
        self._redraw_grid(world)
        self.tap = self.stack.enter_context(
            FrameTap(world, self.interval, self._emit, on_tick=self.view.observe)
        )
        self.tap.poll()  # frame 0: the state after reset

    def on_step(self, world, actions, result, running) -> None:
        self._redraw_grid(world, result.events.conflict)  # AGVs that touched or were refused by another
        if self.bar is not None:
            self.bar.advance(note=f"{self.written} frames")

    def on_end(self, world, env, episode, metrics) -> None:
        self.sim_time = float(world.data.time - self.tap.t0)


def side_by_side_size(layout: Layout, width: int = 640, height: int = 480) -> tuple[int, int]:
    """``(h, w)`` of the side-by-side frames of :func:`render_physics_rollout` on ``layout``."""
    grid = GridRasterizer(layout, height=height)
    blank = np.zeros((height, width, 3), dtype=np.uint8)
    return compose_side_by_side(np.zeros((*grid.size, 3), dtype=np.uint8), blank).shape[:2]


# ---------------------------------------------------------------------- benchmark
def bench_render(
    width: int = 640,
    height: int = 480,
    wall_seconds: float = 5.0,
    layout: Layout | str = "paper",
    n_agvs: int = GridConfig().n_agvs,
    seed: int = 0,
    fps: float = 20,
    shadows: bool = False,
    samples: int = 0,
) -> dict:
    """Frames per second of finished video (render + H.264 encode) at ``width`` x ``height``.

    ``physics_top``: a random-policy physics rollout filmed by :class:`PhysicsView` with the top
    camera through a :class:`FrameTap` (one frame every ``1 / fps`` simulated seconds), for about
    ``wall_seconds`` of wall time; ``fps`` counts drawing and encoding only, ``fps_with_sim`` the
    simulation as well. ``grid``: :class:`GridRasterizer` frames of a random grid rollout at the
    same size, encoded the same way. ``shadows`` and ``samples`` (multisampling) are passed to
    :class:`PhysicsView` to compare their cost. The videos go to a temporary folder and are
    deleted.
    """
    from ..grid import GridCore
    from ..layout import resolve_layout
    from ..physics.world import PhysicsCore
    from ..policies import random_masked

    layout = resolve_layout(layout)
    config = GridConfig(n_agvs=n_agvs, max_steps=100_000)
    rng = np.random.default_rng([seed, 1])
    result: dict = {"width": width, "height": height, "n_agvs": n_agvs, "layout": layout.name}
    with tempfile.TemporaryDirectory(prefix="agvsim-bench-render-") as tmp:
        # ---------------------------------------------------------------- physics, top camera
        core = PhysicsCore(layout, config)
        core.reset(seed=seed)
        render_s = sim_time = 0.0
        frames = 0
        start = time.perf_counter()
        with (
            PhysicsView(core, width, height, camera="top", shadows=shadows, samples=samples) as view,
            VideoWriter(os.path.join(tmp, "physics.mp4"), fps) as writer,
        ):

            def emit(copies: int) -> None:
                nonlocal render_s, frames
                t = time.perf_counter()
                frame = view.frame()
                for _ in range(copies):
                    writer.append(frame)
                frames += copies
                render_s += time.perf_counter() - t

            episode = 0
            while render_s < wall_seconds:  # episodes one after another, until enough was rendered
                _, mask = core.reset(seed=seed + episode)
                episode += 1
                with FrameTap(core, 1.0 / fps, emit, on_tick=view.observe) as tap:
                    tap.poll()
                    while render_s < wall_seconds:
                        step = core.step(random_masked(rng, mask))
                        mask = step.mask
                        if step.terminated[0] or step.truncated[0]:
                            break
                sim_time += float(core.data.time - tap.t0)
            t = time.perf_counter()
            writer.close()
            render_s += time.perf_counter() - t
        wall = time.perf_counter() - start
        result["physics_top"] = {
            "frames": frames,
            "render_seconds": render_s,
            "fps": frames / render_s,
            "fps_with_sim": frames / wall,
            "sim_time": sim_time,
            "episodes": episode,
        }
        # ---------------------------------------------------------------- grid raster
        grid = GridCore(layout, config, n_envs=1)
        _, mask = grid.reset(seed=seed)
        raster = GridRasterizer(layout, width=width, height=height)
        trails = TrailRecorder(16)
        frames = 0
        start = time.perf_counter()
        with VideoWriter(os.path.join(tmp, "grid.mp4"), fps) as writer:
            while time.perf_counter() - start < wall_seconds:
                mask = grid.step(random_masked(rng, mask)).mask
                trails.record(grid)
                writer.append(raster.frame(grid, trails=trails))
                frames += 1
            writer.close()
        wall = time.perf_counter() - start
        result["grid"] = {"frames": frames, "seconds": wall, "fps": frames / wall}
    return result


__all__ = [
    "FrameTap",
    "bench_render",
    "render_physics_rollout",
    "side_by_side_size",
]
