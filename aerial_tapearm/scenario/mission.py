"""A scenario as a tick-by-tick mission: what the steps decide from what the vehicle and the arm report.

The same :class:`Mission` runs a scenario in process (``scenario/runner.py``, over the co-simulation) and
over the bus (``scenario/bus_run.py``, ``tapearm up``). Each control tick N it gets a :class:`TickView`:
the simulation time t_N, the vehicle's sensors and the mount wrench at t_N, the ground truth at t_N, and
the arm's state from the driver's update at tick N-1 (the driver's update at N has not happened yet).
It returns a :class:`MissionOutput`: the arm commands for tick N (at least a keepalive) and the vehicle's
setpoint and motor enable for the period after t_N. Nothing here reads a clock, owns the arm or steps
the physics, so both runs make the same decisions from the same numbers.

Tick 1 is the start-up tick: the driver activates at the measured configuration and gets no command;
the steps begin at tick 2, with the arm state of tick 1.

Outputs in ``out_dir``: ``summary.json`` (schema ``tapearm.summary/1``, see docs/summary-schema.md),
``log.mcap``, ``vehicle.png``, ``arm.png``, ``wrench.png``, ``cables.png``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from aerial_tapearm.arm.backend import ARM_STOPPED
from aerial_tapearm.arm.commander import ArmCommander, DriverCommand
from aerial_tapearm.arm.driver import ArmState, DriverConfig
from aerial_tapearm.arm.spec import ArmSpec
from aerial_tapearm.control.flight import MountWrench
from aerial_tapearm.control.vehicle_control import VehicleSample
from aerial_tapearm.errors import SpecError
from aerial_tapearm.frames import (
    roll_pitch_tilt_deg,
    world_to_body_m,
)
from aerial_tapearm.scenario.checks import CheckResult, RunRecord, evaluate_checks
from aerial_tapearm.scenario.spec import ScenarioSpec
from aerial_tapearm.scenario.steps import STEPS, Outcome, Step, refusal_text
from aerial_tapearm.truth import GroundTruth

SUMMARY_SCHEMA = "tapearm.summary/1"
EXIT_PASSED = 0
EXIT_FAILED = 1
MCAP_EVERY_TICKS = 2  # log.mcap at half the control rate
PAYLOAD_ABOVE_M = 0.05  # the ``payload_above`` target: this far above the grasp point, m


@dataclass(frozen=True)
class TickView:
    """What the mission sees at control tick N.

    Attributes:
        tick: N (from 1).
        t_s: Simulation time t_N, s (nanosecond grid).
        arm: The arm's state from the driver's update at tick N-1 (None at tick 1).
        vehicle: The vehicle's sensors at t_N (None on a test stand).
        wrench: The wrench the arm puts on the vehicle (or the stand) at t_N, body frame.
        truth: The ground truth at t_N.
    """

    tick: int
    t_s: float
    arm: ArmState | None
    vehicle: VehicleSample | None
    wrench: MountWrench
    truth: GroundTruth


@dataclass(frozen=True)
class MissionOutput:
    """What the mission sends for tick N.

    Attributes:
        commands: Arm commands, in order, to the driver before its update at N (empty at tick 1).
        setpoint_world_m: Position setpoint of the vehicle's centre of mass, world, m.
        setpoint_velocity_world_m_s: Its velocity feedforward, world, m/s.
        motors_enabled: The vehicle's motors may spin.
    """

    commands: list[DriverCommand]
    setpoint_world_m: tuple[float, float, float]
    setpoint_velocity_world_m_s: tuple[float, float, float]
    motors_enabled: bool


@dataclass
class RunResult:
    """What a scenario run returns."""

    summary: dict[str, Any]
    out_dir: Path | None
    record: RunRecord

    @property
    def passed(self) -> bool:
        """The verdict."""
        return bool(self.summary["passed"])

    @property
    def exit_code(self) -> int:
        """0 passed, 1 a check or a step failed."""
        return EXIT_PASSED if self.passed else EXIT_FAILED


class _Context:
    """What the steps see (the steps' ``Context`` protocol): the commander, the latest view, the setpoint."""

    def __init__(self, mission: Mission) -> None:
        self._m = mission
        self.driver = mission.commander
        self.has_vehicle = mission.has_vehicle
        self.control_dt_s = mission.control_dt_s
        self.t_s = 0.0
        self.first_arm_motion_s: float | None = None
        self.last_arm_motion_s: float | None = None

    @property
    def arm_state(self) -> ArmState:
        assert self._m.view is not None and self._m.view.arm is not None
        return self._m.view.arm

    def position_world_m(self) -> np.ndarray:
        v = self._m.view
        return np.array(v.vehicle.position_world_m) if v is not None and v.vehicle is not None else np.zeros(3)

    def velocity_world_m_s(self) -> np.ndarray:
        v = self._m.view
        return np.array(v.vehicle.velocity_world_m_s) if v is not None and v.vehicle is not None else np.zeros(3)

    def setpoint_world_m(self) -> np.ndarray:
        return self._m.setpoint_world_m.copy()

    def set_setpoint_world_m(self, p: np.ndarray, velocity_world_m_s: np.ndarray | None = None) -> None:
        self._m.setpoint_world_m = np.asarray(p, dtype=float).copy()
        self._m.setpoint_velocity_world_m_s = np.zeros(3) if velocity_world_m_s is None else np.asarray(velocity_world_m_s, dtype=float).copy()

    def on_ground(self) -> bool:
        assert self._m.view is not None
        return bool(self._m.view.truth.vehicle_on_ground)

    def set_motors_enabled(self, enabled: bool) -> None:
        self._m.motors_enabled = bool(enabled)

    def target_arm_plane_m(self, target: str) -> tuple[float, float]:
        return self._m.target_arm_plane_m(target)

    def target_across_plane_m(self, target: str) -> float:
        return self._m.target_across_plane_m(target)

    def payload_in_gripper(self) -> bool:
        assert self._m.view is not None
        return bool(self._m.view.truth.payload_held)

    def mark_arm_motion(self) -> None:
        if self.first_arm_motion_s is None:
            self.first_arm_motion_s = self.t_s
        self.last_arm_motion_s = self.t_s


class _Recorder:
    """Collects the channels of every tick, and streams a subset into MCAP."""

    def __init__(self, l1_stowed_m: float, l2_stowed_m: float, has_vehicle: bool, mcap_path: Path | None) -> None:
        self.l1_stowed_m = l1_stowed_m
        self.l2_stowed_m = l2_stowed_m
        self.rows: dict[str, list[Any]] = {}
        self.mcap = None
        self._n = 0
        if mcap_path is not None:
            from aerial_tapearm.log.mcap_log import McapRecorder

            self.mcap = McapRecorder(mcap_path)
            self.mcap.add_topic("/vehicle/state", "tapearm.VehicleState", {"position_world_m": "array", "setpoint_world_m": "array", "quat_wxyz": "array", "tilt_deg": "number",
                                                                           "position_error_m": "number"})
            self.mcap.add_topic("/arm/state", "tapearm.ArmState", {k: "number" for k in ("l1_m", "l2_m", "theta_rad", "reference_l1_m", "reference_l2_m", "reference_theta_rad",
                                                                                         "cable_left_tension_n", "cable_right_tension_n", "tool_x_m", "tool_y_m")}
                                | {"gripper": "string", "mode": "string"})
            self.mcap.add_topic("/arm/mount_wrench", "tapearm.MountWrench", {"force_body_n": "array", "torque_body_nm": "array"})
            self.mcap.add_topic("/scenario/step", "tapearm.StepEvent", {"index": "number", "action": "string", "label": "string", "event": "string", "detail": "string"})

    def add(self, view: TickView, arm: ArmState, tool_m: tuple[float, float], step_index: int, setpoint_world_m: np.ndarray) -> None:
        truth = view.truth
        t_s = view.t_s
        values: dict[str, Any] = {
            "t_s": t_s,
            "step_index": step_index,
            "l1_m": arm.l1_m,
            "l2_m": arm.l2_m,
            "theta_rad": arm.theta_rad,
            "reference_l1_m": arm.reference_l1_m,
            "reference_l2_m": arm.reference_l2_m,
            "reference_theta_rad": arm.reference_theta_rad,
            "cable_left_tension_n": arm.cable_left_tension_n,
            "cable_right_tension_n": arm.cable_right_tension_n,
            "tape_folded": "fold" in arm.faults,
            "tool_x_m": tool_m[0],
            "tool_y_m": tool_m[1],
            "l1_stowed_m": self.l1_stowed_m,
            "l2_stowed_m": self.l2_stowed_m,
            "arm_lowest_z_m": truth.arm_lowest_z_m,
            "arm_ground_contacts": truth.arm_ground_contacts,
            "tape_contact_force_n": truth.tape_contact_force_n,
            "tape_contact_statics_n": truth.tape_contact_statics_n,
            "tape_contact_station_m": truth.tape_contact_station_m,
            "tape_contact_deflection_m": truth.tape_contact_deflection_m,
            "arm_swing_deg": truth.arm_swing_deg,
            "payload_world_m": np.array(truth.payload_position_world_m),
            "payload_held": truth.payload_held,
        }
        w = view.wrench
        values["mount_force_body_n"] = np.asarray(w.force_body_n, dtype=float)
        values["mount_torque_body_nm"] = np.asarray(w.torque_body_nm, dtype=float)
        if view.vehicle is not None:
            # the checks measure the true vehicle (with a SITL autopilot, the odometry the steps fly on is its estimate)
            pos = np.array(truth.vehicle_position_world_m if truth.has_vehicle else view.vehicle.position_world_m)
            q = np.array(truth.vehicle_quat_wxyz if truth.has_vehicle else view.vehicle.quat_wxyz)
            roll, pitch, tilt = roll_pitch_tilt_deg(q)
            sp = np.asarray(setpoint_world_m, dtype=float).copy()
            values |= {
                "position_world_m": pos,
                "setpoint_world_m": sp,
                "quat_wxyz": q,
                "roll_deg": roll,
                "pitch_deg": pitch,
                "tilt_deg": tilt,
                "position_error_m": float(np.linalg.norm(pos - sp)),
            }
        else:
            values |= {"tilt_deg": 0.0, "position_error_m": 0.0}
        for k, v in values.items():
            self.rows.setdefault(k, []).append(v)
        if self.mcap is not None and self._n % MCAP_EVERY_TICKS == 0:
            if view.vehicle is not None:
                self.mcap.write("/vehicle/state", t_s, {k: values[k] for k in ("position_world_m", "setpoint_world_m", "quat_wxyz", "tilt_deg", "position_error_m")})
            self.mcap.write("/arm/state", t_s, {k: values[k] for k in ("l1_m", "l2_m", "theta_rad", "reference_l1_m", "reference_l2_m", "reference_theta_rad", "cable_left_tension_n",
                                                                       "cable_right_tension_n", "tool_x_m", "tool_y_m")} | {"gripper": arm.gripper.value, "mode": arm.mode.value})
            self.mcap.write("/arm/mount_wrench", t_s, {"force_body_n": values["mount_force_body_n"], "torque_body_nm": values["mount_torque_body_nm"]})
        self._n += 1

    def event(self, t_s: float, step: Any, event: str, detail: str = "") -> None:
        if self.mcap is not None:
            self.mcap.write("/scenario/step", t_s, {"index": step.index, "action": step.action, "label": step.label, "event": event, "detail": detail})

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, dtype=float) for k, v in self.rows.items()}

    def close(self) -> None:
        if self.mcap is not None:
            self.mcap.close()


