"""Flight control of the quadrotor: cascaded controller, mixer and wind disturbances. Imports no MuJoCo."""

from aerial_tapearm.control.disturbance import DrydenGust, Wind, drag_force_world_n
from aerial_tapearm.control.flight import ControlOutput, FlightController, MountWrench, Setpoint, VehicleState
from aerial_tapearm.control.mixer import MixerResult, QuadMixer

__all__ = [
    "ControlOutput",
    "DrydenGust",
    "FlightController",
    "MixerResult",
    "MountWrench",
    "QuadMixer",
    "Setpoint",
    "VehicleState",
    "Wind",
    "drag_force_world_n",
]
