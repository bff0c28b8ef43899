"""Draw a saved trace (:mod:`agvsim.traces`) instead of simulating: ``agvsim render --trace FILE``.

Nothing is simulated and no actor runs: the frames come from what the trace recorded.

- **Grid** (any trace; physics traces have cells too): :class:`TraceWorld` puts step ``k`` of
  the trace behind the attributes the :class:`~agvsim.render.grid_raster.GridRasterizer` reads of
  a one-env world (cells, targets, phases, task kinds, failures, I/O state, tasks done and
  conflicts so far, from the events), so a frame is drawn by the very code that draws a live grid
  video: a trace recorded from a seed replays as exactly the frames ``agvsim render --world grid``
  draws for that seed, one per step.
- **Physics** (traces with poses): a kinematic replay. The recorded poses are put into the MuJoCo
  warehouse model (free-joint ``qpos``, then ``mj_forward``, never ``mj_step``) and drawn by the
  :class:`~agvsim.render.physics_view.PhysicsView` of live physics videos. Frames follow simulated
  time as live videos do (one every ``speed / fps`` simulated seconds, from the recorded step
  times), with the poses interpolated linearly between the ends of consecutive steps (yaw the
  short way round); the AGVs' states are those of the step under way. Between step ends an AGV
  moves in a straight line at constant speed, which is not how it drove (it turned first, then
  accelerated), but it passes through every recorded pose.
"""

from __future__ import annotations

import contextlib
import math
import time
from pathlib import Path

import numpy as np

from ..episode import EVENTS
from ..progress import progress as show_progress
from ..traces import SavedTrace
from .compose import side_by_side as compose_side_by_side
from .grid_film import check_duration, check_gif_scale, frame_limit, gif_rasterizer, gif_writer, video_outputs
from .grid_raster import GridRasterizer, TrailRecorder
from .video import VideoWriter

_CONFLICT, _TASK_DONE = EVENTS.index("conflict"), EVENTS.index("task_done")


class TraceWorld:
    """Step ``k`` of a saved trace, seen as a one-env world (``[1, N]`` arrays) by the renderers.

    Call :meth:`show` to move to a step; ``counters`` holds ``tasks_done`` and ``conflicts`` so far
    (counted from the trace's events: a world adds at most one of each per AGV and step).
    """

    n_envs = 1

    def __init__(self, saved: SavedTrace):
        self.saved, self.layout = saved, saved.layout
        trace = saved.trace
        self.n_agvs = trace.cells.shape[1]
        steps = len(trace.cells)
        per_step = np.zeros((len(EVENTS), steps, self.n_agvs), dtype=np.int64)
        for step, agv, kind in trace.events:
            per_step[EVENTS.index(kind), step, agv] += 1
        self.refused = per_step[_CONFLICT] > 0
        """``[T + 1, N]`` AGVs another AGV refused in each step (step 0: none)."""
        self.so_far = {
            "tasks_done": np.cumsum(per_step[_TASK_DONE], axis=0),
            "conflicts": np.cumsum(per_step[_CONFLICT], axis=0),
        }
        self.step = -1
        self.show(0)

    def show(self, k: int) -> None:
        """Make the world's arrays those after step ``k`` (0: after the reset)."""
        trace, one = self.saved.trace, slice(k, k + 1)
        self.step = k
        self.t = np.array([k], dtype=np.int64)
        self.pos, self.target = trace.cells[one], trace.targets[one]
        self.phase, self.failed, self.done = trace.phases[one], trace.failed[one], trace.done[one]
        self.task = {"kind": trace.kinds[one]}
        self.io_open = trace.io_open[one]
        self.counters = {name: counts[one] for name, counts in self.so_far.items()}

    def highlight(self) -> np.ndarray | None:
        """``[1, N]`` AGVs refused by another AGV in the step shown (None after the reset)."""
        return None if self.step == 0 else self.refused[self.step : self.step + 1]

    def last_step(self, steps: int | None, tasks: int | None) -> int:
        """The step a video of the trace ends with: its end, ``steps``, or when ``tasks`` are done."""
        last = len(self.saved.trace.moves) if steps is None else min(steps, len(self.saved.trace.moves))
        if tasks is not None:
            reached = np.flatnonzero(self.so_far["tasks_done"].sum(axis=1) >= tasks)
            if len(reached):
                last = min(last, int(reached[0]))
        return last


