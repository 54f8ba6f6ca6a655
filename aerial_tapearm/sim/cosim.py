"""The in-process co-simulation: one MuJoCo world with the vehicle, the arm, its gripper and the props.

It owns the physics and its clock. Per physics step it runs the flight controller at its own rates
(fed, when feedforward is on, by the measured wrench the arm puts on the vehicle at the mount), applies
wind drag, refreshes the tape's run-time properties, and steps MuJoCo, checking for warnings. The arm
driver reaches the arm through :class:`~aerial_tapearm.sim.arm_backend.MujocoArmBackend` (passive: the
co-simulation steps, not the backend).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from aerial_tapearm.arm.driver import ArmDriver, DriverConfig
from aerial_tapearm.control.flight import MountWrench
from aerial_tapearm.errors import SpecError
from aerial_tapearm.frames import base_to_arm_plane
from aerial_tapearm.sim.arm_backend import MujocoArmBackend
from aerial_tapearm.sim.physics import ArmPhysics
from aerial_tapearm.sim.world_options import WorldOptions
from aerial_tapearm.vehicle.spec import VehicleSpec, load_vehicle_spec

CONTROL_DT_S = 0.01  # the arm driver's and the scenario's tick, s
SYNC_LENGTH_M = 0.001  # the tape's run-time properties are refreshed when l1 + l2 has moved this much, m
BLOCK_S = 0.002  # the co-simulation's inner period without a flight controller (tape property checks), s


class CoSimulation:
    """A vehicle carrying the arm, in MuJoCo.

    Args:
        vehicle: A vehicle name or path, or a spec.
        world: The scenario's world options (payload, shelf, wind, feedforward).
        seed: Seed of every random process.
    """

    def __init__(self, vehicle: str | VehicleSpec, world: WorldOptions | None = None, seed: int = 0) -> None:
        from aerial_tapearm.sim.world import build_world

        self.vehicle_spec = vehicle if isinstance(vehicle, VehicleSpec) else load_vehicle_spec(vehicle)
        self.arm_spec = self.vehicle_spec.arm
        self.world = world or WorldOptions()
        self.seed = seed
        built = build_world(self.vehicle_spec, self.world)
        self.model = mujoco.MjModel.from_xml_string(built.xml)
        self.data = mujoco.MjData(self.model)
        self.arm = ArmPhysics(self.model, self.data, self.arm_spec)
        self.arm.reset()
        self.gripper = built.make_gripper(self.model, self.data)
        self.payload = built.make_payload(self.model, self.data)
        self.tool_length_m = built.tool_length_m
        if self.gripper is not None:
            self.arm.tip_load_kg = self.arm_spec.gripper.mass_kg + self.world.payload_kg
        self.dt_s = float(self.model.opt.timestep)
        self.control_dt_s = CONTROL_DT_S
        ratio = self.control_dt_s / self.dt_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise SpecError(self.vehicle_spec.source_path, "physics.timestep_s", f"must divide the {self.control_dt_s:g} s control period")
        self._substeps = int(round(ratio))
        self.block_steps = max(1, int(round(BLOCK_S / self.dt_s)))
        self._synced = (math.nan, math.nan)
        self.vehicle = built.make_vehicle(self.model, self.data, self.world, seed)
        self.has_vehicle = self.vehicle is not None
        if self.vehicle is not None:  # the flight controller's rate loop sets the block
            self.block_steps = int(self.vehicle.spec.loop_divisors()["rate"])
        self._base_body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "arm_base")
        self._ground_geom = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "ground")
        self._arm_bodies = self._subtree(self._base_body)
        payload_body = self.payload._body if self.payload is not None else -1
        self._arm_bodies_no_payload = np.array([b for b in self._arm_bodies if b != payload_body])
        self._arm_geoms = np.array([g for g in range(self.model.ngeom) if int(self.model.geom_bodyid[g]) in set(int(b) for b in self._arm_bodies_no_payload)])
        mujoco.mj_forward(self.model, self.data)
        self.payload_z0_m = float(self.payload.position_world_m[2]) if self.payload is not None else math.nan
        if self.vehicle is not None:
            self.setpoint_world_m = self.vehicle.position_world_m().copy()
        else:
            self.setpoint_world_m = np.zeros(3)
        self.setpoint_velocity_world_m_s = np.zeros(3)
        self.motors_enabled = False

    # ------------------------------------------------------------------ construction helpers
    def _subtree(self, root: int) -> list[int]:
        out = []
        for b in range(self.model.nbody):
            a = b
            while a > 0 and a != root:
                a = int(self.model.body_parentid[a])
            if a == root:
                out.append(b)
        return out

    def make_driver(self, config: DriverConfig | None = None) -> ArmDriver:
        """The arm driver over this simulation's arm (activated)."""
        backend = MujocoArmBackend(physics=self.arm, control_dt_s=self.control_dt_s, step_physics=False, gripper=self.gripper)
        tool_mass = self.arm_spec.gripper.mass_kg if self.gripper is not None else 0.0
        cfg = config or DriverConfig(
            tool_length_m=self.tool_length_m, tool_mass_kg=tool_mass, payload_kg=self.world.payload_kg, gravity_arm_m_s2=self.arm.gravity_arm_plane_m_s2
        )
        driver = ArmDriver(self.arm_spec, backend, cfg)
        driver.activate()
        return driver

    # ------------------------------------------------------------------ time
    @property
    def time_s(self) -> float:
        """Simulation time, s."""
        return float(self.data.time)

    def advance(self, duration_s: float) -> None:
        """Advance the physics by ``duration_s`` (a whole number of physics steps).

        The work is done in blocks of ``block_steps`` physics steps (the flight controller's rate-loop
        period): at each block the flight controller runs (its loops are due at multiples of it) and
        the tape's run-time properties are refreshed when a length has changed by more than
        ``SYNC_LENGTH_M``; at every physics step the arm's drive and cable setpoints move on along their
        rates.
        """
        n = int(round(duration_s / self.dt_s))
        k = self.block_steps
        done = 0
        while done < n:
            steps = min(k, n - done)
            lengths = (self.arm.l1_m, self.arm.l2_m)
            if abs(lengths[0] - self._synced[0]) + abs(lengths[1] - self._synced[1]) > SYNC_LENGTH_M:
                self.arm.sync_tape_properties()
                self._synced = lengths
            if self.vehicle is not None:
                self.vehicle.control(self.time_s, self.setpoint_world_m, self.mount_wrench_on_vehicle(), self.motors_enabled, self.setpoint_velocity_world_m_s)
            for _ in range(steps):
                self.arm.interpolate_commands()
                mujoco.mj_step(self.model, self.data)
            done += steps
        self.arm.check()

    # ------------------------------------------------------------------ measurements
    def mount_wrench_on_vehicle(self) -> MountWrench:
        """The wrench the arm puts on the vehicle at the mount, in the vehicle body frame."""
        if self.vehicle is not None:
            return self.vehicle.mount_wrench(self.arm)
        # On the stand: the stand's frame is the arm base frame.
        return MountWrench(-self.arm.mount_force_n, -self.arm.mount_torque_nm)

    def vehicle_position_world_m(self) -> np.ndarray:
        return self.vehicle.position_world_m() if self.vehicle is not None else np.zeros(3)

    def vehicle_velocity_world_m_s(self) -> np.ndarray:
        return self.vehicle.velocity_world_m_s() if self.vehicle is not None else np.zeros(3)

    def vehicle_quat_wxyz(self) -> np.ndarray:
        return self.vehicle.quat_wxyz() if self.vehicle is not None else np.array([1.0, 0.0, 0.0, 0.0])

    def vehicle_roll_pitch_tilt_deg(self) -> tuple[float, float, float]:
        """Roll, pitch and tilt (angle of body z from vertical) of the vehicle, deg."""
        q = self.vehicle_quat_wxyz()
        w, x, y, z = q
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        zz = 1 - 2 * (x * x + y * y)
        tilt = math.acos(max(-1.0, min(1.0, zz)))
        return math.degrees(roll), math.degrees(pitch), math.degrees(tilt)

    def on_ground(self) -> bool:
        """The vehicle rests on the ground (its landing gear touches it and it barely moves)."""
        return self.vehicle.on_ground() if self.vehicle is not None else True

    def arm_lowest_z_m(self) -> float:
        """Lowest height above the ground of the arm and its gripper (payload excluded), m.

        Taken over the geoms' bounding spheres, so it is a lower bound of the true clearance.
        """
        if self._arm_geoms.size == 0:
            return float(self.data.xpos[self._arm_bodies_no_payload, 2].min())
        z = self.data.geom_xpos[self._arm_geoms, 2] - self.model.geom_rbound[self._arm_geoms]
        return float(z.min())

    def arm_ground_contacts(self) -> int:
        """Number of contacts between the arm (with its gripper) and the ground."""
        n = int(self.data.ncon)
        if n == 0 or self._arm_geoms.size == 0:
            return 0
        g = self.data.contact.geom[:n]
        ground = g == self._ground_geom
        other = np.where(ground[:, 0], g[:, 1], np.where(ground[:, 1], g[:, 0], -1))
        return int(np.isin(other, self._arm_geoms).sum())

    def payload_world_m(self) -> np.ndarray:
        return self.payload.position_world_m if self.payload is not None else np.full(3, math.nan)

    def payload_held(self) -> bool:
        """The gripper holds the payload."""
        if self.payload is None or self.gripper is None:
            return False
        return bool(self.gripper.holding)

    def world_to_arm_plane_m(self, p_world_m: np.ndarray) -> tuple[float, float]:
        """A world point in the arm plane (x across, y along the undeflected arm), m."""
        r = self.data.xmat[self._base_body].reshape(3, 3)
        p_base = r.T @ (np.asarray(p_world_m) - self.data.xpos[self._base_body])
        x, y = base_to_arm_plane(p_base)
        return float(x), float(y)

    def target_arm_plane_m(self, target: str) -> tuple[float, float]:
        """A named target in the arm plane: ``payload`` (its grasp point) or ``payload_above`` (5 cm above).

        On a flying vehicle the target is taken relative to where the arm base would be with the
        vehicle level at its position setpoint (the vehicle's nominal pose), not its instantaneous
        pose: feeding the vehicle's small attitude motions back into the arm's command would close a
        loop through the mount wrench and excite the vehicle.
        """
        if self.payload is None:
            raise SpecError("<scenario>", "target", f"{target!r} needs a payload (world.payload_kg > 0)")
        p = self.payload.grasp_point_world_m
        if target == "payload_above":
            p = p + np.array([0.0, 0.0, 0.05])
        if self.vehicle is None:
            return self.world_to_arm_plane_m(p)
        base = self.setpoint_world_m + self.vehicle.spec.mount.position_body_m()
        x, y = base_to_arm_plane(np.asarray(p) - base)
        return float(x), float(y)

    def video_writer(self, path: Path) -> Any:
        """A video writer that captures frames of this simulation at 30 fps of simulated time."""
        from aerial_tapearm.sim.video import VideoWriter

        return VideoWriter(self.model, path, track_body="vehicle" if self.has_vehicle else "arm_base")
