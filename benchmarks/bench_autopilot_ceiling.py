"""Benchmark: how fast each SITL autopilot runs in lockstep on its own, with no physics to wait for.

The lockstep real-time factor of a run through PX4 or ArduCopter is bounded by the autopilot itself: each
autopilot period, the simulator sends the sensors and waits for the answer, so the wall time per simulated
second is at least the autopilot's own time per simulated second plus the simulator's. This script drives
each autopilot's physics link (the project's simulator side of its protocol, with the same sensor models)
with a vehicle standing still on the ground instead of MuJoCo, the companion's MAVLink bridge connected
and read each 10 ms control tick as in a run, and reports:

- ``null_physics_real_time_factor``: simulated seconds per wall second with nothing to simulate: the
  autopilot's ceiling here, whatever the simulator does;
- ``autopilot_cpu_s_per_sim_s``: the CPU time the autopilot's process (all its threads) spent per
  simulated second (from ``/proc/<pid>/stat``), and ``link_cpu_s_per_sim_s``, this process's (the link,
  the sensor models, the bridge);
- in the same run, the built-in autopilot's in-process ``deploy`` (``builtin_deploy_real_time_factor``),
  and ``lockstep_estimate_real_time_factor``: what the two in series give, 1 / (1 / ceiling + 1 / deploy),
  an estimate to set beside ``bench_autopilot_scenarios.py``'s measured figure.

The vehicle stands disarmed, so the autopilot's controllers idle; its estimator, sensor drivers, logger and
MAVLink run as in flight. Prints one JSON object (and writes it with ``--out``).

Run: ``python benchmarks/bench_autopilot_ceiling.py [--sim-s S] [--instance N] [--out FILE]``.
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

from aerial_tapearm.autopilot.base import VehicleTruth, make_autopilot
from aerial_tapearm.autopilot.mavlink_bridge import MavlinkBridge
from aerial_tapearm.scenario.runner import run_scenario
from aerial_tapearm.vehicle.spec import load_vehicle_spec

TARGET_REAL_TIME_FACTOR = 5.0
CONTROL_TICK_S = 0.01  # the bridge is read once per control tick, as SitlPilot does
START_UP_SIM_S = 10.0  # simulated time run before the timed window: the autopilot's start-up, its estimator aligning


def _process_cpu_s(pid: int) -> float:
    """User + system CPU time of a process and all its threads so far, s (``/proc/<pid>/stat`` fields 14, 15)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def null_physics(name: str, binary: str, sim_s: float, instance: int, out: Path) -> dict[str, Any]:
    """Drive one autopilot with the vehicle standing still for ``START_UP_SIM_S`` + ``sim_s`` simulated seconds."""
    spec = load_vehicle_spec("x500_tapearm")
    link: Any = make_autopilot(name, spec, out_dir=out, seed=0, instance=instance, binary=binary)
    clock = {"t": 0.0}
    bridge = MavlinkBridge(link.url, clock=lambda: clock["t"], target_system=instance + 1 if name == "px4" else 1)
    rest = VehicleTruth.at_rest()
    try:
        if name == "px4":  # as SitlPilot.start: PX4's onboard link sends from its start, ArduPilot's port exists once it runs
            bridge.connect()
            link.start()
        else:
            link.start()
            bridge.connect()
        pid = int(link.process.pid)
        period = float(link.period_s)
        per_tick = max(1, round(CONTROL_TICK_S / period))

        def run(until_s: float) -> int:
            n = 0
            while clock["t"] < until_s - 1e-9:
                link.rotor_thrusts_n(clock["t"], rest)
                clock["t"] += period
                n += 1
                if n % per_tick == 0:
                    bridge.update(clock["t"])
            return n

        run(START_UP_SIM_S)
        t0, w0, c0, a0 = clock["t"], time.perf_counter(), time.process_time(), _process_cpu_s(pid)
        periods = run(START_UP_SIM_S + sim_s)
        wall, cpu, ap_cpu, sim = time.perf_counter() - w0, time.process_time() - c0, _process_cpu_s(pid) - a0, clock["t"] - t0
        heard = bridge.odometry() is not None
    finally:
        bridge.close()
        link.close()
    return {"autopilot": name, "binary": binary, "period_s": period, "timed_sim_s": sim, "timed_wall_s": wall, "periods": periods,
            "null_physics_real_time_factor": sim / wall, "autopilot_cpu_s_per_sim_s": ap_cpu / sim, "link_cpu_s_per_sim_s": cpu / sim,
            "wall_s_per_sim_s": wall / sim, "bridge_heard_estimate": heard}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=30.0, help=f"simulated seconds timed per autopilot (after {START_UP_SIM_S:g} s of start-up)")
    ap.add_argument("--instance", type=int, default=0, help="SITL instance (its ports move with it)")
    ap.add_argument("--out", default=None, help="also write the JSON here")
    args = ap.parse_args(argv)
    doc: dict[str, Any] = {"benchmark": "autopilot_ceiling", "target_real_time_factor": TARGET_REAL_TIME_FACTOR,
                           "machine": {"cpu": cpu_model(), "cores": os.cpu_count(), "python": platform.python_version(), "load_average_before": list(os.getloadavg())},
                           "results": [], "skipped": {}}
    with tempfile.TemporaryDirectory(prefix="bench-ceiling-") as tmp:
        print("deploy with the built-in autopilot (in process) ...", file=sys.stderr, flush=True)
        s = run_scenario("deploy", None, plots=False).summary
        doc["builtin_deploy_real_time_factor"] = float(s["real_time_factor"])
        for name in ("px4", "ardupilot"):
            binary = sitl_binary(name)
            if binary is None:
                doc["skipped"][name] = "no SITL binary found"
                continue
            print(f"{name}: {START_UP_SIM_S:g} s start-up, then {args.sim_s:g} s timed, the vehicle at rest ...", file=sys.stderr, flush=True)
            r = null_physics(name, binary, args.sim_s, args.instance, Path(tmp) / name)
            r["lockstep_estimate_real_time_factor"] = 1.0 / (1.0 / r["null_physics_real_time_factor"] + 1.0 / doc["builtin_deploy_real_time_factor"])
            doc["results"].append(r)
    doc["machine"]["load_average_after"] = list(os.getloadavg())
    emit(doc, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
