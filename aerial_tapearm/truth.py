"""What a simulator knows and a real vehicle would not: the ground truth a scenario's steps and checks use.

The co-simulation fills :class:`GroundTruth` in process; the simulator node publishes it on
``sim/ground_truth`` (``tapearm_msgs/SimGroundTruth``), so a scenario run over the bus sees the same
numbers. Plain floats and tuples, no MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

NAN3 = (math.nan, math.nan, math.nan)


@dataclass(frozen=True)
class GroundTruth:
    """The world at one instant.

    Attributes:
        vehicle_on_ground: The vehicle stands on its legs, nearly still (always True on a test stand).
        has_payload: The world has a payload.
        payload_position_world_m: The payload's centre, world, m (NaN without a payload).
        payload_grasp_point_world_m: Where the gripper should close on it, world, m (NaN without one).
        payload_held: The gripper holds the payload (closed on it, and nothing else supports it).
        arm_lowest_z_m: Lowest height above the ground of the arm and its gripper (bounding spheres), m.
        arm_ground_contacts: Contacts between the arm (with its gripper) and the ground.
        vehicle_body_ground_contacts: Contacts between the ground and a part of the vehicle other than its
            landing gear (hull, rotor arms, rotors): it has tipped over or crashed (0 on a test stand).
        arm_base_position_world_m: Origin of the arm base frame, world, m.
        arm_base_quat_wxyz: Orientation of the arm base frame, base to world, (w, x, y, z).
        tape_contact_force_n: Largest normal force of a contact between a tape segment and the world
            (ground, shelf, crevice, payload) now, N (0 without contact).
        arm_swing_deg: Angle between the world's downward vertical and the line from the arm base's origin
            to the arm's tip, deg (0 hanging straight down; the vehicle's tilt, the bend and the tape's flex in it).
        vehicle_position_world_m: The vehicle's true centre of mass, world, m (NaN on a test stand). A SITL
            autopilot's odometry is its estimate; the checks measure the vehicle against this.
        vehicle_quat_wxyz: Its true orientation, body to world, (w, x, y, z) (NaN on a test stand).
        tape_contact_station_m: When the world touches one proximal tape segment alone (a side contact), the
            contact's distance from the arm base along the base's axis, m (NaN otherwise).
        tape_contact_deflection_m: The tape's centre line there, off the base's axis along the arm plane's x, m
            (NaN without a side contact).
        tape_contact_statics_n: The force the tape's statics gives for that deflection at that station, with the
            rest of the arm hanging beyond it (:func:`aerial_tapearm.arm.tape.side_contact_force_n`), N (NaN
            without a side contact); checked against ``tape_contact_force_n``.
    """

    vehicle_on_ground: bool
    has_payload: bool
    payload_position_world_m: tuple[float, float, float]
    payload_grasp_point_world_m: tuple[float, float, float]
    payload_held: bool
    arm_lowest_z_m: float
    arm_ground_contacts: int
    arm_base_position_world_m: tuple[float, float, float]
    arm_base_quat_wxyz: tuple[float, float, float, float]
    vehicle_body_ground_contacts: int = 0
    tape_contact_force_n: float = 0.0
    arm_swing_deg: float = 0.0
    vehicle_position_world_m: tuple[float, float, float] = NAN3
    vehicle_quat_wxyz: tuple[float, float, float, float] = (math.nan, math.nan, math.nan, math.nan)
    tape_contact_station_m: float = math.nan
    tape_contact_deflection_m: float = math.nan
    tape_contact_statics_n: float = math.nan

    @property
    def has_tape_side_contact(self) -> bool:
        """The world touches one proximal tape segment alone: the side-contact fields are known."""
        return not math.isnan(self.tape_contact_statics_n)

    @property
    def has_vehicle(self) -> bool:
        """A vehicle's true pose is known (False on a test stand)."""
        return not math.isnan(self.vehicle_position_world_m[0])
