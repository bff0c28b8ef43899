"""Builder of one differential-drive AGV as a stand-alone :class:`mujoco.MjSpec`.

The AGV's root body :data:`~agvsim.physics.names.CHASSIS` has its origin on the wheel axle, in
the middle between the wheels, at height ``wheel_radius`` above the floor; its +x axis is the
AGV's front and +y its left. The model builder attaches this body to a world frame with the
prefix ``agv<i>/`` (as mjlab's ``scene.py`` attaches robots), which copies the actuators and
sensors that refer to it.

Parts:

- chassis: a box with the chassis mass (inertia from the box), colliding with static obstacles
  and other AGVs but not the floor (it never reaches it), plus visual lid and front marker;
- two driven wheels: cylinders on hinge joints about the chassis's y axis, driven by velocity
  actuators ``torque = kv * (ctrl - qvel)`` limited to ``motor_torque``; they touch only the floor;
- two passive casters: frictionless spheres under the front and back (condim 1, the cheapest
  contact), which keep the vehicle level without adding joints;
- sensors: wheel encoders (joint position and velocity), motor torques, a touch sensor on a bumper zone just
  larger than the chassis, and four rangefinders on the chassis faces pointing front, back,
  left and right of the chassis (they turn with the AGV), recast every ``rangefinder_period``.

Collisions: wheels and casters touch only the floor, through explicit contact pairs
(:func:`add_floor_pairs`) that bypass the broad phase, so their geoms have ``contype =
conaffinity = 0``; a wheel is a sphere of the wheel radius for collisions (one contact point,
where a lying cylinder makes two) and a cylinder for the eye. Chassis boxes (``contype``
``CHASSIS_BIT``) collide with static obstacles (``STATIC_BIT``, ``conaffinity`` 0) and with each
other; static geoms never collide with each other.
"""

from __future__ import annotations

import mujoco
import numpy as np

from . import names as N
from .config import AGVConfig, PhysicsConfig

STATIC_BIT = 2
"""``contype`` of shelves, pillars, conveyors and walls (their ``conaffinity`` is 0)."""
CHASSIS_BIT = 4
"""``contype`` of AGV chassis boxes."""

CASTER_MASS = 0.2
"""Mass of one caster ball, kg (counted in ``AGVConfig.mass``)."""

_BOX = mujoco.mjtGeom.mjGEOM_BOX
_X_TO_Y = np.array([np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0])  # rotates a cylinder's z axis onto +y
#: Site orientations whose +z axis points front (+x), back, left (+y) and right of the chassis.
_RANGE_QUATS = {
    "front": (np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0),
    "back": (np.sqrt(0.5), 0.0, -np.sqrt(0.5), 0.0),
    "left": (np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0),
    "right": (np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0),
}


