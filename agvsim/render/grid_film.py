"""Render a seeded grid-world rollout to MP4 (and GIF): the engine behind ``agvsim render --world grid``.

The episode is played by the episode runner (:func:`agvsim.episode.run_episodes`) with an actor
from :mod:`agvsim.actors` (a registered name such as ``random`` or ``shortest-path``, or a trained
checkpoint acting greedily), seeded by the seed rule, so a video shows exactly episode 0 whose
metrics ``agvsim rollout`` prints for that seed. Drawing is a :class:`~agvsim.episode.Hook`: a
frame after ``reset`` and after every step, so a video of ``steps`` steps has ``steps + 1`` frames;
AGVs refused by another AGV in a step wear a red ring in that step's frame. A video ends at the
first of ``steps``, ``video_seconds`` and ``tasks``, or with the episode.
"""

from __future__ import annotations

import contextlib
import math
import time
from pathlib import Path

from ..actors import resolve_actor
from ..episode import Actor, Hook, Stop, run_episodes
from ..grid import GridConfig
from ..layout import Layout
from ..progress import progress as show_progress
from ..worlds import make_world, world_entry
from . import palette as pal
from .compose import BLOCK, round_up
from .grid_raster import GridRasterizer, TrailRecorder
from .video import VideoWriter


def render_grid_rollout(
    layout: Layout | str | None = None,
    config: GridConfig | None = None,
    policy: str = "random",
    steps: int | None = None,
    seed: int = 0,
    out: str | Path = "renders/grid-rollout.mp4",
    fps: float = 8,
    cell_px: int = 24,
    gif: bool = False,
    progress: bool = True,
    checkpoint: str | Path | None = None,
    width: int | None = None,
    height: int | None = None,
    trail: int = 16,
    gif_scale: float = 0.5,
    gif_stride: int = 1,
    video_seconds: float | None = None,
    tasks: int | None = None,
    actor: Actor | None = None,
    world: str = "grid",
) -> dict:
    """Run one seeded episode and write its video; returns what was written and how fast.

    Args:
        layout: preset name, layout file or ``Layout`` (default ``paper``; with ``checkpoint``:
            the run's).
        config: the grid world (default ``GridConfig()``; with ``checkpoint``: the run's).
        policy: a registered actor name (:mod:`agvsim.actors`); ignored with ``checkpoint``.
        steps: most steps to render (default: until the episode ends; ``config.max_steps`` in
            the grid, where every step is a grid step; a world whose AGVs move out of step
            takes a step each time some AGV decides, and ends by its own clock).
        seed: seeds the world (start cells, tasks) and the actor's generator: episode 0 of it.
        out: ``.mp4`` (plus a ``.gif`` beside it with ``gif``) or ``.gif`` (GIF only).
        fps: steps per second of video.
        cell_px, width, height: frame geometry (see :class:`GridRasterizer`).
        gif: also write a GIF, drawn at ``gif_scale`` times the frame size (``width`` x
            ``height`` when given, else the cell size, at least 8 px; see :func:`gif_rasterizer`)
            and keeping every ``gif_stride``-th frame.
        progress: show progress (see :mod:`agvsim.progress`).
        checkpoint: a training checkpoint whose policy acts greedily instead of ``policy``.
        trail: cells of trail drawn behind each AGV (0: none).
        video_seconds: stop once the video lasts this long (``ceil(video_seconds * fps)`` frames).
        tasks: stop once this many tasks are done (more than an episode has is refused).
        actor: an actor to run instead of ``policy``/``checkpoint`` (give ``layout`` and ``config``).
        world: a registered world that is not physical (:mod:`agvsim.worlds`): ``grid``, or
            ``async-grid`` (AGVs out of step, each drawn in the cell it stands in after the step).

    Returns:
        ``frames``, ``seconds`` (wall time of simulating, drawing and encoding), ``render_fps``
        (frames per second of that), ``path``, ``gif`` (path or None), ``fps``, ``size``
        ``(h, w)`` (of the MP4; of the GIF when only a GIF is written), ``steps`` and
        ``metrics`` (the episode's metrics, as the runner reports them).
    """
    act, layout, config = resolve_actor(policy, checkpoint, layout, config, actor=actor)
    entry = world_entry(world)
    if entry.physical:
        raise ValueError(f"world {world!r} simulates bodies: film it with render_physics_rollout")
    if steps is None and not entry.out_of_step:  # one step per grid step: the episode's length
        steps = config.max_steps
    check_duration(steps, video_seconds, tasks)
    if video_seconds is not None:
        limit = frame_limit(video_seconds, fps) - 1
        steps = limit if steps is None else min(steps, limit)
    out, gif_path, only_gif = video_outputs(out, gif)
    core = make_world(world, layout, config, 1)
    stop = Stop(steps=steps, tasks=tasks)
    stop.check(core)  # before any file is opened
    raster = GridRasterizer(layout, cell_px=cell_px, width=width, height=height)
    check_gif_scale(gif_scale)
    gif_raster = raster if gif_path is None else gif_rasterizer(raster, gif_scale, width, height)
    trails = TrailRecorder(trail) if trail > 0 else None
    start = time.perf_counter()
    with contextlib.ExitStack() as stack:
        mp4 = None if only_gif else stack.enter_context(VideoWriter(out, fps))
        gif_out = None if gif_path is None else stack.enter_context(gif_writer(gif_path, fps, gif_stride))
        bar = stack.enter_context(
            show_progress(None if steps is None else steps + 1, f"render {out.name}", "frames", progress)
        )

        def emit(world, highlight=None) -> None:
            if trails is not None:
                trails.record(world)
            if mp4 is not None:
                mp4.append(raster.frame(world, highlight=highlight, trails=trails))
            if gif_out is not None:
                gif_out.append(gif_raster.frame(world, highlight=highlight, trails=trails))
            bar.advance()

        metrics = run_episodes(core, act, 1, seed=seed, stop=stop, hooks=[GridFrames(emit)]).metrics[0]
    seconds = time.perf_counter() - start
    taken = int(core.t[0])
    frames = taken + 1
    return {
        "frames": frames,
        "seconds": seconds,
        "render_fps": frames / seconds if seconds > 0 else float("inf"),
        "path": gif_path if only_gif else out,
        "gif": gif_path,
        "fps": fps,
        "size": gif_raster.size if only_gif else raster.size,
        "steps": taken,
        "metrics": metrics,
    }


