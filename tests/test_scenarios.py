"""Every scenario file is a test; the runner's outputs, determinism and bad-input handling."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from aerial_tapearm.cli import main
from aerial_tapearm.errors import SpecError
from aerial_tapearm.scenario.runner import run_scenario
from aerial_tapearm.scenario.spec import load_scenario, scenario_files

SUMMARY_KEYS = {"schema", "scenario", "passed", "checks", "metrics", "sim_time_s", "wall_time_s", "real_time_factor", "steps", "failure"}

# Limits this test holds on its own, whatever a scenario file says (the file's checks may be tighter):
# - a flying vehicle with the arm out stays within 5 deg of level over the manipulation phase (beyond that the
#   tip of a 2 m arm swings 17 cm: no manipulation is possible) and within 0.25 m of its setpoint in calm air;
#   in wind it must lean into it (5 m/s takes about 8 deg): within 10 deg and 0.6 m, the bounds tests/test_flight.py
#   states for the deployed 2 m arm in 5 m/s wind with 1.5 m/s gusts;
# - no cable ever pulls more than 40 N, the cable drives' rating in the arm spec (the driver refuses more);
# - the paper's bench demonstrations reach their targets within 5 mm at rest and 1 cm while the node walks
#   (the paper placed targets on a 3 in grid by eye; these are what the model holds, README's match table).
FLIGHT_MAX_TILT_DEG = 5.0
FLIGHT_MAX_POSITION_ERROR_M = 0.25
WINDY_MAX_TILT_DEG = 10.0
WINDY_MAX_POSITION_ERROR_M = 0.6
MAX_CABLE_TENSION_N = 40.0
PAPER_TIP_ERROR_M = 0.005
PAPER_TIP_ERROR_MOVING_M = 0.01
# - a tape pressed from the side carries the statics' force within 8 %: the 4-segment chain is up to 4 % stiffer
#   than the continuous tape, the soft contact's penetration takes up to 4 % off (docs/tape.md)
CONTACT_STATICS_ERROR = 0.08
SLOW_SCENARIOS = {"stow", "deploy", "grasp", "grasp_crevice", "retract", "deploy_wind", "press_bar"}  # flights: seconds to tens of seconds each


def _params() -> list:
    return [pytest.param(p, id=p.stem, marks=[pytest.mark.slow] if p.stem in SLOW_SCENARIOS else []) for p in scenario_files()]


@pytest.mark.parametrize("path", _params())
def test_scenario_passes(path: Path, tmp_path: Path) -> None:
    """One case per file in scenarios/: the scenario passes its own checks (thresholds in the file) and this test's limits."""
    result = run_scenario(path, tmp_path)
    s = result.summary
    m = s["metrics"]
    assert m["max_cable_tension_n"] <= MAX_CABLE_TENSION_N, m
    world = load_scenario(path).world
    windy = any(world.wind_m_s) or world.gust_intensity_m_s > 0
    if s["vehicle"] != "test_stand":
        tilt, error = (WINDY_MAX_TILT_DEG, WINDY_MAX_POSITION_ERROR_M) if windy else (FLIGHT_MAX_TILT_DEG, FLIGHT_MAX_POSITION_ERROR_M)
        assert m["max_tilt_deg"] < tilt, m
        if m["manipulation_start_s"] is not None:  # without arm motion the metric spans take-off and landing, where the setpoint leads
            assert m["max_position_error_m"] < error, m
    measured = {c["name"]: c["measured"] for c in s["checks"]}
    for check in load_scenario(path).checks:
        if check.kind == "tip_error_m":
            limit = PAPER_TIP_ERROR_M if check.params.get("at_step") else PAPER_TIP_ERROR_MOVING_M
            assert measured[check.name] is not None and measured[check.name] <= limit, (check.name, measured[check.name], limit)
        if check.kind == "tape_contact_statics":
            assert measured[check.name] is not None and measured[check.name] <= CONTACT_STATICS_ERROR, (check.name, measured[check.name])
    failed = [c for c in s["checks"] if not c["passed"]]
    assert s["passed"], f"{s['failure']} {failed}"
    assert SUMMARY_KEYS <= set(s)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["passed"] is True and on_disk["scenario"] == s["scenario"]
    for c in on_disk["checks"]:
        assert {"name", "passed", "measured", "limit", "unit"} <= set(c)
    assert (tmp_path / "log.mcap").stat().st_size > 0
    assert (tmp_path / "arm.png").read_bytes()[:4] == b"\x89PNG"


