"""Vehicles that carry the arm: their spec files (vehicles/<name>/vehicle.toml). Imports no MuJoCo."""

from aerial_tapearm.vehicle.spec import VehicleSpec, load_vehicle_spec

__all__ = ["VehicleSpec", "load_vehicle_spec"]
