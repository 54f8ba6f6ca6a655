"""Runs a scenario in process: the one tick loop over the in-memory transport, and the run's verdict, numbers, log, plots and video.

The vehicle side (:class:`~aerial_tapearm.nodes.sim.VehicleSide`: MuJoCo, sensors, the built-in
autopilot at its rate loop), the arm driver (:class:`~aerial_tapearm.nodes.arm.ArmSide`) and the mission
(:class:`~aerial_tapearm.scenario.mission_node.MissionSide`) exchange the seam's messages once per
control tick through a :class:`~aerial_tapearm.bus.transport.MemoryTransport`, stepped in one thread by
:func:`~aerial_tapearm.nodes.loop.run_in_process`. ``tapearm up`` (``scenario/bus_run.py``) runs the
same participants over Zenoh, one process each. Nothing here sleeps.

Outputs in ``out_dir``: ``summary.json`` (schema ``tapearm.summary/1``, see docs/summary-schema.md),
``log.mcap`` (vehicle, arm, mount wrench, step events; opens in Foxglove), ``vehicle.png``, ``arm.png``,
``wrench.png``, ``cables.png``, and ``video.mp4`` on request.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Any, TextIO

from aerial_tapearm.errors import TapeArmError, UserError
from aerial_tapearm.facts import AUTOPILOTS, WorldFacts, world_facts
from aerial_tapearm.scenario.mission import (
    EXIT_FAILED,
    EXIT_PASSED,
    SUMMARY_SCHEMA,
    Mission,
    RunResult,
)
from aerial_tapearm.scenario.spec import ScenarioSpec, load_scenario
from aerial_tapearm.vehicle.spec import load_vehicle_spec

__all__ = ["EXIT_FAILED", "EXIT_PASSED", "SUMMARY_SCHEMA", "RunResult", "mission_for", "prepare_spec", "run_all", "run_scenario"]

VEHICLE_ID = "sim0"


def run_scenario(
    scenario: ScenarioSpec | str | Path,
    out_dir: str | Path | None = None,
    *,
    seed: int | None = None,
    feedforward: bool | None = None,
    autopilot: str | None = None,
    autopilot_bin: str | None = None,
    autopilot_instance: int = 0,
    video: bool = False,
    plots: bool = True,
    progress: TextIO | None = None,
) -> RunResult:
    """Run one scenario in process.

    Args:
        scenario: A spec, or a path/name of a scenario file.
        out_dir: Where to write summary.json, log.mcap, plots (and video); None writes nothing.
        seed: Override the scenario's seed.
        feedforward: Override the scenario's ``autopilot.feedforward``.
        autopilot: Override the scenario's ``autopilot.kind`` (``builtin``, ``px4``, ``ardupilot``).
        autopilot_bin: The SITL binary (else ``TAPEARM_PX4_BIN`` / ``TAPEARM_ARDUPILOT_BIN``, else PATH).
        autopilot_instance: The SITL instance: its ports move with it (docs/autopilots.md), so runs side by side
            each take their own.
        video: Render an MP4 offscreen (needs ``MUJOCO_GL=egl`` or another headless GL).
        plots: Write the PNG plots.
        progress: Stream for the progress bar (shown only on a terminal).

    Returns:
        The result; ``summary`` is what summary.json holds.

    Raises:
        SpecError: The scenario or a file it names is malformed (a user's mistake).
        UserError: A SITL autopilot whose binary is not found.
    """
    from aerial_tapearm.bus.transport import MemoryTransport
    from aerial_tapearm.nodes.arm import ArmSide
    from aerial_tapearm.nodes.loop import run_in_process
    from aerial_tapearm.nodes.sim import VehicleSide, make_autopilot
    from aerial_tapearm.scenario.mission_node import MissionSide
    from aerial_tapearm.sim.cosim import CoSimulation

    spec = prepare_spec(scenario, seed=seed, feedforward=feedforward, autopilot=autopilot)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)

    wall0 = time.perf_counter()
    facts = facts_of(spec)
    mission = mission_for(spec, facts, out, progress)
    world = CoSimulation(spec.vehicle, spec.world, seed=spec.seed, control_dt_s=facts.control_dt_s)
    renderer = world.video_writer(out / "video.mp4") if (video and out is not None) else None
    vehicle = VehicleSide(world, make_autopilot(world, spec.autopilot, out_dir=out, binary=autopilot_bin, instance=autopilot_instance),
                          on_advance=(lambda: renderer.maybe_capture(world)) if renderer else None)
    arm = ArmSide(world.arm_spec, facts.driver_config())
    mission_side = MissionSide(mission)
    try:
        run_in_process([vehicle, mission_side, arm], MemoryTransport(VEHICLE_ID))
    except TapeArmError as exc:  # the simulation itself failed (a MuJoCo warning, a non-finite state)
        mission.fail(f"simulation error: {exc}")
    finally:
        mission.close()
        vehicle.close()
        if renderer is not None:
            renderer.close()
    wall = time.perf_counter() - wall0
    sim = {k: v for k, v in vehicle.summary().items() if not k.startswith("round_trip")}  # a round trip only means something across processes
    ap = autopilot_summary(spec, facts)
    if ap is not None and "autopilot" in sim:
        ap |= sim.pop("autopilot")  # a SITL autopilot's version, readiness and commands
    extra = {"run": {"transport": "memory", "timing": "lockstep", "autopilot": ap, "sim": sim}}
    return mission.finish(mission_side.last_t_s, wall, plots=plots, extra=extra, artifacts={"video": "video.mp4"} if renderer is not None else None)


def autopilot_summary(spec: ScenarioSpec, facts: WorldFacts) -> dict[str, Any] | None:
    """What the summary says of the autopilot that flies (None on a test stand): its name; the built-in one's
    version and feedforward (a SITL autopilot's version, readiness and commands come from the vehicle side)."""
    if not facts.flying:
        return None
    from aerial_tapearm import __version__

    if spec.autopilot.kind == "builtin":
        return {"name": "builtin", "version": f"aerial-tapearm {__version__}", "feedforward": spec.autopilot.feedforward}
    return {"name": spec.autopilot.kind}


def prepare_spec(scenario: ScenarioSpec | str | Path, *, seed: int | None = None, feedforward: bool | None = None, autopilot: str | None = None) -> ScenarioSpec:
    """Load a scenario (a spec, or a path/name of a file) and apply the command line's overrides.

    Raises:
        UserError: ``autopilot`` is not one of :data:`~aerial_tapearm.facts.AUTOPILOTS`.
    """
    spec = scenario if isinstance(scenario, ScenarioSpec) else load_scenario(scenario)
    if seed is not None:
        spec = replace(spec, seed=seed)
    if feedforward is not None:
        spec = replace(spec, autopilot=replace(spec.autopilot, feedforward=feedforward))
    if autopilot is not None:
        if autopilot not in AUTOPILOTS:
            raise UserError(f"--autopilot = {autopilot!r}: allowed: {', '.join(AUTOPILOTS)}")
        spec = replace(spec, autopilot=replace(spec.autopilot, kind=autopilot))
    return spec


def facts_of(spec: ScenarioSpec) -> WorldFacts:
    """The world facts of a scenario, from its spec files alone (no MuJoCo model)."""
    return world_facts(load_vehicle_spec(spec.vehicle), spec.world)


def mission_for(spec: ScenarioSpec, facts: WorldFacts, out: Path | None, progress: TextIO | None = None) -> Mission:
    """The mission of a scenario in its world (the arm driver's configuration is the world's)."""
    vspec = load_vehicle_spec(spec.vehicle)
    return Mission(spec, vspec.arm, facts.driver_config(), has_vehicle=facts.flying,
                   mount_position_body_m=None if facts.mount_position_body_m is None else list(facts.mount_position_body_m),
                   control_dt_s=facts.control_dt_s, out_dir=out, progress=progress)


def run_all(out_root: str | Path, **kwargs: Any) -> list[RunResult]:
    """Run every scenario in ``scenarios/``, each into ``out_root/<name>/``."""
    from aerial_tapearm.scenario.spec import scenario_files

    results = []
    for path in scenario_files():
        spec = load_scenario(path)
        results.append(run_scenario(spec, Path(out_root) / spec.name, **kwargs))
    return results
