"""What a scenario's world is, from the spec files alone: its options, and the facts every participant needs without a physics model.

:class:`WorldOptions` (payload, shelf, bar, wind and gusts) belongs to the world; :class:`AutopilotOptions`
(which autopilot flies, the mount-wrench feedforward) to what flies the vehicle. :func:`world_facts`
computes the tool length and mass, the carried mass, gravity in the arm plane and the loop periods from
the vehicle's and the arm's specs, so a launcher or a companion-side node never compiles a MuJoCo model;
tests/test_facts.py checks them against the compiled model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from aerial_tapearm.arm.spec import ArmSpec
from aerial_tapearm.arm.tape import pair_linear_density_kg_m
from aerial_tapearm.vehicle.spec import VehicleSpec

AUTOPILOTS = ("builtin", "px4", "ardupilot")  # what can fly a quadrotor: the project's controller, or a SITL build through MAVLink
CONTROL_DT_S = 0.01  # the arm driver's and the mission's tick (the seam's period), s


@dataclass(frozen=True)
class WorldOptions:
    """The scenario's world and disturbances.

    Attributes:
        payload_kg: Mass of the object to grasp (0: no object), kg.
        payload_position_m: Where the object stands on the ground (world x, y), m.
        shelf: Place a shelf with a crevice (the paper's motivation) around the object.
        shelf_height_m: Height of the shelf's top, m.
        wind_m_s: Constant wind in the world frame, m/s.
        gust_intensity_m_s: RMS of the Dryden gusts, m/s (0: none).
        arm_drag: The air's drag acts on the tape, the gripper and the payload too (:mod:`aerial_tapearm.sim.air`);
            False leaves it on the vehicle's body only.
        bar: Place a fixed horizontal roller bar, along the world's y on two posts, to press the tape against
            (:func:`aerial_tapearm.sim.props.bar_mjcf`).
        bar_position_m: The bar's centre, world (x, y, z), m.
        bar_radius_m: Its radius, m.
    """

    payload_kg: float = 0.0
    payload_position_m: tuple[float, float] = (0.0, 0.0)
    shelf: bool = False
    shelf_height_m: float = 0.5
    wind_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_intensity_m_s: float = 0.0
    arm_drag: bool = True
    bar: bool = False
    bar_position_m: tuple[float, float, float] = (1.0, 0.0, 1.0)
    bar_radius_m: float = 0.015


GPS_RECEIVERS = ("standard", "rtk")  # a SITL autopilot's GPS receiver (aerial_tapearm.sim.sensors.gps_receiver_noise)


@dataclass(frozen=True)
class AutopilotOptions:
    """What flies the vehicle (the scenario's ``[autopilot]`` table).

    Attributes:
        kind: One of :data:`AUTOPILOTS`.
        feedforward: Feed the arm's measured mount wrench to the attitude controller (built-in autopilot).
        gps: The GPS receiver a SITL autopilot's estimate is made from: ``standard`` or ``rtk``
            (:func:`aerial_tapearm.sim.sensors.gps_receiver_noise`); the built-in autopilot flies on the
            vehicle's own sensors and ignores it.
    """

    kind: str = "builtin"
    feedforward: bool = True
    gps: str = "standard"


def tool_length_m(spec: ArmSpec) -> float:
    """Distance from the arm's ``tip_mount`` to the gripper's grasp point (the pads' centre) along the distal axis, m."""
    g = spec.gripper
    return g.palm_height_m + g.finger_length_m - g.pad_height_m / 2.0


def total_arm_mass_kg(spec: ArmSpec) -> float:
    """Mass of the whole arm with both tapes, kg (base, node, tip mount and all the tape)."""
    return spec.mass.base_kg + spec.mass.node_kg + spec.mass.tip_mount_kg + pair_linear_density_kg_m(spec.tape) * spec.geometry.tape_length_m


@dataclass(frozen=True)
class WorldFacts:
    """The numbers of a world that the arm driver, the mission and the autopilot start from.

    Attributes:
        flying: The vehicle flies (False: a test stand).
        tool_length_m: Tip mount to grasp point (0 without a gripper: the tip is the tool point), m.
        tool_mass_kg: The gripper's mass (0 without one), kg.
        payload_kg: The object to grasp, kg.
        carried_mass_kg: What the vehicle carries for sure: the arm with its tapes and the gripper, kg.
        gravity_arm_m_s2: Gravity in the arm plane as mounted, (x, y), m/s^2.
        mount_position_body_m: The arm mount in the body frame (FLU), m (None on a test stand).
        control_dt_s: The control tick, s.
        rate_period_s: The built-in autopilot's rate-loop period (the physics blocks), s.
        physics_dt_s: The physics step, s.
    """

    flying: bool
    tool_length_m: float
    tool_mass_kg: float
    payload_kg: float
    carried_mass_kg: float
    gravity_arm_m_s2: tuple[float, float]
    mount_position_body_m: tuple[float, float, float] | None
    control_dt_s: float
    rate_period_s: float
    physics_dt_s: float

    def driver_config(self, **overrides: Any) -> Any:
        """The arm driver's configuration for this world (``DriverConfig``: tool length and mass, payload, gravity
        in the arm plane); ``overrides`` replace fields (e.g. ``command_timeout_s``)."""
        from dataclasses import replace

        from aerial_tapearm.arm.driver import DriverConfig

        cfg = DriverConfig(tool_length_m=self.tool_length_m, tool_mass_kg=self.tool_mass_kg, payload_kg=self.payload_kg,
                           gravity_arm_m_s2=self.gravity_arm_m_s2)
        return replace(cfg, **overrides) if overrides else cfg


def world_facts(vehicle: VehicleSpec, world: WorldOptions | None = None, control_dt_s: float = CONTROL_DT_S) -> WorldFacts:
    """The facts of a vehicle's world, from its spec, its arm's and the world options alone.

    Args:
        vehicle: The vehicle (a quadrotor flies with the gripper; a test stand's arm has none).
        world: The world options (the payload).
        control_dt_s: The control tick, s.
    """
    world = world or WorldOptions()
    arm = vehicle.arm
    g = vehicle.physics.gravity_m_s2
    flying = vehicle.kind == "quadrotor"
    dt = vehicle.physics.timestep_s
    if flying:
        body = vehicle.body
        mount = tuple(float(v) for v in body.mount.position_body_m())  # type: ignore[attr-defined]
        rate = dt * body.loop_divisors()["rate"]  # type: ignore[attr-defined]
        # hanging straight down from a level vehicle: gravity runs along the arm (+y of the arm plane)
        gravity = (0.0, g)
        tool, tool_mass = tool_length_m(arm), arm.gripper.mass_kg
    else:
        mount = None
        rate = 0.002 if dt <= 0.002 else dt
        pitch = vehicle.mount.arm_pitch_rad
        gravity = (-g * math.sin(pitch), g * math.cos(pitch))
        tool, tool_mass = 0.0, 0.0
    return WorldFacts(
        flying=flying, tool_length_m=tool, tool_mass_kg=tool_mass, payload_kg=world.payload_kg,
        carried_mass_kg=total_arm_mass_kg(arm) + tool_mass, gravity_arm_m_s2=(float(gravity[0]), float(gravity[1])),
        mount_position_body_m=mount, control_dt_s=float(control_dt_s), rate_period_s=float(rate), physics_dt_s=float(dt),
    )
