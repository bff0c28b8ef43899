"""Off-screen MuJoCo video of the physics warehouse (EGL; CPU through Mesa), with in-scene overlays.

:class:`PhysicsView` renders one :class:`~agvsim.physics.world.PhysicsCore` through its own EGL
``GLContext`` and ``MjrContext``. Everything a frame shows is drawn by MuJoCo itself, nothing is
pasted onto the pixels afterwards:

- AGVs coloured by state: the lid (``chassis_top``) of every AGV gets the
  :mod:`~agvsim.render.palette` colour of :func:`~agvsim.render.palette.agv_states` each frame
  (``model.geom_rgba``), so an AGV heading to a shelf is the same blue as in a grid video;
- each on-duty AGV's current target: a flat square ring on the target cell in the AGV's colour
  (the grid raster draws the same outline square);
- the trail each AGV drove: flat strips along its recorded chassis positions, fading with age
  (blended towards the floor with the palette's ``TRAIL_FADE`` weights);
- contacts: red spheres at the contact points of AGVs (with obstacles or each other) and a red
  halo under an AGV for ``contact_hold`` seconds after each of its contacts;
- AGV indices as MuJoCo geom labels, a status line ``t=12  18.4 s  tasks done 3  contacts 1``
  (``mjr_text`` in a bar above the 3D view) and a legend of the state colours (below it).

Overlays are ``mjvGeom`` s appended to the ``mjvScene`` after ``mjv_updateScene`` (never more than
``scene.maxgeom``: extra ones are dropped and counted in :attr:`PhysicsView.dropped`).

Speed: on CPUs (llvmpipe) the costs are the pixels shaded and multisampling. Defaults that look
good and are fast: no shadows, no reflections, no skybox, no multisampling (``samples=0``; 4x
MSAA costs about twice the time), an offscreen buffer exactly the frame size. The scene's lights
are scaled ("auto exposure") so a floor-facing surface is lit at about 1.0: the model's lights add
up to over 1.6 on the floor, which washes colours out; the AGV lids also get no specular
highlight. The model's own lights and materials are not touched.

Rollout videos, the simulation tap and the render benchmark are in
:mod:`agvsim.render.physics_film`.
"""

from __future__ import annotations

import contextlib
import functools
import math

import mujoco
import numpy as np

from ..layout import Layout
from ..physics import names as N
from ..physics.config import PhysicsConfig
from ..physics.frames import cell_to_xy
from . import palette as pal
from .compose import BLOCK
from .egl import RenderUnavailable, egl_context_class

CAMERAS = ("top", "perspective", "follow", "track")
"""Camera choices: the orthographic top view of the whole warehouse, the angled overview, the
chase camera of AGV ``follow_agv``, and the world camera tracking AGV 0 from above."""
_MODEL_CAMERA = {"top": N.CAM_TOP, "perspective": N.CAM_PERSPECTIVE, "track": N.CAM_TRACK}
_ON_DUTY = (pal.TO_SHELF, pal.TO_IO, pal.PARKING)
_BOX = mujoco.mjtGeom.mjGEOM_BOX
_SPHERE = mujoco.mjtGeom.mjGEOM_SPHERE
_CYLINDER = mujoco.mjtGeom.mjGEOM_CYLINDER
_FADE_LEVELS = 8  # trail colours are quantised so collinear pieces merge into few strips
_EYE3 = np.eye(3).reshape(-1)
# Heights of the flat overlays (metres); 2 mm apart so they never z-fight in the top view.
_Z_TRAIL, _Z_TARGET, _Z_HALO = 0.010, 0.030, 0.036


def _font_scale(height: int) -> int:
    if height <= 540:
        return int(mujoco.mjtFontScale.mjFONTSCALE_100)
    return int(mujoco.mjtFontScale.mjFONTSCALE_150 if height <= 900 else mujoco.mjtFontScale.mjFONTSCALE_200)