class _Progress:
    """A one-line progress display on a terminal (nothing when not a terminal)."""

    def __init__(self, name: str, n_steps: int, stream: TextIO | None) -> None:
        self.name = name
        self.n = n_steps
        self.stream = stream if stream is not None and stream.isatty() else None
        self._last = 0.0

    def show(self, i: int, label: str, t_s: float, wall_s: float, force: bool = False) -> None:
        if self.stream is None:
            return
        now = time.monotonic()
        if not force and now - self._last < 0.2:
            return
        self._last = now
        done = int(30 * i / max(self.n, 1))
        rtf = t_s / wall_s if wall_s > 0 else 0.0
        self.stream.write(f"\r{self.name} [{'#' * done}{'.' * (30 - done)}] step {min(i + 1, self.n)}/{self.n} {label:<10} t={t_s:6.1f} s  x{rtf:4.1f} real time ")
        self.stream.flush()

    def end(self) -> None:
        if self.stream is not None:
            self.stream.write("\n")
            self.stream.flush()


class Mission:
    """One scenario, decided tick by tick.

    Args:
        spec: The scenario.
        arm_spec: The arm the driver runs.
        driver_config: The driver's configuration (tool length and mass, payload, gravity).
        has_vehicle: The scenario flies (False: a test stand).
        mount_position_body_m: The arm mount in the vehicle's body frame, m (targets are taken from the
            arm base at the vehicle's setpoint, level: its nominal pose).
        control_dt_s: The control tick, s.
        out_dir: Where ``log.mcap`` (while running) and, from :meth:`finish`, ``summary.json`` and the plots go; None writes nothing.
        progress: Stream for the progress bar (shown only on a terminal).
    """

    def __init__(self, spec: ScenarioSpec, arm_spec: ArmSpec, driver_config: DriverConfig, *, has_vehicle: bool,
                 mount_position_body_m: np.ndarray | None, control_dt_s: float, out_dir: Path | None = None,
                 progress: TextIO | None = None) -> None:
        self.spec = spec
        self.arm_spec = arm_spec
        self.has_vehicle = has_vehicle
        self.control_dt_s = float(control_dt_s)
        self.mount_position_body_m = np.zeros(3) if mount_position_body_m is None else np.asarray(mount_position_body_m, dtype=float)
        self.commander = ArmCommander(arm_spec, driver_config)
        self.tool_length_m = driver_config.tool_length_m
        self.steps: list[Step] = [STEPS[s.action](s.params) for s in spec.steps]
        for st, s in zip(self.steps, spec.steps):
            if st.needs_vehicle and not has_vehicle:
                raise SpecError(spec.path, f"steps[{s.index}].action", f"step {s.action!r} needs a flying vehicle; {spec.vehicle!r} is a test stand")
        self.out_dir = out_dir
        self.view: TickView | None = None
        self.setpoint_world_m = np.zeros(3)
        self.setpoint_velocity_world_m_s = np.zeros(3)
        self.motors_enabled = False
        self.payload_z0_m = math.nan
        self.ctx = _Context(self)
        g = arm_spec.geometry
        self._rec = _Recorder(g.l1_initial_m, g.l2_initial_m, has_vehicle, out_dir / "log.mcap" if out_dir is not None else None)
        self._bar = _Progress(spec.name, len(self.steps), progress)
        self.step_rows: list[dict[str, Any]] = [{"index": s.index, "action": s.action, "label": s.label, "status": "not_run", "t_start_s": None, "t_end_s": None, "detail": ""} for s in spec.steps]
        self.intervals: dict[str, tuple[float, float]] = {}
        self.failure = ""
        self._i = 0  # the current step
        self._started = False
        self._t0 = 0.0
        self._ending: Outcome | None = None  # the current step finished at the last tick; closed at this one
        self._record_pending = False
        self._restart = False
        self._wall0 = time.perf_counter()
        self._refusal_seen = ""
        self.finished = False
        self.tilt_limit_deg = _tilt_limit_deg(spec) if has_vehicle else math.inf

    # ------------------------------------------------------------------ targets
    def target_arm_plane_m(self, target: str) -> tuple[float, float]:
        """A named target in the arm plane: ``payload`` (its grasp point) or ``payload_above`` (5 cm above), m.

        On a flying vehicle the target is taken relative to where the arm base would be with the
        vehicle level at its position setpoint (its nominal pose), not its instantaneous pose: feeding
        the vehicle's small attitude motions back into the arm's command would close a loop through the
        mount wrench and excite the vehicle; with an autopilot that flies on its own estimate, that pose is
        moved by the estimate's position error. On a stand, from the arm base's pose.
        """
        x, _, z = self._target_in_base_m(target)
        return float(x), float(-z)

    def target_across_plane_m(self, target: str) -> float:
        """How far a named target lies off the arm plane, along the arm base's y axis (the plane's normal), m:
        what the planar arm cannot reach and the vehicle must fly out.

        Taken from where the vehicle truly is (level, its axes the world's), as a camera on it would see the
        object: the autopilot's estimate error and its hold error both in it. On a stand, from the arm base's pose.
        """
        assert self.view is not None
        truth = self.view.truth
        if not (self.has_vehicle and truth.has_vehicle):
            return float(self._target_in_base_m(target)[1])
        p = self._target_world_m(target)
        return float(p[1] - truth.vehicle_position_world_m[1] - self.mount_position_body_m[1])

    def _target_world_m(self, target: str) -> np.ndarray:
        """A named target's point in the world, m."""
        assert self.view is not None
        truth = self.view.truth
        if not truth.has_payload:
            raise SpecError("<scenario>", "target", f"{target!r} needs a payload (world.payload_kg > 0)")
        p = np.array(truth.payload_grasp_point_world_m)
        return p + np.array([0.0, 0.0, PAYLOAD_ABOVE_M]) if target == "payload_above" else p

    def _target_in_base_m(self, target: str) -> np.ndarray:
        """A named target in the arm base frame (in its nominal pose on a flying vehicle: level, at the
        setpoint, its axes the world's), m."""
        assert self.view is not None
        truth = self.view.truth
        p = self._target_world_m(target)
        if not self.has_vehicle:
            return np.asarray(world_to_body_m(p, truth.arm_base_position_world_m, truth.arm_base_quat_wxyz), dtype=float)
        base = self.setpoint_world_m + self.mount_position_body_m
        vehicle = self.view.vehicle
        if truth.has_vehicle and vehicle is not None:
            # An autopilot flying on its own estimate (PX4's, ArduPilot's EKF) holds the setpoint in that estimate,
            # so the vehicle truly is off it by the estimate's error: the target is taken from there, as a camera on
            # the vehicle would see it. Position only (the attitude stays nominal, as above); the built-in autopilot's
            # odometry is its sensors, the truth: no change there.
            base = base + (np.array(truth.vehicle_position_world_m) - np.array(vehicle.position_world_m))
        return p - base

    # ------------------------------------------------------------------ the tick
    def _output(self, commands: list[DriverCommand]) -> MissionOutput:
        sp, sv = self.setpoint_world_m, self.setpoint_velocity_world_m_s
        return MissionOutput(commands, (float(sp[0]), float(sp[1]), float(sp[2])), (float(sv[0]), float(sv[1]), float(sv[2])), self.motors_enabled)

    def _close_step(self, outcome: Outcome, t_s: float) -> None:
        s = self.spec.steps[self._i]
        row = self.step_rows[self._i]
        row["t_end_s"] = t_s
        self.intervals[s.label] = (self._t0, t_s)
        if outcome.failed:
            row["status"] = "failed"
            row["detail"] = outcome.failed
            self.failure = f"step {self._i} ({s.label}) failed: {outcome.failed}"
            self._rec.event(t_s, s, "failed", outcome.failed)
            self.finished = True
        else:
            row["status"] = "done"
            self._rec.event(t_s, s, "done")
        self._i += 1
        self._started = False
        if self._i >= len(self.steps):
            self.finished = True

    def tick(self, view: TickView) -> MissionOutput | None:
        """Decide tick N from its view; None when the scenario is over (nothing more to send)."""
        if self.finished:
            return None
        self.view = view
        ctx = self.ctx
        ctx.t_s = view.t_s
        if view.arm is None:  # tick 1: the driver activates; hold the vehicle where it stands, motors off
            if view.vehicle is not None:
                self.setpoint_world_m = np.array(view.vehicle.position_world_m)
            if view.truth.has_payload:
                self.payload_z0_m = float(view.truth.payload_position_world_m[2])
            return self._output([])
        if self._record_pending:
            a = view.arm
            tx = a.tip_x_m + self.tool_length_m * math.sin(a.theta_rad)
            ty = a.tip_y_m + self.tool_length_m * math.cos(a.theta_rad)
            self._rec.add(view, a, (tx, ty), self._record_index, self.setpoint_world_m)
            self._bar.show(self._record_index, self.spec.steps[min(self._record_index, len(self.steps) - 1)].label, view.t_s, time.perf_counter() - self._wall0)
        if self._ending is not None:
            ending, self._ending = self._ending, None
            self._close_step(ending, view.t_s)
        lost = self._lost_control(view)
        if lost:
            if not self.finished and self._started:
                self._close_step(Outcome(failed=lost), view.t_s)
            self.fail(lost)
            return None
        a = view.arm
        if a.last_refusal and a.last_refusal != self._refusal_seen:
            # the driver itself refused a command its planning twin let through: the running step fails on it
            self._refusal_seen = a.last_refusal
            if self._started and not self.finished:
                self._close_step(Outcome(failed=refusal_text(a.last_refusal_code, a.last_refusal)), view.t_s)
        while not self.finished:
            s = self.spec.steps[self._i]
            step = self.steps[self._i]
            if not self._started:
                self._started = True
                self._t0 = view.t_s
                self.step_rows[self._i]["t_start_s"] = view.t_s
                self._rec.event(view.t_s, s, "start")
                outcome = step.start(ctx)
                if outcome.done or outcome.failed:
                    self._close_step(outcome, view.t_s)
                    continue
            if self._restart:
                self._restart = False
                self._rec.event(view.t_s, s, "restart", "the arm's driver restarted")
                again = step.start(ctx)
                if again.failed:
                    self._close_step(again, view.t_s)
                    continue
            if view.t_s - self._t0 > s.timeout_s + 1e-9:
                self._close_step(Outcome(failed=f"timed out after {s.timeout_s:g} s of simulated time"), view.t_s)
                continue
            outcome = step.update(ctx)
            stopped = ARM_STOPPED in ctx.arm_state.faults
            if step.moves_arm and stopped and not outcome.failed:  # held where it is by its backend: the motion did not happen
                outcome = Outcome(failed=f"the arm stopped: its backend reports {', '.join(sorted(ctx.arm_state.faults))}")
            if ctx.first_arm_motion_s is not None and s.action not in ("take_off", "land"):
                ctx.mark_arm_motion()  # the manipulation phase runs from the first arm motion to the last step before landing
            if outcome.done or outcome.failed:
                self._ending = outcome  # this tick still runs; the step closes at the next one
            self._record_pending = True
            self._record_index = self._i
            return self._output(self.commander.take())
        return None

    def _lost_control(self, view: TickView) -> str:
        """Why the vehicle is out of control at this tick ("" when it is not): tilted past the flight
        controller's limit, or touching the ground with a part other than its legs."""
        if view.vehicle is None:
            return ""
        truth = view.truth  # the true attitude (a SITL autopilot's odometry is its estimate)
        tilt = roll_pitch_tilt_deg(np.array(truth.vehicle_quat_wxyz if truth.has_vehicle else view.vehicle.quat_wxyz))[2]
        if tilt > self.tilt_limit_deg:
            return f"vehicle lost control at t = {view.t_s:.2f} s: tilt {tilt:.1f} deg > limit {self.tilt_limit_deg:g} deg"
        n = view.truth.vehicle_body_ground_contacts
        if n > 0:
            return f"vehicle lost control at t = {view.t_s:.2f} s: {n} contact{'s' if n > 1 else ''} of its body (hull, rotor arms, rotors) with the ground"
        return ""

    def restart_step(self) -> None:
        """Start the running step again at the next tick: the arm's driver restarted (a new node) and holds
        at its measured configuration, without the commands the step sent before. Its timeout runs on."""
        if self._started and self._ending is None and not self.finished:
            self._restart = True

    def fail(self, reason: str) -> None:
        """Stop the mission with a failure that is not a step's (the simulation or a node failed)."""
        if not self.failure:
            self.failure = reason
        self.finished = True

    # ------------------------------------------------------------------ the end
    def close(self) -> None:
        """Close the log and the progress bar (idempotent)."""
        self._bar.end()
        self._rec.close()

    def finish(self, sim_time_s: float, wall_time_s: float, plots: bool = True, extra: dict[str, Any] | None = None,
               artifacts: dict[str, Any] | None = None) -> RunResult:
        """Evaluate the checks; write ``summary.json`` and the plots (when there is an ``out_dir``).

        Args:
            sim_time_s: Simulated time at the end, s.
            wall_time_s: Wall time of the run, s.
            plots: Write the PNG plots.
            extra: More top-level fields of the summary (e.g. how the run was made).
            artifacts: More entries of ``artifacts`` (e.g. a video, the bus recording).
        """
        self.close()
        arrays = self._rec.arrays()
        if not arrays:
            arrays = {"t_s": np.zeros(0)}
        ctx = self.ctx
        manip = None
        if ctx.first_arm_motion_s is not None and ctx.last_arm_motion_s is not None:
            manip = (ctx.first_arm_motion_s, ctx.last_arm_motion_s)
        record = RunRecord(arrays, self.intervals, manip, payload_z0_m=self.payload_z0_m, tool_length_m=self.tool_length_m)
        results: list[CheckResult] = []
        if arrays["t_s"].size:
            results = evaluate_checks(self.spec.checks, record)
        completed = sum(1 for r in self.step_rows if r["status"] == "done")
        results.insert(0, CheckResult("steps_completed", completed == len(self.steps), float(completed), float(len(self.steps)), "steps", self.failure))
        passed = all(r.passed for r in results)
        spec = self.spec
        summary: dict[str, Any] = {
            "schema": SUMMARY_SCHEMA,
            "scenario": spec.name,
            "scenario_path": spec.path,
            "vehicle": spec.vehicle,
            "seed": spec.seed,
            "feedforward": spec.autopilot.feedforward,
            "autopilot": spec.autopilot.kind if self.has_vehicle else None,
            "passed": passed,
            "failure": self.failure,
            "steps": self.step_rows,
            "checks": [r.as_dict() for r in results],
            "metrics": _metrics(record),
            "sim_time_s": sim_time_s,
            "wall_time_s": wall_time_s,
            "real_time_factor": sim_time_s / wall_time_s if wall_time_s > 0 else math.inf,
        }
        if extra:
            summary |= extra
        out = self.out_dir
        if out is not None:
            arts: dict[str, Any] = {"log": "log.mcap"}
            if plots and arrays["t_s"].size:
                from aerial_tapearm.scenario.plots import plot_run

                arts["plots"] = [p.name for p in plot_run(record, out, spec.name)]
            arts |= artifacts or {}
            summary["artifacts"] = arts
            (out / "summary.json").write_text(json.dumps(_json_safe(summary), indent=2) + "\n", encoding="utf-8")
        return RunResult(summary, out, record)


