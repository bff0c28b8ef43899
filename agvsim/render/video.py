"""Write rollout videos (MP4 or GIF) atomically, and read them back for checks.

MP4 is H.264 (``libx264`` from the ffmpeg binary the ``imageio-ffmpeg`` wheel ships) in
``yuv420p``, which every player and browser shows; frames are padded to multiples of 16 so
ffmpeg never rescales them. GIF is for READMEs and issue threads: frames can be downscaled
(``scale``) and thinned (``stride``), and all are mapped (PIL, no dithering) onto one palette of
at most ``colors`` colours: the colours of ``palette`` (e.g. the AGV state colours, so they
survive exactly) plus a median-cut of the first frame. One palette keeps the static parts of
consecutive frames identical, so PIL's GIF writer stores only the pixels that changed; flat
graphics rendered small (rather than downscaled, which blurs edges) compress best.

Writes are atomic: frames go to a temp file beside the target, which replaces the target only
when the writer closes without error. A crash or an exception mid-video leaves the previous
file, if any, as it was, and no temp file behind.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from fractions import Fraction
from pathlib import Path

import numpy as np
from PIL import Image

from ..atomic import sync_directory
from .compose import pad_frame

FORMATS = {".mp4": "mp4", ".gif": "gif"}


class VideoWriter:
    """Append frames, then :meth:`close` (commit) or :meth:`abort`; best used as a context manager.

    Args:
        path: the video to write (``.mp4`` or ``.gif`` unless ``fmt`` says which).
        fps: frames per second at which frames are appended (simulation steps per second of video).
        fmt: ``"mp4"`` or ``"gif"``; default from the suffix of ``path``.
        quality: MP4 quality 1..10 (imageio-ffmpeg's scale; 7 is CRF 15, crisp flat graphics).
        scale: resize every frame by this factor first (GIFs: 0.5 makes them about 4x smaller).
        stride: keep every ``stride``-th frame; the file's rate is ``fps / stride``, so the video
            lasts as long as with every frame.
        colors: GIF palette size (2..256).
        palette: ``uint8`` RGB colours the GIF palette must hold exactly.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        fps: float,
        fmt: str | None = None,
        quality: float = 7,
        scale: float = 1.0,
        stride: int = 1,
        colors: int = 256,
        palette=None,
    ):
        self.path = Path(path)
        self.fmt = fmt or FORMATS.get(self.path.suffix.lower())
        if self.fmt not in ("mp4", "gif"):
            raise ValueError(f"cannot tell the video format of '{self.path}': use .mp4 or .gif, or pass fmt")
        if fps <= 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        if stride < 1:
            raise ValueError(f"stride must be >= 1, got {stride}")
        if not 0 < scale <= 1:
            raise ValueError(f"scale must be in (0, 1], got {scale}")
        if not 2 <= colors <= 256:
            raise ValueError(f"colors must be in 2..256, got {colors}")
        self.fps = Fraction(fps).limit_denominator(1000) / stride
        self.quality, self.scale, self.stride, self.colors = quality, scale, stride, colors
        self.required = np.zeros((0, 3), dtype=np.uint8) if palette is None else np.asarray(palette, np.uint8)
        if self.required.ndim != 2 or self.required.shape[1] != 3 or len(self.required) >= colors:
            raise ValueError(
                f"palette must be fewer than {colors} RGB colours, got shape {self.required.shape}"
            )
        self._palette: Image.Image | None = None
        self.size: tuple[int, int] | None = None  # (h, w) of the frames written
        self.appended = 0
        self.written = 0
        self._gif: list[Image.Image] = []
        self._encoder = None
        self._closed = False
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{self.path.name}.", suffix=f".tmp.{self.fmt}", dir=self.path.parent
        )
        os.close(fd)
        self._tmp = Path(tmp)

    # ------------------------------------------------------------------ context manager
    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    # ------------------------------------------------------------------ frames
    def append(self, frame: np.ndarray) -> None:
        """Add one ``[H, W, 3]`` uint8 frame (every frame of a video has the same size)."""
        if self._closed:
            raise ValueError(f"VideoWriter for '{self.path}' is closed")
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"frames must be uint8 arrays [H, W, 3], got {frame.dtype} {frame.shape}")
        self.appended += 1
        if (self.appended - 1) % self.stride:
            return
        if self.scale != 1:
            h, w = frame.shape[:2]
            size = (max(1, round(w * self.scale)), max(1, round(h * self.scale)))
            frame = np.asarray(Image.fromarray(frame).resize(size, Image.Resampling.BOX))
        if self.fmt == "mp4":
            frame = pad_frame(frame)
        if self.size is None:
            self.size = frame.shape[:2]
            if self.fmt == "mp4":
                self._encoder = _mp4_encoder(self._tmp, self.size, self.fps, self.quality)
        elif frame.shape[:2] != self.size:
            raise ValueError(f"frame size {frame.shape[:2]} differs from the first frame's {self.size}")
        if self.fmt == "mp4":
            self._encoder.send(np.ascontiguousarray(frame))
        else:
            img = Image.fromarray(frame)
            if self._palette is None:
                self._palette = _gif_palette(img, self.required, self.colors)
            self._gif.append(img.quantize(palette=self._palette, dither=Image.Dither.NONE))
        self.written += 1

    # ------------------------------------------------------------------ finish
    def close(self) -> Path:
        """Finish the file and move it into place; returns the path."""
        if self._closed:
            return self.path
        try:
            if self.written == 0:
                raise ValueError(f"no frames were appended to '{self.path}'")
            if self.fmt == "mp4":
                self._encoder.close()  # waits for ffmpeg to write the whole file
                self._encoder = None
            else:
                duration = 1000.0 / float(self.fps)
                first, *rest = self._gif
                first.save(
                    self._tmp, format="GIF", save_all=True, append_images=rest, duration=duration, loop=0
                )
            with open(self._tmp, "rb+") as f:
                os.fsync(f.fileno())
            os.chmod(self._tmp, (self.path.stat().st_mode & 0o7777) if self.path.exists() else 0o644)
            os.replace(self._tmp, self.path)
        except BaseException:
            self.abort()
            raise
        self._closed = True
        self._gif = []
        sync_directory(self.path.parent)
        return self.path

    def abort(self) -> None:
        """Drop the temp file; an earlier file at ``path`` stays as it was."""
        self._closed = True
        self._gif = []
        encoder, self._encoder = self._encoder, None
        try:
            if encoder is not None:
                with contextlib.suppress(Exception):  # the video is being thrown away anyway
                    encoder.close()  # ffmpeg exits (and stops writing) before its file goes
        finally:  # even when a second Ctrl-C interrupts the wait for ffmpeg
            self._tmp.unlink(missing_ok=True)


