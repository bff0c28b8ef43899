"""Procedural MuJoCo warehouse built from a :class:`~agvsim.layout.Layout` with ``mujoco.MjSpec``.

:func:`build_spec` returns an editable spec, :func:`build_model` the compiled model. Coordinates
follow :mod:`agvsim.physics.frames` (x east, y north, one cell = ``cfg.cell_size`` metres).

What is in the model, and why it is cheap to step:

- a floor plane with a cell grid texture, lane markings, I/O and charger pads: visual geoms only
  (``contype = conaffinity = 0``, group 1), so they never enter collision detection;
- shelves: one rack mesh per shelf cell for the eye (group 1) and, for physics, one box per
  maximal rectangle of shelf cells (:func:`~agvsim.physics.covering.cover_rectangles`): the
  paper's 180 shelves collide as 30 boxes (group 3, hidden by default), each in its own static
  body so the broad phase prunes it by its own bounding box. Pillars, conveyors and wall cells
  are merged the same way; a perimeter wall closes the grid;
- static geoms have ``conaffinity = 0`` and only AGV chassis boxes look for them, so statics
  never test against each other or the floor; wheels and casters touch the floor through
  explicit contact pairs and skip the broad phase (see :mod:`agvsim.physics.agv`);
- lights (a directional sun and two spots, shadows off unless ``cfg.shadows``), cameras ``top``
  (orthographic, frames the whole warehouse), ``perspective`` and ``track`` (follows AGV 0), and
  per AGV ``agv<i>/follow`` and ``agv<i>/onboard``;
- AGVs from :func:`~agvsim.physics.agv.build_agv_spec`, attached with the prefix ``agv<i>/`` at
  their start cells; their freejoint ``qpos0`` is that pose, so ``mj_resetData`` puts them back
  (the planar model's joints get the same through :func:`~agvsim.physics.agv.place_planar`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..layout import Cell, Layout
from . import names as N
from .agv import STATIC_BIT, add_floor_pairs, agv_colour, build_agv_spec, look_at_quat, place_planar
from .assets import model_assets, rack_filename
from .config import PhysicsConfig
from .covering import CellRect, cover_rectangles
from .frames import cell_to_xy, yaw_quat

_BOX = mujoco.mjtGeom.mjGEOM_BOX
_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}
_MARK_Z = 0.001
_COLOURS = {
    "shelf": (0.85, 0.45, 0.1, 0.35),
    "pillar": (0.55, 0.55, 0.58, 1.0),
    "conveyor": (0.3, 0.35, 0.4, 0.35),
    "wall": (0.72, 0.72, 0.7, 1.0),
    "aisle": (0.95, 0.8, 0.1, 1.0),
    "output": (0.1, 0.7, 0.3, 1.0),
    "input": (0.15, 0.4, 0.9, 1.0),
    "closed": (0.45, 0.45, 0.45, 1.0),
    "charger": (0.95, 0.5, 0.1, 1.0),
}


def default_start_cells(layout: Layout, n_agvs: int) -> np.ndarray:
    """The first ``n_agvs`` plain aisle cells (``Cell.FREE``) in row-major order."""
    free = np.flatnonzero(layout.kind.reshape(-1) == Cell.FREE)
    if n_agvs > len(free):
        raise ValueError(f"n_agvs={n_agvs} exceeds the {len(free)} free aisle cells of {layout!r}")
    return free[:n_agvs]


def build_spec(
    layout: Layout,
    n_agvs: int,
    cfg: PhysicsConfig | None = None,
    start_cells=None,
    start_headings=None,
) -> mujoco.MjSpec:
    """The warehouse and its AGVs as an editable spec.

    Args:
        layout: The warehouse grid.
        n_agvs: Number of AGVs (0 builds the empty warehouse).
        cfg: Physics config (default :class:`PhysicsConfig()`).
        start_cells: Flat cells the AGVs start on (distinct, passable); default
            :func:`default_start_cells`.
        start_headings: Start yaw per AGV in radians (default 0: facing east).
    """
    cfg = cfg or PhysicsConfig()
    if not isinstance(n_agvs, int | np.integer) or n_agvs < 0:
        raise ValueError(f"n_agvs must be an integer >= 0, got {n_agvs!r}")
    cells = _check_start_cells(layout, n_agvs, start_cells)
    headings = np.zeros(n_agvs) if start_headings is None else np.broadcast_to(start_headings, (n_agvs,))
    spec = mujoco.MjSpec()
    spec.modelname = f"agvsim_{layout.name}"
    spec.assets = model_assets(cfg)
    _set_options(spec, cfg)
    _add_floor(spec, layout, cfg)
    if cfg.decor:
        _add_markings(spec, layout, cfg)
    _add_statics(spec, layout, cfg)
    _add_lights(spec, layout, cfg)
    _add_world_cameras(spec, layout, cfg, n_agvs)
    xy = cell_to_xy(layout, cells, cfg.cell_size)
    for i in range(n_agvs):
        frame = spec.worldbody.add_frame(pos=[xy[i, 0], xy[i, 1], 0.0], quat=yaw_quat(headings[i]))
        agv = build_agv_spec(cfg, rgba=agv_colour(i))
        frame.attach_body(agv.body(N.CHASSIS), N.agv_prefix(i), "")
        if cfg.agv_model == "planar":  # no floor contact; qpos is the world pose
            place_planar(spec, N.agv_prefix(i), xy[i, 0], xy[i, 1], headings[i])
        else:
            add_floor_pairs(spec, N.agv_prefix(i), N.FLOOR, cfg)
    return spec


def build_model(layout: Layout, n_agvs: int, cfg: PhysicsConfig | None = None, **kwargs) -> mujoco.MjModel:
    """:func:`build_spec` compiled (same arguments)."""
    return build_spec(layout, n_agvs, cfg, **kwargs).compile()


def model_from_xml(xml: str, cfg: PhysicsConfig | None = None) -> mujoco.MjModel:
    """Compile XML written by ``build_spec(...).to_xml()``, supplying the in-memory mesh assets."""
    return mujoco.MjModel.from_xml_string(xml, assets=model_assets(cfg or PhysicsConfig()))


# ---------------------------------------------------------------------------------------------


def _check_start_cells(layout: Layout, n_agvs: int, start_cells) -> np.ndarray:
    if start_cells is None:
        return default_start_cells(layout, n_agvs)
    cells = np.asarray(start_cells, dtype=np.int64).reshape(-1)
    if len(cells) != n_agvs:
        raise ValueError(f"start_cells has {len(cells)} cells for {n_agvs} AGVs")
    if ((cells < 0) | (cells >= layout.n_cells)).any() or not layout.passable[cells].all():
        raise ValueError(f"start_cells must be passable cells of the layout, got {cells.tolist()}")
    if len(np.unique(cells)) != len(cells):
        raise ValueError(f"start_cells must be distinct, got {cells.tolist()}")
    return cells


def _set_options(spec: mujoco.MjSpec, cfg: PhysicsConfig) -> None:
    spec.option.timestep = cfg.timestep
    spec.option.integrator = _INTEGRATORS[cfg.integrator]
    spec.option.iterations = cfg.solver_iterations
    spec.option.ls_iterations = max(4, cfg.solver_iterations // 2)
    spec.option.solver = mujoco.mjtSolver.mjSOL_CG if cfg.solver == "cg" else mujoco.mjtSolver.mjSOL_NEWTON
    if not cfg.islands:
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_ISLAND
    spec.option.cone = (
        mujoco.mjtCone.mjCONE_ELLIPTIC if cfg.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    )
    spec.visual.global_.offwidth = cfg.render_width
    spec.visual.global_.offheight = cfg.render_height
    spec.visual.quality.shadowsize = 4096 if cfg.shadows else 0
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    spec.visual.map.zfar = 200.0


def _extent(layout: Layout, cfg: PhysicsConfig) -> tuple[float, float]:
    return layout.width * cfg.cell_size, layout.height * cfg.cell_size


def _add_floor(spec: mujoco.MjSpec, layout: Layout, cfg: PhysicsConfig) -> None:
    # The checker texture tiles 2 x 2 cells and draws its edges: grid lines on the cell borders.
    # Uniform plane textures are anchored at the plane's centre, so the centre goes on an even
    # multiple of the cell size and the plane is made large enough to cover the warehouse.
    tex = spec.add_texture(
        name=N.FLOOR_TEXTURE,
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        mark=mujoco.mjtMark.mjMARK_EDGE,
        rgb1=[0.78, 0.78, 0.76],
        rgb2=[0.76, 0.76, 0.74],
        markrgb=[0.45, 0.45, 0.43],
        width=128,
        height=128,
    )
    mat = spec.add_material(name=N.FLOOR_MATERIAL, texuniform=True, reflectance=0.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    mat.texrepeat = [1.0 / cfg.cell_size, 1.0 / cfg.cell_size]
    w, h = _extent(layout, cfg)
    two = 2 * cfg.cell_size
    centre = np.round(np.array([w, h]) / 2 / two) * two
    half = np.abs(centre - [0.0, 0.0]).max() + max(w, h) / 2 + 4 * cfg.cell_size
    spec.worldbody.add_geom(
        name=N.FLOOR,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[half, half, 0.1],
        pos=[centre[0], centre[1], 0.0],
        material=mat.name,
        contype=0,  # wheels and casters meet the floor through explicit pairs (agv.add_floor_pairs)
        conaffinity=0,
    )
    rack = spec.add_mesh(name=N.RACK_MESH, file=rack_filename(cfg))
    rack.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
    spec.add_material(name=N.RACK_MATERIAL, rgba=[0.25, 0.42, 0.7, 1.0], specular=0.3, shininess=0.3)


def _rect_box(
    layout: Layout, cfg: PhysicsConfig, rect: CellRect, inset: float
) -> tuple[np.ndarray, np.ndarray]:
    """Centre ``(x, y)`` and half extents ``(hx, hy)`` of a cell rectangle shrunk by ``inset``."""
    c = cfg.cell_size
    corner = cell_to_xy(layout, layout.cell(rect.row + rect.rows - 1, rect.col), c) - c / 2  # south-west
    size = np.array([rect.cols, rect.rows]) * c
    return corner + size / 2, size / 2 - inset


def _visual(body, name, kind, pos, size, rgba, geom_type=_BOX, **kw) -> None:
    body.add_geom(
        name=N.VISUAL.format(kind, name), type=geom_type, pos=pos, size=size, rgba=rgba,
        contype=0, conaffinity=0, group=1, **kw,
    )  # fmt: skip


def _add_markings(spec: mujoco.MjSpec, layout: Layout, cfg: PhysicsConfig) -> None:
    world, c = spec.worldbody, cfg.cell_size
    line = 0.04 * c
    for i, rect in enumerate(cover_rectangles(layout.kind == Cell.FREE)):
        (x, y), (hx, hy) = _rect_box(layout, cfg, rect, 0.0)
        along_x = rect.cols >= rect.rows
        size = [hx - 0.2 * c, line / 2, _MARK_Z] if along_x else [line / 2, hy - 0.2 * c, _MARK_Z]
        if min(size[:2]) > 0:
            _visual(world, i, "aisle", [x, y, _MARK_Z], size, _COLOURS["aisle"])
    for i, point in enumerate(layout.io_points):
        colour = _COLOURS[point.role] if point.open else _COLOURS["closed"]
        x, y = cell_to_xy(layout, layout.cell(point.row, point.col), c)
        _visual(world, i, "io", [x, y, 2 * _MARK_Z], [0.42 * c, 0.42 * c, _MARK_Z], colour)
    for i, cell in enumerate(layout.chargers):
        x, y = cell_to_xy(layout, cell, c)
        _visual(world, i, "charger", [x, y, 2 * _MARK_Z], [0.3 * c, 0.3 * c, _MARK_Z], _COLOURS["charger"])
        _visual(
            world,
            f"{i}_post",
            "charger",
            [x, y + 0.42 * c, 0.2],
            [0.08 * c, 0.03 * c, 0.2],
            (0.2, 0.2, 0.2, 1),
        )


def _collision_box(world, kind: str, index: int, pos, half, group: int) -> None:
    # Each merged box gets its own static body (same name as the geom): the broad phase then
    # prunes it by its own bounding box instead of walking the world body's geoms for every AGV
    # part, which halves collision time on the paper warehouse.
    name = N.COLLISION.format(kind, index)
    body = world.add_body(name=name, pos=pos)
    body.add_geom(
        name=name, type=_BOX, size=half, rgba=_COLOURS[kind],
        contype=STATIC_BIT, conaffinity=0, condim=3, group=group,
    )  # fmt: skip


def _add_statics(spec: mujoco.MjSpec, layout: Layout, cfg: PhysicsConfig) -> None:
    world, c = spec.worldbody, cfg.cell_size
    heights = {
        Cell.SHELF: cfg.rack_height,
        Cell.PILLAR: cfg.pillar_height,
        Cell.CONVEYOR: cfg.conveyor_height,
        Cell.WALL: cfg.wall_height,
    }
    insets = {
        Cell.SHELF: cfg.rack_inset,
        Cell.PILLAR: (c - cfg.pillar_size) / 2,
        Cell.CONVEYOR: cfg.rack_inset,
        Cell.WALL: 0.0,
    }
    for kind, height in heights.items():
        name = N.STATIC_KINDS[kind - Cell.SHELF]
        visible = kind in (Cell.PILLAR, Cell.WALL)  # these boxes are their own visuals
        for i, rect in enumerate(cover_rectangles(layout.kind == kind)):
            (x, y), (hx, hy) = _rect_box(layout, cfg, rect, insets[kind])
            _collision_box(world, name, i, [x, y, height / 2], [hx, hy, height / 2], 0 if visible else 3)
            if kind == Cell.CONVEYOR and cfg.decor:
                _conveyor_visual(world, i, x, y, hx, hy, height)
    for i, cell in enumerate(layout.shelf_cells if cfg.decor else ()):
        x, y = cell_to_xy(layout, cell, c)
        world.add_geom(
            name=N.VISUAL.format("shelf", i), type=mujoco.mjtGeom.mjGEOM_MESH, meshname=N.RACK_MESH,
            material=N.RACK_MATERIAL, pos=[x, y, 0.0], contype=0, conaffinity=0, group=1,
        )  # fmt: skip
    if cfg.perimeter_wall:
        w, h = _extent(layout, cfg)
        t, z = cfg.wall_thickness, cfg.wall_height / 2
        n = len(cover_rectangles(layout.kind == Cell.WALL))
        for j, (pos, half) in enumerate(
            (
                ([w / 2, -t / 2, z], [w / 2 + t, t / 2, z]),
                ([w / 2, h + t / 2, z], [w / 2 + t, t / 2, z]),
                ([-t / 2, h / 2, z], [t / 2, h / 2, z]),
                ([w + t / 2, h / 2, z], [t / 2, h / 2, z]),
            )
        ):
            _collision_box(world, "wall", n + j, pos, half, 0)


def _conveyor_visual(world, i: int, x: float, y: float, hx: float, hy: float, height: float) -> None:
    """Frame, dark belt and end rollers of one conveyor block (belt runs along its long side)."""
    _visual(world, f"{i}_frame", "conveyor", [x, y, (height - 0.04) / 2], [hx, hy, (height - 0.04) / 2],
            (0.55, 0.58, 0.6, 1.0))  # fmt: skip
    along_x = hx >= hy
    belt = [hx - 0.06, hy * 0.85, 0.02] if along_x else [hx * 0.85, hy - 0.06, 0.02]
    _visual(world, f"{i}_belt", "conveyor", [x, y, height - 0.02], belt, (0.12, 0.12, 0.13, 1.0))
    roll = (
        np.array([np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0])
        if along_x
        else np.array([np.sqrt(0.5), 0, np.sqrt(0.5), 0])
    )
    for end in (-1, 1):
        pos = (
            [x + end * (hx - 0.04), y, height - 0.03]
            if along_x
            else [x, y + end * (hy - 0.04), height - 0.03]
        )
        length = hy * 0.9 if along_x else hx * 0.9
        _visual(world, f"{i}_roller{end + 1}", "conveyor", pos, [0.04, length, 0.0], (0.7, 0.7, 0.72, 1.0),
                geom_type=mujoco.mjtGeom.mjGEOM_CYLINDER, quat=roll)  # fmt: skip


def _add_lights(spec: mujoco.MjSpec, layout: Layout, cfg: PhysicsConfig) -> None:
    w, h = _extent(layout, cfg)
    top = max(cfg.rack_height, cfg.pillar_height) + 0.5 * max(w, h)
    spec.worldbody.add_light(
        name=N.LIGHT_SUN, type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=[w / 2, h / 2, top],
        dir=[0.25, 0.35, -1.0], diffuse=[0.6, 0.6, 0.6], specular=[0.1, 0.1, 0.1], castshadow=cfg.shadows,
    )  # fmt: skip
    for i, fx in enumerate((0.3, 0.7)):
        spec.worldbody.add_light(
            name=N.LIGHT_SPOT.format(i), type=mujoco.mjtLightType.mjLIGHT_SPOT, pos=[fx * w, h / 2, top],
            dir=[0.0, 0.0, -1.0], cutoff=60.0, exponent=2.0, diffuse=[0.3, 0.3, 0.3], castshadow=False,
        )  # fmt: skip


def _add_world_cameras(spec: mujoco.MjSpec, layout: Layout, cfg: PhysicsConfig, n_agvs: int) -> None:
    w, h = _extent(layout, cfg)
    margin = 2 * cfg.wall_thickness + 0.5 * cfg.cell_size
    aspect = cfg.render_width / cfg.render_height
    view_h = max(h + margin, (w + margin) / aspect)
    centre = np.array([w / 2, h / 2, 0.0])
    height = max(cfg.rack_height, cfg.pillar_height) + view_h
    spec.worldbody.add_camera(
        name=N.CAM_TOP, pos=centre + [0.0, 0.0, height], quat=[1.0, 0.0, 0.0, 0.0],
        proj=mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC, fovy=view_h,
    )  # fmt: skip
    eye = centre + np.array([-0.2 * w, -0.75 * h - 2.0, 0.65 * max(w, h)])
    look = centre + [0.0, 0.05 * h, 0.0]
    spec.worldbody.add_camera(name=N.CAM_PERSPECTIVE, pos=eye, quat=look_at_quat(eye, look), fovy=50.0)
    if n_agvs:
        track_eye = centre + [0.0, -0.6 * h, 0.5 * max(w, h)]
        spec.worldbody.add_camera(
            name=N.CAM_TRACK, pos=track_eye, quat=look_at_quat(track_eye, centre), fovy=30.0,
            mode=mujoco.mjtCamLight.mjCAMLIGHT_TARGETBODYCOM, targetbody=N.agv_name(0, N.CHASSIS),
        )  # fmt: skip
