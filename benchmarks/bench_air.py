"""Benchmark of the arm's drag (aerial_tapearm.sim.air): the co-simulation's step with and without it, in one run.

Co-simulations of the ``deploy_wind`` world (5 m/s wind, 1.5 m/s gusts), with ``arm_drag`` on (recomputed every
block, or every few blocks) and off, hover with the arm deploying; they are timed in alternating rounds of the same simulated time, so a
change of the machine's load hits both alike. Also times :meth:`ArmAir.apply` alone.

Prints one JSON object: ``us_per_step`` with and without the drag, their ``ratio`` (with / without; the
issue's bound: a few percent), the same with the drag recomputed every ``held_period_blocks`` blocks and held
in between (``ratio_held``), and ``apply_us`` (one call, once per rate-loop block of ``block_steps``) against a
bare ``mj_step`` on the same model timed beside it, and as a share of a block without the drag. On a loaded
machine the whole-step ratio is noisy (two runs of the same co-simulation differ by as much); the apply's
share is the steadier figure.

Run: ``python benchmarks/bench_air.py [--seconds S] [--rounds N] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import replace
from typing import Any

import mujoco
from _machine import emit

from aerial_tapearm.arm.driver import ArmDriver
from aerial_tapearm.autopilot.builtin import BuiltinAutopilot
from aerial_tapearm.scenario.spec import load_scenario
from aerial_tapearm.sim.cosim import CoSimulation


class _Flight:
    """A co-simulation hovering with its arm deploying (as bench_cosim's overhead run)."""

    def __init__(self, arm_drag: bool, period_blocks: int = 1) -> None:
        from aerial_tapearm.sim.air import ArmAir

        spec = load_scenario("deploy_wind")
        self.sim = CoSimulation(spec.vehicle, replace(spec.world, arm_drag=arm_drag), seed=spec.seed)
        sim = self.sim
        if arm_drag and period_blocks != 1:
            sim.vehicle.arm_air = ArmAir(sim.model, sim.data, period_blocks=period_blocks)
        self.autopilot = BuiltinAutopilot(sim.vehicle.spec, feedforward=True, nominal_carried_mass_kg=sim.facts.carried_mass_kg)
        self.autopilot.set_setpoint((0.0, 0.0, 1.5), (0.0, 0.0, 0.0), True)
        self.driver = ArmDriver(sim.arm_spec, sim.make_backend(), sim.facts.driver_config())
        self.driver.activate()
        self.run(2.0)
        self.driver.command_joint(1.5, 0.04, 0.0)

    def run(self, seconds: float) -> float:
        """Advance ``seconds`` of simulated time; the wall time it took, s."""
        sim, fly = self.sim, self.autopilot.rotor_thrusts_n
        t0 = time.perf_counter()
        for _ in range(int(round(seconds / sim.control_dt_s))):
            self.driver.update(sim.control_dt_s)
            sim.advance(sim.control_dt_s, fly)
        return time.perf_counter() - t0


def main(seconds: float = 1.0, rounds: int = 6, held_period_blocks: int = 5) -> dict[str, Any]:
    """Run the benchmark and return its JSON-ready result."""
    on, held, off = _Flight(True), _Flight(True, held_period_blocks), _Flight(False)
    wall = {"on": 0.0, "held": 0.0, "off": 0.0}
    for _ in range(rounds):
        for flight, key in ((on, "on"), (held, "held"), (off, "off")):
            wall[key] += flight.run(seconds)
    steps = rounds * int(round(seconds / on.sim.dt_s))
    air = on.sim.vehicle.arm_air
    v = on.sim.vehicle.wind.air_velocity_world_m_s
    # ArmAir.apply alone and a bare mj_step on the same model, interleaved, best of five: the apply's cost in physics steps
    bare = mujoco.MjData(on.sim.model)
    mujoco.mj_copyData(bare, on.sim.model, on.sim.data)
    apply_s, step_s = [], []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(2000):
            air.apply(v)
        apply_s.append((time.perf_counter() - t0) / 2000)
        t0 = time.perf_counter()
        for _ in range(1000):
            mujoco.mj_step(on.sim.model, bare)
        step_s.append((time.perf_counter() - t0) / 1000)
    apply_us, bare_us = min(apply_s) * 1e6, min(step_s) * 1e6
    with_us, held_us, without_us = (wall[k] / steps * 1e6 for k in ("on", "held", "off"))
    return {
        "benchmark": "air",
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(), "mujoco": mujoco.__version__,
                    "load_1min": os.getloadavg()[0]},
        "physics_steps_each": steps,
        "drag_geoms": len(air.geom_names),
        "block_steps": on.sim.block_steps,
        "us_per_step_with_drag": with_us,
        "us_per_step_without_drag": without_us,
        "ratio": with_us / without_us,
        "held_period_blocks": held_period_blocks,
        "us_per_step_with_drag_held": held_us,
        "ratio_held": held_us / without_us,
        "apply_us": apply_us,
        "bare_mj_step_us": bare_us,
        "apply_in_bare_steps": apply_us / bare_us,
        "apply_share_of_block_without_drag": apply_us / (on.sim.block_steps * without_us),
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per round and side")
    parser.add_argument("--rounds", type=int, default=6, help="alternating rounds")
    parser.add_argument("--out", default=None, help="also write the JSON here (e.g. benchmarks/results/air.json)")
    ns = parser.parse_args()
    emit(main(ns.seconds, ns.rounds), ns.out, indent=2)