def _tilt_limit_deg(spec: ScenarioSpec) -> float:
    """The flight controller's tilt limit (``[control] tilt_max_deg`` of the scenario's vehicle), deg; inf
    for a vehicle without one."""
    from aerial_tapearm.vehicle.spec import load_vehicle_spec

    control = getattr(load_vehicle_spec(spec.vehicle).body, "control", None)
    return float(control.tilt_max_deg) if control is not None else math.inf


def _metrics(rec: RunRecord) -> dict[str, float | None]:
    """Headline numbers over the manipulation phase (first arm motion to last) and the whole run."""
    c = rec.channels
    if c["t_s"].size == 0:
        return {"max_tilt_deg": None, "max_position_error_m": None}
    mask = rec.window("manipulation", None)
    if not mask.any():
        mask = np.ones_like(c["t_s"], dtype=bool)
    tension = np.maximum(c["cable_left_tension_n"], c["cable_right_tension_n"])
    force = c["mount_force_body_n"]
    return {
        "max_tilt_deg": float(c["tilt_deg"][mask].max()),
        "max_position_error_m": float(c["position_error_m"][mask].max()),
        "max_cable_tension_n": float(tension.max()),
        "max_mount_force_n": float(np.linalg.norm(force, axis=1).max()),
        "max_tape_contact_force_n": float(c["tape_contact_force_n"].max()),
        "max_arm_swing_deg": float(c["arm_swing_deg"][mask].max()),
        "final_l1_m": float(c["l1_m"][-1]),
        "final_l2_m": float(c["l2_m"][-1]),
        "final_theta_deg": float(np.degrees(c["theta_rad"][-1])),
        "manipulation_start_s": None if rec.manipulation_s is None else rec.manipulation_s[0],
        "manipulation_end_s": None if rec.manipulation_s is None else rec.manipulation_s[1],
    }


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (np.floating, np.integer)):
        return _json_safe(value.item())
    if isinstance(value, np.bool_):
        return bool(value)
    return value
