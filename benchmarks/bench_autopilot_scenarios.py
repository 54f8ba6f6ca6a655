"""Benchmark: a scenario flown by each autopilot in lockstep, in one run; the real-time factors and their ratios.

For the built-in controller, PX4 SITL and ArduCopter SITL (the two when their binaries are found: the
environment, PATH, or the shared builds beside the checkout), ``tapearm run SCENARIO --autopilot NAME`` in
process. Per autopilot: whether the scenario passed, its simulated and wall time, and two real-time
factors: over the whole run, and over the scenario alone (without the SITL warm-up on the ground before
the first tick, which for ArduCopter is about 41 s of simulated time); the ratio of each SITL's scenario
factor to the built-in one's, measured in the same run so the machine's load affects both alike. The load
average before and after is part of the result: the autopilots are processes of their own and share
the cores.

Run: ``python benchmarks/bench_autopilot_scenarios.py [--scenario deploy] [--out FILE]``; prints one JSON
object. The target of the autopilot issue is 5x real time with each autopilot.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import cpu_model, emit, sitl_binary

from aerial_tapearm.scenario.runner import run_scenario

TARGET_REAL_TIME_FACTOR = 5.0


def run_one(scenario: str, autopilot: str, binary: str | None, out: Path) -> dict[str, Any]:
    """One run; the figures of its summary."""
    result = run_scenario(scenario, out, autopilot=autopilot, autopilot_bin=binary, plots=False)
    s = result.summary
    sim = s["run"]["sim"]
    warm_sim, warm_wall = float(sim.get("warm_up_s", 0.0)), float(sim.get("warm_up_wall_s", 0.0))
    sim_s, wall_s = float(s["sim_time_s"]), float(s["wall_time_s"])
    scen_sim, scen_wall = sim_s - warm_sim, wall_s - warm_wall
    return {"autopilot": autopilot, "version": s["run"]["autopilot"].get("version"), "passed": bool(s["passed"]), "failure": s.get("failure", ""),
            "sim_time_s": sim_s, "wall_time_s": wall_s, "real_time_factor": sim_s / wall_s if wall_s > 0 else None,
            "warm_up_sim_s": warm_sim, "warm_up_wall_s": warm_wall,
            "scenario_sim_s": scen_sim, "scenario_wall_s": scen_wall, "scenario_real_time_factor": scen_sim / scen_wall if scen_wall > 0 else None}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="deploy")
    ap.add_argument("--out", default=None, help="also write the JSON here")
    args = ap.parse_args(argv)
    doc: dict[str, Any] = {"benchmark": "autopilot_scenarios", "scenario": args.scenario, "target_real_time_factor": TARGET_REAL_TIME_FACTOR,
                           "machine": {"cpu": cpu_model(), "cores": os.cpu_count(), "python": platform.python_version(), "load_average_before": list(os.getloadavg())},
                           "results": [], "skipped": {}}
    with tempfile.TemporaryDirectory(prefix="bench-autopilot-") as tmp:
        for name in ("builtin", "px4", "ardupilot"):
            binary = None if name == "builtin" else sitl_binary(name)
            if name != "builtin" and binary is None:
                doc["skipped"][name] = "no SITL binary found"
                continue
            print(f"{args.scenario} with {name} ...", file=sys.stderr, flush=True)
            doc["results"].append(run_one(args.scenario, name, binary, Path(tmp) / name))
    doc["machine"]["load_average_after"] = list(os.getloadavg())
    base = next((r for r in doc["results"] if r["autopilot"] == "builtin"), None)
    for r in doc["results"]:
        if base and base["scenario_real_time_factor"] and r["scenario_real_time_factor"]:
            r["scenario_relative_to_builtin"] = r["scenario_real_time_factor"] / base["scenario_real_time_factor"]
    emit(doc, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
