"""Physical parameters of the warehouse model and its AGVs, as frozen dataclasses.

Defaults describe a small Kiva-style differential-drive AGV (60 kg, 0.6 m x 0.5 m) in the paper's
1 m grid, driving at the paper's 1.0 m/s. Every field is checked in ``__post_init__`` and an
invalid value raises :class:`ValueError` naming the field, so a bad command-line flag fails at
parse time rather than as a divergence minutes into a run. Build variants with
:func:`dataclasses.replace`; never mutate a default.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

INTEGRATORS = ("euler", "implicit", "implicitfast", "rk4")


def _check_positive(obj, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not isinstance(value, int | float) or isinstance(value, bool) or not value > 0:
            raise ValueError(f"{type(obj).__name__}.{name} must be a positive number, got {value!r}")


def _check_nonnegative(obj, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not isinstance(value, int | float) or isinstance(value, bool) or not value >= 0:
            raise ValueError(f"{type(obj).__name__}.{name} must be a number >= 0, got {value!r}")


@dataclass(frozen=True)
class AGVConfig:
    """One differential-drive AGV: body, wheels, motors, sensors and motion limits."""

    chassis_length: float = 0.6
    """Chassis extent along the AGV's forward (+x) axis, metres."""
    chassis_width: float = 0.5
    """Chassis extent across the AGV (+y is its left), metres."""
    chassis_height: float = 0.25
    """Chassis box height, metres."""
    ground_clearance: float = 0.04
    """Gap between the floor and the chassis underside (the wheels reach below it)."""
    mass: float = 60.0
    """Total mass in kg, wheels included (the chassis gets ``mass - 2 * wheel_mass``)."""
    wheel_radius: float = 0.08
    """Driven wheel radius, metres."""
    wheel_width: float = 0.04
    """Driven wheel width, metres."""
    track_width: float = 0.42
    """Distance between the two driven wheels' contact patches, metres."""
    wheel_mass: float = 1.5
    """Mass of one driven wheel, kg."""
    wheel_friction: float = 1.0
    """Sliding friction coefficient of the rubber wheels on the floor."""
    wheel_armature: float = 0.05
    """Motor rotor inertia reflected through the gearbox onto each wheel hinge, kg m^2. Besides
    being realistic for a geared hub drive, it keeps the implicit velocity servo consistent with
    the rolling contact: with a bare 1.5 kg wheel the chassis ran ~25% ahead of its wheels while
    accelerating (measured at a 2 ms step)."""
    wheel_timeconst: float = 0.004
    """Time constant of the wheel-floor contact (``solref``), seconds; stiffer than MuJoCo's 0.02
    default so the tyres do not creep, and at least two physics steps."""
    motor_torque: float = 12.0
    """Wheel motor torque limit (actuator force range), N m."""
    kv: float = 20.0
    """Velocity actuator gain: torque = kv * (commanded - actual wheel speed), N m s / rad."""
    max_wheel_speed: float = 20.0
    """Wheel speed command limit (actuator control range), rad/s."""
    caster_radius: float = 0.03
    """Radius of the two passive ball casters (front and back), metres."""
    caster_friction: float = 0.0
    """Caster friction; 0 makes them frictionless (condim 1) point supports, the cheapest contact."""
    max_speed: float = 1.0
    """Top driving speed, m/s (the paper's AGV speed)."""
    max_accel: float = 1.0
    """Linear acceleration and braking limit of the velocity profile, m/s^2."""
    max_yaw_rate: float = 1.5
    """Turn-in-place yaw rate limit, rad/s."""
    max_yaw_accel: float = 3.0
    """Yaw acceleration limit of the turn profile, rad/s^2."""
    rangefinder_cutoff: float = 5.0
    """Rangefinder readings are clipped to this distance, metres (-1 still means no hit)."""
    rangefinder_period: float = 0.1
    """Seconds between rangefinder updates (10 Hz, like a ToF/ultrasonic ranger). A ray tests
    every geom of the warehouse, so casting 4 per AGV every 2 ms step would cost more than the
    rest of the physics; 0 casts every step."""
    bumper_margin: float = 0.01
    """How far the bumper (touch sensor zone) reaches beyond the chassis on every side, metres."""

    def __post_init__(self) -> None:
        _check_positive(
            self,
            "chassis_length",
            "chassis_width",
            "chassis_height",
            "mass",
            "wheel_radius",
            "wheel_width",
            "track_width",
            "wheel_mass",
            "wheel_friction",
            "wheel_armature",
            "wheel_timeconst",
            "motor_torque",
            "kv",
            "max_wheel_speed",
            "caster_radius",
            "max_speed",
            "max_accel",
            "max_yaw_rate",
            "max_yaw_accel",
            "rangefinder_cutoff",
        )
        _check_nonnegative(self, "ground_clearance", "caster_friction", "bumper_margin", "rangefinder_period")
        if self.mass <= 2 * self.wheel_mass:
            raise ValueError(f"AGVConfig.mass ({self.mass}) must exceed twice wheel_mass ({self.wheel_mass})")
        if self.track_width + self.wheel_width > self.chassis_width:
            raise ValueError(
                f"AGVConfig.track_width ({self.track_width}) plus wheel_width must fit under the chassis"
                f" (chassis_width {self.chassis_width})"
            )
        if self.wheel_radius <= self.ground_clearance:
            raise ValueError(
                f"AGVConfig.wheel_radius ({self.wheel_radius}) must exceed ground_clearance"
                f" ({self.ground_clearance}) or the chassis sits on the floor"
            )
        if 2 * self.caster_radius > self.wheel_radius + self.ground_clearance:
            raise ValueError(f"AGVConfig.caster_radius ({self.caster_radius}) is too large for the chassis")
        if self.max_speed / self.wheel_radius > self.max_wheel_speed:
            raise ValueError(
                f"AGVConfig.max_wheel_speed ({self.max_wheel_speed} rad/s) cannot reach max_speed"
                f" ({self.max_speed} m/s) with wheel_radius {self.wheel_radius}"
            )

    @property
    def footprint_radius(self) -> float:
        """Radius of the circle that holds the chassis in any orientation (for clearances)."""
        return 0.5 * (self.chassis_length**2 + self.chassis_width**2) ** 0.5

    @property
    def chassis_mass(self) -> float:
        return self.mass - 2 * self.wheel_mass


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and tolerances of the grid-action controller (turn in place, then drive one cell)."""

    pos_tol: float = 0.02
    """An AGV has settled when its centre is this close to the target cell centre, metres."""
    yaw_tol_deg: float = 2.0
    """... and its heading this close to the target heading, degrees ..."""
    settle_speed: float = 0.05
    """... and it moves slower than this, m/s ..."""
    settle_yaw_rate: float = 0.1
    """... and turns slower than this, rad/s."""
    turn_done_deg: float = 1.0
    """The turn-in-place phase hands over to driving below this heading error, degrees."""
    k_turn: float = 5.0
    """Turn phase: yaw-rate command per radian of heading error, 1/s (the final approach)."""
    brake_fraction: float = 0.9
    """The braking curve ``v = sqrt(2 b d)`` plans with ``b = brake_fraction * max_accel``: the
    margin lets the speed ramp (limited to ``max_accel``) follow the curve despite tracking lag."""
    k_dist: float = 6.0
    """Drive phase: speed command per metre to go, 1/s (the final approach)."""
    k_heading: float = 6.0
    """Drive phase: yaw-rate command per radian of heading error, 1/s."""
    k_cross: float = 3.0
    """Drive phase: cross-track correction at top speed, radians of heading per metre off the path
    (through ``atan``; it scales with the signed speed)."""
    timeout_s: float = 8.0
    """Default macro-step timeout, seconds (a 180 degree turn plus a cell takes about 4.7 s)."""

    def __post_init__(self) -> None:
        _check_positive(
            self,
            "pos_tol",
            "yaw_tol_deg",
            "settle_speed",
            "settle_yaw_rate",
            "turn_done_deg",
            "k_turn",
            "brake_fraction",
            "k_dist",
            "k_heading",
            "timeout_s",
        )
        _check_nonnegative(self, "k_cross")
        if self.brake_fraction > 1:
            raise ValueError(f"ControllerConfig.brake_fraction must be in (0, 1], got {self.brake_fraction}")
        if self.turn_done_deg > self.yaw_tol_deg:
            raise ValueError(
                f"ControllerConfig.turn_done_deg ({self.turn_done_deg}) must not exceed yaw_tol_deg"
                f" ({self.yaw_tol_deg})"
            )


@dataclass(frozen=True)
class PhysicsConfig:
    """The MuJoCo warehouse: simulation options, static geometry, rendering and the AGVs."""

    timestep: float = 0.002
    """Physics step, seconds."""
    integrator: str = "implicitfast"
    """MuJoCo integrator; velocity-actuated light wheels diverge with ``euler`` (see DESIGN.md)."""
    control_decimation: int = 10
    """Physics steps per controller update: 10 x 2 ms is a 50 Hz outer loop, a common rate for
    AGV motion control (MuJoCo's velocity actuators are the 500 Hz inner wheel loop). At 100 Hz
    the Python control layer costs about 30% on top of the physics with 10 AGVs, at 50 Hz about
    15%. Contacts are sampled at this rate."""
    cone: str = "elliptic"
    """Friction cone, ``elliptic`` (3 constraint rows per wheel contact) or ``pyramidal`` (4)."""
    solver: str = "newton"
    """Constraint solver: ``newton`` (MuJoCo's default; one iteration per step here) or ``cg``
    (cheaper per iteration, but it needs ~8 iterations while AGVs drive: measured 20% slower on
    the paper warehouse with 10 AGVs)."""
    solver_iterations: int = 20
    """Constraint solver iteration cap (contacts here are few and well conditioned)."""
    islands: bool = False
    """Solve each constraint island on its own. With one small island per AGV the bookkeeping
    costs more than it saves (measured), so it is off."""
    cell_size: float = 1.0
    """Edge of one grid cell, metres."""
    shelf_levels: int = 4
    """Boards in a rack, floor board included."""
    rack_height: float = 2.0
    """Height of a rack's uprights, metres."""
    rack_inset: float = 0.05
    """Gap between a rack (and its collision box) and the cell border on each side, metres."""
    boxes_per_level: int = 2
    """Stored cartons drawn on each rack board above the floor board."""
    pillar_size: float = 0.6
    """Edge of a square building pillar, metres."""
    pillar_height: float = 4.0
    """Pillar height, metres."""
    conveyor_height: float = 0.7
    """Height of a conveyor's belt surface, metres."""
    wall_height: float = 1.2
    """Height of the perimeter wall and of wall cells, metres."""
    wall_thickness: float = 0.2
    """Thickness of the perimeter wall outside the grid, metres."""
    decor: bool = True
    """Build the visual-only world geoms (rack meshes, floor markings, conveyor belts). Headless
    training can drop them: physics is identical (they never collide; rangefinders see the
    collision boxes at the same faces) and a step is about 8% cheaper on the paper warehouse."""
    perimeter_wall: bool = True
    """Close the warehouse with a wall just outside the grid."""
    shadows: bool = False
    """Let lights cast shadows (costly on software renderers)."""
    render_width: int = 640
    """Default offscreen frame width, pixels (a multiple of 16 for video encoders)."""
    render_height: int = 480
    """Default offscreen frame height, pixels (a multiple of 16 for video encoders)."""
    agv: AGVConfig = field(default_factory=AGVConfig)
    """Parameters shared by every AGV."""
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    """Grid-action controller gains and tolerances."""

    def __post_init__(self) -> None:
        _check_positive(
            self,
            "timestep",
            "cell_size",
            "rack_height",
            "pillar_size",
            "pillar_height",
            "conveyor_height",
            "wall_height",
            "wall_thickness",
        )
        _check_nonnegative(self, "rack_inset")
        for name in (
            "control_decimation",
            "solver_iterations",
            "shelf_levels",
            "render_width",
            "render_height",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"PhysicsConfig.{name} must be an integer >= 1, got {value!r}")
        if not isinstance(self.boxes_per_level, int) or self.boxes_per_level < 0:
            raise ValueError(
                f"PhysicsConfig.boxes_per_level must be an integer >= 0, got {self.boxes_per_level!r}"
            )
        if self.solver not in ("cg", "newton"):
            raise ValueError(f"PhysicsConfig.solver must be 'cg' or 'newton', got {self.solver!r}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise ValueError(f"PhysicsConfig.cone must be 'elliptic' or 'pyramidal', got {self.cone!r}")
        if self.integrator not in INTEGRATORS:
            raise ValueError(
                f"PhysicsConfig.integrator must be one of {INTEGRATORS}, got {self.integrator!r}"
            )
        if 2 * self.rack_inset >= self.cell_size:
            raise ValueError(f"PhysicsConfig.rack_inset ({self.rack_inset}) leaves no rack in the cell")
        if self.pillar_size > self.cell_size:
            raise ValueError(f"PhysicsConfig.pillar_size ({self.pillar_size}) exceeds cell_size")
        if not isinstance(self.agv, AGVConfig):
            raise ValueError(f"PhysicsConfig.agv must be an AGVConfig, got {type(self.agv).__name__}")
        if not isinstance(self.controller, ControllerConfig):
            raise ValueError(
                f"PhysicsConfig.controller must be a ControllerConfig, got {type(self.controller).__name__}"
            )
        if self.agv.wheel_timeconst < 2 * self.timestep:
            raise ValueError(
                f"PhysicsConfig.agv.wheel_timeconst ({self.agv.wheel_timeconst}) must be at least two"
                f" timesteps ({2 * self.timestep})"
            )
        if self.agv.footprint_radius * 2 >= self.cell_size:
            raise ValueError(
                f"PhysicsConfig.agv: the chassis diagonal ({2 * self.agv.footprint_radius:.3f} m) must fit"
                f" in a cell (cell_size {self.cell_size}) so an AGV can turn in place"
            )

    @property
    def control_dt(self) -> float:
        """Seconds between controller updates."""
        return self.timestep * self.control_decimation


def config_dict(cfg) -> dict:
    """Plain nested dict of a config (for checkpoints and logs)."""
    return asdict(cfg)
