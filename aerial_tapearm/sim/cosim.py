"""The co-simulation's world in MuJoCo: the vehicle, the arm, its gripper and the props, stepped by one loop.

It owns the model, the data and the clock. :meth:`CoSimulation.advance` steps one control period in
blocks of the autopilot's period (the built-in flight controller's rate loop): at the start of each
block the vehicle's sensors are sampled, the autopilot answers with rotor thrusts, the wind's drag is
applied, and the arm's physics runs :meth:`~aerial_tapearm.sim.physics.ArmPhysics.advance` (the one
mj_step loop, with the tape rule). The ground truth is read apart (:mod:`aerial_tapearm.sim.ground_truth`);
the arm driver reaches the arm through :class:`~aerial_tapearm.sim.arm_backend.MujocoArmBackend`
(passive: the co-simulation steps, not the backend). No flight control here: the vehicle side of the
tick loop (:mod:`aerial_tapearm.nodes.sim`) attaches the autopilot.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco

from aerial_tapearm.arm.tape import pair_ei_nm2
from aerial_tapearm.control.flight import MountWrench
from aerial_tapearm.control.vehicle_control import VehicleSample
from aerial_tapearm.errors import SpecError
from aerial_tapearm.facts import CONTROL_DT_S, WorldFacts, WorldOptions, world_facts
from aerial_tapearm.sim.arm_backend import MujocoArmBackend
from aerial_tapearm.sim.ground_truth import GroundTruthProbe
from aerial_tapearm.sim.physics import BLOCK_S, ArmPhysics
from aerial_tapearm.timebase import quantize_s
from aerial_tapearm.truth import GroundTruth
from aerial_tapearm.vehicle.spec import VehicleSpec, load_vehicle_spec

RotorCommandSource = Callable[[float, VehicleSample, MountWrench], "tuple[float, ...]"]


class CoSimulation:
    """A vehicle carrying the arm (or the arm on its test stand), in MuJoCo.

    Args:
        vehicle: A vehicle name or path, or a spec.
        world: The scenario's world options (payload, shelf, wind).
        seed: Seed of every random process.
        control_dt_s: The control tick (the arm driver's and the scenario's), s; a whole multiple of the
            physics step and of the flight controller's rate-loop period.
    """

    def __init__(self, vehicle: str | VehicleSpec, world: WorldOptions | None = None, seed: int = 0, control_dt_s: float = CONTROL_DT_S) -> None:
        from aerial_tapearm.sim.world import build_world

        self.vehicle_spec = vehicle if isinstance(vehicle, VehicleSpec) else load_vehicle_spec(vehicle)
        self.arm_spec = self.vehicle_spec.arm
        self.world = world or WorldOptions()
        self.seed = seed
        self.facts: WorldFacts = world_facts(self.vehicle_spec, self.world, control_dt_s)
        built = build_world(self.vehicle_spec, self.world)
        self.model = mujoco.MjModel.from_xml_string(built.xml)
        self.data = mujoco.MjData(self.model)
        self.arm = ArmPhysics(self.model, self.data, self.arm_spec)
        self.arm.reset()
        self.gripper = built.make_gripper(self.model, self.data)
        self.payload = built.make_payload(self.model, self.data)
        if self.gripper is not None:
            self.arm.tip_load_kg = self.arm_spec.gripper.mass_kg + self.world.payload_kg
        self.dt_s = float(self.model.opt.timestep)
        self.control_dt_s = float(control_dt_s)
        ratio = self.control_dt_s / self.dt_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise SpecError(self.vehicle_spec.source_path, "physics.timestep_s", f"must divide the {self.control_dt_s:g} s control period")
        self.vehicle = built.make_vehicle(self.model, self.data, self.world, seed)
        self.has_vehicle = self.vehicle is not None
        self.block_steps = int(self.vehicle.spec.loop_divisors()["rate"]) if self.vehicle is not None else max(1, int(round(BLOCK_S / self.dt_s)))
        self.truth = GroundTruthProbe(self.model, self.data, self.vehicle, self.gripper, self.payload, tape_ei_nm2=pair_ei_nm2(self.arm_spec.tape))
        mujoco.mj_forward(self.model, self.data)

    def make_backend(self) -> MujocoArmBackend:
        """The driver's backend over this simulation's arm (passive: :meth:`advance` steps the physics)."""
        return MujocoArmBackend(physics=self.arm, control_dt_s=self.control_dt_s, step_physics=False, gripper=self.gripper)

    # ------------------------------------------------------------------ time
    @property
    def time_s(self) -> float:
        """Simulation time on the nanosecond grid of message headers, s (:func:`aerial_tapearm.timebase.quantize_s`)."""
        return quantize_s(float(self.data.time))

    @property
    def block_s(self) -> float:
        """The period of one block (the autopilot's rate loop), s."""
        return self.block_steps * self.dt_s

    def advance(self, duration_s: float, rotor_command: RotorCommandSource | None = None) -> None:
        """Advance the physics by ``duration_s`` (a whole number of physics steps), block by block.

        At the start of each block of ``block_steps`` physics steps the rotor thrusts come from
        ``rotor_command(t_s, sample, wrench)`` (required when a vehicle flies; the rotors keep the last
        thrusts otherwise); then the block steps (:meth:`step_block`). Raises ``SimulationError`` on a
        MuJoCo warning or a non-finite state at the end.
        """
        n = int(round(duration_s / self.dt_s))
        done = 0
        vehicle = self.vehicle
        while done < n:
            steps = min(self.block_steps, n - done)
            thrusts = None
            if vehicle is not None and rotor_command is not None:
                thrusts = rotor_command(self.time_s, vehicle.sample(), self.mount_wrench_on_vehicle())
            self.step_block(thrusts, steps)
            done += steps
        self.arm.check()

    def step_block(self, thrusts_n: tuple[float, ...] | None, steps: int | None = None) -> None:
        """One block: command the rotors (``thrusts_n``, N, with the wind's drag; None: unchanged), then
        ``steps`` physics steps (``block_steps`` by default) of the one physics loop. Nothing here reads
        the sensors, so a sample taken before a block is the one the autopilot gets at its start."""
        if self.vehicle is not None and thrusts_n is not None:
            self.vehicle.apply(thrusts_n)
        self.arm.advance(self.block_steps if steps is None else steps)

    # ------------------------------------------------------------------ measurements
    def mount_wrench_on_vehicle(self) -> MountWrench:
        """The wrench the arm puts on the vehicle at the mount, in the vehicle body frame (on a stand: the arm base frame)."""
        if self.vehicle is not None:
            return self.vehicle.mount_wrench(self.arm)
        return MountWrench(-self.arm.mount_force_n, -self.arm.mount_torque_nm)

    def vehicle_sample(self) -> VehicleSample | None:
        """The vehicle's sensors now (None on a test stand)."""
        return self.vehicle.sample() if self.vehicle is not None else None

    def ground_truth(self) -> GroundTruth:
        """What the scenario's steps and checks know of the world now (``sim/ground_truth`` on the bus)."""
        return self.truth.read()

    def video_writer(self, path: Path) -> Any:
        """A video writer that captures frames of this simulation at 30 fps of simulated time."""
        from aerial_tapearm.sim.video import VideoWriter

        return VideoWriter(self.model, path, track_body="vehicle" if self.has_vehicle else "arm_base")
