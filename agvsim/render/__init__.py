"""Rendering of rollouts: shared colours, a top-down grid raster, video files and composition.

Nothing here needs OpenGL or a display: grid frames are drawn with numpy and PIL, videos are
encoded by the ffmpeg binary of ``imageio-ffmpeg``. The physics renderer reads the same
:mod:`~agvsim.render.palette`, so grid and physics videos of one seed look alike.

The physics renderer (:mod:`~agvsim.render.physics_view`: :class:`PhysicsView`; and
:mod:`~agvsim.render.physics_film`: :func:`render_physics_rollout`, :func:`bench_render`)
renders with MuJoCo through EGL (:mod:`~agvsim.render.egl`); it is imported on first use, so
``import agvsim.render`` stays free of mujoco and OpenGL.
"""

from .compose import pad_frame, side_by_side
from .egl import RenderUnavailable, check_egl, ensure_egl
from .grid_film import render_grid_rollout
from .grid_raster import GridRasterizer, TrailRecorder
from .palette import STATE_COLORS, STATE_NAMES, agv_states, rgb8
from .video import VideoWriter, read_video

_PHYSICS = {
    "PhysicsView": "physics_view",
    "FrameTap": "physics_film",
    "bench_render": "physics_film",
    "render_physics_rollout": "physics_film",
    "side_by_side_size": "physics_film",
}


def __getattr__(name: str):
    """The physics renderer's names, imported on first use (it imports mujoco)."""
    if name in _PHYSICS:
        import importlib

        return getattr(importlib.import_module(f".{_PHYSICS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "STATE_COLORS",
    "STATE_NAMES",
    "FrameTap",
    "GridRasterizer",
    "PhysicsView",
    "RenderUnavailable",
    "TrailRecorder",
    "VideoWriter",
    "agv_states",
    "bench_render",
    "check_egl",
    "ensure_egl",
    "pad_frame",
    "read_video",
    "render_grid_rollout",
    "render_physics_rollout",
    "rgb8",
    "side_by_side",
    "side_by_side_size",
]
