"""Runs a scenario in the in-process co-simulation and writes its verdict, numbers, log, plots and video.

One clock: the simulation's. Each control tick (the vehicle spec's arm/scenario rate) the current step
updates, the arm driver runs one tick over the MuJoCo backend, then the co-simulation advances the
physics (with the flight controller at its own rates inside it) by one control period, and the tick is
recorded. Nothing here sleeps.

Outputs in ``out_dir``: ``summary.json`` (schema ``tapearm.summary/1``, see docs/summary-schema.md),
``log.mcap`` (vehicle, arm, mount wrench, step events; opens in Foxglove), ``vehicle.png``, ``arm.png``,
``wrench.png``, ``cables.png``, and ``video.mp4`` on request.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from aerial_tapearm.arm.driver import ArmDriver, ArmState
from aerial_tapearm.errors import SpecError, TapeArmError
from aerial_tapearm.scenario.checks import CheckResult, RunRecord, evaluate_checks
from aerial_tapearm.scenario.spec import ScenarioSpec, load_scenario
from aerial_tapearm.scenario.steps import STEPS, Outcome, Step

SUMMARY_SCHEMA = "tapearm.summary/1"
EXIT_PASSED = 0
EXIT_FAILED = 1
MCAP_EVERY_TICKS = 2  # log.mcap at half the control rate


@dataclass
class RunResult:
    """What :func:`run_scenario` returns."""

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
    """What the steps see: the driver, the vehicle, the world, one clock."""

    def __init__(self, sim: Any, driver: ArmDriver) -> None:
        self.sim = sim
        self.driver = driver
        self.has_vehicle = sim.has_vehicle
        self.control_dt_s = sim.control_dt_s
        self.t_s = sim.time_s
        self.first_arm_motion_s: float | None = None
        self.last_arm_motion_s: float | None = None
        self._arm_state: ArmState | None = None

    @property
    def arm_state(self) -> ArmState:
        assert self._arm_state is not None
        return self._arm_state

    def position_world_m(self) -> np.ndarray:
        return self.sim.vehicle_position_world_m()

    def velocity_world_m_s(self) -> np.ndarray:
        return self.sim.vehicle_velocity_world_m_s()

    def setpoint_world_m(self) -> np.ndarray:
        return self.sim.setpoint_world_m.copy()

    def set_setpoint_world_m(self, p: np.ndarray, velocity_world_m_s: np.ndarray | None = None) -> None:
        self.sim.setpoint_world_m = np.asarray(p, dtype=float).copy()
        self.sim.setpoint_velocity_world_m_s = np.zeros(3) if velocity_world_m_s is None else np.asarray(velocity_world_m_s, dtype=float).copy()

    def on_ground(self) -> bool:
        return bool(self.sim.on_ground())

    def set_motors_enabled(self, enabled: bool) -> None:
        self.sim.motors_enabled = enabled

    def target_arm_plane_m(self, target: str) -> tuple[float, float]:
        return self.sim.target_arm_plane_m(target)

    def payload_in_gripper(self) -> bool:
        return bool(self.sim.payload_held())

    def mark_arm_motion(self) -> None:
        if self.first_arm_motion_s is None:
            self.first_arm_motion_s = self.t_s
        self.last_arm_motion_s = self.t_s


class _Recorder:
    """Collects the channels of every tick, and streams a subset into MCAP."""

    def __init__(self, sim: Any, mcap_path: Path | None) -> None:
        self.sim = sim
        self.rows: dict[str, list[Any]] = {}
        self.mcap = None
        self._n = 0
        if mcap_path is not None:
            from aerial_tapearm.log.mcap_log import McapRecorder

            self.mcap = McapRecorder(mcap_path)
            self.mcap.add_topic("/vehicle/state", "tapearm.VehicleState", {"position_world_m": "array", "setpoint_world_m": "array", "quat_wxyz": "array", "tilt_deg": "number", "position_error_m": "number"})
            self.mcap.add_topic("/arm/state", "tapearm.ArmState", {k: "number" for k in ("l1_m", "l2_m", "theta_rad", "reference_l1_m", "reference_l2_m", "reference_theta_rad", "cable_left_tension_n", "cable_right_tension_n", "tool_x_m", "tool_y_m")} | {"gripper": "string", "mode": "string"})
            self.mcap.add_topic("/arm/mount_wrench", "tapearm.MountWrench", {"force_body_n": "array", "torque_body_nm": "array"})
            self.mcap.add_topic("/scenario/step", "tapearm.StepEvent", {"index": "number", "action": "string", "label": "string", "event": "string", "detail": "string"})

    def add(self, t_s: float, arm: ArmState, tool_m: tuple[float, float], step_index: int) -> None:
        sim = self.sim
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
            "tool_x_m": tool_m[0],
            "tool_y_m": tool_m[1],
            "l1_stowed_m": sim.arm_spec.geometry.l1_initial_m,
            "l2_stowed_m": sim.arm_spec.geometry.l2_initial_m,
            "arm_lowest_z_m": sim.arm_lowest_z_m(),
            "arm_ground_contacts": sim.arm_ground_contacts(),
            "payload_world_m": sim.payload_world_m(),
            "payload_held": sim.payload_held(),
        }
        w = sim.mount_wrench_on_vehicle()
        values["mount_force_body_n"] = w.force_body_n
        values["mount_torque_body_nm"] = w.torque_body_nm
        if sim.has_vehicle:
            pos = sim.vehicle_position_world_m()
            q = sim.vehicle_quat_wxyz()
            roll, pitch, tilt = sim.vehicle_roll_pitch_tilt_deg()
            values |= {
                "position_world_m": pos,
                "setpoint_world_m": sim.setpoint_world_m.copy(),
                "quat_wxyz": q,
                "roll_deg": roll,
                "pitch_deg": pitch,
                "tilt_deg": tilt,
                "position_error_m": float(np.linalg.norm(pos - sim.setpoint_world_m)),
            }
        else:
            values |= {"tilt_deg": 0.0, "position_error_m": 0.0}
        for k, v in values.items():
            self.rows.setdefault(k, []).append(v)
        if self.mcap is not None and self._n % MCAP_EVERY_TICKS == 0:
            if sim.has_vehicle:
                self.mcap.write("/vehicle/state", t_s, {k: values[k] for k in ("position_world_m", "setpoint_world_m", "quat_wxyz", "tilt_deg", "position_error_m")})
            self.mcap.write("/arm/state", t_s, {k: values[k] for k in ("l1_m", "l2_m", "theta_rad", "reference_l1_m", "reference_l2_m", "reference_theta_rad", "cable_left_tension_n", "cable_right_tension_n", "tool_x_m", "tool_y_m")} | {"gripper": arm.gripper.value, "mode": arm.mode.value})
            self.mcap.write("/arm/mount_wrench", t_s, {"force_body_n": w.force_body_n, "torque_body_nm": w.torque_body_nm})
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


def run_scenario(
    scenario: ScenarioSpec | str | Path,
    out_dir: str | Path | None = None,
    *,
    seed: int | None = None,
    feedforward: bool | None = None,
    video: bool = False,
    plots: bool = True,
    progress: TextIO | None = None,
) -> RunResult:
    """Run one scenario.

    Args:
        scenario: A spec, or a path/name of a scenario file.
        out_dir: Where to write summary.json, log.mcap, plots (and video); None writes nothing.
        seed: Override the scenario's seed.
        feedforward: Override the scenario's ``world.feedforward``.
        video: Render an MP4 offscreen (needs ``MUJOCO_GL=egl`` or another headless GL).
        plots: Write the PNG plots.
        progress: Stream for the progress bar (shown only on a terminal).

    Returns:
        The result; ``summary`` is what summary.json holds.

    Raises:
        SpecError: The scenario or a file it names is malformed (a user's mistake).
    """
    from aerial_tapearm.sim.cosim import CoSimulation

    spec = scenario if isinstance(scenario, ScenarioSpec) else load_scenario(scenario)
    if seed is not None:
        spec = replace(spec, seed=seed)
    if feedforward is not None:
        spec = replace(spec, world=replace(spec.world, feedforward=feedforward))
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)

    wall0 = time.perf_counter()
    sim = CoSimulation(spec.vehicle, spec.world, seed=spec.seed)
    driver = sim.make_driver()
    steps: list[Step] = [STEPS[s.action](s.params) for s in spec.steps]
    for st, s in zip(steps, spec.steps):
        if st.needs_vehicle and not sim.has_vehicle:
            raise SpecError(spec.path, f"steps[{s.index}].action", f"step {s.action!r} needs a flying vehicle; {spec.vehicle!r} is a test stand")
    ctx = _Context(sim, driver)
    rec = _Recorder(sim, out / "log.mcap" if out is not None else None)
    renderer = sim.video_writer(out / "video.mp4") if (video and out is not None) else None
    bar = _Progress(spec.name, len(steps), progress)
    step_rows: list[dict[str, Any]] = [{"index": s.index, "action": s.action, "label": s.label, "status": "not_run", "t_start_s": None, "t_end_s": None, "detail": ""} for s in spec.steps]
    intervals: dict[str, tuple[float, float]] = {}
    failure = ""
    dt = sim.control_dt_s
    tool = driver.config.tool_length_m
    try:
        ctx._arm_state = driver.update(0.0)
        for i, (step, s) in enumerate(zip(steps, spec.steps)):
            ctx.t_s = sim.time_s
            t0 = sim.time_s
            row = step_rows[i]
            row["t_start_s"] = t0
            rec.event(t0, s, "start")
            outcome: Outcome = step.start(ctx)
            while not (outcome.done or outcome.failed):
                if sim.time_s - t0 > s.timeout_s + 1e-9:
                    outcome = Outcome(failed=f"timed out after {s.timeout_s:g} s of simulated time")
                    break
                outcome = step.update(ctx)
                if ctx.first_arm_motion_s is not None and s.action not in ("take_off", "land"):
                    ctx.mark_arm_motion()  # the manipulation phase runs from the first arm motion to the last step before landing
                arm = driver.update(dt)
                ctx._arm_state = arm
                sim.advance(dt)
                ctx.t_s = sim.time_s
                tx = arm.tip_x_m + tool * math.sin(arm.theta_rad)
                ty = arm.tip_y_m + tool * math.cos(arm.theta_rad)
                rec.add(sim.time_s, arm, (tx, ty), i)
                if renderer is not None:
                    renderer.maybe_capture(sim)
                bar.show(i, s.label, sim.time_s, time.perf_counter() - wall0)
            row["t_end_s"] = sim.time_s
            intervals[s.label] = (t0, sim.time_s)
            if outcome.failed:
                row["status"] = "failed"
                row["detail"] = outcome.failed
                failure = f"step {i} ({s.label}) failed: {outcome.failed}"
                rec.event(sim.time_s, s, "failed", outcome.failed)
                break
            row["status"] = "done"
            rec.event(sim.time_s, s, "done")
    except TapeArmError as exc:  # the simulation itself failed (a MuJoCo warning, a non-finite state)
        failure = f"simulation error: {exc}"
    finally:
        bar.end()
        rec.close()
        if renderer is not None:
            renderer.close()
    wall = time.perf_counter() - wall0

    arrays = rec.arrays()
    if not arrays:
        arrays = {"t_s": np.zeros(0)}
    manip = None
    if ctx.first_arm_motion_s is not None and ctx.last_arm_motion_s is not None:
        manip = (ctx.first_arm_motion_s, ctx.last_arm_motion_s)
    record = RunRecord(arrays, intervals, manip, payload_z0_m=sim.payload_z0_m, tool_length_m=tool)
    results: list[CheckResult] = []
    if arrays["t_s"].size:
        results = evaluate_checks(spec.checks, record)
    completed = sum(1 for r in step_rows if r["status"] == "done")
    results.insert(0, CheckResult("steps_completed", completed == len(steps), float(completed), float(len(steps)), "steps", failure))
    passed = all(r.passed for r in results)
    summary: dict[str, Any] = {
        "schema": SUMMARY_SCHEMA,
        "scenario": spec.name,
        "scenario_path": spec.path,
        "vehicle": spec.vehicle,
        "seed": spec.seed,
        "feedforward": spec.world.feedforward,
        "passed": passed,
        "failure": failure,
        "steps": step_rows,
        "checks": [r.as_dict() for r in results],
        "metrics": _metrics(record),
        "sim_time_s": sim.time_s,
        "wall_time_s": wall,
        "real_time_factor": sim.time_s / wall if wall > 0 else math.inf,
    }
    if out is not None:
        artifacts: dict[str, Any] = {"log": "log.mcap"}
        if plots and arrays["t_s"].size:
            from aerial_tapearm.scenario.plots import plot_run

            artifacts["plots"] = [p.name for p in plot_run(record, out, spec.name)]
        if renderer is not None:
            artifacts["video"] = "video.mp4"
        summary["artifacts"] = artifacts
        (out / "summary.json").write_text(json.dumps(_json_safe(summary), indent=2) + "\n", encoding="utf-8")
    return RunResult(summary, out, record)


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


def run_all(out_root: str | Path, **kwargs: Any) -> list[RunResult]:
    """Run every scenario in ``scenarios/``, each into ``out_root/<name>/``."""
    from aerial_tapearm.scenario.spec import scenario_files

    results = []
    for path in scenario_files():
        spec = load_scenario(path)
        results.append(run_scenario(spec, Path(out_root) / spec.name, **kwargs))
    return results

