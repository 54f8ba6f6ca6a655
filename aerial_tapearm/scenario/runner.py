"""Runs a scenario in the in-process co-simulation and writes its verdict, numbers, log, plots and video.

One clock: the simulation's. Each control tick the mission (``scenario/mission.py``) decides from the
tick's view, the arm driver takes the mission's commands and runs one update over the MuJoCo backend,
then the co-simulation advances the physics by one control period (the flight controller at its own
rates inside it). The same sequence runs over the bus in ``scenario/bus_run.py``. Nothing here sleeps.

Outputs in ``out_dir``: ``summary.json`` (schema ``tapearm.summary/1``, see docs/summary-schema.md),
``log.mcap`` (vehicle, arm, mount wrench, step events; opens in Foxglove), ``vehicle.png``, ``arm.png``,
``wrench.png``, ``cables.png``, and ``video.mp4`` on request.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from aerial_tapearm.arm.driver import ArmState
from aerial_tapearm.errors import TapeArmError
from aerial_tapearm.scenario.mission import (
    EXIT_FAILED,
    EXIT_PASSED,
    SUMMARY_SCHEMA,
    Mission,
    RunResult,
    TickView,
)
from aerial_tapearm.scenario.spec import ScenarioSpec, load_scenario

__all__ = ["EXIT_FAILED", "EXIT_PASSED", "SUMMARY_SCHEMA", "RunResult", "mission_for", "prepare_spec", "run_all", "run_scenario", "sim_view"]


def run_scenario(
    scenario: ScenarioSpec | str | Path,
    out_dir: str | Path | None = None,
    *,
    seed: int | None = None,
    feedforward: bool | None = None,
    video: bool = False,
    plots: bool = True,
    progress: TextIO | None = None,
) -> RunResult:
    """Run one scenario in process.

    Args:
        scenario: A spec, or a path/name of a scenario file.
        out_dir: Where to write summary.json, log.mcap, plots (and video); None writes nothing.
        seed: Override the scenario's seed.
        feedforward: Override the scenario's ``world.feedforward``.
        video: Render an MP4 offscreen (needs ``MUJOCO_GL=egl`` or another headless GL).
        plots: Write the PNG plots.
        progress: Stream for the progress bar (shown only on a terminal).

    Returns:
        The result; ``summary`` is what summary.json holds.

    Raises:
        SpecError: The scenario or a file it names is malformed (a user's mistake).
    """
    from aerial_tapearm.sim.cosim import CoSimulation

    spec = prepare_spec(scenario, seed=seed, feedforward=feedforward)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)

    wall0 = time.perf_counter()
    sim = CoSimulation(spec.vehicle, spec.world, seed=spec.seed)
    driver = sim.make_driver(activate=False)
    mission = mission_for(spec, sim, out, progress)
    renderer = sim.video_writer(out / "video.mp4") if (video and out is not None) else None
    dt = sim.control_dt_s
    tick = 1
    try:
        while True:
            view = sim_view(sim, tick, driver.state if tick > 1 else None)
            cmd = mission.tick(view)
            if cmd is None:
                break
            for c in cmd.commands:
                c.apply_to(driver)  # the mission's commander already refused what the driver would refuse
            if tick == 1:
                driver.activate()
            else:
                driver.update(dt)
            sim.setpoint_world_m = np.array(cmd.setpoint_world_m)
            sim.setpoint_velocity_world_m_s = np.array(cmd.setpoint_velocity_world_m_s)
            sim.motors_enabled = cmd.motors_enabled
            sim.advance(dt)
            if renderer is not None:
                renderer.maybe_capture(sim)
            tick += 1
    except TapeArmError as exc:  # the simulation itself failed (a MuJoCo warning, a non-finite state)
        mission.fail(f"simulation error: {exc}")
    finally:
        mission.close()
        if renderer is not None:
            renderer.close()
    wall = time.perf_counter() - wall0
    return mission.finish(sim.time_s, wall, plots=plots, artifacts={"video": "video.mp4"} if renderer is not None else None)


def prepare_spec(scenario: ScenarioSpec | str | Path, *, seed: int | None = None, feedforward: bool | None = None) -> ScenarioSpec:
    """Load a scenario (a spec, or a path/name of a file) and apply the command line's overrides."""
    spec = scenario if isinstance(scenario, ScenarioSpec) else load_scenario(scenario)
    if seed is not None:
        spec = replace(spec, seed=seed)
    if feedforward is not None:
        spec = replace(spec, world=replace(spec.world, feedforward=feedforward))
    return spec


def mission_for(spec: ScenarioSpec, sim: Any, out: Path | None, progress: TextIO | None = None) -> Mission:
    """The mission of a scenario in a co-simulation's world (the driver configuration is the world's)."""
    mount = sim.vehicle.spec.mount.position_body_m() if sim.vehicle is not None else None
    return Mission(spec, sim.arm_spec, sim.driver_config(), has_vehicle=sim.has_vehicle, mount_position_body_m=mount,
                   control_dt_s=sim.control_dt_s, out_dir=out, progress=progress)


def sim_view(sim: Any, tick: int, arm: ArmState | None) -> TickView:
    """The view of control tick ``tick`` of an in-process co-simulation (what the bus would carry)."""
    return TickView(tick=tick, t_s=sim.time_s, arm=arm, vehicle=sim.vehicle_sample(), wrench=sim.mount_wrench_on_vehicle(), truth=sim.ground_truth())


def run_all(out_root: str | Path, **kwargs: Any) -> list[RunResult]:
    """Run every scenario in ``scenarios/``, each into ``out_root/<name>/``."""
    from aerial_tapearm.scenario.spec import scenario_files

    results = []
    for path in scenario_files():
        spec = load_scenario(path)
        results.append(run_scenario(spec, Path(out_root) / spec.name, **kwargs))
    return results

