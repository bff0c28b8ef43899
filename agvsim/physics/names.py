"""Every name in the MuJoCo warehouse model, in one place.

Code reaches model elements through these constants (``model.body(agv_name(0, CHASSIS))``,
``data.bind(spec.sensor(...))``), never through raw ids or string literals, so renaming a part
is a one-line change and a typo is an ``AttributeError`` instead of a silent ``-1``.

An AGV is built once as a stand-alone body tree with the short part names below and attached to
the world with the prefix :data:`AGV_PREFIX` (``"agv3/"``), so its chassis is ``"agv3/chassis"``
and its left wheel motor ``"agv3/left_motor"``. Static warehouse geoms are named by kind and a
running index (``"shelf_col7"``, ``"shelf_vis42"``); :func:`static_kind_of` reads the kind back.
"""

from __future__ import annotations

import re

# ---------------------------------------------------------------- AGV parts (unprefixed)
AGV_PREFIX = "agv{}/"
"""Prefix of every element of AGV ``i``; format with the AGV index."""
CHASSIS = "chassis"
"""The AGV's root body (it carries the freejoint) and its collision box geom's stem."""
CHASSIS_GEOM = "chassis_box"
CHASSIS_TOP = "chassis_top"
"""Visual lid: a differently coloured plate that shows the AGV's colour from above."""
FRONT_MARK = "front_mark"
"""Visual arrow-like plate at the front, so heading is visible in renders."""
FREEJOINT = "root"
LEFT_WHEEL = "left_wheel"
RIGHT_WHEEL = "right_wheel"
WHEELS = (LEFT_WHEEL, RIGHT_WHEEL)
"""Driven wheel bodies, collision geoms and hinge joints share these names."""
WHEEL_VISUAL = "{}_visual"
"""Visual cylinder of a wheel; format with a wheel name."""
LEFT_MOTOR = "left_motor"
RIGHT_MOTOR = "right_motor"
MOTORS = (LEFT_MOTOR, RIGHT_MOTOR)
"""Velocity actuators, in the same order as :data:`WHEELS`."""
FRONT_CASTER = "front_caster"
BACK_CASTER = "back_caster"
CASTERS = (FRONT_CASTER, BACK_CASTER)
BUMPER_SITE = "bumper"
"""Box site just larger than the chassis: the touch sensor's zone."""
BUMPER = "bumper_touch"
"""Touch sensor: summed normal force of the chassis's contacts inside the bumper zone."""
ENCODER_POS = "{}_encoder_pos"
ENCODER_VEL = "{}_encoder_vel"
"""Wheel encoder sensors; format with a wheel name."""
MOTOR_TORQUE = "{}_torque"
"""Motor torque (actuator force) sensor; format with a motor name."""
RANGE_DIRECTIONS = ("front", "back", "left", "right")
"""Rangefinder directions in the chassis frame (they turn with the AGV)."""
RANGE_SITE = "range_{}_site"
RANGEFINDER = "range_{}"
"""Rangefinder site and sensor names; format with one of :data:`RANGE_DIRECTIONS`."""
PLANAR_JOINTS = ("slide_x", "slide_y", "yaw")
"""Joints of a planar AGV (``PhysicsConfig.agv_model = "planar"``) in qpos order: world x, world
y, heading; they replace the wheeled AGV's freejoint and wheel hinges."""
PLANAR_SERVOS = ("drive_x", "drive_y", "drive_yaw")
"""Velocity actuators of a planar AGV, one per joint of :data:`PLANAR_JOINTS`, in that order;
they take the place of :data:`MOTORS`."""
SERVO_SPEED = "{}_speed"
"""Velocity sensor of a planar servo; format with a name of :data:`PLANAR_SERVOS` (its force
sensor is :data:`MOTOR_TORQUE` of the same name)."""
CAM_FOLLOW = "follow"
"""Chase camera fixed to each AGV's chassis, behind and above it."""
CAM_ONBOARD = "onboard"
"""Forward-looking camera on each AGV's front."""

# ---------------------------------------------------------------- world
FLOOR = "floor"
FLOOR_TEXTURE = "floor_grid"
FLOOR_MATERIAL = "floor_mat"
RACK_MESH = "rack"
RACK_MATERIAL = "rack_mat"
CAM_TOP = "top"
"""Orthographic top-down camera framing the whole warehouse."""
CAM_PERSPECTIVE = "perspective"
"""Angled overview camera from the south-west."""
CAM_TRACK = "track"
"""World camera that tracks AGV 0's centre of mass from above."""
LIGHT_SUN = "sun"
LIGHT_SPOT = "spot{}"

# Static geom kinds: ``<kind>_col<i>`` is a merged collision box, ``<kind>_vis<i>`` a visual.
STATIC_KINDS = ("shelf", "pillar", "conveyor", "wall")
"""Kinds of static obstacle geometry, in the order of :data:`agvsim.physics.sim.CONTACT_KINDS`."""
MARK_KINDS = ("aisle", "io", "charger")
"""Kinds of floor markings (visual only)."""
COLLISION = "{}_col{}"
VISUAL = "{}_vis{}"

_STATIC_RE = re.compile(r"^(?P<kind>[a-z]+)_(?P<role>col|vis)\d+$")
_AGV_RE = re.compile(r"^agv(?P<index>\d+)/")


def agv_prefix(index: int) -> str:
    """The name prefix of AGV ``index`` (``"agv0/"``)."""
    return AGV_PREFIX.format(index)


def agv_name(index: int, part: str) -> str:
    """Full model name of ``part`` of AGV ``index``: ``agv_name(2, LEFT_WHEEL) == "agv2/left_wheel"``."""
    return agv_prefix(index) + part


def agv_index_of(name: str) -> int:
    """AGV index encoded in a prefixed element name, or -1 for elements of the world."""
    m = _AGV_RE.match(name or "")
    return int(m.group("index")) if m else -1


def static_kind_of(name: str) -> tuple[str, str] | None:
    """``(kind, "col" | "vis")`` of a static geom name, or ``None`` for anything else."""
    m = _STATIC_RE.match(name or "")
    if m is None or m.group("kind") not in STATIC_KINDS + MARK_KINDS:
        return None
    return m.group("kind"), m.group("role")