def _gif_palette(first: Image.Image, required: np.ndarray, colors: int) -> Image.Image:
    """A ``P`` image holding ``required`` colours, then a median cut of ``first`` to fill ``colors``."""
    free = colors - len(required)
    cut = first.quantize(free, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    found = np.asarray(cut.getpalette()[: 3 * free], dtype=np.uint8).reshape(-1, 3)
    table = np.zeros((256, 3), dtype=np.uint8)
    table[: len(required)] = required
    table[len(required) : len(required) + len(found)] = found
    # Unused slots repeat the first colour: nearest-colour mapping then never picks black by accident.
    table[len(required) + len(found) :] = table[0]
    out = Image.new("P", (1, 1))
    out.putpalette(table.reshape(-1).tolist())
    return out


def _mp4_encoder(path: Path, size: tuple[int, int], fps: Fraction, quality: float):
    import imageio_ffmpeg

    h, w = size
    encoder = imageio_ffmpeg.write_frames(
        str(path),
        (w, h),
        fps=fps,
        codec="libx264",
        pix_fmt_out="yuv420p",
        quality=quality,
        macro_block_size=16,
        ffmpeg_log_level="error",
        output_params=["-preset", "fast", "-tune", "animation", "-movflags", "+faststart"],
    )
    encoder.send(None)  # start ffmpeg
    return encoder


def read_video(path: str | os.PathLike) -> tuple[int, tuple[int, int], float]:
    """Decode every frame of an MP4 or GIF: ``(n_frames, (height, width), fps)``."""
    path = Path(path)
    if path.suffix.lower() == ".gif":
        with Image.open(path) as img:
            durations = []
            for k in range(img.n_frames):
                img.seek(k)
                img.load()
                durations.append(img.info.get("duration", 100) or 100)
            return img.n_frames, (img.height, img.width), 1000.0 / float(np.mean(durations))
    import imageio.v2 as iio

    reader = iio.get_reader(str(path), format="FFMPEG")
    try:
        meta = reader.get_meta_data()
        n, shape = 0, None
        for frame in reader:
            shape = frame.shape[:2]
            n += 1
    finally:
        reader.close()
    w, h = meta["size"]
    if shape is not None and shape != (h, w):
        raise ValueError(f"{path}: frames decode as {shape}, the header says {(h, w)}")
    return n, (h, w), float(meta["fps"])
