"""The MuJoCo warehouse model: frames, merged geometry, assets, names, divergence and contacts."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from agvsim.layout import Cell, Layout
from agvsim.moves import DIRECTIONS, HEADINGS, Move
from agvsim.physics import (
    CONTACT_KINDS,
    ModelIndex,
    PhysicsConfig,
    PhysicsDriver,
    PhysicsError,
    build_model,
    build_spec,
    cell_to_xy,
    contact_pairs,
    ensure_assets,
    model_from_xml,
    move_heading,
    rack_mesh,
    set_poses,
    step_checked,
    xy_to_cell,
)
from agvsim.physics import names as N
from agvsim.physics.assets import ASSETS_DIR, rack_filename, rack_obj
from agvsim.physics.config import AGVConfig, ControllerConfig
from agvsim.physics.covering import cover_rectangles


@pytest.fixture(scope="module")
def paper() -> Layout:
    return Layout.preset("paper")


@pytest.fixture(scope="module")
def paper_spec(paper):
    return build_spec(paper, 3)


def _geom_names(model: mujoco.MjModel) -> list[str]:
    return [model.geom(i).name for i in range(model.ngeom)]


# ----------------------------------------------------------------------------- frames


def test_cell_xy_round_trip_and_compass(paper):
    cells = np.arange(paper.n_cells)
    xy = cell_to_xy(paper, cells)
    assert np.array_equal(xy_to_cell(paper, xy), cells)
    assert np.array_equal(xy_to_cell(paper, xy + 0.49), cells)  # anywhere inside the cell
    # North (row - 1) is +y, east (col + 1) is +x, and the headings of the moves point there.
    centre = paper.cell(5, 5)
    for move in DIRECTIONS:
        dr, dc = {Move.NORTH: (-1, 0), Move.SOUTH: (1, 0), Move.WEST: (0, -1), Move.EAST: (0, 1)}[move]
        step = cell_to_xy(paper, paper.cell(5 + dr, 5 + dc)) - cell_to_xy(paper, centre)
        yaw = move_heading(move)
        assert np.allclose(step, [np.cos(yaw), np.sin(yaw)], atol=1e-12)
    assert np.isnan(move_heading(Move.WAIT))
    assert np.allclose(move_heading(list(Move))[1:], HEADINGS[1:])
    assert xy_to_cell(paper, [[-0.1, 3.0], [3.0, paper.height + 0.1]]).tolist() == [-1, -1]


def test_cover_rectangles_tiles_exactly():
    rng = np.random.default_rng(0)
    for _ in range(20):
        mask = rng.random((7, 9)) < 0.5
        cover = np.zeros(mask.shape, dtype=np.int64)
        for r in cover_rectangles(mask):
            cover[r.row : r.row + r.rows, r.col : r.col + r.cols] += 1
        assert np.array_equal(cover, mask.astype(np.int64))  # no gaps, no overlaps


# ----------------------------------------------------------------------------- the model


def test_paper_preset_has_180_racks_and_merged_collision(paper, paper_spec):
    model = paper_spec.compile()
    names = _geom_names(model)
    racks = [n for n in names if N.static_kind_of(n) == ("shelf", "vis")]
    shelf_boxes = [n for n in names if N.static_kind_of(n) == ("shelf", "col")]
    assert len(racks) == paper.n_shelves == 180
    assert len(shelf_boxes) == 30  # one box per 2 x 3 group
    rack_ids = [model.geom(n).id for n in racks]
    assert (model.geom_contype[rack_ids] == 0).all() and (model.geom_conaffinity[rack_ids] == 0).all()
    assert (model.geom_type[rack_ids] == mujoco.mjtGeom.mjGEOM_MESH).all()
    # Every shelf cell centre lies inside exactly one merged collision box.
    centres = cell_to_xy(paper, paper.shelf_cells)
    boxes = [model.geom(n).id for n in shelf_boxes]
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    inside = np.zeros(len(centres), dtype=np.int64)
    for g in boxes:
        lo = data.geom_xpos[g, :2] - model.geom_size[g, :2]
        hi = data.geom_xpos[g, :2] + model.geom_size[g, :2]
        inside += ((centres >= lo) & (centres <= hi)).all(axis=1)
    assert (inside == 1).all()
    colliding = (model.geom_contype | model.geom_conaffinity) > 0
    static = [n for n, c in zip(names, colliding, strict=True) if c and N.agv_index_of(n) < 0]
    assert len(static) <= 40, static  # 30 shelf groups + 4 perimeter walls


def test_elements_are_reached_by_name(paper_spec):
    model = paper_spec.compile()
    for i in range(3):
        assert model.body(N.agv_name(i, N.CHASSIS)).id > 0
        for wheel, motor in zip(N.WHEELS, N.MOTORS, strict=True):
            joint = model.joint(N.agv_name(i, wheel))
            assert joint.type == mujoco.mjtJoint.mjJNT_HINGE
            act = model.actuator(N.agv_name(i, motor))
            assert act.trnid[0] == joint.id
            assert act.forcelimited and act.forcerange[1] == PhysicsConfig().agv.motor_torque
        for direction in N.RANGE_DIRECTIONS:
            assert model.sensor(N.agv_name(i, N.RANGEFINDER.format(direction))).type == (
                mujoco.mjtSensor.mjSENS_RANGEFINDER
            )
        assert model.sensor(N.agv_name(i, N.BUMPER)).type == mujoco.mjtSensor.mjSENS_TOUCH
        assert model.camera(N.agv_name(i, N.CAM_FOLLOW)).id >= 0
    for cam in (N.CAM_TOP, N.CAM_PERSPECTIVE, N.CAM_TRACK):
        assert model.camera(cam).id >= 0
    assert model.cam_projection[model.camera(N.CAM_TOP).id] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.timestep == pytest.approx(0.002)
    index = ModelIndex.from_model(model)
    assert index.n_agvs == 3 and index.qpos_stride == 9 and index.qvel_stride == 8
    assert sorted(set(index.geom_agv.tolist())) == [-1, 0, 1, 2]


def test_agv_mass_and_footprint(paper_spec):
    model = paper_spec.compile()
    cfg = PhysicsConfig()
    chassis = model.body(N.agv_name(0, N.CHASSIS)).id
    assert model.body_subtreemass[chassis] == pytest.approx(cfg.agv.mass)
    box = model.geom(N.agv_name(0, N.CHASSIS_GEOM))
    assert 2 * cfg.agv.footprint_radius < cfg.cell_size  # can turn in place inside a cell
    assert np.allclose(2 * box.size, [0.6, 0.5, 0.25])


def test_xml_round_trip(paper_spec):
    model = paper_spec.compile()
    again = model_from_xml(paper_spec.to_xml())
    for attr in ("nbody", "ngeom", "njnt", "nu", "nsensor", "npair", "nmesh", "nmeshvert", "ncam", "nlight"):
        assert getattr(again, attr) == getattr(model, attr), attr
    d1, d2 = mujoco.MjData(model), mujoco.MjData(again)
    d1.ctrl[:] = d2.ctrl[:] = 4.0
    mujoco.mj_step(model, d1, 100)
    mujoco.mj_step(again, d2, 100)
    assert np.allclose(d1.qpos, d2.qpos, atol=1e-9)


def test_depot_builds_pillars_conveyor_chargers():
    layout = Layout.preset("depot")
    model = build_model(layout, 2)
    kinds = [N.static_kind_of(n) for n in _geom_names(model)]
    for kind, cell in (("pillar", Cell.PILLAR), ("conveyor", Cell.CONVEYOR)):
        boxes = sum(k == (kind, "col") for k in kinds)
        assert 1 <= boxes <= (layout.kind == cell).sum()
    assert sum(k == ("charger", "vis") for k in kinds) >= len(layout.chargers)
    assert sum(k == ("io", "vis") for k in kinds) == len(layout.io_points)


def test_start_cells_are_checked(paper):
    with pytest.raises(ValueError, match="passable"):
        build_spec(paper, 1, start_cells=[paper.shelf_cells[0]])
    with pytest.raises(ValueError, match="distinct"):
        build_spec(paper, 2, start_cells=[1, 1])


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="timestep"):
        PhysicsConfig(timestep=0.0)
    with pytest.raises(ValueError, match="integrator"):
        PhysicsConfig(integrator="verlet")
    with pytest.raises(ValueError, match="track_width"):
        AGVConfig(track_width=0.6)
    with pytest.raises(ValueError, match="chassis diagonal"):
        PhysicsConfig(agv=AGVConfig(chassis_length=0.9, chassis_width=0.6, track_width=0.5))
    with pytest.raises(ValueError, match="pos_tol"):
        ControllerConfig(pos_tol=-1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        PhysicsConfig().timestep = 1.0  # type: ignore[misc]


# ----------------------------------------------------------------------------- assets


def test_rack_asset_regenerates_identically(tmp_path):
    cfg = PhysicsConfig()
    committed = ASSETS_DIR / rack_filename(cfg)
    assert committed.is_file(), "run agvsim.physics.assets.ensure_assets() and commit assets/meshes"
    assert committed.read_bytes() == rack_obj(cfg)
    assert committed.stat().st_size < 200_000
    path = ensure_assets(cfg, tmp_path)
    stamp = path.stat().st_mtime_ns
    assert ensure_assets(cfg, tmp_path).stat().st_mtime_ns == stamp  # not rewritten
    mesh = rack_mesh(cfg)
    assert mesh.is_watertight and mesh.bounds[1][2] == pytest.approx(cfg.rack_height)
    other = dataclasses.replace(cfg, shelf_levels=3)
    assert rack_filename(other) != rack_filename(cfg)
    assert ensure_assets(other, tmp_path).read_bytes() == rack_obj(other)


# ----------------------------------------------------------------------------- divergence


def test_forced_divergence_names_agv_and_time(paper):
    model = build_model(paper, 3)
    data = mujoco.MjData(model)
    index = ModelIndex.from_model(model)
    step_checked(model, data, 50, index)
    data.qvel[index.free_dof[1, 3]] = 1e13  # absurd spin of AGV 1
    with pytest.raises(PhysicsError, match=r"agv1") as err:
        step_checked(model, data, 10, index)
    assert err.value.agv == 1
    assert err.value.time == pytest.approx(0.1, abs=0.003)
    assert "t = 0.10" in str(err.value)

    mujoco.mj_resetData(model, data)
    step_checked(model, data, 25, index)
    data.ctrl[index.motor[2, 1]] = np.nan
    with pytest.raises(PhysicsError, match=r"agv2") as err:
        step_checked(model, data, 5)  # index rebuilt from names
    assert err.value.agv == 2 and err.value.what == "ctrl"
    assert err.value.time == pytest.approx(0.05, abs=0.003)


def test_driver_raises_on_divergence(paper):
    driver = PhysicsDriver(paper, 2, PhysicsConfig(agv=AGVConfig(kv=1e9, motor_torque=1e12)))
    driver.data.qvel[driver.index.wheel_qvel[0, 0]] = 1e12
    with pytest.raises(PhysicsError, match="agv0"):
        driver.macro_step([Move.EAST, Move.WAIT])


# ----------------------------------------------------------------------------- contacts


def test_agvs_driven_into_each_other_touch(paper):
    a, b = paper.cell(3, 5), paper.cell(3, 7)
    driver = PhysicsDriver(paper, 2, start_cells=[a, b], start_headings=[0.0, np.pi])
    # Both aim for the cell between them: the caller breaks the traffic rule on purpose.
    report = driver.macro_step([Move.EAST, Move.WEST], timeout_s=3.0)
    agv = CONTACT_KINDS.index("agv")
    assert report.timed_out and not report.settled.any()
    assert (report.contact_ticks[:, agv] > 0).all()
    assert report.agv_pairs == ((0, 1),)
    assert report.contact_ticks[:, :agv].sum() == 0  # nothing static was hit
    assert report.min_clearance < 0.0  # circumscribed circles overlap when the bumpers touch
    summary = contact_pairs(driver.model, driver.data, driver.index)
    assert summary.flags[:, agv].all()
    assert (driver.data.sensordata[driver.index.bumper] > 0).all()


def test_agv_driven_into_shelf_touches_shelf(paper):
    start = paper.cell(3, 1)
    assert paper.kind[2, 1] == Cell.SHELF
    driver = PhysicsDriver(paper, 1, start_cells=[start], start_headings=[np.pi / 2])
    gap = 0.5 + PhysicsConfig().rack_inset - PhysicsConfig().agv.chassis_length / 2
    assert driver.rangefinders()[0, 0] == pytest.approx(gap, abs=0.01)  # the front ranger sees it
    report = driver.macro_step([Move.NORTH], timeout_s=3.0)
    shelf = CONTACT_KINDS.index("shelf")
    assert report.timed_out
    assert report.contact_ticks[0, shelf] > 0
    assert report.contact_ticks[0].sum() == report.contact_ticks[0, shelf]
    assert report.cells[0] == start  # stopped by the rack, still in its aisle cell


def test_rangefinders_see_neighbours(paper):
    driver = PhysicsDriver(paper, 1, start_cells=[paper.cell(0, 1)])
    front, back, left, right = driver.rangefinders()[0]
    cfg = PhysicsConfig()
    half_w = cfg.agv.chassis_width / 2
    assert left == pytest.approx(0.5 - half_w, abs=0.01)  # perimeter wall to the north
    assert right == pytest.approx(0.5 + cfg.rack_inset - half_w, abs=0.01)  # rack to the south
    assert back == pytest.approx(1.5 - cfg.agv.chassis_length / 2, abs=0.01)  # west wall
    assert front == pytest.approx(cfg.agv.rangefinder_cutoff)  # open aisle: clipped


def test_set_poses_places_and_stops(paper):
    model = build_model(paper, 2)
    data = mujoco.MjData(model)
    data.qvel[:] = 1.0
    cells = [paper.cell(6, 4), paper.cell(9, 8)]
    set_poses(model, data, paper, cells, [np.pi / 2, np.pi])
    driver_xy = data.qpos[[0, 1, 9, 10]].reshape(2, 2)
    assert np.array_equal(xy_to_cell(paper, driver_xy), cells)
    assert not data.qvel.any()


def test_decor_free_model_simulates_identically(paper):
    starts = [paper.cell(3, 1), paper.cell(0, 5)]
    runs = []
    for decor in (True, False):
        driver = PhysicsDriver(paper, 2, PhysicsConfig(decor=decor), start_cells=starts)
        report = driver.macro_step([Move.NORTH, Move.SOUTH], timeout_s=3.5)  # both into racks
        runs.append((driver.data.qpos.copy(), driver.rangefinders(), report.contact_ticks))
    (q1, r1, c1), (q2, r2, c2) = runs
    assert np.allclose(q1, q2, atol=1e-9) and np.allclose(r1, r2, atol=1e-9) and np.array_equal(c1, c2)
    assert c1[:, CONTACT_KINDS.index("shelf")].all()
