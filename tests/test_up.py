"""``tapearm up``: a scenario over the bus, the vehicle side and the recorder real processes on loopback (real Zenoh,
scouting off), the companion's nodes (mission, arm driver) composed in the launcher, or the arm a process of its own.

Lockstep over the bus must give the in-process summary exactly: the nodes compute with the same
numbers in the same order (times on the nanosecond grid, float64 on the wire), so every field but the
wall time and the run's description is compared with ``==``, floats included. A node killed (SIGKILL)
and started again mid-scenario must be survived: the sim waits for it, the arm holds and resumes, and
the scenario still passes its checks (its numbers then differ from the in-process run: the restarted
node starts from scratch).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from aerial_tapearm.scenario.bus_run import Restart, run_over_bus
from aerial_tapearm.scenario.runner import prepare_spec, run_scenario

pytestmark = pytest.mark.slow  # whole scenarios with node processes over Zenoh

NOT_COMPARED = ("wall_time_s", "real_time_factor", "artifacts", "run")


def _comparable(summary: dict) -> dict:
    return {k: v for k, v in json.loads(json.dumps(summary, default=float)).items() if k not in NOT_COMPARED}


@pytest.mark.parametrize("name", ["stow", "deploy", "grasp", "retract"])
def test_lockstep_over_the_bus_matches_in_process_exactly(name: str, tmp_path: Path) -> None:
    spec = prepare_spec(name)
    bus = run_over_bus(spec, tmp_path / "bus", plots=False)
    local = run_scenario(spec, tmp_path / "local", plots=False)
    assert bus.passed, bus.summary["failure"] or bus.summary["checks"]
    run = bus.summary["run"]
    assert run["transport"] == "bus" and run["timing"] == "lockstep"
    assert all(n["starts"] == 1 for n in run["nodes"].values()), run["nodes"]
    # the companion computer's nodes composed in the launcher: the arm's samples reach the mission in memory, and the
    # recorder (another process) over Zenoh; the vehicle side is a process of its own
    assert run["companion_process"] == ["mission", "arm"] and set(run["nodes"]) == {"sim", "recorder"}, run
    assert run["sim"]["stale_actuators"] == 0 and run["sim"]["rejoins"] == 0, run["sim"]
    a, b = _comparable(local.summary), _comparable(bus.summary)
    diff = {k: (a[k], b.get(k)) for k in a if a[k] != b.get(k)}
    assert not diff, diff
    saved = json.loads((tmp_path / "bus" / "summary.json").read_text())
    assert saved["passed"] and saved["artifacts"]["bus_log"] == "bus.mcap"


def test_bus_recording_holds_every_node_stream(tmp_path: Path) -> None:
    """The recorder node's MCAP of a bus run opens with the ``mcap`` reader and has the streams of every node."""
    from mcap.reader import make_reader

    result = run_over_bus(prepare_spec("stow"), tmp_path, plots=False)
    assert result.passed
    with (tmp_path / "bus.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    topics = {c.topic for c in summary.channels.values()}
    for t in ("vehicle/odometry", "vehicle/actuators", "vehicle/setpoint", "arm/command", "arm/actuators", "arm/measurement",
              "arm/joint_states", "arm/wrench", "sim/tick", "sim/ground_truth"):
        assert any(topic.endswith(t) for topic in topics), (t, sorted(topics))


def test_a_killed_and_restarted_arm_node_is_survived(tmp_path: Path) -> None:
    """Deploy with the arm node killed (SIGKILL) at 6 s, mid-deployment, and started again 0.3 s later: the vehicle
    side waits for it (its autopilot holds the vehicle: the rate loop is in its process) and publishes the tick
    again, the new driver re-activates at the measured configuration, the mission restarts the step, and deploy passes."""
    node = "arm"
    result = run_over_bus(prepare_spec("deploy"), tmp_path, restarts=[Restart(node, 6.0, 0.3)], plots=False)
    run = result.summary["run"]
    assert result.passed, (result.summary["failure"], result.summary["checks"], (tmp_path / "nodes" / f"{node}.log").read_text()[-3000:])
    assert run["nodes"][node]["starts"] == 2 and run["restarts"][0]["node"] == node
    assert run["companion_process"] == ["mission"], run  # a restart needs the arm in a process of its own
    assert run["sim"]["rejoins"] >= 1, run["sim"]
    steps = {s["label"]: s for s in result.summary["steps"]}
    assert all(s["status"] == "done" for s in steps.values()), steps


def test_up_command_line(tmp_path: Path) -> None:
    """``tapearm up`` as a user runs it: exit 0 and the verdict for a passing scenario; exit 2 and one line for a bad one."""
    ok = subprocess.run([sys.executable, "-m", "aerial_tapearm.cli", "up", "stow", "--out", str(tmp_path / "ok"), "--no-record", "--json"],
                        capture_output=True, text=True, timeout=600)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert json.loads(ok.stdout)["passed"] is True
    bad = subprocess.run([sys.executable, "-m", "aerial_tapearm.cli", "up", "stow", "--restart", "sim@1"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--restart" in bad.stderr and "Traceback" not in bad.stderr, bad.stderr


def test_realtime_over_the_bus_is_within_tolerance_of_in_process(tmp_path: Path) -> None:
    """The paper's reach targets on the test stand, with the sim on the wall clock (``--timing realtime``): the
    scenario passes, and each target's error is within 2 mm of the in-process run's (the commands apply up to
    a tick later than in lockstep, a few tenths of a millimetre at the arm's rates; 2 mm leaves room for a
    loaded machine missing deadlines)."""
    spec = prepare_spec("paper_reach_targets")
    rt = run_over_bus(spec, tmp_path / "rt", timing="realtime", record=False, plots=False)
    local = run_scenario(spec, tmp_path / "local", plots=False)
    assert rt.passed, (rt.summary["failure"], rt.summary["checks"])
    assert rt.summary["run"]["timing"] == "realtime"
    ref = {c["name"]: c["measured"] for c in local.summary["checks"]}
    for c in rt.summary["checks"]:
        if c["name"].startswith("target_"):
            assert abs(c["measured"] - ref[c["name"]]) <= 0.002, (c, ref[c["name"]])


def test_a_republished_tick_does_not_wait_for_the_status_a_killed_arm_never_sent() -> None:
    """The arm node killed between its actuators and its status of tick N - 1: the mission waits for that status
    (lockstep), the restarted arm never sends it, and the sim publishes tick N again once the arm is back. The
    mission then answers tick N on the latest status it has, instead of waiting for ever (a deadlock seen in CI)."""
    from aerial_tapearm.bus.seam import TickInfo
    from aerial_tapearm.scenario.mission_node import MissionSide
    from aerial_tapearm.scenario.runner import facts_of, mission_for

    spec = prepare_spec("deploy")
    side = MissionSide(mission_for(spec, facts_of(spec), None))
    t601, t602 = (TickInfo.at(k, k * 0.01, 0.01, ("arm", "mission")) for k in (601, 602))
    side.prev_tick = 601  # it answered 601; the arm's status of 601 never came
    side.answered = 601
    side.ticks.done(601)
    side.status[600] = object()  # the last status there is
    side.wrench[t602.stamp_ns] = object()
    side.truth[602] = object()
    side.odom[t602.stamp_ns] = object()
    side._on_tick(t601)
    side._on_tick(t602)
    assert not side.ready()  # lockstep: waiting for the arm's status of 601
    side._on_tick(t602)  # the sim publishes 602 again after the arm rejoined
    assert side.ready()
