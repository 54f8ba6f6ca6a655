"""Benchmark of scenarios over the bus against the same scenarios in process, in one run: lockstep speed and real-time lateness.

Runs, one after the other on this machine:
- ``deploy`` in process (``tapearm run``: the one tick loop over the in-memory transport);
- ``deploy`` over the bus in lockstep (``tapearm up``: the vehicle side a process over Zenoh on loopback,
  the arm driver and the mission composed in this one), without the recorder node and with it;
- ``deploy`` and ``grasp`` over the bus in real time (``--timing realtime``), with the share of control
  ticks whose answers came after their deadline.

For each: wall time, real-time factor (simulated over wall time), whether it passed; for lockstep also
whether the summary equals the in-process one (every field but the wall time and the run's description),
the vehicle side's tick round trip (state published -> last answer in, median and p99), the vehicle
side's step of a control tick (its thread's CPU and wall time, median: what sets the pace once the
answers are hidden behind it), and the ratio of its real-time factor to the in-process one measured in
this run (the machine's load moves both).

Targets (issue: one node loop over two transports): lockstep over the bus at least 0.5x the in-process
real-time factor and at least 5x real time; real time with under 1 % late control ticks.

The machine is shared and noisy (the real-time lateness moved from 0.2 % to 15 % between three rounds run
back to back here): ``--repeat N`` runs every run N times, reports each round and takes the medians for
the figures and the targets.

Prints one JSON object; ``--out FILE`` also writes it there (``benchmarks/results/bus_deploy.json``).
Run: ``python benchmarks/bench_bus_deploy.py [--repeat N] [--out FILE] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from _machine import cpu_model, emit

from aerial_tapearm.scenario.bus_run import run_over_bus
from aerial_tapearm.scenario.runner import prepare_spec, run_scenario

NOT_COMPARED = ("wall_time_s", "real_time_factor", "artifacts", "run")
TARGET_RTF = 5.0
TARGET_RATIO = 0.5
TARGET_LATE = 0.01


def _comparable(summary: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in json.loads(json.dumps(summary, default=float)).items() if k not in NOT_COMPARED}


def _one_round(root: Path) -> dict[str, Any]:
    """One round of every run, in order; the rows of :func:`main`'s JSON."""
    deploy = prepare_spec("deploy")
    rows: dict[str, Any] = {}
    t0 = time.perf_counter()
    local = run_scenario(deploy, root / "in_process", plots=False)
    wall_local = time.perf_counter() - t0
    rtf_local = local.summary["sim_time_s"] / wall_local
    sim_local = local.summary["run"]["sim"]
    rows["deploy_in_process"] = {"wall_s": wall_local, "real_time_factor": rtf_local, "passed": local.passed,
                                 "vehicle_step_cpu_median_ms": sim_local.get("step_cpu_median_ms"), "vehicle_step_wall_median_ms": sim_local.get("step_wall_median_ms")}
    ref = _comparable(local.summary)
    for name, record in (("deploy_bus_lockstep", False), ("deploy_bus_lockstep_recorded", True)):
        t0 = time.perf_counter()
        bus = run_over_bus(deploy, root / name, record=record, plots=False)
        wall = time.perf_counter() - t0
        sim = bus.summary["run"]["sim"] or {}
        rtf = bus.summary["sim_time_s"] / wall
        rows[name] = {"wall_s": wall, "real_time_factor": rtf, "passed": bus.passed, "equals_in_process": _comparable(bus.summary) == ref,
                      "control_ticks": sim.get("ticks"), "tick_round_trip_median_us": sim.get("round_trip_median_us"),
                      "tick_round_trip_p99_us": sim.get("round_trip_p99_us"), "ratio_to_in_process": rtf / rtf_local,
                      "vehicle_step_cpu_median_ms": sim.get("step_cpu_median_ms"), "vehicle_step_wall_median_ms": sim.get("step_wall_median_ms")}
    for scen in ("deploy", "grasp"):
        spec = prepare_spec(scen)
        t0 = time.perf_counter()
        rt = run_over_bus(spec, root / f"{scen}_realtime", timing="realtime", record=False, plots=False)
        wall = time.perf_counter() - t0
        sim = rt.summary["run"]["sim"] or {}
        ticks, late = sim.get("ticks") or 0, sim.get("deadline_misses") or 0
        rows[f"{scen}_bus_realtime"] = {"wall_s": wall, "real_time_factor": rt.summary["sim_time_s"] / wall, "passed": rt.passed,
                                        "failure": rt.summary["failure"], "control_ticks": ticks, "late_control_ticks": late,
                                        "late_fraction": late / ticks if ticks else None, "stale_actuator_commands": sim.get("stale_actuators")}
    return rows


