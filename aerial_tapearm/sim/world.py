"""Builds the co-simulation's world: the vehicle's scene with the arm, plus the gripper, payload and shelf.

Returns the MJCF text and the factories of the accessors the co-simulation needs once the model is
compiled (vehicle dynamics and control, gripper, payload), keyed by the vehicle's kind.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco

from aerial_tapearm.errors import SpecError
from aerial_tapearm.facts import WorldOptions
from aerial_tapearm.sim.scene import build_scene_element
from aerial_tapearm.vehicle.spec import VehicleSpec


@dataclass
class BuiltWorld:
    """A world ready to compile, and how to reach its parts afterwards."""

    xml: str
    make_vehicle: Callable[[mujoco.MjModel, mujoco.MjData, WorldOptions, int], Any]
    make_gripper: Callable[[mujoco.MjModel, mujoco.MjData], Any]
    make_payload: Callable[[mujoco.MjModel, mujoco.MjData], Any]


def _none(*_args: Any) -> None:
    return None


def _fixed_props(world: WorldOptions) -> list[ET.Element]:
    """The world's fixed props that need no payload: the roller bar."""
    from aerial_tapearm.sim.props import bar_mjcf

    return [bar_mjcf(world.bar_position_m, world.bar_radius_m)] if world.bar else []


def build_world(vehicle: VehicleSpec, world: WorldOptions) -> BuiltWorld:
    """The world of a scenario for a vehicle.

    On the test stand the arm has no gripper (its tip is the tool point, as in the paper's bench
    demonstrations); a flying vehicle's arm carries the gripper, and a payload (with an optional shelf
    and crevice around it) is placed when ``world.payload_kg > 0``.

    Args:
        vehicle: The vehicle (its kind selects how it is built and flown).
        world: Payload, shelf, bar and wind options.

    Raises:
        SpecError: The vehicle kind has no co-simulation.
    """
    if vehicle.kind == "test_stand":
        root, _parts = build_scene_element(vehicle, props=_fixed_props(world))
        ET.indent(root)
        return BuiltWorld(ET.tostring(root, encoding="unicode"), _none, _none, _none)
    if vehicle.kind == "quadrotor":
        return _quadrotor_world(vehicle, world)
    raise SpecError(vehicle.source_path or vehicle.name, "kind", f"no co-simulation for vehicle kind {vehicle.kind!r}")


def _quadrotor_world(vehicle: VehicleSpec, world: WorldOptions) -> BuiltWorld:
    from aerial_tapearm.sim.gripper import GripperPhysics
    from aerial_tapearm.sim.props import Crevice, PayloadPhysics, shelf_mjcf
    from aerial_tapearm.sim.vehicle_physics import QuadrotorPhysics

    has_payload = world.payload_kg > 0
    props = _fixed_props(world)
    position: tuple[float, ...] = world.payload_position_m
    if has_payload and world.shelf:
        crevice = Crevice(center_world_m=world.payload_position_m, floor_height_m=world.shelf_height_m)
        props.append(shelf_mjcf(crevice))
        position = (*world.payload_position_m, world.shelf_height_m)
    root, _parts = build_scene_element(vehicle, gripper=True, payload_kg=world.payload_kg if has_payload else None, payload_position_m=position, props=props)
    ET.indent(root)
    spec = vehicle.body

    def make_vehicle(model: mujoco.MjModel, data: mujoco.MjData, w: WorldOptions, seed: int) -> Any:
        from aerial_tapearm.sim.physics import ArmPhysics

        return QuadrotorPhysics(model, data, spec, ArmPhysics(model, data, vehicle.arm), w, seed)

    def make_gripper(model: mujoco.MjModel, data: mujoco.MjData) -> Any:
        return GripperPhysics(model, data)

    def make_payload(model: mujoco.MjModel, data: mujoco.MjData) -> Any:
        return PayloadPhysics(model, data) if has_payload else None

    return BuiltWorld(ET.tostring(root, encoding="unicode"), make_vehicle, make_gripper, make_payload)
