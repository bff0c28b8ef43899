"""Physical parameters of the warehouse model and its AGVs, as frozen dataclasses.

Defaults describe a small Kiva-style differential-drive AGV (60 kg, 0.6 m x 0.5 m) in the paper's
1 m grid, driving at the paper's 1.0 m/s. Every field is checked in ``__post_init__`` against its
type and the rule declared next to it (:func:`~agvsim.typed.setting`), and an invalid value raises
:class:`~agvsim.typed.ConfigError` naming the field, so a bad command-line flag fails at parse time
rather than as a divergence minutes into a run. Build variants with
:func:`dataclasses.replace`; never mutate a default.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Literal, get_args

from ..typed import check, field_error, setting

Integrator = Literal["euler", "implicit", "implicitfast", "rk4"]
INTEGRATORS = get_args(Integrator)
AGVModel = Literal["wheeled", "planar"]
AGV_MODELS = get_args(AGVModel)
"""The AGV models :class:`PhysicsConfig` can build (``agv_model``)."""


@dataclass(frozen=True)
class AGVConfig:
    """One differential-drive AGV: body, wheels, motors, sensors and motion limits."""

    chassis_length: float = setting(0.6, gt=0)
    """Chassis extent along the AGV's forward (+x) axis, metres."""
    chassis_width: float = setting(0.5, gt=0)
    """Chassis extent across the AGV (+y is its left), metres."""
    chassis_height: float = setting(0.25, gt=0)
    """Chassis box height, metres."""
    ground_clearance: float = setting(0.04, ge=0)
    """Gap between the floor and the chassis underside (the wheels reach below it)."""
    mass: float = setting(60.0, gt=0)
    """Total mass in kg, wheels included (the chassis gets ``mass - 2 * wheel_mass``)."""
    wheel_radius: float = setting(0.08, gt=0)
    """Driven wheel radius, metres."""
    wheel_width: float = setting(0.04, gt=0)
    """Driven wheel width, metres."""
    track_width: float = setting(0.42, gt=0)
    """Distance between the two driven wheels' contact patches, metres."""
    wheel_mass: float = setting(1.5, gt=0)
    """Mass of one driven wheel, kg."""
    wheel_friction: float = setting(1.0, gt=0)
    """Sliding friction coefficient of the rubber wheels on the floor."""
    wheel_armature: float = setting(0.05, gt=0)
    """Motor rotor inertia reflected through the gearbox onto each wheel hinge, kg m^2. Besides
    being realistic for a geared hub drive, it keeps the implicit velocity servo consistent with
    the rolling contact: with a bare 1.5 kg wheel the chassis ran ~25% ahead of its wheels while
    accelerating (measured at a 2 ms step)."""
    wheel_timeconst: float = setting(0.004, gt=0)
    """Time constant of the wheel-floor contact (``solref``), seconds; stiffer than MuJoCo's 0.02
    default so the tyres do not creep, and at least two physics steps."""
    motor_torque: float = setting(12.0, gt=0)
    """Wheel motor torque limit (actuator force range), N m."""
    kv: float = setting(20.0, gt=0)
    """Velocity actuator gain: torque = kv * (commanded - actual wheel speed), N m s / rad."""
    max_wheel_speed: float = setting(20.0, gt=0)
    """Wheel speed command limit (actuator control range), rad/s."""
    caster_radius: float = setting(0.03, gt=0)
    """Radius of the two passive ball casters (front and back), metres."""
    caster_friction: float = setting(0.0, ge=0)
    """Caster friction; 0 makes them frictionless (condim 1) point supports, the cheapest contact."""
    max_speed: float = setting(1.0, gt=0)
    """Top driving speed, m/s (the paper's AGV speed)."""
    max_accel: float = setting(1.0, gt=0)
    """Linear acceleration and braking limit of the velocity profile, m/s^2."""
    max_yaw_rate: float = setting(1.5, gt=0)
    """Turn-in-place yaw rate limit, rad/s."""
    max_yaw_accel: float = setting(3.0, gt=0)
    """Yaw acceleration limit of the turn profile, rad/s^2."""
    rangefinder_cutoff: float = setting(5.0, gt=0)
    """Rangefinder readings are clipped to this distance, metres (-1 still means no hit)."""
    rangefinder_period: float = setting(0.1, ge=0)
    """Seconds between rangefinder updates (10 Hz, like a ToF/ultrasonic ranger). A ray tests
    every geom of the warehouse, so casting 4 per AGV every 2 ms step would cost more than the
    rest of the physics; 0 casts every step."""
    bumper_margin: float = setting(0.01, ge=0)
    """How far the bumper (touch sensor zone) reaches beyond the chassis on every side, metres."""

    def __post_init__(self) -> None:
        check(self)
        if self.mass <= 2 * self.wheel_mass:
            raise field_error("mass", self.mass, f"more than twice wheel_mass ({self.wheel_mass})")
        if self.track_width + self.wheel_width > self.chassis_width:
            raise field_error(
                "track_width",
                self.track_width,
                f"a value that, plus wheel_width ({self.wheel_width}), fits under the chassis"
                f" (chassis_width {self.chassis_width})",
            )
        if self.wheel_radius <= self.ground_clearance:
            raise field_error(
                "wheel_radius",
                self.wheel_radius,
                f"more than ground_clearance ({self.ground_clearance}), or the chassis sits on the floor",
            )
        if 2 * self.caster_radius > self.wheel_radius + self.ground_clearance:
            raise field_error(
                "caster_radius",
                self.caster_radius,
                f"at most (wheel_radius + ground_clearance) / 2"
                f" ({(self.wheel_radius + self.ground_clearance) / 2:g})"
                " to fit under the chassis",
            )
        if self.max_speed / self.wheel_radius > self.max_wheel_speed:
            raise field_error(
                "max_wheel_speed",
                self.max_wheel_speed,
                f"at least max_speed / wheel_radius ({self.max_speed / self.wheel_radius:g} rad/s)",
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

    pos_tol: float = setting(0.02, gt=0)
    """An AGV has settled when its centre is this close to the target cell centre, metres."""
    yaw_tol_deg: float = setting(2.0, gt=0)
    """... and its heading this close to the target heading, degrees ..."""
    settle_speed: float = setting(0.05, gt=0)
    """... and it moves slower than this, m/s ..."""
    settle_yaw_rate: float = setting(0.1, gt=0)
    """... and turns slower than this, rad/s."""
    turn_done_deg: float = setting(1.0, gt=0)
    """The turn-in-place phase hands over to driving below this heading error, degrees."""
    k_turn: float = setting(5.0, gt=0)
    """Turn phase: yaw-rate command per radian of heading error, 1/s (the final approach)."""
    brake_fraction: float = setting(0.9, gt=0, le=1)
    """The braking curve ``v = sqrt(2 b d)`` plans with ``b = brake_fraction * max_accel``: the
    margin lets the speed ramp (limited to ``max_accel``) follow the curve despite tracking lag."""
    k_dist: float = setting(6.0, gt=0)
    """Drive phase: speed command per metre to go, 1/s (the final approach)."""
    k_heading: float = setting(6.0, gt=0)
    """Drive phase: yaw-rate command per radian of heading error, 1/s."""
    k_cross: float = setting(3.0, ge=0)
    """Drive phase: cross-track correction at top speed, radians of heading per metre off the path
    (through ``atan``; it scales with the signed speed)."""
    timeout_s: float = setting(8.0, gt=0)
    """Default macro-step timeout, seconds (a 180 degree turn plus a cell takes about 4.7 s)."""

    def __post_init__(self) -> None:
        check(self)
        if self.turn_done_deg > self.yaw_tol_deg:
            raise field_error(
                "turn_done_deg", self.turn_done_deg, f"at most yaw_tol_deg ({self.yaw_tol_deg})"
            )


@dataclass(frozen=True)
class FidelityConfig:
    """Noise and per-AGV variation on top of the ideal model (the fidelity ladder's upper rungs).

    Everything is off by default (zeros), and with everything off the physics is bit for bit what
    it was without this config. Every draw comes from generators seeded by ``seed`` and the
    episode (:mod:`agvsim.physics.fidelity`), so a noisy episode replays identically. Presets of
    the ladder's rungs are :data:`agvsim.physics.fidelity.RUNGS`.
    """

    seed: int = setting(0, ge=0)
    """Mixed into every noise generator with the episode's seed: another value, other noise."""
    range_std: float = setting(0.0, ge=0)
    """Gaussian noise on every rangefinder reading that hits something, metres (clipped to
    ``[0, rangefinder_cutoff]``)."""
    range_dropout: float = setting(0.0, ge=0, le=1)
    """Probability that a reading is lost (reads -1, "nothing seen", as a missed echo does)."""
    pose_std: float = setting(0.0, ge=0)
    """Standard deviation of the position error of the pose each AGV believes, metres, per axis.
    The believed pose drives the controller and gives the cell an AGV reports (its observation).
    The error is drawn anew each time the AGV's centre enters another cell and held until the
    next, as a floor-code or reflector fix corrects a real AGV's estimate: a differential drive
    cannot follow an estimate that jitters sideways every tick (it re-aims, never settles)."""
    heading_std_deg: float = setting(0.0, ge=0, le=45)
    """Standard deviation of the believed heading's error, degrees (drawn with the position's)."""
    wheel_std: float = setting(0.0, ge=0, lt=1)
    """Relative Gaussian noise on every wheel speed command (0.05: 5% of the command), drawn
    per wheel and control tick."""
    latency_ticks: int = setting(0, ge=0, le=100)
    """Control ticks between the controller computing a wheel command and the motor getting it
    (a ring buffer; the motors hold zero speed for the first ticks of an episode)."""
    mass_spread: float = setting(0.0, ge=0, lt=1)
    """Each AGV's chassis mass is scaled by a factor drawn uniformly from ``[1 - s, 1 + s]``."""
    payload_max: float = setting(0.0, ge=0)
    """Each AGV carries a payload drawn uniformly from ``[0, payload_max]`` kg on its chassis."""
    friction_spread: float = setting(0.0, ge=0, lt=1)
    """Each AGV's wheel-floor friction is scaled by a factor from ``[1 - s, 1 + s]``."""
    motor_spread: float = setting(0.0, ge=0, lt=1)
    """Each AGV's motor torque limit is scaled by a factor from ``[1 - s, 1 + s]``."""

    def __post_init__(self) -> None:
        check(self)

    @property
    def sensing(self) -> bool:
        """Rangefinder noise or dropout is on."""
        return self.range_std > 0 or self.range_dropout > 0

    @property
    def pose(self) -> bool:
        """The believed pose differs from the true one."""
        return self.pose_std > 0 or self.heading_std_deg > 0

    @property
    def actuation(self) -> bool:
        """Wheel command noise or latency is on."""
        return self.wheel_std > 0 or self.latency_ticks > 0

    @property
    def variation(self) -> bool:
        """AGVs differ from each other (mass, payload, friction, motors)."""
        return max(self.mass_spread, self.payload_max, self.friction_spread, self.motor_spread) > 0


@dataclass(frozen=True)
class PhysicsConfig:
    """The MuJoCo warehouse: simulation options, static geometry, rendering and the AGVs."""

    timestep: float = setting(0.002, gt=0)
    """Physics step, seconds."""
    integrator: Integrator = "implicitfast"
    """MuJoCo integrator; velocity-actuated light wheels diverge with ``euler``."""
    control_decimation: int = setting(10, ge=1)
    """Physics steps per controller update: 10 x 2 ms is a 50 Hz outer loop, a common rate for
    AGV motion control (MuJoCo's velocity actuators are the 500 Hz inner wheel loop). At 100 Hz
    the Python control layer costs about 30% on top of the physics with 10 AGVs, at 50 Hz about
    15%. Contacts are sampled at this rate."""
    cone: Literal["elliptic", "pyramidal"] = "elliptic"
    """Friction cone, ``elliptic`` (3 constraint rows per wheel contact) or ``pyramidal`` (4)."""
    solver: Literal["newton", "cg"] = "newton"
    """Constraint solver: ``newton`` (MuJoCo's default; one iteration per step here) or ``cg``
    (cheaper per iteration, but it needs ~8 iterations while AGVs drive: measured 20% slower on
    the paper warehouse with 10 AGVs)."""
    solver_iterations: int = setting(20, ge=1)
    """Constraint solver iteration cap (contacts here are few and well conditioned)."""
    islands: bool = False
    """Solve each constraint island on its own. With one small island per AGV the bookkeeping
    costs more than it saves (measured), so it is off."""
    cell_size: float = setting(1.0, gt=0)
    """Edge of one grid cell, metres."""
    shelf_levels: int = setting(4, ge=1)
    """Boards in a rack, floor board included."""
    rack_height: float = setting(2.0, gt=0)
    """Height of a rack's uprights, metres."""
    rack_inset: float = setting(0.05, ge=0)
    """Gap between a rack (and its collision box) and the cell border on each side, metres."""
    boxes_per_level: int = setting(2, ge=0)
    """Stored cartons drawn on each rack board above the floor board."""
    pillar_size: float = setting(0.6, gt=0)
    """Edge of a square building pillar, metres."""
    pillar_height: float = setting(4.0, gt=0)
    """Pillar height, metres."""
    conveyor_height: float = setting(0.7, gt=0)
    """Height of a conveyor's belt surface, metres."""
    wall_height: float = setting(1.2, gt=0)
    """Height of the perimeter wall and of wall cells, metres."""
    wall_thickness: float = setting(0.2, gt=0)
    """Thickness of the perimeter wall outside the grid, metres."""
    decor: bool = True
    """Build the visual-only world geoms (rack meshes, floor markings, conveyor belts). Headless
    training can drop them: physics is identical (they never collide; rangefinders see the
    collision boxes at the same faces) and a step is about 8% cheaper on the paper warehouse."""
    perimeter_wall: bool = True
    """Close the warehouse with a wall just outside the grid."""
    shadows: bool = False
    """Let lights cast shadows (costly on software renderers)."""
    render_width: int = setting(640, ge=1)
    """Default offscreen frame width, pixels (a multiple of 16 for video encoders)."""
    render_height: int = setting(480, ge=1)
    """Default offscreen frame height, pixels (a multiple of 16 for video encoders)."""
    agv_model: AGVModel = "wheeled"
    """How each AGV is simulated. ``wheeled`` (the reference): a freejoint chassis on two driven
    wheel hinges and two casters that touch the floor. ``planar``: the same chassis, footprint,
    mass and sensors on three joints (slide x, slide y, yaw) with no floor contact, driven by
    two velocity servos that act on the chassis as the wheels' motors would (the same wheel
    speed commands, gains and torque limits) and a sideways servo for the tyres' grip: 3 degrees
    of freedom and no contacts per AGV instead of 8 and 4, for fleets too large for the wheels."""
    agv: AGVConfig = field(default_factory=AGVConfig)
    """Parameters shared by every AGV."""
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    """Grid-action controller gains and tolerances."""
    fidelity: FidelityConfig = field(default_factory=FidelityConfig)
    """Sensor and actuator noise, latency and per-AGV variation (all off by default)."""

    def __post_init__(self) -> None:
        check(self)
        if 2 * self.rack_inset >= self.cell_size:
            raise field_error(
                "rack_inset", self.rack_inset, f"less than half cell_size ({self.cell_size}), or no rack fits"
            )
        if self.pillar_size > self.cell_size:
            raise field_error("pillar_size", self.pillar_size, f"at most cell_size ({self.cell_size})")
        if self.agv_model == "wheeled" and self.agv.wheel_timeconst < 2 * self.timestep:
            raise field_error(
                "agv.wheel_timeconst",
                self.agv.wheel_timeconst,
                f"at least two timesteps ({2 * self.timestep:g})",
            )
        if self.agv.footprint_radius * 2 >= self.cell_size:
            raise field_error(
                "cell_size",
                self.cell_size,
                f"more than the chassis diagonal ({2 * self.agv.footprint_radius:.3f} m),"
                " so an AGV can turn in place",
            )

    @property
    def control_dt(self) -> float:
        """Seconds between controller updates."""
        return self.timestep * self.control_decimation


def config_dict(cfg) -> dict:
    """Plain nested dict of a config (for checkpoints and logs)."""
    return asdict(cfg)


PLANAR_TIMESTEP = 0.01
"""Physics step of :func:`model_config`'s planar model, seconds: with no wheel-floor contact to
resolve (the wheeled model's 4 ms tyre time constant needs 2 ms steps), the planar AGV's
velocity servos and chassis contacts are stable at 10 ms, and its moves take the wheeled
model's times to the control tick (``tests/physics/test_planar.py``)."""


def model_config(agv_model: str, base: PhysicsConfig | None = None) -> PhysicsConfig:
    """The physics config that simulates ``agv_model`` (one of :data:`AGV_MODELS`) as intended.

    ``wheeled``: ``base`` (default :class:`PhysicsConfig()`) as it is. ``planar``: ``base`` with
    the planar model on a :data:`PLANAR_TIMESTEP` step, the control decimation adjusted so that
    the controller still runs every ``base.control_dt`` seconds (50 Hz by default).
    """
    from dataclasses import replace

    base = base or PhysicsConfig()
    if agv_model not in AGV_MODELS:
        raise field_error("agv_model", agv_model, "one of " + ", ".join(AGV_MODELS))
    if agv_model == "wheeled":
        return replace(base, agv_model="wheeled")
    decimation = max(1, round(base.control_dt / PLANAR_TIMESTEP))
    return replace(
        base, agv_model="planar", timestep=base.control_dt / decimation, control_decimation=decimation
    )
