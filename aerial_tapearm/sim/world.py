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
from aerial_tapearm.scenario.spec import WorldOptions
from aerial_tapearm.sim.scene import build_scene_element
from aerial_tapearm.vehicle.spec import VehicleSpec


@dataclass
class BuiltWorld:
    """A world ready to compile, and how to reach its parts afterwards."""

    xml: str
    tool_length_m: float
    make_vehicle: Callable[[mujoco.MjModel, mujoco.MjData, WorldOptions, int], Any]
    make_gripper: Callable[[mujoco.MjModel, mujoco.MjData], Any]
    make_payload: Callable[[mujoco.MjModel, mujoco.MjData], Any]


def _none(*_args: Any) -> None:
    return None


def build_world(vehicle: VehicleSpec, world: WorldOptions) -> BuiltWorld:
    """The world of a scenario for a vehicle.

    Args:
        vehicle: The vehicle (its kind selects how it is built and flown).
        world: Payload, shelf, wind and feedforward options.

    Raises:
        SpecError: The vehicle kind has no co-simulation.
    """
    if vehicle.kind == "test_stand":
        root, _parts = build_scene_element(vehicle)
        ET.indent(root)
        return BuiltWorld(ET.tostring(root, encoding="unicode"), 0.0, _none, _none, _none)
    raise SpecError(vehicle.source_path or vehicle.name, "kind", f"no co-simulation for vehicle kind {vehicle.kind!r}")