# ---------------------------------------------------------------------- grid
def grid_trace_frames(world: TraceWorld, raster: GridRasterizer, trail: int = 16, last: int | None = None):
    """Yield the grid frame after the reset and after each step up to ``last`` (default: all),
    drawn as a live grid video draws them (trail of ``trail`` cells, conflict rings)."""
    trails = TrailRecorder(trail) if trail > 0 else None
    last = len(world.saved.trace.moves) if last is None else last
    for k in range(last + 1):
        world.show(k)
        if trails is not None:
            trails.record(world)
        yield raster.frame(world, highlight=world.highlight(), trails=trails)


def render_grid_trace(
    saved: SavedTrace,
    out: str | Path = "renders/grid-trace.mp4",
    fps: float = 8,
    cell_px: int = 24,
    width: int | None = None,
    height: int | None = None,
    gif: bool = False,
    progress: bool = True,
    trail: int = 16,
    gif_scale: float = 0.5,
    gif_stride: int = 1,
    steps: int | None = None,
    video_seconds: float | None = None,
    tasks: int | None = None,
) -> dict:
    """Write the grid video of a saved trace (one frame per step); returns what was written.

    Args and the returned dict are those of :func:`~agvsim.render.grid_film.render_grid_rollout`
    (``metrics`` are the recorded ones), plus ``trace`` (the file) and ``actor``.
    """
    check_duration(steps, video_seconds, tasks)
    world = TraceWorld(saved)
    last = world.last_step(steps, tasks)
    if video_seconds is not None:
        last = min(last, frame_limit(video_seconds, fps) - 1)
    out, gif_path, only_gif = video_outputs(out, gif)
    raster = GridRasterizer(saved.layout, cell_px=cell_px, width=width, height=height)
    check_gif_scale(gif_scale)
    gif_raster = raster if gif_path is None else gif_rasterizer(raster, gif_scale, width, height)
    start = time.perf_counter()
    with contextlib.ExitStack() as stack:
        mp4 = None if only_gif else stack.enter_context(VideoWriter(out, fps))
        gif_out = None if gif_path is None else stack.enter_context(gif_writer(gif_path, fps, gif_stride))
        bar = stack.enter_context(show_progress(last + 1, f"render {out.name}", "frames", progress))
        if mp4 is not None:
            for frame in grid_trace_frames(world, raster, trail, last):
                mp4.append(frame)
                bar.advance()
        if gif_out is not None:
            for frame in grid_trace_frames(world, gif_raster, trail, last):
                gif_out.append(frame)
                if mp4 is None:
                    bar.advance()
    seconds = time.perf_counter() - start
    return {
        **_about(saved, last + 1, seconds, gif_path if only_gif else out, gif_path, fps),
        "size": gif_raster.size if only_gif else raster.size,
        "steps": last,
    }