class GridFrames(Hook):
    """Calls ``emit(world, highlight)`` after the reset and after every step of env 0; ``highlight``
    ``[1, N]`` marks the AGVs refused by another AGV in that step (the step's ``conflict`` events,
    :class:`~agvsim.worlds.StepEvents`; None for the reset frame)."""

    def __init__(self, emit):
        self.emit = emit

    def on_reset(self, world, episodes) -> None:
        self.emit(world, None)

    def on_step(self, world, actions, result, running) -> None:
        if running[0]:
            self.emit(world, result.events.conflict)


def video_outputs(out: str | Path, gif: bool) -> tuple[Path, Path | None, bool]:
    """``(out, the GIF's path or None, only a GIF)``: an ``out`` ending in ``.gif`` is the GIF
    alone; ``gif`` adds one beside the MP4."""
    out = Path(out)
    only_gif = out.suffix.lower() == ".gif"
    return out, out if only_gif else (out.with_suffix(".gif") if gif else None), only_gif


def frame_limit(video_seconds: float | None, fps: float) -> int | None:
    """Frames a video of ``video_seconds`` holds (at least one); None without a limit."""
    return None if video_seconds is None else max(math.ceil(video_seconds * fps - 1e-9), 1)


def gif_rasterizer(
    raster: GridRasterizer, gif_scale: float, width: int | None, height: int | None
) -> GridRasterizer:
    """The rasterizer of a grid GIF: ``raster``'s frame ``gif_scale`` times as large, as the
    physics GIF is. A frame size that was asked for (``width``, ``height``) is kept, scaled and
    rounded up to multiples of 16; without one, the cells are scaled (at least 8 px). The GIF is
    drawn small rather than downscaled: crisp edges compress far better in a GIF."""
    check_gif_scale(gif_scale)
    if gif_scale == 1:
        return raster
    if width is None and height is None:
        return GridRasterizer(raster.layout, cell_px=max(8, round(raster.cell_px * gif_scale)))
    scaled = [None if v is None else max(BLOCK, round_up(round(v * gif_scale))) for v in (width, height)]
    return GridRasterizer(raster.layout, width=scaled[0], height=scaled[1])


def check_gif_scale(gif_scale: float) -> None:
    if not 0 < gif_scale <= 1:
        raise ValueError(f"gif_scale must be in (0, 1], got {gif_scale}")


def gif_writer(path: Path, fps: float, stride: int, scale: float = 1.0) -> VideoWriter:
    """The GIF writer of every video: the palette keeps the state colours, conflicts and text exact."""
    keep = [*pal.STATE_COLORS_8, pal.rgb8(pal.CONFLICT), pal.rgb8(pal.TEXT)]
    return VideoWriter(path, fps, scale=scale, stride=stride, palette=keep)


def check_duration(steps: int | None, video_seconds: float | None, tasks: int | None) -> None:
    """Refuse a video length that cannot be: negative steps, no time, no tasks."""
    if steps is not None and steps < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    if video_seconds is not None and not video_seconds > 0:
        raise ValueError(f"video_seconds must be > 0, got {video_seconds}")
    if tasks is not None and tasks < 1:
        raise ValueError(f"tasks must be >= 1, got {tasks}")
