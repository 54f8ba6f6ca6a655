"""The tapearm command line, in-process (main(argv)) and as a real subprocess of the installed script."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from aerial_tapearm.cli import main
from aerial_tapearm.resources import data_path


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_fk_keys_and_values(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, "fk", "--l1", "0.254", "--l2", "0.438", "--theta", "10")
    for key in ("l1_m", "l2_m", "theta_deg", "x_m", "y_m", "cable_left_m", "cable_right_m"):
        assert key in d
    assert d["x_m"] == pytest.approx(0.438 * math.sin(math.radians(10)))
    assert d["y_m"] == pytest.approx(0.254 + 0.438 * math.cos(math.radians(10)))
    assert d["cable_left_m"] > d["cable_right_m"]


def test_ik_modes(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, "ik", "0.0762", "0.6858", "--l1", "0.4318")
    assert d["theta_deg"] == pytest.approx(16.7, abs=0.06) and d["l2_m"] == pytest.approx(0.265, abs=1e-3)
    d = run_json(capsys, "ik", "0.0762", "0.6858", "--theta", "10.008")
    assert d["l1_m"] == pytest.approx(0.254, abs=1e-3)
    d = run_json(capsys, "ik", "0.0762", "0.6858", "--min-angle")
    assert d["l1_m"] == pytest.approx(0.076) and d["theta_deg"] == pytest.approx(7.12, abs=0.01)
    d = run_json(capsys, "ik", "0.229", "0.838", "--family", "--count", "5")
    assert len(d["configurations"]) == 5
    assert all({"l1_m", "l2_m", "theta_deg", "x_m", "y_m"} <= set(c) for c in d["configurations"])


def test_tape_moments(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "m.png"
    d = run_json(capsys, "tape", "--angle", "60", "--plot", str(png))
    assert d["moment_pinched_nm"] == pytest.approx(0.055, rel=0.15)
    assert d["moment_unpinched_nm"] == pytest.approx(0.654, rel=0.15)
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_workspace_map(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "map.png"
    d = run_json(capsys, "workspace", "--grid", "200", "--out", str(png))
    # Closed form: the reachable set is the +-55 deg sector of radius L - l1_min about the lowest node
    # position (0, l1_min), less the disc of radius l2_min around it. Tolerance 1%: a 200 x 200 grid's
    # cells resolve the boundary to about 1%.
    theta_max = math.radians(55.0)
    exact = theta_max * ((2.0 - 0.076) ** 2 - 0.02**2)
    assert d["reachable_area_m2"] == pytest.approx(exact, rel=0.01)
    assert d["reachable_area_m2"] < d["ideal_sector_area_m2"]
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_table_output_is_readable(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fk", "--l1", "0.3", "--l2", "0.5", "--theta", "20"]) == 0
    out = capsys.readouterr().out
    assert "theta_deg" in out and "x_m" in out and "{" not in out


@pytest.mark.parametrize(
    "argv,fragment",
    [
        (["ik", "2.0", "0.1"], "hinge_angle"),
        (["ik", "0.0", "9.0"], "tape_length"),
        (["fk", "--l1", "0.01", "--l2", "0.3", "--theta", "0"], "l1_m = 0.01 is outside"),
        (["fk", "--l1", "0.3", "--l2", "0.3", "--theta", "70"], "theta_deg = 70 is outside"),
        (["ik", "0.1", "1.0", "--family", "--count", "0"], "count"),
        (["workspace", "--length-max", "-1"], "length_max_m"),
        (["fk", "--l1", "0.3", "--l2", "0.5", "--theta", "0", "--arm", "/nonexistent/arm.toml"], "no arm.toml"),
    ],
)
def test_user_mistakes_exit_2_with_one_line(capsys: pytest.CaptureFixture[str], argv: list[str], fragment: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err
    assert len(err.splitlines()) == 1
    assert "Traceback" not in err


def test_malformed_spec_file_exit_2(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bad = tmp_path / "arm.toml"
    text = data_path("vehicles", "pinched_tape_arm", "arm.toml").read_text(encoding="utf-8")
    bad.write_text(text.replace("hinge_limit_deg = { value = 55.0", "hinge_limit_deg = { value = -5"), encoding="utf-8")
    assert main(["tape", "--arm", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "geometry.hinge_limit_deg" in err and len(err.strip().splitlines()) == 1


def test_explore_writes_plots_and_summary(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    d = run_json(capsys, "explore", "--out", str(tmp_path))
    assert (tmp_path / "workspace.png").is_file() and (tmp_path / "moment_curves.png").is_file()
    saved = json.loads((tmp_path / "explore.json").read_text())
    assert saved["configurations"] == d["configurations"]
    assert len(d["configurations"]) == 5


def test_installed_script_runs_as_subprocess() -> None:
    exe = shutil.which("tapearm") or str(Path(sys.executable).with_name("tapearm"))
    done = subprocess.run([exe, "ik", "0.229", "0.838", "--json"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["x_m"] == pytest.approx(0.229)
    bad = subprocess.run([exe, "ik", "3", "0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    helped = subprocess.run([exe, "ik", "--help"], capture_output=True, text=True, timeout=60)
    assert helped.returncode == 0 and "--family" in helped.stdout


def test_model_writes_mjcf_that_compiles(capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import mujoco

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    for vehicle in ("test_stand", "x500_tapearm"):
        out = tmp_path / f"{vehicle}.xml"
        d = run_json(capsys, "model", "--vehicle", vehicle, "--out", str(out), "--view")
        assert d["mjcf_path"] == str(out) and "no display" in d["viewer"]
        model = mujoco.MjModel.from_xml_path(str(out))
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "pinch") >= 0
    assert main(["model", "--vehicle", "no_such_vehicle", "--out", str(tmp_path / "x.xml")]) == 2


def test_node_subcommands_reach_each_node(capsys: pytest.CaptureFixture[str]) -> None:
    for name in ("sim", "arm", "recorder"):
        with pytest.raises(SystemExit) as info:
            main(["node", name, "--help"])
        assert info.value.code == 0
        assert "--vehicle-id" in capsys.readouterr().out