def test_scenario_files_exist_for_every_demonstration() -> None:
    names = {p.stem for p in scenario_files()}
    assert {"paper_reach_targets", "paper_same_target", "paper_constant_theta", "paper_stationary_bend"} <= names


SHORT = """
schema = "tapearm.scenario/1"
name = "short"
vehicle = "test_stand"
seed = 3

[[steps]]
action = "reach"
x_m = 0.1
y_m = 0.5
timeout_s = 20

[[checks]]
kind = "tip_error_m"
x_m = 0.1
y_m = 0.5
limit = 0.005
"""


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_same_seed_same_summary(tmp_path: Path) -> None:
    """Determinism: two runs of one scenario and seed agree in everything but the wall-clock fields."""
    p = _write(tmp_path, SHORT)
    a = run_scenario(p, tmp_path / "a").summary
    b = run_scenario(p, tmp_path / "b").summary
    for s in (a, b):
        for k in ("wall_time_s", "real_time_factor", "artifacts"):
            s.pop(k)
        for k in ("step_cpu_median_ms", "step_wall_median_ms"):  # what the vehicle side's step cost: wall-clock figures too
            assert s["run"]["sim"].pop(k) > 0.0
    assert a == b


def test_log_mcap_reads_back(tmp_path: Path) -> None:
    from aerial_tapearm.log.mcap_log import read_messages

    p = _write(tmp_path, SHORT)
    run_scenario(p, tmp_path)
    msgs = read_messages(tmp_path / "log.mcap")
    assert {"/arm/state", "/arm/mount_wrench", "/scenario/step"} <= set(msgs)
    assert msgs["/arm/state"][-1]["l1_m"] > 0
    events = [m["event"] for m in msgs["/scenario/step"]]
    assert events == ["start", "done"]


