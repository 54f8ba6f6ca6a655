"""Real PX4 and ArduCopter SITL builds fly the MuJoCo X500 with the arm, deploying it in a hover, through the MAVLink bridge.

Each flight runs ``python -m aerial_tapearm.autopilot.flight_check`` in a subprocess with a timeout: arm
(refused before the autopilot is ready, accepted after), climb to 3 m, hover 8 s while the arm deploys
(proximal tape to 1.5 m) and hold, stow it again, land and disarm.
Skipped, with the reason, when the binary is not found (``TAPEARM_PX4_BIN`` / ``TAPEARM_ARDUPILOT_BIN``,
PATH, or the shared builds in ``../shared/sitl`` beside the checkout).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from aerial_tapearm.autopilot.base import BINARY_ENV, find_autopilot_binary
from aerial_tapearm.errors import UserError

REPO = Path(__file__).resolve().parents[1]
SHARED = {"px4": REPO.parent / "shared" / "sitl" / "px4" / "bin" / "px4", "ardupilot": REPO.parent / "shared" / "sitl" / "ardupilot" / "arducopter"}
FLIGHT_TIMEOUT_S = 420  # wall clock for the whole flight: ArduCopter needs ~45 s of simulated time to get a GPS fix


def _binary(name: str) -> Path:
    try:
        return find_autopilot_binary(name)
    except UserError as e:
        if SHARED[name].is_file():
            return SHARED[name]
        pytest.skip(f"no {name} SITL build: {e}")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["px4", "ardupilot"])
def test_autopilot_flies_the_mujoco_vehicle(name: str, tmp_path: Path) -> None:
    binary = _binary(name)
    env = dict(os.environ)
    env[BINARY_ENV[name]] = str(binary)
    cmd = [sys.executable, "-m", "aerial_tapearm.autopilot.flight_check", "--autopilot", name, "--out", str(tmp_path), "--seed", "3", "--deploy-l1", "1.5"]
    try:
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=FLIGHT_TIMEOUT_S, check=False)
    except subprocess.TimeoutExpired:
        log = tmp_path / "nodes" / f"{name}.log"
        tail = log.read_text(errors="replace").splitlines()[-15:] if log.exists() else []
        pytest.fail(f"{name} check flight took more than {FLIGHT_TIMEOUT_S} s; log tail: {tail}")
    assert done.returncode == 0, f"{name} check flight failed: {done.stderr.strip()[-2000:]}"
    r = json.loads(done.stdout)
    # The bridge's command and ACK logic against the real autopilot: an arm command sent at its first
    # heartbeat is refused (its estimator has no attitude/position yet), a later one accepted.
    assert r["early_arm_refused"], f"arming was accepted before the autopilot was ready: {r['early_arm_result']}"
    assert r["arm_accepted_s"] > 0
    # The arm deployed (l1 + l2 from 0.116 m stowed to 1.5 m + the node's 0.04 m) and was stowed again.
    assert r["arm_extension_max_m"] == pytest.approx(1.54, abs=0.02), f"arm reached {r['arm_extension_max_m']:.3f} m, expected 1.54 +- 0.02 m"
    # Hover 3 m above the start. Limits: 0.5 m in height (the autopilots hold their own estimate, which
    # sits off the truth by barometer/GPS offsets: typically 0.1 to 0.2 m, once 0.4 m for PX4 on the ground
    # in about one run in five, when it then climbs 0.4 m short; the rest is control error), 0.5 m
    # horizontally, and the estimate itself within 0.5 m of the truth.
    assert 2.5 <= r["max_height_m"] <= 3.6, f"max height {r['max_height_m']:.2f} m, limits [2.5, 3.6] m (3 m +- the 0.5 m above, +0.1 m overshoot)"
    assert r["hover_height_error_max_m"] < 0.5, f"hover height error {r['hover_height_error_max_m']:.2f} m (> limit 0.5 m)"
    assert r["hover_horizontal_error_max_m"] < 0.5, f"hover horizontal error {r['hover_horizontal_error_max_m']:.2f} m (> limit 0.5 m)"
    assert r["hover_estimate_error_max_m"] < 0.5, f"estimate error {r['hover_estimate_error_max_m']:.2f} m (> limit 0.5 m)"
    # Landed on its legs, then the autopilot disarmed itself.
    assert r["landed_s"] > r["takeoff_reached_s"] and r["disarmed_s"] >= r["landed_s"]
    assert (tmp_path / "nodes" / f"{name}.log").stat().st_size > 0


SCENARIO_TIMEOUT_S = 600  # wall clock for one scenario run: ArduCopter's 41 s GPS warm-up plus the scenario, at ~1.5x real time on a loaded machine
# A scenario run per (autopilot, scenario), each on its own SITL instance so a run left over from a failed test
# never holds the ports of the next.
SCENARIO_RUNS = [(ap, scen, i) for i, (ap, scen) in enumerate((ap, scen) for ap in ("px4", "ardupilot") for scen in ("stow", "deploy"))]
# The grasp with each: PX4 on its RTK-fixed GPS (grasp.toml's [autopilot] gps), ArduCopter on its own simulated
# GPS; the reach aimed from where the vehicle truly holds, the vehicle flown across the arm plane onto the object.
SCENARIO_RUNS += [("px4", "grasp", 4), ("ardupilot", "grasp", 5)]
# retract through ArduCopter (4 runs of 4 here); through PX4 its landing moved the stowed arm past 1 cm in 2 runs of 3 (docs/autopilots.md, section 7)
SCENARIO_RUNS.append(("ardupilot", "retract", 6))


def _run_cli(binary: Path, name: str, argv: list[str], out: Path) -> tuple[int, dict, str]:
    env = dict(os.environ)
    env[BINARY_ENV[name]] = str(binary)
    try:
        done = subprocess.run([sys.executable, "-m", "aerial_tapearm.cli", *argv, "--out", str(out)], env=env, capture_output=True, text=True,
                              timeout=SCENARIO_TIMEOUT_S, check=False)
    except subprocess.TimeoutExpired:
        log = out / "nodes" / f"{name}.log"
        tail = log.read_text(errors="replace").splitlines()[-15:] if log.exists() else []
        pytest.fail(f"{' '.join(argv)} took more than {SCENARIO_TIMEOUT_S} s; {name} log tail: {tail}")
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    return done.returncode, summary, done.stderr[-3000:]


def _check_flown_by(summary: dict, name: str, out: Path) -> None:
    """The summary names the autopilot and the version it reported, and its log is in the output folder."""
    ap = summary["run"]["autopilot"]
    assert ap["name"] == name
    assert ap["version"].startswith(f"{name} v"), ap["version"]  # the version from its AUTOPILOT_VERSION message
    assert ap["ready_s"] > 0 and any("arm: accepted" in c for c in ap["commands"]), ap
    assert (out / "nodes" / f"{name}.log").stat().st_size > 0


@pytest.mark.slow
@pytest.mark.parametrize(("name", "scenario", "instance"), SCENARIO_RUNS, ids=[f"{a}-{s}" for a, s, _ in SCENARIO_RUNS])
def test_scenario_flies_through_the_autopilot(name: str, scenario: str, instance: int, tmp_path: Path) -> None:
    """``tapearm run SCENARIO --autopilot NAME``: the scenario's own steps and checks (their limits are in the
    scenario files), flown by the real autopilot through the MAVLink bridge, pass."""
    binary = _binary(name)
    code, summary, err = _run_cli(binary, name, ["run", scenario, "--autopilot", name, "--autopilot-instance", str(instance)], tmp_path)
    assert summary, f"no summary.json; stderr: {err}"
    failed = [c for c in summary["checks"] if not c["passed"]]
    assert code == 0 and summary["passed"], f"{scenario} with {name} failed: {summary.get('failure')}; checks: {failed}"
    _check_flown_by(summary, name, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "instance"), [("px4", 7), ("ardupilot", 8)])
def test_deploy_over_the_bus_through_the_autopilot(name: str, instance: int, tmp_path: Path) -> None:
    """``tapearm up deploy --autopilot NAME``: the sim node starts the autopilot and the same scenario passes over Zenoh."""
    binary = _binary(name)
    code, summary, err = _run_cli(binary, name, ["up", "deploy", "--autopilot", name, "--autopilot-instance", str(instance)], tmp_path)
    assert summary, f"no summary.json; stderr: {err}"
    failed = [c for c in summary["checks"] if not c["passed"]]
    assert code == 0 and summary["passed"], f"deploy over the bus with {name} failed: {summary.get('failure')}; {failed}; {err}"
    assert summary["run"]["transport"] == "bus"
    _check_flown_by(summary, name, tmp_path)


def test_missing_autopilot_binary_is_one_line_and_exit_2(tmp_path: Path) -> None:
    """No binary anywhere: one line naming what to set, exit code 2, nothing started."""
    env = {k: v for k, v in os.environ.items() if k not in BINARY_ENV.values()}
    env["PATH"] = str(tmp_path)  # neither px4 nor arducopter on it
    done = subprocess.run([sys.executable, "-m", "aerial_tapearm.cli", "run", "stow", "--autopilot", "ardupilot", "--out", str(tmp_path / "out")],
                          env=env, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "TAPEARM_ARDUPILOT_BIN" in lines[0] and "--autopilot-bin" in lines[0], lines
    assert not (tmp_path / "out" / "summary.json").exists()
