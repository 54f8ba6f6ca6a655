"""Benchmark of the autopilots in lockstep: real-time factor of the same hover with each, in one run.

For the built-in controller, PX4 SITL and ArduCopter SITL (the two when their binaries are found), the
X500 with the arm climbs to 3 m and hovers (optionally deploying the arm, ``--deploy-l1``); the timed
window is the hover: simulated seconds per wall-clock second while the autopilot holds position, and
the CPU time this process (physics, sensors, the links) spent in it, which bounds the real-time factor
from this side whatever the load. The autopilots' whole flights (start-up, arming, climb, hover,
landing) are reported too.

Prints one JSON object (and writes it with ``--out``); the machine's load is part of it because the
autopilots run in processes of their own and share the cores with whatever else runs.

Run: ``python benchmarks/bench_autopilot.py [--deploy-l1 M] [--hover-s S] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import cpu_model, emit, sitl_binary

from aerial_tapearm.arm.driver import ArmDriver
from aerial_tapearm.autopilot.builtin import BuiltinAutopilot
from aerial_tapearm.autopilot.flight_check import CONTROL_TICK_S, run_check_flight
from aerial_tapearm.sim.cosim import CoSimulation


def builtin_hover(hover_s: float, deploy_l1_m: float | None, seed: int) -> dict[str, Any]:
    """The built-in controller at its rate loop, the same climb and timed hover window."""
    sim = CoSimulation("x500_tapearm", seed=seed)
    assert sim.vehicle is not None
    ap = BuiltinAutopilot(sim.vehicle.spec, feedforward=True, nominal_carried_mass_kg=sim.facts.carried_mass_kg)
    start = tuple(float(v) for v in sim.vehicle.position_world_m())
    ap.set_setpoint((start[0], start[1], start[2] + 3.0), (0.0, 0.0, 0.0), True)
    driver = ArmDriver(sim.arm_spec, sim.make_backend(), sim.facts.driver_config())
    driver.activate()
    n = round(ap.period_s / sim.dt_s)
    goal = [None]
    stowed_l2 = float(sim.arm.l2_m)

    def run(duration_s: float) -> None:
        end = sim.time_s + duration_s
        next_tick = sim.time_s
        while sim.time_s < end - 1e-9:
            sim.step_block(ap.rotor_thrusts_n(sim.time_s, sim.vehicle.sample(), sim.mount_wrench_on_vehicle()), n)
            if sim.time_s >= next_tick - 1e-9:
                next_tick = sim.time_s + CONTROL_TICK_S
                if goal[0] is not None:
                    driver.command_joint(*goal[0])
                driver.update(CONTROL_TICK_S)

    run(8.0)  # climb and settle (not timed)
    if deploy_l1_m is not None:
        goal[0] = (deploy_l1_m, stowed_l2, 0.0)
    t0, s0, c0 = time.perf_counter(), sim.time_s, time.process_time()
    run(hover_s)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    height_error = abs(float(sim.vehicle.position_world_m()[2]) - ap.setpoint_world_m[2])
    return {
        "autopilot": "builtin", "period_s": ap.period_s, "hover_sim_s": sim.time_s - s0, "hover_wall_s": wall,
        "hover_real_time_factor": (sim.time_s - s0) / wall, "hover_process_cpu_s": cpu, "height_error_at_end_m": height_error, "arm_extension_m": float(sim.arm.l1_m + sim.arm.l2_m),
    }


def sitl_hover(name: str, hover_deploy_l1_m: float | None, seed: int) -> dict[str, Any]:
    """One check flight with a real autopilot; None fields when its binary is not there."""
    binary = sitl_binary(name)
    if binary is None:
        return {"autopilot": name, "skipped": "no SITL binary found"}
    with tempfile.TemporaryDirectory(prefix=f"bench-{name}-") as out:
        r = run_check_flight(name, out_dir=out, binary=binary, seed=seed, deploy_l1_m=hover_deploy_l1_m)
    return {
        "autopilot": name, "binary": binary, "period_s": 0.004 if name == "px4" else 0.002,
        "hover_sim_s": r.hover_sim_s, "hover_wall_s": r.hover_wall_s, "hover_real_time_factor": r.hover_real_time_factor,
        "hover_process_cpu_s": r.hover_process_cpu_s,
        "flight_sim_s": r.sim_time_s, "flight_wall_s": r.wall_time_s, "flight_real_time_factor": r.real_time_factor,
        "hover_height_error_max_m": r.hover_height_error_max_m, "arm_extension_max_m": r.arm_extension_max_m,
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hover-s", type=float, default=8.0, help="length of the timed hover window, simulated s (the SITL flights use 8 s)")
    ap.add_argument("--deploy-l1", type=float, default=None, help="deploy the arm to this proximal length during the hover, m")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="also write the JSON here")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    rows = [builtin_hover(args.hover_s, args.deploy_l1, args.seed)]
    for name in ("px4", "ardupilot"):
        rows.append(sitl_hover(name, args.deploy_l1, args.seed))
    base = rows[0]["hover_real_time_factor"]
    for r in rows[1:]:
        if "hover_real_time_factor" in r:
            r["relative_to_builtin"] = r["hover_real_time_factor"] / base
    doc = {
        "benchmark": "autopilot_lockstep_hover",
        "deploy_l1_m": args.deploy_l1,
        "machine": {"cpu": cpu_model(), "cores": os.cpu_count(), "python": platform.python_version(), "load_average_before": load_before, "load_average_after": os.getloadavg()},
        "target_real_time_factor": 5.0,
        "results": rows,
    }
    emit(doc, args.out)


if __name__ == "__main__":
    main()
