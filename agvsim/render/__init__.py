"""Rendering of rollouts: shared colours, a top-down grid raster, video files and composition.

Nothing here needs OpenGL or a display: grid frames are drawn with numpy and PIL, videos are
encoded by the ffmpeg binary of ``imageio-ffmpeg``. The physics renderer reads the same
:mod:`~agvsim.render.palette`, so grid and physics videos of one seed look alike.
"""

from .frames import pad_frame, side_by_side
from .grid_raster import GridRasterizer, TrailRecorder
from .palette import STATE_COLORS, STATE_NAMES, agv_states, rgb8
from .rollout import render_grid_rollout
from .video import VideoWriter, read_video

__all__ = [
    "STATE_COLORS",
    "STATE_NAMES",
    "GridRasterizer",
    "TrailRecorder",
    "VideoWriter",
    "agv_states",
    "pad_frame",
    "read_video",
    "render_grid_rollout",
    "rgb8",
    "side_by_side",
]
