"""Where a control tick's time goes: a scenario run in process, its time split among the loop's parts.

Each part below is timed by a wrapper around its functions, exclusive of the parts it calls (a stack of
timers: entering a part pauses its caller's clock), over a whole scenario run:

- ``physics``: MuJoCo's ``mj_step`` (the C physics, collision and constraint solver included);
- ``tape_rule``: the tape's run-time properties (:meth:`ArmPhysics.sync_tape_properties`) and fold events;
- ``step_loop``: the one physics loop's Python around ``mj_step`` (setpoint interpolation, fold test);
- ``flight_controller``: the built-in autopilot's cascaded loops and mixer, once per rate-loop period;
- ``arm_drag``: the air's drag on the tape, gripper and payload (:class:`~aerial_tapearm.sim.air.ArmAir`), once a block;
- ``vehicle_io``: the vehicle's sensor sample, rotor commands and body drag, the mount wrench;
- ``cosim_blocks``: the co-simulation's block loop around those;
- ``arm_side``: the arm driver's tick and the commands it applies (:class:`ArmSide`);
- ``mission``: the scenario's steps, checks and the run record (:class:`MissionSide`);
- ``seam_publish``: the vehicle side's per-tick publications (odometry, measurement, ground truth, clock);
- ``vehicle_side``: the rest of the vehicle side's tick;
- ``other``: the loop, the in-memory transport and start-up (the run's wall time minus the parts).

In the same run the same model's bare ``mj_step`` is timed from a state saved mid-run, so
``physics_share`` (physics / total) is the ratio the issue's 0.6 target is about for a whole run, and
``bare_real_time_factor`` bounds what any loop around that physics can reach. The wrappers cost about a
microsecond a call: ``instrumented_wall_s`` against ``wall_s`` (the same run without them) shows it.

Run: ``python benchmarks/bench_step_profile.py [SCENARIO ...] [--out FILE]`` (default: deploy grasp).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections import Counter, defaultdict
from collections.abc import Callable
from typing import Any

import mujoco
from _machine import emit

from aerial_tapearm.arm.driver import ArmDriver
from aerial_tapearm.control.vehicle_control import VehicleControl
from aerial_tapearm.nodes.arm import ArmSide
from aerial_tapearm.nodes.sim import VehicleSide
from aerial_tapearm.scenario.mission_node import MissionSide
from aerial_tapearm.scenario.runner import run_scenario
from aerial_tapearm.sim.air import ArmAir
from aerial_tapearm.sim.cosim import CoSimulation
from aerial_tapearm.sim.physics import ArmPhysics
from aerial_tapearm.sim.vehicle_physics import QuadrotorPhysics

# (part, owner, attribute): every function timed, by the part its exclusive time counts to
PARTS: tuple[tuple[str, Any, str], ...] = (
    ("physics", mujoco, "mj_step"),
    ("tape_rule", ArmPhysics, "sync_tape_properties"),
    ("tape_rule", ArmPhysics, "_apply_folds"),
    ("step_loop", ArmPhysics, "advance"),
    ("flight_controller", VehicleControl, "thrusts"),
    ("arm_drag", ArmAir, "apply"),
    ("vehicle_io", QuadrotorPhysics, "sample"),
    ("vehicle_io", QuadrotorPhysics, "apply"),
    ("vehicle_io", QuadrotorPhysics, "mount_wrench"),
    ("cosim_blocks", CoSimulation, "advance"),
    ("arm_side", ArmSide, "step"),
    ("arm_side", ArmDriver, "update"),
    ("mission", MissionSide, "step"),
    ("seam_publish", VehicleSide, "_publish"),
    ("vehicle_side", VehicleSide, "step"),
)


class StackTimer:
    """Exclusive wall time per part: a timed call pauses the clock of the timed call it runs inside."""

    def __init__(self) -> None:
        self.exclusive_s: dict[str, float] = defaultdict(float)
        self.calls: Counter[str] = Counter()
        self._stack: list[list[Any]] = []  # [part, start of its running stretch]

    def wrap(self, part: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        """``fn`` timed as ``part``."""
        stack, excl, calls, clock = self._stack, self.exclusive_s, self.calls, time.perf_counter

        def timed(*args: Any, **kwargs: Any) -> Any:
            now = clock()
            if stack:
                top = stack[-1]
                excl[top[0]] += now - top[1]
            stack.append([part, now])
            try:
                return fn(*args, **kwargs)
            finally:
                end = clock()
                p, start = stack.pop()
                excl[p] += end - start
                calls[p] += 1
                if stack:
                    stack[-1][1] = end

        return timed


def bare_us_per_step(model: mujoco.MjModel, state: mujoco.MjData, steps: int = 5000) -> float:
    """Bare ``mj_step`` from a saved state on the same model, microseconds a step."""
    data = mujoco.MjData(model)
    mujoco.mj_copyData(data, model, state)
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for _ in range(steps):
        step(model, data)
    return (time.perf_counter() - t0) / steps * 1e6


def profile(name: str) -> dict[str, Any]:
    """One scenario: plain runs (the faster counts) around an instrumented one, and bare mj_step on its model from mid-run."""
    plain = run_scenario(name, None, plots=False)  # also the warm-up: imports, caches
    timer = StackTimer()
    originals = [(owner, attr, getattr(owner, attr)) for _, owner, attr in PARTS]
    saved: dict[str, Any] = {}
    raw_step = mujoco.mj_step
    total_steps = int(round(plain.summary["sim_time_s"] / 0.001))

    def step_and_save(model: mujoco.MjModel, data: mujoco.MjData) -> None:
        raw_step(model, data)
        if "model" not in saved and timer.calls["physics"] >= total_steps // 2:
            snap = mujoco.MjData(model)
            mujoco.mj_copyData(snap, model, data)
            saved["model"], saved["state"] = model, snap

    try:
        for part, owner, attr in PARTS:
            fn = step_and_save if owner is mujoco else getattr(owner, attr)
            setattr(owner, attr, timer.wrap(part, fn))
        t0 = time.perf_counter()
        run = run_scenario(name, None, plots=False)
        instrumented_s = time.perf_counter() - t0
    finally:
        for owner, attr, fn in originals:
            setattr(owner, attr, fn)
    again = run_scenario(name, None, plots=False)
    wall_s = min(plain.summary["wall_time_s"], again.summary["wall_time_s"])
    ticks = run.summary["run"]["sim"]["ticks"] if "run" in run.summary else round(run.summary["sim_time_s"] / 0.01)
    parts = dict(timer.exclusive_s)
    parts["other"] = max(0.0, instrumented_s - sum(parts.values()))
    bare_us = bare_us_per_step(saved["model"], saved["state"]) if saved else float("nan")
    dt_s = float(saved["model"].opt.timestep) if saved else 0.001
    return {
        "scenario": name,
        "passed": bool(run.summary["passed"]),
        "sim_time_s": run.summary["sim_time_s"],
        "control_ticks": ticks,
        "wall_s": wall_s,
        "real_time_factor": run.summary["sim_time_s"] / wall_s,
        "instrumented_wall_s": instrumented_s,
        "ms_per_tick": {k: 1e3 * v / ticks for k, v in sorted(parts.items(), key=lambda kv: -kv[1])},
        "share": {k: v / instrumented_s for k, v in sorted(parts.items(), key=lambda kv: -kv[1])},
        "calls": dict(timer.calls),
        "physics_share": parts.get("physics", 0.0) / instrumented_s,
        "bare_mj_step_us": bare_us,
        "bare_real_time_factor": dt_s * 1e6 / bare_us,
    }


def main(names: list[str]) -> dict[str, Any]:
    """The JSON-ready result for these scenarios."""
    return {
        "benchmark": "step_profile",
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(), "mujoco": mujoco.__version__,
                    "load_average_1min": os.getloadavg()[0]},
        "scenarios": [profile(n) for n in names],
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=["deploy", "grasp"])
    parser.add_argument("--out", default=None, help="also write the JSON here (e.g. benchmarks/results/step_profile.json)")
    ns = parser.parse_args()
    emit(main(ns.scenarios), ns.out, indent=2)
