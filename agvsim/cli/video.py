"""Rendering commands: ``render`` and ``bench render``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

from .output import console


def render(
    world: Literal["physics", "grid", "side-by-side"] = "physics",
    layout: str = "paper",
    n_agvs: int = 5,
    checkpoint: Path | None = None,
    policy: Literal["random", "shortest-path"] = "random",
    camera: Literal["top", "perspective", "follow"] = "top",
    follow_agv: int = 0,
    width: int = 640,
    height: int = 480,
    fps: float = 20,
    steps: int | None = None,
    seconds: float | None = None,
    tasks: int | None = None,
    max_steps: int = 50,
    lifelong: bool = False,
    seed: int = 0,
    out: Path | None = None,
    gif: bool = False,
    shadows: bool = False,
    quiet: bool = False,
) -> None:
    """Render a rollout to MP4 (and GIF): physics through EGL off-screen, or the grid as a raster.

    Args:
        world: physics (MuJoCo, EGL), grid (top-down raster, no OpenGL) or side-by-side (both, same seed).
        layout: Preset name or layout file (ignored with --checkpoint: the run's layout is used).
        n_agvs: AGVs (ignored with --checkpoint).
        checkpoint: A trained policy (agvsim train); without one, --policy moves the AGVs.
        policy: random masked moves, or the shortest-path planner.
        camera: top (whole warehouse), perspective, or follow (one AGV, see --follow-agv).
        follow_agv: The AGV the follow camera tracks.
        width: Frame width in pixels (a multiple of 16).
        height: Frame height in pixels (a multiple of 16).
        fps: Frames per second of the video (physics: one frame every 1/fps simulated seconds).
        steps: Stop after this many env steps.
        seconds: Stop after this many seconds of video (physics).
        tasks: Stop once this many tasks are done (use with --lifelong).
        max_steps: Steps per episode.
        lifelong: AGVs keep taking new tasks.
        seed: Seed of tasks, start cells and moves.
        out: Output file (.mp4 or .gif); default renders/<world>-rollout.mp4.
        gif: Also write a GIF beside the MP4.
        shadows: Render shadows (slower).
        quiet: No progress bar.
    """
    from ..grid import GridConfig

    if width % 16 or height % 16:
        raise ValueError(f"--width and --height must be multiples of 16, got {width}x{height}")
    config = (
        None if checkpoint is not None else GridConfig(n_agvs=n_agvs, max_steps=max_steps, lifelong=lifelong)
    )
    lay = None if checkpoint is not None else layout
    out = out or Path("renders") / f"{world}-rollout.mp4"
    if world == "grid":
        from ..render.rollout import render_grid_rollout

        result = render_grid_rollout(
            lay, config, policy=policy, steps=steps, seed=seed, out=out, fps=fps, gif=gif,
            progress=not quiet, checkpoint=checkpoint, width=width, height=height,
        )  # fmt: skip
    else:
        from ..render.egl import ensure_egl

        ensure_egl()  # before mujoco is imported
        from ..render.physics_rollout import render_physics_rollout

        result = render_physics_rollout(
            lay, config, policy=policy, steps=steps, seed=seed, out=out, fps=fps, width=width, height=height,
            camera=camera, gif=gif, progress=not quiet, checkpoint=checkpoint, side_by_side=world == "side-by-side",
            seconds=seconds, tasks=tasks, follow_agv=follow_agv, shadows=shadows,
        )  # fmt: skip
    summary = {k: v for k, v in result.items() if not isinstance(v, dict)}
    console.print(summary)


def bench_render(
    width: int = 640, height: int = 480, seconds: float = 5.0, n_agvs: int = 10, json_out: bool = False
) -> None:
    """Frames per second of finished video (render + encode): physics top camera (EGL) and grid raster.

    Args:
        width: Frame width.
        height: Frame height.
        seconds: Wall time per measurement.
        n_agvs: AGVs in the paper warehouse.
        json_out: Print JSON instead of a table.
    """
    from ..render.egl import ensure_egl

    ensure_egl()
    from ..bench import machine
    from ..render.physics_rollout import bench_render as run

    result = run(width=width, height=height, seconds=seconds, n_agvs=n_agvs)
    if json_out:
        print(json.dumps({"bench": "render", "machine": machine(), "results": result}, indent=2, default=str))
        return
    console.print(result)
