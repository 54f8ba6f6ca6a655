"""Benchmark of the deploy scenario over the bus in lockstep against the same scenario in process, in one run.

Runs ``scenarios/deploy.toml`` three ways, one after the other on this machine: in process
(``tapearm run``), over the bus in lockstep without the recorder node, and with it (``tapearm up``, every
node a process on loopback). For each it reports the wall time and the real-time factor (simulated over
wall time); for the bus runs also the sim's tick round trip (publishing a tick's state to the last
answer, median and p99; with the X500 one sim tick is one 2 ms rate-loop period, every fifth also a
control tick that awaits the arm and the mission) and whether the summary equals the in-process one
(every field but the wall time and the run's description). The ratios are taken within this one run,
so a noisy machine moves all of them together.

Prints one JSON object. Target (issue: the Zenoh bus): at least 5x real time over the bus.

Run: ``python benchmarks/bench_bus_deploy.py [--scenario deploy] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

from aerial_tapearm.scenario.bus_run import run_over_bus
from aerial_tapearm.scenario.runner import prepare_spec, run_scenario

NOT_COMPARED = ("wall_time_s", "real_time_factor", "artifacts", "run")
TARGET_RTF = 5.0


def _comparable(summary: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in json.loads(json.dumps(summary, default=float)).items() if k not in NOT_COMPARED}


def main() -> None:
    """Run the benchmark and print its JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="deploy", help="scenario name or file (default: %(default)s)")
    ap.add_argument("--keep", default=None, help="write the runs' outputs here (default: a temporary folder)")
    args = ap.parse_args()
    spec = prepare_spec(args.scenario)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.keep or tmp)
        t0 = time.perf_counter()
        local = run_scenario(spec, root / "in_process", plots=False)
        wall_local = time.perf_counter() - t0
        rows: dict[str, Any] = {"in_process": {"wall_s": wall_local, "real_time_factor": local.summary["sim_time_s"] / wall_local, "passed": local.passed}}
        ref = _comparable(local.summary)
        for name, record in (("bus_lockstep", False), ("bus_lockstep_recorded", True)):
            t0 = time.perf_counter()
            bus = run_over_bus(spec, root / name, record=record, plots=False)
            wall = time.perf_counter() - t0
            sim = bus.summary["run"]["sim"] or {}
            rows[name] = {
                "wall_s": wall,
                "real_time_factor": bus.summary["sim_time_s"] / wall,
                "passed": bus.passed,
                "equals_in_process": _comparable(bus.summary) == ref,
                "sim_ticks": sim.get("ticks"),
                "tick_round_trip_median_us": sim.get("round_trip_median_us"),
                "tick_round_trip_p99_us": sim.get("round_trip_p99_us"),
                "ratio_to_in_process": wall_local / wall,
            }
    out = {
        "benchmark": "bus_deploy",
        "scenario": spec.name,
        "sim_time_s": local.summary["sim_time_s"],
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()},
        "runs": rows,
        "target_real_time_factor": TARGET_RTF,
        "target_met": rows["bus_lockstep"]["real_time_factor"] >= TARGET_RTF,
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
