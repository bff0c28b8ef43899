"""Frame plumbing shared by every renderer: padding to video-friendly sizes and side-by-side panels.

H.264 in yuv420p wants both sides to be multiples of 16 (the macro block); every frame this
package produces is padded here, with the background colour, rather than rescaled by ffmpeg.
"""

from __future__ import annotations

import numpy as np

from .palette import BACKGROUND, rgb8

BLOCK = 16
"""Frame sides are multiples of this (H.264 macro block)."""
SEPARATOR = 16
"""Pixels between the panels of :func:`side_by_side`."""


def round_up(n: int, multiple: int = BLOCK) -> int:
    """Smallest multiple of ``multiple`` that is >= ``n``."""
    return -(-int(n) // multiple) * multiple


def pad_frame(
    frame: np.ndarray,
    height: int | None = None,
    width: int | None = None,
    color=BACKGROUND,
    multiple: int = BLOCK,
) -> np.ndarray:
    """``frame`` padded at the bottom and right to ``height`` x ``width`` (default: the next
    multiples of ``multiple``) with ``color``; returned as is when nothing needs padding."""
    frame = np.asarray(frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"frames must be uint8 arrays [H, W, 3], got {frame.dtype} {frame.shape}")
    h, w = frame.shape[:2]
    height = round_up(h, multiple) if height is None else height
    width = round_up(w, multiple) if width is None else width
    if height < h or width < w:
        raise ValueError(f"cannot pad a {h}x{w} frame down to {height}x{width}")
    if (height, width) == (h, w):
        return frame
    out = np.empty((height, width, 3), dtype=np.uint8)
    out[:] = rgb8(color)
    out[:h, :w] = frame
    return out


def side_by_side(left: np.ndarray, right: np.ndarray, color=BACKGROUND) -> np.ndarray:
    """Two frames next to each other (e.g. grid | physics of one seed) with a 16-px separator.

    The shorter one is centred vertically; the result's sides are multiples of 16.
    """
    left, right = np.asarray(left), np.asarray(right)
    for name, f in (("left", left), ("right", right)):
        if f.ndim != 3 or f.shape[2] != 3 or f.dtype != np.uint8:
            raise ValueError(f"{name} frame must be uint8 [H, W, 3], got {f.dtype} {f.shape}")
    height = round_up(max(left.shape[0], right.shape[0]))
    width = round_up(left.shape[1] + SEPARATOR + right.shape[1])
    out = np.empty((height, width, 3), dtype=np.uint8)
    out[:] = rgb8(color)
    x = 0
    for f in (left, right):
        y = (height - f.shape[0]) // 2
        out[y : y + f.shape[0], x : x + f.shape[1]] = f
        x += f.shape[1] + SEPARATOR
    return out