# ---------------------------------------------------------------------- physics
def render_physics_trace(
    saved: SavedTrace,
    out: str | Path = "renders/physics-trace.mp4",
    fps: float = 20,
    width: int = 640,
    height: int = 480,
    camera: str = "top",
    follow_agv: int = 0,
    gif: bool = False,
    progress: bool = True,
    side_by_side: bool = False,
    speed: float = 1.0,
    steps: int | None = None,
    video_seconds: float | None = None,
    tasks: int | None = None,
    shadows: bool = False,
    trail: int = 64,
    gif_scale: float = 0.5,
    gif_stride: int = 2,
) -> dict:
    """Write the physics video of a saved trace with poses (kinematic replay; module docstring).

    Args and the returned dict are those of
    :func:`~agvsim.render.physics_film.render_physics_rollout`: a video of ``T`` simulated
    seconds has ``1 + floor(T * fps / speed)`` frames; plus ``trace`` (the file) and ``actor``.
    """
    import mujoco

    from ..physics.frames import yaw_quat
    from ..physics.world import PhysicsCore
    from .physics_view import PhysicsView

    if saved.trace.poses is None or saved.trace.times is None:
        where = saved.path or "the trace"
        raise ValueError(
            f"{where}: a {saved.world} trace has no poses to replay in physics (draw it as grid)"
        )
    if fps <= 0 or speed <= 0:
        raise ValueError(f"fps and speed must be > 0, got fps={fps}, speed={speed}")
    check_duration(steps, video_seconds, tasks)
    check_gif_scale(gif_scale)
    world = TraceWorld(saved)
    last = world.last_step(steps, tasks)
    times, poses = saved.trace.times, saved.trace.poses
    interval = speed / fps
    end = float(times[last] - times[0])
    if video_seconds is not None:
        end = min(end, (frame_limit(video_seconds, fps) - 1) * interval)
    n_frames = math.floor(end / interval + 1e-9) + 1
    out, gif_path, only_gif = video_outputs(out, gif)
    model_world = PhysicsCore(saved.layout, saved.config, saved.physics)  # only its model and data
    world.model, world.data, world.driver = model_world.model, model_world.data, model_world.driver
    world.physics = model_world.physics
    model, data, index = world.model, world.data, world.driver.index
    z = model.qpos0[index.pose_qpos[:, 2]]
    start = time.perf_counter()
    render_s = 0.0
    with contextlib.ExitStack() as stack:
        view = stack.enter_context(
            PhysicsView(
                world, width, height, camera=camera, follow_agv=follow_agv, shadows=shadows, trail=trail
            )
        )
        raster = GridRasterizer(saved.layout, height=height) if side_by_side else None
        grid = (
            grid_trace_frames(world, raster, max(1, trail // 4) if trail > 0 else 0, last) if raster else None
        )
        grid_frame, grid_step = None, -1
        mp4 = None if only_gif else stack.enter_context(VideoWriter(out, fps))
        gif_out = None
        if gif_path is not None:
            gif_out = stack.enter_context(gif_writer(gif_path, fps, gif_stride, scale=gif_scale))
        bar = stack.enter_context(show_progress(n_frames, f"render {out.name}", "frames", progress))
        for j in range(n_frames):
            t = float(times[0]) + j * interval
            shown = min(int(np.searchsorted(times, t + 1e-9, side="right")) - 1, last)
            xy, yaw = _pose_at(times, poses, t, last)
            tick = time.perf_counter()
            while grid is not None and grid_step < shown:  # the raster draws every step, in order
                grid_frame, grid_step = next(grid), grid_step + 1
            world.show(shown)
            data.qpos[index.pose_qpos] = np.column_stack([xy, z, yaw_quat(yaw)])
            data.qvel[:] = 0.0
            data.time = t
            mujoco.mj_forward(model, data)
            frame = view.frame()
            if grid_frame is not None:
                frame = compose_side_by_side(grid_frame, frame)
            for writer in (mp4, gif_out):
                if writer is not None:
                    writer.append(frame)
            render_s += time.perf_counter() - tick
            bar.advance()
        tick = time.perf_counter()
        stack.close()
        render_s += time.perf_counter() - tick
    seconds = time.perf_counter() - start
    size = (height, width)
    if side_by_side:
        size = compose_side_by_side(
            np.zeros((*raster.size, 3), np.uint8), np.zeros((*size, 3), np.uint8)
        ).shape[:2]
    if only_gif:
        size = (round(size[0] * gif_scale), round(size[1] * gif_scale))
    return {
        **_about(saved, n_frames, seconds, gif_path if only_gif else out, gif_path, fps),
        "render_seconds": render_s,
        "size": size,
        "steps": last,
        "sim_time": end,
    }


def _pose_at(times: np.ndarray, poses: np.ndarray, t: float, last: int) -> tuple[np.ndarray, np.ndarray]:
    """``(xy [N, 2], yaw [N])`` at simulated time ``t``: linear between the ends of the steps around it."""
    if last == 0:
        return poses[0, :, :2], poses[0, :, 2]
    k = min(max(int(np.searchsorted(times, t, side="right")) - 1, 0), last - 1)
    span = float(times[k + 1] - times[k])
    a = min(max((t - float(times[k])) / span, 0.0), 1.0) if span > 0 else 1.0
    before, after = poses[k], poses[k + 1]
    turn = (after[:, 2] - before[:, 2] + np.pi) % (2 * np.pi) - np.pi  # the short way round
    return before[:, :2] + a * (after[:, :2] - before[:, :2]), before[:, 2] + a * turn


# ---------------------------------------------------------------------- shared
def _about(saved: SavedTrace, frames: int, seconds: float, path: Path, gif: Path | None, fps: float) -> dict:
    return {
        "frames": frames,
        "seconds": seconds,
        "render_fps": frames / seconds if seconds > 0 else float("inf"),
        "path": path,
        "gif": gif,
        "fps": fps,
        "trace": saved.path,
        "actor": saved.actor,
        "metrics": saved.metrics,
    }


__all__ = ["TraceWorld", "grid_trace_frames", "render_grid_trace", "render_physics_trace"]
