"""Benchmark of tapearm sweep: runs per hour with 1 and with 2 workers, in the local pool and on Ray started here, in one run.

Runs the same sweep (a scenario, ``--seeds N``, no grid) four ways one after the other on this machine:
the local process pool with 1 and 2 workers, and Ray started on this machine (``ray.init(num_cpus=1)``, then
``num_cpus=2``). Each rate counts the sweep's wall time from the call to the last row written: for the
local pool that includes starting the worker processes (each imports the package and MuJoCo once); for
Ray it does not include ``ray.init``, reported apart as ``ray_init_s``. Plots are off, as every run of a
shipped scenario passes (a failed run would add its plots). Scaling is the 2-worker rate over the 1-worker
rate, measured within this run, so the machine's load moves both together; 2 is the most 2 cores can give.
The rows of all four sweeps are compared (every column but the wall time).

Prints one JSON object.

Run: ``python benchmarks/bench_sweep.py [--scenario paper_stationary_bend] [--runs 8] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from _machine import cpu_model, emit  # benchmarks/_machine.py (the scripts run from this folder)

from aerial_tapearm.scenario.sweep import build_plan, comparable, run_sweep


def _measure(plan: Any, out: Path, **kwargs: Any) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    t0 = time.perf_counter()
    res = run_sweep(plan, out, plots=False, **kwargs)
    wall = time.perf_counter() - t0
    runs = [r["wall_time_s"] for r in res.rows]
    return {
        "wall_s": wall,
        "runs_per_hour": len(res.rows) / wall * 3600,
        "passed": res.sweep["passed"],
        "run_wall_median_s": statistics.median(runs),
    }, res.rows


def main() -> None:
    """Run the benchmark and print its JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper_stationary_bend", help="scenario name or file (default: %(default)s)")
    ap.add_argument("--runs", type=int, default=8, help="runs in each sweep (default: %(default)s)")
    ap.add_argument("--out", default=None, help="also write the JSON to this file")
    args = ap.parse_args()
    import ray

    plan = build_plan(args.scenario, seeds=args.runs)
    load_start = os.getloadavg()
    result: dict[str, Any] = {"scenario": plan.scenario, "runs_per_sweep": args.runs}
    rows: dict[str, list[dict[str, Any]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for workers in (1, 2):
            result[f"local_{workers}_workers"], rows[f"local_{workers}"] = _measure(plan, root / f"local_{workers}", workers=workers)
        for cpus in (1, 2):
            t0 = time.perf_counter()
            ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False, logging_level="WARNING")
            init_s = time.perf_counter() - t0
            try:
                m, rows[f"ray_{cpus}"] = _measure(plan, root / f"ray_{cpus}", ray_address="auto")
            finally:
                ray.shutdown()
            result[f"ray_{cpus}_workers"] = m | {"ray_init_s": init_s}
    ref = comparable(rows["local_1"])
    result["rows_equal_across_all_four"] = all(comparable(r) == ref for r in rows.values())
    result["scaling_local_2_over_1"] = result["local_2_workers"]["runs_per_hour"] / result["local_1_workers"]["runs_per_hour"]
    result["scaling_ray_2_over_1"] = result["ray_2_workers"]["runs_per_hour"] / result["ray_1_workers"]["runs_per_hour"]
    result["ray_2_over_local_2"] = result["ray_2_workers"]["runs_per_hour"] / result["local_2_workers"]["runs_per_hour"]
    result["machine"] = {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "load_average_1min_start": load_start[0],
        "load_average_1min_end": os.getloadavg()[0],
        "python": platform.python_version(),
        "ray": ray.__version__,
    }
    emit(result, args.out, indent=2)


if __name__ == "__main__":
    main()
