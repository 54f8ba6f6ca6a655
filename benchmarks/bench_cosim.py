"""Benchmark of the co-simulation: real-time factor of every scenario, and in one run the
co-simulation's tick rate against a bare ``mj_step`` loop on the same model.

Prints one JSON object:
- ``scenarios``: for each scenario file, simulated time, wall time and real-time factor (one run each);
- ``overhead``: physics steps per second of a bare ``mj_step`` loop on the deploy scenario's compiled
  model against the full co-simulation (flight control, arm driver, setpoint interpolation, tape
  property updates, recording) on the same model, measured back to back, and their ratio (the issue's
  target: ratio >= 0.6, i.e. everything the project adds costs at most 40% of the physics).

Run: ``python benchmarks/bench_cosim.py [--quick] [--out FILE]`` (``--quick`` skips the scenario sweep).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from typing import Any

import mujoco
from _machine import emit

from aerial_tapearm.arm.driver import ArmDriver
from aerial_tapearm.autopilot.builtin import BuiltinAutopilot
from aerial_tapearm.scenario.runner import run_scenario
from aerial_tapearm.scenario.spec import load_scenario, scenario_files
from aerial_tapearm.sim.cosim import CoSimulation


def scenario_rtf() -> list[dict[str, Any]]:
    """One run of every scenario, without writing files."""
    rows = []
    for path in scenario_files():
        r = run_scenario(path, None, plots=False)
        s = r.summary
        rows.append({"scenario": s["scenario"], "passed": s["passed"], "sim_time_s": s["sim_time_s"], "wall_time_s": s["wall_time_s"], "real_time_factor": s["real_time_factor"]})
    return rows


def overhead(sim_seconds: float = 5.0) -> dict[str, Any]:
    """Bare mj_step against the co-simulation on the same model, hovering with the arm deploying."""
    spec = load_scenario("deploy")
    sim = CoSimulation(spec.vehicle, spec.world, seed=spec.seed)
    autopilot = BuiltinAutopilot(sim.vehicle.spec, feedforward=True, nominal_carried_mass_kg=sim.facts.carried_mass_kg)
    autopilot.set_setpoint((0.0, 0.0, 1.5), (0.0, 0.0, 0.0), True)
    driver = ArmDriver(sim.arm_spec, sim.make_backend(), sim.facts.driver_config())
    driver.activate()
    fly = autopilot.rotor_thrusts_n
    n = int(round(sim_seconds / sim.dt_s))
    # warm up into hover, then start a deployment so the arm moves during the timed run
    for _ in range(200):
        driver.update(sim.control_dt_s)
        sim.advance(sim.control_dt_s, fly)
    driver.command_joint(1.5, 0.04, 0.0)
    state = mujoco.MjData(sim.model)
    mujoco.mj_copyData(state, sim.model, sim.data)

    # bare physics from the same state, the controls held
    bare = mujoco.MjData(sim.model)
    mujoco.mj_copyData(bare, sim.model, state)
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(sim.model, bare)
    bare_s = time.perf_counter() - t0

    # the co-simulation's own loop: driver tick + advance (what the runner does besides the steps' logic)
    ticks = int(round(sim_seconds / sim.control_dt_s))
    t0 = time.perf_counter()
    for _ in range(ticks):
        driver.update(sim.control_dt_s)
        sim.advance(sim.control_dt_s, fly)
    cosim_s = time.perf_counter() - t0
    bare_rate = n / bare_s
    cosim_rate = n / cosim_s
    return {
        "model": spec.vehicle,
        "physics_steps": n,
        "bare_mj_step_steps_per_s": bare_rate,
        "cosim_steps_per_s": cosim_rate,
        "ratio": cosim_rate / bare_rate,
        "target_ratio": 0.6,
        "bare_us_per_step": 1e6 / bare_rate,
        "cosim_us_per_step": 1e6 / cosim_rate,
    }


def main(quick: bool = False) -> dict[str, Any]:
    """Run the benchmark and return its JSON-ready result."""
    out: dict[str, Any] = {
        "benchmark": "cosim",
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(), "mujoco": mujoco.__version__},
        "overhead": overhead(),
    }
    if not quick:
        out["scenarios"] = scenario_rtf()
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip the sweep over every scenario")
    parser.add_argument("--out", default=None, help="also write the JSON here (e.g. benchmarks/results/cosim.json)")
    ns = parser.parse_args()
    emit(main(ns.quick), ns.out, indent=2)
