"""The options of a co-simulation's world: payload, shelf, wind and gusts, and the mount-wrench feedforward."""

from __future__ import annotations

from dataclasses import dataclass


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
        feedforward: Feed the arm's reaction wrench to the attitude controller.
    """

    payload_kg: float = 0.0
    payload_position_m: tuple[float, float] = (0.0, 0.0)
    shelf: bool = False
    shelf_height_m: float = 0.5
    wind_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_intensity_m_s: float = 0.0
    feedforward: bool = True