def main() -> dict[str, Any]:
    """Run the benchmark; print and return its JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="also write the JSON here")
    ap.add_argument("--keep", default=None, help="write the runs' outputs here (default: a temporary folder)")
    ap.add_argument("--repeat", type=int, default=1, help="rounds of every run (the figures are their medians; each round's are kept)")
    args = ap.parse_args()
    rounds: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(max(1, args.repeat)):
            print(f"round {i + 1} of {args.repeat}", file=sys.stderr, flush=True)
            rounds.append(_one_round(Path(args.keep or tmp) / f"round_{i}"))

    def median(run: str, key: str) -> float | None:
        """The median over the rounds that have the figure (None when none has: a run with no control tick)."""
        have = [r[run][key] for r in rounds if r[run].get(key) is not None]
        return float(statistics.median(have)) if have else None

    def at_least(x: float | None, target: float) -> bool:
        return x is not None and x >= target

    figures = {
        "in_process_real_time_factor": median("deploy_in_process", "real_time_factor"),
        "lockstep_real_time_factor": median("deploy_bus_lockstep", "real_time_factor"),
        "lockstep_ratio_to_in_process": median("deploy_bus_lockstep", "ratio_to_in_process"),
        "lockstep_tick_round_trip_median_us": median("deploy_bus_lockstep", "tick_round_trip_median_us"),
        "lockstep_tick_round_trip_p99_us": median("deploy_bus_lockstep", "tick_round_trip_p99_us"),
        "in_process_vehicle_step_cpu_median_ms": median("deploy_in_process", "vehicle_step_cpu_median_ms"),
        "lockstep_vehicle_step_cpu_median_ms": median("deploy_bus_lockstep", "vehicle_step_cpu_median_ms"),
        "lockstep_vehicle_step_wall_median_ms": median("deploy_bus_lockstep", "vehicle_step_wall_median_ms"),
        "realtime_deploy_late_fraction": median("deploy_bus_realtime", "late_fraction"),
        "realtime_grasp_late_fraction": median("grasp_bus_realtime", "late_fraction"),
    }
    passed = all(r[run]["passed"] for r in rounds for run in r)
    out = {
        "benchmark": "bus_deploy",
        "machine": {"cpus": os.cpu_count(), "cpu": cpu_model(), "python": platform.python_version(), "platform": platform.platform(),
                    "load_average_1min_at_end": os.getloadavg()[0]},
        "rounds": len(rounds),
        "medians": figures,
        "all_passed": passed,
        "all_equal_in_process": all(r[n]["equals_in_process"] for r in rounds for n in ("deploy_bus_lockstep", "deploy_bus_lockstep_recorded")),
        "each_round": rounds,
        "targets": {"lockstep_real_time_factor": TARGET_RTF, "lockstep_ratio_to_in_process": TARGET_RATIO, "realtime_late_fraction_below": TARGET_LATE},
        "targets_met": {
            "lockstep_real_time_factor": at_least(figures["lockstep_real_time_factor"], TARGET_RTF),
            "lockstep_ratio_to_in_process": at_least(figures["lockstep_ratio_to_in_process"], TARGET_RATIO),
            "realtime_deploy_and_grasp": passed and all(figures[k] is not None and figures[k] < TARGET_LATE  # type: ignore[operator]
                                                        for k in ("realtime_deploy_late_fraction", "realtime_grasp_late_fraction")),
        },
    }
    emit(out, args.out, indent=2)
    return out


if __name__ == "__main__":
    main()