def look_at_quat(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Quaternion of a MuJoCo camera at ``eye`` looking at ``target`` (cameras look along -z)."""
    forward = np.asarray(target, dtype=np.float64) - np.asarray(eye, dtype=np.float64)
    z = -forward / np.linalg.norm(forward)
    x = np.cross(up, z)
    if np.linalg.norm(x) < 1e-9:  # looking straight down: image up is +y (north)
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.stack([x, y, z], axis=1).reshape(-1))
    return quat


def agv_colour(index: int) -> tuple[float, float, float, float]:
    """A distinct, saturated colour for AGV ``index`` (golden-ratio hue steps)."""
    hue = (0.08 + 0.618034 * index) % 1.0
    sat, val = 0.75, 0.9
    k = (np.array([5.0, 3.0, 1.0]) + hue * 6.0) % 6.0
    rgb = val - val * sat * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]), 1.0)


def build_agv_spec(cfg: PhysicsConfig, rgba=(0.9, 0.5, 0.1, 1.0)) -> mujoco.MjSpec:
    """A spec holding one AGV whose root body is :data:`~agvsim.physics.names.CHASSIS`.

    Args:
        cfg: Physics config; ``cfg.agv`` sizes the vehicle and ``cfg.agv_model`` picks the
            wheeled reference or the planar model (:func:`build_planar_agv_spec`).
        rgba: Chassis colour.
    """
    if cfg.agv_model == "planar":
        return build_planar_agv_spec(cfg, rgba)
    a: AGVConfig = cfg.agv
    spec = mujoco.MjSpec()
    chassis = spec.worldbody.add_body(name=N.CHASSIS, pos=[0.0, 0.0, a.wheel_radius])
    chassis.add_freejoint(name=N.FREEJOINT)
    half, box_z = _chassis_geoms(chassis, a, rgba, a.chassis_mass - 2 * CASTER_MASS)
    for wheel, side in zip(N.WHEELS, (1.0, -1.0), strict=True):
        body = chassis.add_body(name=wheel, pos=[0.0, side * a.track_width / 2, 0.0])
        body.add_joint(
            name=wheel,
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0.0, 1.0, 0.0],
            armature=a.wheel_armature,
            damping=0.01,
        )
        body.add_geom(
            name=wheel,
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[a.wheel_radius, 0.0, 0.0],
            mass=a.wheel_mass,
            rgba=(0.08, 0.08, 0.08, 1.0),
            contype=0,
            conaffinity=0,
            group=3,
        )
        _wheel_visual(body, wheel, a, [0.0, 0.0, 0.0])
    for caster, pos in zip(N.CASTERS, _caster_positions(a), strict=True):
        chassis.add_geom(
            name=caster,
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[a.caster_radius, 0.0, 0.0],
            pos=pos,
            mass=CASTER_MASS,
            rgba=(0.6, 0.6, 0.6, 1.0),
            contype=0,
            conaffinity=0,
        )
    _add_wheel_sensors(spec, cfg)
    _add_body_sensors(spec, chassis, cfg, half, box_z)
    _add_cameras(chassis, a)
    for wheel, motor in zip(N.WHEELS, N.MOTORS, strict=True):
        act = spec.add_actuator(name=motor, target=wheel, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        _wheel_servo(act, a)
    return spec


def build_planar_agv_spec(cfg: PhysicsConfig, rgba=(0.9, 0.5, 0.1, 1.0)) -> mujoco.MjSpec:
    """One AGV of the planar model (``PhysicsConfig.agv_model = "planar"``), for fleets at scale.

    The same chassis box (with its lid and front mark), footprint, bumper, rangefinders and
    cameras as the wheeled AGV, with
    the whole vehicle mass (``AGVConfig.mass``) on the chassis, on three joints
    (:data:`~agvsim.physics.names.PLANAR_JOINTS`: slide along world x, slide along world y,
    yaw) at the axle height, so nothing touches the floor. Each joint has a velocity servo
    (:data:`~agvsim.physics.names.PLANAR_SERVOS`) as stiff and as force-limited as the wheel
    motors acting together: gain ``2 kv / r^2`` and force ``2 motor_torque / r`` along x and y,
    ``kv b^2 / 2 r^2`` and ``motor_torque b / r`` about the yaw axis (``r`` wheel radius, ``b``
    track width). :mod:`agvsim.physics.planar` turns the controller's wheel speeds into their
    commands, so the planar AGV drives at the wheeled one's speeds, accelerations and turn rates
    and does not slide sideways. Joint transmissions keep a step linear in the fleet size (a
    site transmission's Jacobian costs one pass over every degree of freedom per actuator).

    Joints are created at the origin with default axes; :func:`place_planar` sets their axes and
    references to an attached AGV's start pose, so that ``qpos`` is the world x, y and heading.
    """
    a: AGVConfig = cfg.agv
    spec = mujoco.MjSpec()
    chassis = spec.worldbody.add_body(name=N.CHASSIS, pos=[0.0, 0.0, a.wheel_radius])
    for joint, axis in zip(N.PLANAR_JOINTS, np.eye(3), strict=True):
        kind = mujoco.mjtJoint.mjJNT_HINGE if joint == N.PLANAR_JOINTS[2] else mujoco.mjtJoint.mjJNT_SLIDE
        chassis.add_joint(name=joint, type=kind, axis=axis)
    # No wheel or caster geoms, not even visual ones: every rangefinder ray tests every geom of
    # the warehouse, so at 200 AGVs four geoms per AGV cost about a third of the rays' time.
    half, box_z = _chassis_geoms(chassis, a, rgba, a.mass)
    r, b = a.wheel_radius, a.track_width
    linear = (2.0 * a.kv / r**2, 2.0 * a.motor_torque / r, 2.0 * a.max_wheel_speed * r)
    turn = (a.kv * b**2 / (2.0 * r**2), a.motor_torque * b / r, 2.0 * a.max_wheel_speed * r / b)
    for servo, joint, (kv, force, speed) in zip(
        N.PLANAR_SERVOS, N.PLANAR_JOINTS, (linear, linear, turn), strict=True
    ):
        act = spec.add_actuator(name=servo, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_velocity(kv=kv)
        act.ctrllimited = act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange, act.forcerange = [-speed, speed], [-force, force]
        # Force and speed histories, as the wheeled AGV's torque and encoder sensors: the driver
        # integrates |force x speed| over every physics step of a tick from them.
        for name, kind in ((N.MOTOR_TORQUE, "ACTUATORFRC"), (N.SERVO_SPEED, "ACTUATORVEL")):
            spec.add_sensor(
                name=name.format(servo), type=getattr(mujoco.mjtSensor, f"mjSENS_{kind}"),
                objtype=mujoco.mjtObj.mjOBJ_ACTUATOR, objname=servo, nsample=cfg.control_decimation,
            )  # fmt: skip
    _add_body_sensors(spec, chassis, cfg, half, box_z)
    _add_cameras(chassis, a)
    return spec


def place_planar(spec: mujoco.MjSpec, prefix: str, x: float, y: float, yaw: float) -> None:
    """Point the joints of the planar AGV attached with ``prefix`` at its start pose.

    The chassis body sits at ``(x, y)`` facing ``yaw`` (its attachment frame). Slide axes
    counter-rotated by ``yaw`` move it along world x and y, and MuJoCo measures slide and hinge
    joints from their reference (``qpos0``): references ``x``, ``y`` and ``yaw`` make ``qpos`` the
    world pose itself, with the start pose as ``qpos0`` (so ``mj_resetData`` puts the AGV back).
    """
    c, s = np.cos(yaw), np.sin(yaw)
    slide_x, slide_y, hinge = (spec.joint(prefix + joint) for joint in N.PLANAR_JOINTS)
    angle = np.degrees(yaw) if spec.compiler.degree else yaw
    # Spring references alike (the joints have no springs): mj_setConst, which the fidelity
    # layer's variation calls, leaves qpos at them, as it leaves a freejoint at its qpos0.
    slide_x.axis, slide_x.ref, slide_x.springref = [c, -s, 0.0], x, x
    slide_y.axis, slide_y.ref, slide_y.springref = [s, c, 0.0], y, y
    hinge.ref = hinge.springref = angle


def _chassis_geoms(chassis, a: AGVConfig, rgba, mass: float) -> tuple[np.ndarray, float]:
    """The chassis collision box of ``mass`` kg, its lid and front mark: ``(half extents, box z)``."""
    box_z = a.ground_clearance + a.chassis_height / 2 - a.wheel_radius
    half = np.array([a.chassis_length / 2, a.chassis_width / 2, a.chassis_height / 2])
    chassis.add_geom(
        name=N.CHASSIS_GEOM,
        type=_BOX,
        size=half,
        pos=[0.0, 0.0, box_z],
        mass=mass,
        rgba=tuple(0.55 * c for c in rgba[:3]) + (1.0,),  # darker sides, the lid shows the colour
        contype=CHASSIS_BIT,
        conaffinity=CHASSIS_BIT | STATIC_BIT,
        condim=3,
        friction=[0.5, 0.005, 0.0001],
    )
    top_z = box_z + half[2]
    lid = [0.92 * half[0], 0.9 * half[1], 0.004]
    _visual_box(chassis, N.CHASSIS_TOP, lid, [0.0, 0.0, top_z + 0.004], rgba)
    _visual_box(
        chassis,
        N.FRONT_MARK,
        [0.12 * half[0], 0.6 * half[1], 0.006],
        [0.72 * half[0], 0.0, top_z + 0.006],
        (0.12, 0.12, 0.14, 1.0),
    )
    return half, box_z


def _caster_positions(a: AGVConfig) -> list[list[float]]:
    """Front and back caster centres in the chassis frame."""
    caster_x = a.chassis_length / 2 - a.caster_radius - 0.03
    return [[sx * caster_x, 0.0, a.caster_radius - a.wheel_radius] for sx in (1.0, -1.0)]


def _wheel_visual(body, wheel: str, a: AGVConfig, pos) -> None:
    body.add_geom(
        name=N.WHEEL_VISUAL.format(wheel),
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[a.wheel_radius, a.wheel_width / 2, 0.0],
        pos=pos,
        quat=_X_TO_Y,
        rgba=(0.08, 0.08, 0.08, 1.0),
        contype=0,
        conaffinity=0,
        group=1,
        mass=0.0,
        density=0.0,
    )


def _wheel_servo(act, a: AGVConfig) -> None:
    """A wheel motor: velocity servo of gain ``kv``, speed and torque limited as the real one."""
    act.set_to_velocity(kv=a.kv)
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.ctrlrange = [-a.max_wheel_speed, a.max_wheel_speed]
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.forcerange = [-a.motor_torque, a.motor_torque]


def add_floor_pairs(spec: mujoco.MjSpec, prefix: str, floor: str, cfg: PhysicsConfig) -> None:
    """Explicit wheel-floor (condim 3) and caster-floor contact pairs of one attached AGV."""
    a = cfg.agv
    for wheel in N.WHEELS:
        spec.add_pair(
            name=prefix + wheel, geomname1=floor, geomname2=prefix + wheel, condim=3,
            friction=[a.wheel_friction, a.wheel_friction, 0.005, 0.0001, 0.0001],
            solref=[a.wheel_timeconst, 1.0], solreffriction=[a.wheel_timeconst, 1.0],
        )  # fmt: skip
    for caster in N.CASTERS:
        mu = a.caster_friction
        spec.add_pair(
            name=prefix + caster, geomname1=floor, geomname2=prefix + caster, condim=3 if mu > 0 else 1,
            friction=[mu, mu, 0.0, 0.0, 0.0],
        )  # fmt: skip


def _visual_box(body, name, half, pos, rgba) -> None:
    body.add_geom(
        name=name,
        type=_BOX,
        size=half,
        pos=pos,
        rgba=rgba,
        contype=0,
        conaffinity=0,
        group=1,
        mass=0.0,
        density=0.0,
    )


def _add_wheel_sensors(spec, cfg: PhysicsConfig) -> None:
    """Wheel encoders (joint position and speed) and motor torques of the wheeled AGV."""
    joint = mujoco.mjtObj.mjOBJ_JOINT
    for wheel in N.WHEELS:
        spec.add_sensor(
            name=N.ENCODER_POS.format(wheel),
            type=mujoco.mjtSensor.mjSENS_JOINTPOS,
            objtype=joint,
            objname=wheel,
        )
        # History-only buffers (nsample = physics steps per control tick, no delay): the driver
        # integrates |torque x wheel speed| over every physics step of a tick from them.
        spec.add_sensor(
            name=N.ENCODER_VEL.format(wheel),
            type=mujoco.mjtSensor.mjSENS_JOINTVEL,
            objtype=joint,
            objname=wheel,
            nsample=cfg.control_decimation,
        )
    _add_torque_sensors(spec, cfg)


def _add_torque_sensors(spec, cfg: PhysicsConfig) -> None:
    for motor in N.MOTORS:
        spec.add_sensor(
            name=N.MOTOR_TORQUE.format(motor),
            type=mujoco.mjtSensor.mjSENS_ACTUATORFRC,
            objtype=mujoco.mjtObj.mjOBJ_ACTUATOR,
            objname=motor,
            nsample=cfg.control_decimation,
        )


def _add_body_sensors(spec, chassis, cfg: PhysicsConfig, half: np.ndarray, box_z: float) -> None:
    """The bumper touch sensor and the four rangefinders on the chassis faces."""
    a = cfg.agv
    site = mujoco.mjtObj.mjOBJ_SITE
    chassis.add_site(
        name=N.BUMPER_SITE,
        type=_BOX,
        size=half + a.bumper_margin,
        pos=[0.0, 0.0, box_z],
        rgba=(1.0, 0.0, 0.0, 0.0),
        group=5,
    )
    spec.add_sensor(name=N.BUMPER, type=mujoco.mjtSensor.mjSENS_TOUCH, objtype=site, objname=N.BUMPER_SITE)
    offset = {
        "front": (half[0], 0.0),
        "back": (-half[0], 0.0),
        "left": (0.0, half[1]),
        "right": (0.0, -half[1]),
    }
    for direction in N.RANGE_DIRECTIONS:
        dx, dy = offset[direction]
        site_name = N.RANGE_SITE.format(direction)
        chassis.add_site(
            name=site_name,
            pos=[dx * 1.01, dy * 1.01, box_z],
            quat=_RANGE_QUATS[direction],
            size=[0.01, 0.0, 0.0],
            rgba=(1.0, 0.2, 0.2, 0.0),
            group=5,
        )
        sensor = spec.add_sensor(
            name=N.RANGEFINDER.format(direction),
            type=mujoco.mjtSensor.mjSENS_RANGEFINDER,
            objtype=site,
            objname=site_name,
            cutoff=a.rangefinder_cutoff,
        )
        sensor.intprm[0] = 1 << int(mujoco.mjtRayDataField.mjRAYDATA_DIST)
        if a.rangefinder_period > cfg.timestep:  # rays are costly: cast them at the sensor's rate
            sensor.nsample = 1
            sensor.interval = [a.rangefinder_period, 0.0]


def _add_cameras(chassis, a: AGVConfig) -> None:
    eye = np.array([-1.6, 0.0, 1.3])
    chassis.add_camera(
        name=N.CAM_FOLLOW,
        pos=eye,
        quat=look_at_quat(eye, [0.6, 0.0, 0.0]),
        mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
        fovy=60.0,
    )
    front = np.array(
        [a.chassis_length / 2 + 0.01, 0.0, a.ground_clearance + a.chassis_height - a.wheel_radius]
    )
    chassis.add_camera(
        name=N.CAM_ONBOARD, pos=front, quat=look_at_quat(front, front + [1.0, 0.0, -0.15]), fovy=75.0
    )