def test_impossible_command_fails_with_reason_not_crash(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = _write(tmp_path, SHORT.replace("x_m = 0.1\ny_m = 0.5\ntimeout_s", "x_m = 0.9\ny_m = 0.3\ntimeout_s"))
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 1
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert not s["passed"]
    assert "refused" in s["failure"] and "hinge_angle" in s["failure"]


def test_failed_check_exits_1(tmp_path: Path) -> None:
    p = _write(tmp_path, SHORT.replace("limit = 0.005", "limit = 0.0"))
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 1


def test_step_timeout_is_reported(tmp_path: Path) -> None:
    p = _write(tmp_path, SHORT.replace("timeout_s = 20", "timeout_s = 0.5"))
    s = run_scenario(p, None).summary
    assert not s["passed"] and "timed out after 0.5 s" in s["failure"]


@pytest.mark.parametrize(
    "old,new,key,fragment",
    [
        ('action = "reach"', 'action = "teleport"', "steps[0].action", "must be one of"),
        ("x_m = 0.1\ny_m = 0.5\ntimeout_s = 20", "x_m = 0.1\ntimeout_s = 20", "steps[0]", "reach needs x_m and y_m"),
        ("timeout_s = 20", "timeout_s = -1", "steps[0].timeout_s", "(0, 3600]"),
        ("timeout_s = 20", 'timeout_s = 20\ntrack = "yes"', "steps[0].track", "true or false"),
        ('kind = "tip_error_m"', 'kind = "vibes"', "checks[0].kind", "must be one of"),
        ("limit = 0.005", 'limit = "small"', "checks[0].limit", "finite number"),
        ('schema = "tapearm.scenario/1"', 'schema = "v0"', "schema", "tapearm.scenario/1"),
        ("seed = 3", "seed = -3", "seed", ">= 0"),
    ],
)
def test_bad_scenario_files_name_file_and_key(tmp_path: Path, old: str, new: str, key: str, fragment: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert old in SHORT
    p = _write(tmp_path, SHORT.replace(old, new, 1))
    with pytest.raises(SpecError) as info:
        load_scenario(p)
    assert str(p) in str(info.value) and key in str(info.value) and fragment in str(info.value)
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and key in err
    assert not (tmp_path / "o" / "summary.json").exists()


def test_flight_step_on_test_stand_is_a_user_error(tmp_path: Path) -> None:
    p = _write(tmp_path, SHORT.replace('action = "reach"\nx_m = 0.1\ny_m = 0.5', 'action = "take_off"\naltitude_m = 2.0'))
    with pytest.raises(SpecError, match="needs a flying vehicle"):
        run_scenario(p, None)


HOVER = """
schema = "tapearm.scenario/1"
name = "hover_gusts"
vehicle = "x500_tapearm"
seed = 7

[world]
gust_intensity_m_s = GUST

[[steps]]
action = "take_off"
altitude_m = 2.0
timeout_s = 15

[[steps]]
action = "hover"
duration_s = 4.0

[[steps]]
action = "bend"
theta_deg = 0.0
timeout_s = 5

[[steps]]
action = "hover"
duration_s = 6.0
"""


@pytest.mark.slow
def test_gusts_push_the_vehicle_and_are_seeded(tmp_path: Path) -> None:
    """Dryden gusts of 1.5 m/s RMS move the hovering vehicle measurably more than still air (at least
    3x the still-air error), and the same seed reproduces the run."""
    calm = run_scenario(_write(tmp_path, HOVER.replace("GUST", "0.0"), "calm.toml"), None, plots=False).summary
    gusty = run_scenario(_write(tmp_path, HOVER.replace("GUST", "1.5"), "gusty.toml"), None, plots=False).summary
    again = run_scenario(_write(tmp_path, HOVER.replace("GUST", "1.5"), "gusty.toml"), None, plots=False).summary
    assert gusty["metrics"]["max_position_error_m"] > 3.0 * calm["metrics"]["max_position_error_m"]
    assert again["metrics"] == gusty["metrics"]


@pytest.mark.slow
def test_reach_flies_the_vehicle_across_the_arm_plane_to_an_object_off_it(tmp_path: Path) -> None:
    """The planar arm cannot reach out of its plane: an object 15 mm beside it (what ArduCopter's estimate is
    off the truth across the plane) is reached by the vehicle flying across. The gripper opens 10 mm wider
    than the knob's cap each side, so without that a pad lands on the cap, the tracked reach pushes on, and
    the distal tape folds."""
    from aerial_tapearm.log.mcap_log import read_messages
    from aerial_tapearm.scenario.steps import ALIGN_DEADBAND_M

    off_m = 0.015
    text = Path(load_scenario("grasp").path).read_text(encoding="utf-8")
    moved = text.replace("payload_position_m = [0.12, 0.0]", f"payload_position_m = [0.12, {off_m}]")
    assert moved != text
    aligned = run_scenario(_write(tmp_path, moved, "aside.toml"), tmp_path / "aligned", plots=False).summary
    assert aligned["passed"], aligned["failure"]
    # where the vehicle was told to hold while it closed the gripper: moved across by the offset, within the deadband
    grasp = next(s for s in aligned["steps"] if s["label"] == "grasp")
    states = read_messages(tmp_path / "aligned" / "log.mcap")["/vehicle/state"]
    t_ns = [m["timestamp"]["sec"] * 10**9 + m["timestamp"]["nsec"] for m in states]
    at_grasp = [m["setpoint_world_m"][1] for m, t in zip(states, t_ns, strict=True) if grasp["t_start_s"] * 1e9 <= t <= grasp["t_end_s"] * 1e9]
    assert at_grasp and all(abs(y - off_m) <= ALIGN_DEADBAND_M + 1e-9 for y in at_grasp), at_grasp[:3]

    fixed = moved.replace("plan_for_payload = true", "plan_for_payload = true\nalign_vehicle = false")
    assert fixed.count("align_vehicle = false") == 2
    unaligned = run_scenario(_write(tmp_path, fixed, "fixed.toml"), None, plots=False).summary
    assert not unaligned["passed"] and "reach" in unaligned["failure"], unaligned["failure"]
