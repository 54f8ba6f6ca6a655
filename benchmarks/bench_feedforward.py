"""Benchmark of the mount-wrench feedforward: peak tilt and position error during deploy and grasp,
with and without it, and their ratios (with / without), in one run. Prints JSON.

Both metrics are the summary's, taken over the manipulation phase (first arm motion to the last step
before landing). A run without feedforward that does not complete is reported with its failure.
"""

from __future__ import annotations

import json
import os
import platform
from typing import Any

from aerial_tapearm.scenario.runner import run_scenario

SCENARIOS = ("deploy", "grasp")


def main() -> dict[str, Any]:
    """Run each scenario with and without the feedforward."""
    rows: dict[str, Any] = {}
    for name in SCENARIOS:
        runs = {}
        for ff in (True, False):
            s = run_scenario(name, None, plots=False, feedforward=ff).summary
            runs["with" if ff else "without"] = {
                "passed": s["passed"],
                "failure": s["failure"],
                "max_tilt_deg": s["metrics"]["max_tilt_deg"],
                "max_position_error_m": s["metrics"]["max_position_error_m"],
            }
        w, wo = runs["with"], runs["without"]
        runs["tilt_ratio"] = w["max_tilt_deg"] / wo["max_tilt_deg"] if wo["max_tilt_deg"] else None
        runs["position_error_ratio"] = w["max_position_error_m"] / wo["max_position_error_m"] if wo["max_position_error_m"] else None
        rows[name] = runs
    return {"benchmark": "feedforward", "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform()}, "scenarios": rows}


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