class PhysicsView:
    """Renders RGB ``uint8`` frames of a physics warehouse (see the module docstring).

    Args:
        core: a :class:`~agvsim.physics.world.PhysicsCore` (or anything with its ``model``,
            ``data``, ``driver``, ``layout``, ``physics`` and grid state arrays).
        width, height: frame size in pixels, multiples of 16.
        camera: one of :data:`CAMERAS`.
        follow_agv: the AGV the ``follow`` camera chases.
        shadows: let the sun cast shadows (about 2.5x slower on CPUs).
        trail: points of trail kept per AGV (0: no trails); one point every ``trail_spacing``.
        trail_spacing: metres between trail points (default a quarter cell: 64 points trail 16
            cells, as long as the grid raster's default trail).
        samples: multisampling (0, 2, 4, 8); 0 is fastest.
        status: draw the status bar (time, tasks done, contacts) above the 3D view.
        legend: draw the state-colour legend below the 3D view (when it fits the width).
        labels: label each AGV with its index.
        contact_hold: seconds an AGV keeps its red halo after a contact.
        exposure: scale the scene lights so the floor is lit at about 1.0 (see module docstring).
        rays: draw the rangefinder rays (MuJoCo's yellow sensor lines).
        max_geom: size of the ``mjvScene`` (model geoms plus overlays).

    Raises:
        RenderUnavailable: EGL does not work here (the message says which packages to install).
    """

    def __init__(
        self,
        core,
        width: int = 640,
        height: int = 480,
        camera: str = "top",
        follow_agv: int = 0,
        shadows: bool = False,
        trail: int = 64,
        trail_spacing: float | None = None,
        samples: int = 0,
        status: bool = True,
        legend: bool = True,
        labels: bool = True,
        contact_hold: float = 0.5,
        exposure: bool = True,
        rays: bool = False,
        max_geom: int = 4000,
    ):
        self._gl = self._con = None  # close() works whatever __init__ gets to
        for name, v in (("width", width), ("height", height)):
            if not isinstance(v, int | np.integer) or v <= 0 or v % BLOCK:
                raise ValueError(f"frame {name} must be a positive multiple of {BLOCK}, got {v}")
        if camera not in CAMERAS:
            raise ValueError(f"camera must be one of {', '.join(CAMERAS)}; got {camera!r}")
        if trail < 0:
            raise ValueError(f"trail must be >= 0, got {trail}")
        self.core = core
        self.model: mujoco.MjModel = core.model
        self.data: mujoco.MjData = core.data
        self.layout: Layout = core.layout
        self.cfg: PhysicsConfig = core.physics
        self.width, self.height = int(width), int(height)
        self.n = int(core.n_agvs)
        if not 0 <= follow_agv < self.n:
            raise ValueError(f"follow_agv must be in 0..{self.n - 1}, got {follow_agv}")
        self.camera_name = camera
        model_cam = N.agv_name(follow_agv, N.CAM_FOLLOW) if camera == "follow" else _MODEL_CAMERA[camera]
        cam_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, model_cam)
        if cam_id < 0:
            raise ValueError(f"the model has no camera {model_cam!r}")
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.camera.fixedcamid = cam_id
        self.shadows, self.exposure, self.labels = bool(shadows), bool(exposure), bool(labels)
        self.contact_hold = float(contact_hold)
        self.dropped = 0
        """Overlay geoms dropped because the scene was full (0 unless ``max_geom`` is too small)."""

        # ------------------------------------------------------------ GL context and buffers
        context_cls = _owned_context_class(egl_context_class())
        vis = self.model.vis
        saved = (vis.global_.offwidth, vis.global_.offheight, vis.quality.offsamples, vis.quality.shadowsize)
        vis.global_.offwidth, vis.global_.offheight = self.width, self.height
        vis.quality.offsamples = int(samples)
        if self.shadows and vis.quality.shadowsize == 0:
            vis.quality.shadowsize = 2048
        try:
            try:
                self._gl = context_cls(self.width, self.height)
                self._gl.make_current()
            except Exception as err:
                raise RenderUnavailable(
                    f"could not create an EGL context ({type(err).__name__}: {err}); "
                    "run agvsim.render.egl.check_egl() for what to install"
                ) from err
            self._con = mujoco.MjrContext(self.model, _font_scale(self.height))
        finally:
            (vis.global_.offwidth, vis.global_.offheight, vis.quality.offsamples, vis.quality.shadowsize) = (
                saved
            )
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self.scene = mujoco.MjvScene(self.model, maxgeom=max_geom)
        flags = mujoco.mjtRndFlag
        self.scene.flags[flags.mjRND_SHADOW] = self.shadows
        self.scene.flags[flags.mjRND_REFLECTION] = False
        self.scene.flags[flags.mjRND_SKYBOX] = False
        self.option = mujoco.MjvOption()
        self.option.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = bool(rays)
        self._pixels = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._full = mujoco.MjrRect(0, 0, self.width, self.height)

        # ------------------------------------------------------------ layout of the frame
        con = self._con
        self._char_w = np.asarray(con.charWidth, dtype=np.int64)
        self.bar_h = int(math.ceil((con.charHeight + 6) / 8) * 8)
        self._legend_entries = [
            *zip(pal.STATE_LABELS, pal.STATE_COLORS, strict=True),
            ("contact", pal.CONFLICT),
        ]
        legend_w = self._legend_width()
        self.status = bool(status)
        self.legend = bool(legend) and legend_w <= self.width
        top = self.bar_h if self.status else 0
        bottom = self.bar_h if self.legend else 0
        self.viewport = mujoco.MjrRect(0, bottom, self.width, self.height - top - bottom)
        """The 3D view inside the frame (OpenGL convention: ``bottom`` counts from the bottom)."""

        # ------------------------------------------------------------ model ids
        self._lid = np.array(
            [self.model.geom(N.agv_name(i, N.CHASSIS_TOP)).id for i in range(self.n)], dtype=np.int64
        )
        self._io_geoms = [
            (mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, N.VISUAL.format("io", i)), p.role)
            for i, p in enumerate(self.layout.io_points)
        ]
        self._fixed_colours = [
            (g, np.array([*color, 1.0], dtype=np.float32))
            for kind, count, color in (
                ("shelf", len(self.layout.shelf_cells), pal.SHELF),
                ("charger", len(self.layout.chargers), pal.CHARGER),
            )
            for i in range(count)
            if (g := mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, N.VISUAL.format(kind, i))) >= 0
        ]
        self._slot_map: dict[int, int] | None = None
        self._probe = [*self._lid[:1].tolist(), *self._lid[-1:].tolist()] + [
            g for g, _ in self._fixed_colours[-1:]
        ]
        index = core.driver.index
        self._geom_agv = np.asarray(index.geom_agv)
        self._geom_kind = np.asarray(index.geom_kind)
        self._bumper = np.asarray(index.bumper)
        self._chassis_body = np.asarray(index.chassis_body)
        self._floor_rgb = self._floor_colour()
        self._state_rgb = np.asarray(pal.STATE_COLORS, dtype=np.float64)
        self._conflict = np.array([*pal.CONFLICT, 1.0], dtype=np.float32)
        c = self.cfg.cell_size
        self._ring_half, self._ring_w = 0.42 * c, 0.10 * c
        self._trail_w = 0.16 * c
        self._halo_r = 1.08 * self.cfg.agv.footprint_radius
        self._top_z = self.cfg.agv.ground_clearance + self.cfg.agv.chassis_height + 0.01

        # ------------------------------------------------------------ per-episode records
        self.trail_len = int(trail)
        self.trail_spacing = 0.25 * c if trail_spacing is None else float(trail_spacing)
        self._trail = np.zeros((self.n, max(self.trail_len, 1), 2))
        self._trail_head = np.zeros(self.n, dtype=np.int64)
        self._trail_count = np.zeros(self.n, dtype=np.int64)
        self._last_contact = np.full(self.n, -np.inf)
        self._touching = np.zeros(self.n, dtype=bool)
        self.contact_events = 0
        """AGV contacts so far in the episode: times an AGV started touching an obstacle or
        another AGV after ``contact_hold`` seconds without (a touch of two AGVs counts for both),
        sampled every control tick while a :class:`FrameTap` is attached (else at every frame)."""
        self._episode_t = None

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Free the GL resources (also done on garbage collection)."""
        if self._con is not None and self._gl is not None:
            with contextlib.suppress(Exception):
                self._gl.make_current()
                self._con.free()
        self._con = None
        if self._gl is not None:
            with contextlib.suppress(Exception):
                self._gl.free()
        self._gl = None

    def __enter__(self) -> PhysicsView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()

    @property
    def size(self) -> tuple[int, int]:
        """``(height, width)`` of every frame."""
        return self.height, self.width

    # ------------------------------------------------------------------ records
    def reset(self) -> None:
        """Forget trails, contact highlights and counts (done by itself when the episode restarts)."""
        self._trail_head[:] = 0
        self._trail_count[:] = 0
        self._last_contact[:] = -np.inf
        self._touching[:] = False
        self.contact_events = 0

    def _check_episode(self) -> None:
        t = int(np.asarray(self.core.t).reshape(-1)[0])
        if self._episode_t is None or t < self._episode_t:
            self.reset()
        self._episode_t = t

    def observe(self) -> None:
        """Record which AGVs touch something now (cheap when nothing does): the contact halos
        and the contact count. :class:`FrameTap` calls it after every control tick."""
        d = self.data
        if not d.sensordata[self._bumper].any():
            self._touching[:] = False
            return
        touching = np.zeros(self.n, dtype=bool)
        ncon = d.ncon
        if ncon:
            geoms = d.contact.geom[:ncon]
            agv, kind = self._geom_agv[geoms], self._geom_kind[geoms]
            for side in (0, 1):
                other = 1 - side
                hit = (agv[:, side] >= 0) & (
                    (kind[:, other] >= 0) | ((agv[:, other] >= 0) & (agv[:, other] != agv[:, side]))
                )
                touching[agv[hit, side]] = True
        # A contact that chatters (touch, release, touch within contact_hold) counts once.
        fresh = touching & (d.time - self._last_contact > self.contact_hold + 1e-9)
        self.contact_events += int(fresh.sum())
        self._last_contact[touching] = d.time
        self._touching = touching

    def _record_trails(self, xy: np.ndarray) -> None:
        if self.trail_len == 0:
            return
        k = self.trail_len
        newest = self._trail[np.arange(self.n), self._trail_head]
        far = (self._trail_count == 0) | (np.hypot(*(xy - newest).T) >= self.trail_spacing - 1e-9)
        if far.any():
            i = np.flatnonzero(far)
            head = np.where(self._trail_count[i] == 0, 0, (self._trail_head[i] + 1) % k)
            self._trail_head[i] = head
            self._trail[i, head] = xy[i]
            self._trail_count[i] = np.minimum(self._trail_count[i] + 1, k)

    # ------------------------------------------------------------------ geometry
    def project(self, xyz) -> tuple[np.ndarray, np.ndarray]:
        """Pixel ``(row, col)`` (floats, row 0 at the top of the frame) where world points
        ``xyz [..., 3]`` appear in the last frame drawn (its camera and viewport)."""
        cam = self._glcam
        p = np.asarray(xyz, dtype=np.float64) - cam["pos"]
        right = np.cross(cam["forward"], cam["up"])
        x, y, z = p @ right, p @ cam["up"], p @ cam["forward"]
        if not cam["orthographic"]:
            x, y = x * cam["near"] / z, y * cam["near"] / z
        bottom, top = cam["bottom"], cam["top"]
        vp = self.viewport
        half_w = 0.5 * (top - bottom) * vp.width / vp.height
        u = (x - cam["center"] + half_w) / (2 * half_w)  # 0..1 left to right
        v = (y - bottom) / (top - bottom)  # 0..1 bottom to top
        col = vp.left + u * vp.width
        row = self.height - (vp.bottom + v * vp.height)
        return row, col

    def _fit_top_camera(self) -> None:
        """Frame the whole warehouse in the viewport, whatever its aspect ratio."""
        c = self.cfg.cell_size
        w, h = self.layout.width * c, self.layout.height * c
        margin = 2 * self.cfg.wall_thickness + 0.5 * c
        view_h = max(h + margin, (w + margin) * self.viewport.height / self.viewport.width)
        for cam in self.scene.camera:
            cam.frustum_bottom, cam.frustum_top = -view_h / 2, view_h / 2

    # ------------------------------------------------------------------ frames
    def frame(self, text: str | None = None) -> np.ndarray:
        """The current physics state as a ``[H, W, 3]`` uint8 array (a fresh array).

        Args:
            text: status line to show instead of the default one.
        """
        if self._con is None:
            raise RuntimeError("PhysicsView.frame after close()")
        core, m, d, scn = self.core, self.model, self.data, self.scene
        self._check_episode()
        self.observe()
        state = pal.agv_states(core.phase[0], core.task["kind"][0], core.failed[0], core.done[0])
        colors = self._state_rgb[state]
        m.geom_rgba[self._lid, :3] = colors
        xy = d.xpos[self._chassis_body, :2].copy()
        self._record_trails(xy)

        mujoco.mjv_updateScene(m, d, self.option, None, self.camera, mujoco.mjtCatBit.mjCAT_ALL, scn)
        if self.camera_name == "top":
            self._fit_top_camera()
        self._tune_lights()
        self._recolour_scene()
        if self.trail_len:
            self._add_trails(xy, colors)
        self._add_targets(state, colors)
        self._add_contacts(xy)
        if self.labels:
            self._add_labels(xy)
        self._remember_camera()

        self._gl.make_current()
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        if self.status or self.legend:
            mujoco.mjr_rectangle(self._full, *pal.BAR, 1.0)
        mujoco.mjr_render(self.viewport, scn, self._con)
        if self.status:
            self._draw_status(text)
        if self.legend:
            self._draw_legend()
        mujoco.mjr_readPixels(self._pixels, None, self._full, self._con)
        return self._pixels[::-1].copy()

    def status_text(self) -> str:
        """The default status line: step, simulated seconds, tasks done, contacts so far."""
        core = self.core
        done = int(core.counters["tasks_done"][0].sum())
        sim = float(self.data.time)
        return f"t={int(core.t[0])}  {sim:.1f} s  tasks done {done}  contacts {self.contact_events}"

    # ------------------------------------------------------------------ scene tweaks
    def _tune_lights(self) -> None:
        scn = self.scene
        if self.exposure:
            forward = np.asarray(scn.camera[0].forward, dtype=np.float64)
            total = 0.0
            for light in scn.lights[: scn.nlight]:
                direction = forward if light.headlight else np.asarray(light.dir, dtype=np.float64)
                norm = np.linalg.norm(direction)
                down = max(0.0, -direction[2] / norm) if norm > 0 else 0.0
                total += float(np.mean(light.ambient)) + float(np.mean(light.diffuse)) * down
            if total > 1.0:
                gain = 1.0 / total
                for light in scn.lights[: scn.nlight]:
                    light.ambient[:] = np.asarray(light.ambient) * gain
                    light.diffuse[:] = np.asarray(light.diffuse) * gain
                    light.specular[:] = np.asarray(light.specular) * gain
        if self.shadows:
            for light in scn.lights[: scn.nlight]:
                if not light.headlight and light.type == mujoco.mjtLightType.mjLIGHT_DIRECTIONAL:
                    light.castshadow = True

    def _slots(self) -> dict[int, int]:
        """Scene slot of every model geom drawn (cached while the scene's composition holds)."""
        geoms, scn = self.scene.geoms, self.scene
        cached = self._slot_map
        probe = self._probe
        if cached is not None and all(
            (slot := cached.get(g)) is not None and slot < scn.ngeom and geoms[slot].objid == g for g in probe
        ):
            return cached
        obj = int(mujoco.mjtObj.mjOBJ_GEOM)
        cached = self._slot_map = {geoms[k].objid: k for k in range(scn.ngeom) if geoms[k].objtype == obj}
        return cached

    def _recolour_scene(self) -> None:
        """Palette colours in the scene (not the model): no specular highlight on the AGV lids,
        racks in the shelf colour, I/O pads by role and *current* open state, charger pads."""
        geoms = self.scene.geoms
        slots = self._slots()
        for g in self._lid.tolist():
            k = slots.get(g)
            if k is not None:
                geoms[k].specular = 0.0
                geoms[k].reflectance = 0.0
        for g, rgba in self._fixed_colours:
            k = slots.get(g)
            if k is not None:
                geoms[k].rgba[:] = rgba
        io_open = np.asarray(self.core.io_open[0], dtype=bool)
        for (g, role), is_open in zip(self._io_geoms, io_open.tolist(), strict=True):
            k = slots.get(g) if g >= 0 else None
            if k is not None:
                geoms[k].rgba[:3] = pal.io_color(role, is_open)

    # ------------------------------------------------------------------ overlay geoms
    def _geom(self, type_, size, pos, rgba, mat=_EYE3):
        scn = self.scene
        if scn.ngeom >= scn.maxgeom:
            self.dropped += 1
            return None
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, type_, size, pos, mat, rgba)
        g.category = mujoco.mjtCatBit.mjCAT_DECOR
        g.specular = 0.0
        g.castshadow = False
        scn.ngeom += 1
        return g

    def _strip(self, a, b, width: float, z: float, rgba: np.ndarray) -> None:
        """A flat box from ``a`` to ``b`` (xy), reaching ``width / 2`` past both ends."""
        dx, dy = b[0] - a[0], b[1] - a[1]
        length = math.hypot(dx, dy)
        c, s = (dx / length, dy / length) if length > 1e-9 else (1.0, 0.0)
        mat = np.array([c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0])
        size = np.array([length / 2 + width / 2, width / 2, 0.002])
        pos = np.array([(a[0] + b[0]) / 2, (a[1] + b[1]) / 2, z])
        self._geom(_BOX, size, pos, rgba, mat)

    def _add_trails(self, xy: np.ndarray, colors: np.ndarray) -> None:
        k = self.trail_len
        lo, hi = pal.TRAIL_FADE
        rgba = np.ones(4, dtype=np.float32)
        for i in range(self.n):
            count = int(self._trail_count[i])
            if count == 0:
                continue
            slots = (self._trail_head[i] - np.arange(count)) % k
            pts = np.vstack([xy[i : i + 1], self._trail[i, slots]])  # newest first, from the AGV
            seg = np.diff(pts, axis=0)
            keep = np.hypot(seg[:, 0], seg[:, 1]) > 1e-6
            if not keep.any():
                continue
            age = np.arange(len(seg)) / max(k - 1, 1)
            level = np.minimum((age * _FADE_LEVELS).astype(np.int64), _FADE_LEVELS - 1)
            direction = np.round(np.arctan2(seg[:, 1], seg[:, 0]) / (np.pi / 4)).astype(np.int64) % 8
            # Runs of segments with the same fade level and compass direction become one strip.
            start = 0
            n_seg = len(seg)
            rank = 0
            while start < n_seg:
                end = start + 1
                while end < n_seg and level[end] == level[start] and direction[end] == direction[start]:
                    end += 1
                if keep[start:end].any():
                    weight = hi + (lo - hi) * (level[start] + 0.5) / _FADE_LEVELS
                    rgba[:3] = self._floor_rgb + (colors[i] - self._floor_rgb) * weight
                    z = _Z_TRAIL + 0.016 * (1.0 - (start / max(n_seg, 1)))  # newer pieces on top
                    self._strip(pts[start], pts[end], self._trail_w, z - 0.002 * (rank % 2), rgba)
                    rank += 1
                start = end

    def _add_targets(self, state: np.ndarray, colors: np.ndarray) -> None:
        core = self.core
        target = np.asarray(core.target[0])
        duty = np.flatnonzero(np.isin(state, _ON_DUTY))
        if len(duty) == 0:
            return
        centres = cell_to_xy(self.layout, target[duty], self.cfg.cell_size)
        h, w = self._ring_half, self._ring_w
        rgba = np.ones(4, dtype=np.float32)
        for j, i in enumerate(duty.tolist()):
            x, y = centres[j]
            rgba[:3] = colors[i]
            z = _Z_TARGET + 0.0005 * (i % 4)
            for sx, sy, hx, hy in (
                (0.0, h - w / 2, h, w / 2),
                (0.0, -(h - w / 2), h, w / 2),
                (h - w / 2, 0.0, w / 2, h - w),
                (-(h - w / 2), 0.0, w / 2, h - w),
            ):
                self._geom(_BOX, np.array([hx, hy, 0.002]), np.array([x + sx, y + sy, z]), rgba)

    def _add_contacts(self, xy: np.ndarray) -> None:
        d = self.data
        recent = np.flatnonzero(d.time - self._last_contact <= self.contact_hold)
        for i in recent.tolist():
            self._geom(
                _CYLINDER,
                np.array([self._halo_r, 0.003, 0.0]),
                np.array([xy[i, 0], xy[i, 1], _Z_HALO]),
                self._conflict,
            )
        if not self._touching.any() or d.ncon == 0:
            return
        ncon = d.ncon
        geoms = d.contact.geom[:ncon]
        agv, kind = self._geom_agv[geoms], self._geom_kind[geoms]
        involved = ((agv[:, 0] >= 0) & ((kind[:, 1] >= 0) | (agv[:, 1] >= 0))) | (
            (agv[:, 1] >= 0) & ((kind[:, 0] >= 0) | (agv[:, 0] >= 0))
        )
        involved &= agv[:, 0] != agv[:, 1]
        size = np.array([0.07 * self.cfg.cell_size, 0.0, 0.0])
        for pos in d.contact.pos[:ncon][involved]:
            self._geom(_SPHERE, size, np.array([pos[0], pos[1], max(pos[2], 0.1)]), self._conflict)

    def _add_labels(self, xy: np.ndarray) -> None:
        offset = 0.32 * self.cfg.cell_size
        clear = np.zeros(4, dtype=np.float32)
        size = np.array([0.01, 0.0, 0.0])
        for i in range(self.n):
            g = self._geom(
                _SPHERE, size, np.array([xy[i, 0] + offset, xy[i, 1] + offset, self._top_z]), clear
            )
            if g is not None:
                g.label = str(i)

    def _remember_camera(self) -> None:
        cam = self.scene.camera[0]
        self._glcam = {
            "pos": np.array(cam.pos, dtype=np.float64),
            "forward": np.array(cam.forward, dtype=np.float64),
            "up": np.array(cam.up, dtype=np.float64),
            "center": float(cam.frustum_center),
            "bottom": float(cam.frustum_bottom),
            "top": float(cam.frustum_top),
            "near": float(cam.frustum_near),
            "orthographic": bool(cam.orthographic),
        }

    # ------------------------------------------------------------------ bars
    def _text_width(self, text: str) -> int:
        codes = np.frombuffer(text.encode("ascii", "replace"), dtype=np.uint8)
        return int(self._char_w[codes].sum())

    def _legend_width(self) -> int:
        sw = self._con.charHeight // 2 + 4
        return 6 + sum(sw + 4 + self._text_width(label) + 12 for label, _ in self._legend_entries)

    def _text(self, text: str, rect: mujoco.MjrRect, x_px: int, rgb) -> None:
        """Text at ``x_px`` from the left of ``rect``, centred vertically (mjr_text is relative to
        the viewport of the last ``mjr_rectangle``, which ``rect`` becomes here)."""
        mujoco.mjr_rectangle(rect, 0.0, 0.0, 0.0, 0.0)  # sets the viewport; draws nothing
        baseline = (rect.height - self._con.charHeight) / 2 + 0.22 * self._con.charHeight
        mujoco.mjr_text(
            int(mujoco.mjtFont.mjFONT_NORMAL),
            text,
            self._con,
            x_px / rect.width,
            baseline / rect.height,
            *(float(v) for v in rgb),
        )

    def _draw_status(self, text: str | None) -> None:
        bar = mujoco.MjrRect(0, self.height - self.bar_h, self.width, self.bar_h)
        self._text(self.status_text() if text is None else text, bar, 6, pal.TEXT)

    def _draw_legend(self) -> None:
        bar = mujoco.MjrRect(0, 0, self.width, self.bar_h)
        sw = self._con.charHeight // 2 + 4
        x = 6
        placed = []
        for label, rgb in self._legend_entries:
            y = (self.bar_h - sw) // 2
            mujoco.mjr_rectangle(mujoco.MjrRect(x, y, sw, sw), *rgb, 1.0)
            placed.append((label, x + sw + 4))
            x += sw + 4 + self._text_width(label) + 12
        for label, tx in placed:
            self._text(label, bar, tx, pal.TEXT)

    def _floor_colour(self) -> np.ndarray:
        """Mean colour of the floor texture (the trail fades towards it), else the palette floor."""
        m = self.model
        tex = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXTURE, N.FLOOR_TEXTURE)
        if tex < 0:
            return np.asarray(pal.FLOOR, dtype=np.float64)
        adr, h, w, nc = m.tex_adr[tex], m.tex_height[tex], m.tex_width[tex], m.tex_nchannel[tex]
        data = m.tex_data[adr : adr + h * w * nc].reshape(-1, nc)[:, :3]
        return data.mean(axis=0) / 255.0


@functools.cache
def _owned_context_class(cls):
    """``cls`` without its own ``__del__``: a view frees its ``MjrContext`` with the GL context
    current and only then the context. Left to the garbage collector, a cycle could destroy the
    context first and the ``MjrContext`` after it, without a current context (as
    ``mujoco.Renderer`` does, for the same reason)."""
    return type(f"_Owned{cls.__name__}", (cls,), {"__del__": lambda self: None})
