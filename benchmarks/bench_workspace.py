"""Benchmark: the workspace map at 400 x 400 (the paper's Fig. 4b, 2 m), seconds. Prints JSON."""

from __future__ import annotations

import json
import os
import platform
import time

from aerial_tapearm.arm.kinematics import KinematicLimits
from aerial_tapearm.arm.spec import load_arm_spec
from aerial_tapearm.arm.workspace import compute_workspace


def main(grid: int = 400, repeats: int = 5) -> dict:
    """Best-of-``repeats`` time to compute the map (without plotting)."""
    limits = KinematicLimits.from_spec(load_arm_spec(), 2.0)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        ws = compute_workspace(limits, grid, grid)
        best = min(best, time.perf_counter() - t0)
    return {
        "benchmark": "workspace_map",
        "grid": f"{grid}x{grid}",
        "seconds": best,
        "reachable_area_m2": ws.reachable_area_m2,
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform()},
    }


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
