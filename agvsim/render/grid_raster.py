"""Top-down raster of one grid-world env with numpy and PIL: no OpenGL, no display.

What a frame shows, bottom to top: the warehouse (drawn once per I/O open state and reused),
each AGV's trail (its last ``K`` cells, fading with age), its current target (an outline
square in the AGV's colour), the AGVs (discs coloured by :func:`~agvsim.render.palette.agv_states`
with their index), red rings around AGVs whose move another AGV refused this step, and a
status line ``t=12  tasks done 3  conflicts 1`` (conflicts so far in the episode). A legend
of the state colours sits at the bottom when it fits. Frames are padded to multiples of 16.

Pixel geometry: cell ``(row, col)`` covers ``[oy + row*cell_px, oy + (row+1)*cell_px)`` x
``[ox + col*cell_px, ...)``; :meth:`GridRasterizer.cell_center` gives the pixel an AGV's disc
is centred on, which is what tests and overlays project poses to.
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..layout import Cell, Layout
from . import palette as pal
from .compose import BLOCK, round_up

_SUPERSAMPLE = 4  # sprites are drawn this much larger, then box-filtered: smooth discs, cheap frames
_ON_DUTY = (pal.TO_SHELF, pal.TO_IO, pal.PARKING)


class TrailRecorder:
    """The last ``length`` distinct cells each AGV of each env stood on, as ring buffers.

    Call :meth:`record` after ``reset`` and after every ``step``. A wait does not add a cell
    (the trail shows where an AGV drove, not how long it stood); an env whose time went back
    (a reset, automatic or not) starts its trails afresh.
    """

    def __init__(self, length: int = 16):
        if length < 1:
            raise ValueError(f"trail length must be >= 1, got {length}")
        self.length = length
        self.cells: np.ndarray | None = None  # [E, N, K] flat cells
        self.head = np.zeros((0, 0), dtype=np.int64)  # [E, N] slot of the newest cell
        self.count = np.zeros((0, 0), dtype=np.int64)  # [E, N] valid slots
        self.last_t = np.zeros(0, dtype=np.int64)  # [E] core.t at the last record

    def record(self, core) -> None:
        """Add the current cells of every AGV of ``core`` (a ``GridCore`` or anything with
        ``pos [E, N]`` and ``t [E]``)."""
        pos = np.asarray(core.pos)
        t = np.asarray(core.t)
        if self.cells is None or self.cells.shape[:2] != pos.shape:
            self.cells = np.repeat(pos[:, :, None], self.length, axis=2)
            self.head = np.zeros(pos.shape, dtype=np.int64)
            self.count = np.ones(pos.shape, dtype=np.int64)
            self.last_t = t.copy()
            return
        e_idx = np.arange(pos.shape[0])[:, None]
        newest = self.cells[e_idx, np.arange(pos.shape[1])[None, :], self.head]
        restart = (t < self.last_t) | ((t == self.last_t) & (pos != newest).any(axis=1))
        if restart.any():
            self.cells[restart] = pos[restart][:, :, None]
            self.head[restart] = 0
            self.count[restart] = 1
        moved = (pos != newest) & ~restart[:, None] & (t > self.last_t)[:, None]
        if moved.any():
            e, i = np.nonzero(moved)
            self.head[e, i] = (self.head[e, i] + 1) % self.length
            self.cells[e, i, self.head[e, i]] = pos[e, i]
            self.count[e, i] = np.minimum(self.count[e, i] + 1, self.length)
        self.last_t = t.copy()

    def trail(self, env: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """``(cells, valid)``, both ``[N, K]``, newest first, of env ``env``."""
        if self.cells is None:
            raise ValueError("TrailRecorder.trail before the first record()")
        k = np.arange(self.length)
        slots = (self.head[env][:, None] - k[None, :]) % self.length
        cells = np.take_along_axis(self.cells[env], slots, axis=1)
        return cells, k[None, :] < self.count[env][:, None]


class GridRasterizer:
    """Draws RGB ``uint8`` frames of one env of a ``GridCore`` on ``layout``.

    Args:
        layout: the warehouse the worlds run on.
        cell_px: pixels per cell when no frame size is given.
        width, height: frame size in pixels (multiples of 16); the largest cell size that fits
            is used and the warehouse is centred. Give one or both; ``cell_px`` is then ignored.
        legend: draw the state-colour legend at the bottom when it fits the width.
        labels: write each AGV's index on its disc.
    """

    def __init__(
        self,
        layout: Layout,
        cell_px: int = 24,
        width: int | None = None,
        height: int | None = None,
        legend: bool = True,
        labels: bool = True,
    ):
        for name, v in (("width", width), ("height", height)):
            if v is not None and (v <= 0 or v % BLOCK):
                raise ValueError(f"frame {name} must be a positive multiple of {BLOCK}, got {v}")
        self.layout = layout
        self.labels = labels
        rows, cols = layout.height, layout.width
        self.bar_h = (
            32 if (height or 0) >= 720 or (height is None and width is None and cell_px >= 48) else 16
        )
        self.font = _font(self.bar_h - 5)
        self._legend_entries = _legend_entries()
        legend_w = _legend_width(self._legend_entries, self.font, self.bar_h)
        if width is not None or height is not None:
            # Largest cell size that fits; the legend's row is reserved when it can fit the width.
            legend_h = self.bar_h if legend and (width is None or legend_w <= width) else 0
            fits = [] if width is None else [width // cols]
            if height is not None:
                fits.append((height - self.bar_h - legend_h) // rows)
            cell_px = min(fits)
            if cell_px < 4:
                raise ValueError(
                    f"a {width}x{height} frame leaves under 4 pixels per cell of a {rows}x{cols} grid"
                )
        if cell_px < 4:
            raise ValueError(f"cell_px must be >= 4, got {cell_px}")
        self.cell_px = cp = int(cell_px)
        grid_w, grid_h = cols * cp, rows * cp
        self.width = width if width is not None else round_up(grid_w)
        self.legend = legend and legend_w <= self.width
        legend_h = self.bar_h if self.legend else 0
        self.height = height if height is not None else round_up(self.bar_h + grid_h + legend_h)
        self.ox = (self.width - grid_w) // 2
        self.oy = self.bar_h + (self.height - self.bar_h - legend_h - grid_h) // 2
        self._label_font = _font(max(7, int(cp * 0.42)))
        self._io_font = _font(max(7, int(cp * 0.5)))
        self._backgrounds: dict[bytes, Image.Image] = {}
        self._discs, self._ring = _sprites(cp)
        self._trail_w = max(2, cp // 6)
        self._target_inset = max(1, cp // 10)
        self._target_w = max(1, cp // 12)
        self._floor8 = np.array(pal.rgb8(pal.FLOOR), dtype=np.float64)
        self._text_color = [(255, 255, 255) if _luma(c) < 0.62 else (20, 20, 20) for c in pal.STATE_COLORS]
        self._background(layout.io_open)  # draw the static background once, up front

    # ------------------------------------------------------------------ geometry
    @property
    def size(self) -> tuple[int, int]:
        """``(height, width)`` of every frame."""
        return self.height, self.width

    def cell_center(self, cells) -> tuple[np.ndarray, np.ndarray]:
        """Pixel ``(y, x)`` (integer arrays) on which the discs of AGVs in ``cells`` are centred."""
        r, c = np.divmod(np.asarray(cells, dtype=np.int64), self.layout.width)
        half = self.cell_px // 2
        return self.oy + r * self.cell_px + half, self.ox + c * self.cell_px + half

    # ------------------------------------------------------------------ frames
    def frame(
        self,
        core,
        env: int = 0,
        highlight: np.ndarray | None = None,
        trails: TrailRecorder | None = None,
        text: str | None = None,
    ) -> np.ndarray:
        """The current state of env ``env`` of ``core`` as a ``[H, W, 3]`` uint8 array.

        Args:
            core: a ``GridCore`` (or a world with the same state arrays).
            highlight: ``[N]`` (or ``[E, N]``) bool, AGVs to ring in red: those another AGV
                refused this step.
            trails: a recorder kept up to date with ``record(core)``; no trails without one.
            text: status line to show instead of the default one.
        """
        img = self._background(core.io_open[env]).copy()
        draw = ImageDraw.Draw(img)
        pos, target = core.pos[env], core.target[env]
        state = pal.agv_states(core.phase[env], core.task["kind"][env], core.failed[env], core.done[env])
        colors = pal.STATE_COLORS_8[state]
        cy, cx = self.cell_center(pos)
        if trails is not None:
            self._draw_trails(draw, trails, env, colors)
        self._draw_targets(draw, target, state, colors)
        cp, half = self.cell_px, self.cell_px // 2
        for i in range(len(pos)):
            x0, y0 = int(cx[i]) - half, int(cy[i]) - half
            disc_rgb, disc_mask = self._discs[state[i]]
            img.paste(disc_rgb, (x0, y0), disc_mask)
        if highlight is not None:
            hl = np.asarray(highlight, dtype=bool)
            hl = hl[env] if hl.ndim == 2 else hl
            for i in np.flatnonzero(hl):
                x0, y0 = int(cx[i]) - half, int(cy[i]) - half
                img.paste(pal.rgb8(pal.CONFLICT), (x0, y0, x0 + cp, y0 + cp), self._ring)
        if self.labels:
            for i in range(len(pos)):
                draw.text(
                    (int(cx[i]), int(cy[i])),
                    str(i),
                    fill=self._text_color[state[i]],
                    font=self._label_font,
                    anchor="mm",
                )
        if text is None:
            done = int(core.counters["tasks_done"][env].sum())
            conflicts = int(core.counters["conflicts"][env].sum())
            text = f"t={int(core.t[env])}  tasks done {done}  conflicts {conflicts}"
        draw.text((6, self.bar_h // 2), text, fill=pal.rgb8(pal.TEXT), font=self.font, anchor="lm")
        return np.array(img)

    # ------------------------------------------------------------------ layers
    def _draw_trails(self, draw: ImageDraw.ImageDraw, trails: TrailRecorder, env: int, colors) -> None:
        cells, valid = trails.trail(env)
        k = cells.shape[1]
        if k < 2:
            return
        ys, xs = self.cell_center(cells)
        lo, hi = pal.TRAIL_FADE
        weight = hi + (lo - hi) * np.arange(k - 1) / max(k - 2, 1)  # newest segment strongest
        seg_rgb = (
            self._floor8 + (colors[:, None, :].astype(np.float64) - self._floor8) * weight[None, :, None]
        )
        seg_rgb = np.rint(seg_rgb).astype(np.uint8)
        # Segments join neighbouring cells, so each is an axis-aligned bar: drawn as a rectangle
        # reaching half a line width past both centres, consecutive bars meet in clean corners.
        seg_ok = valid[:, 1:] & (
            np.abs(ys[:, 1:] - ys[:, :-1]) + np.abs(xs[:, 1:] - xs[:, :-1]) == self.cell_px
        )
        r = self._trail_w // 2
        x0 = np.minimum(xs[:, 1:], xs[:, :-1]) - r
        y0 = np.minimum(ys[:, 1:], ys[:, :-1]) - r
        x1 = np.maximum(xs[:, 1:], xs[:, :-1]) - r + self._trail_w - 1
        y1 = np.maximum(ys[:, 1:], ys[:, :-1]) - r + self._trail_w - 1
        for j in range(k - 2, -1, -1):  # oldest first, so newer segments lie on top
            for i in np.flatnonzero(seg_ok[:, j]):
                box = (int(x0[i, j]), int(y0[i, j]), int(x1[i, j]), int(y1[i, j]))
                draw.rectangle(box, fill=tuple(int(v) for v in seg_rgb[i, j]))

    def _draw_targets(self, draw: ImageDraw.ImageDraw, target, state, colors) -> None:
        r, c = np.divmod(np.asarray(target), self.layout.width)
        cp, inset = self.cell_px, self._target_inset
        for i in np.flatnonzero(np.isin(state, _ON_DUTY)):
            x0 = self.ox + int(c[i]) * cp + inset
            y0 = self.oy + int(r[i]) * cp + inset
            box = [x0, y0, x0 + cp - 1 - 2 * inset, y0 + cp - 1 - 2 * inset]
            draw.rectangle(box, outline=tuple(int(v) for v in colors[i]), width=self._target_w)

    # ------------------------------------------------------------------ static background
    def _background(self, io_open) -> Image.Image:
        key = np.asarray(io_open, dtype=bool).tobytes()
        img = self._backgrounds.get(key)
        if img is None:
            img = self._backgrounds[key] = self._draw_background(np.asarray(io_open, dtype=bool))
        return img

    def _draw_background(self, io_open: np.ndarray) -> Image.Image:
        layout, cp = self.layout, self.cell_px
        frame = np.empty((self.height, self.width, 3), dtype=np.uint8)
        frame[:] = pal.rgb8(pal.BACKGROUND)
        grid = np.repeat(np.repeat(pal.cell_color_map(layout, io_open), cp, axis=0), cp, axis=1)
        kind = np.repeat(np.repeat(layout.kind, cp, axis=0), cp, axis=1)
        yy = np.arange(grid.shape[0])[:, None] % cp
        xx = np.arange(grid.shape[1])[None, :] % cp
        border = (yy == 0) | (xx == 0) | (yy == cp - 1) | (xx == cp - 1)
        grid[((yy == 0) | (xx == 0)) & (kind < Cell.SHELF)] = pal.rgb8(pal.GRID_LINE)
        grid[border & (kind == Cell.SHELF)] = pal.rgb8(pal.SHELF_EDGE)
        frame[self.oy : self.oy + grid.shape[0], self.ox : self.ox + grid.shape[1]] = grid
        img = Image.fromarray(frame)
        draw = ImageDraw.Draw(img)
        mark = (60, 60, 60)
        for p in layout.io_points:
            y, x = self.cell_center(p.row * layout.width + p.col)
            draw.text(
                (int(x), int(y)),
                "O" if p.role == "output" else "I",
                fill=mark,
                font=self._io_font,
                anchor="mm",
            )
        for cell in layout.chargers:
            y, x = self.cell_center(cell)
            draw.text((int(x), int(y)), "+", fill=mark, font=self._io_font, anchor="mm")
        if self.legend:
            self._draw_legend(draw)
        return img

    def _draw_legend(self, draw: ImageDraw.ImageDraw) -> None:
        y = self.height - self.bar_h // 2
        x = 6
        d = self.bar_h - 8
        for label, color, ring in self._legend_entries:
            box = [x, y - d // 2, x + d, y - d // 2 + d]
            if ring:
                draw.ellipse(box, outline=color, width=2)
            else:
                draw.ellipse(box, fill=color)
            x += d + 4
            draw.text((x, y), label, fill=pal.rgb8(pal.TEXT), font=self.font, anchor="lm")
            x += int(self.font.getlength(label)) + 10


def _legend_entries() -> list[tuple[str, tuple[int, int, int], bool]]:
    """``(label, colour, drawn as a ring)`` of each legend entry: the AGV states, then conflicts."""
    items = [(label, pal.rgb8(c), False) for label, c in zip(pal.STATE_LABELS, pal.STATE_COLORS, strict=True)]
    return [*items, ("conflict", pal.rgb8(pal.CONFLICT), True)]


def _legend_width(entries, font, bar_h: int) -> int:
    d = bar_h - 8
    return 6 + sum(d + 4 + int(font.getlength(label)) + 10 for label, _, _ in entries)


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, ValueError, OSError):  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def _luma(rgb) -> float:
    r, g, b = rgb
    return 0.299 * r + 0.587 * g + 0.114 * b


def _sprites(cp: int) -> tuple[list[tuple[Image.Image, Image.Image]], Image.Image]:
    """Anti-aliased AGV discs (``(rgb, mask)`` per state) and the conflict ring mask, ``cp`` x ``cp``."""
    s = _SUPERSAMPLE
    big = cp * s
    centre = big / 2
    radius = 0.38 * cp * s
    edge = max(1.0, cp / 24) * s
    yy, xx = np.mgrid[0:big, 0:big] + 0.5
    dist = np.hypot(yy - centre, xx - centre)

    def shrink(mask: np.ndarray) -> Image.Image:
        img = Image.fromarray((mask * 255).astype(np.uint8), "L")
        return img.resize((cp, cp), Image.Resampling.BOX)

    outer = shrink(dist <= radius)
    inner = dist <= radius - edge
    edge8 = np.array(pal.rgb8(pal.AGV_EDGE), dtype=np.uint8)
    discs = []
    for color in pal.STATE_COLORS_8:
        rgb = np.where(inner[:, :, None], color, edge8).astype(np.uint8)
        discs.append((Image.fromarray(rgb).resize((cp, cp), Image.Resampling.BOX), outer))
    ring_w = max(2.0, cp / 10) * s
    ring_in = radius + 0.5 * s
    ring = shrink((dist >= ring_in) & (dist <= min(ring_in + ring_w, centre)))
    return discs, ring
