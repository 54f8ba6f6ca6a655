"""The wheel carries the data folders and the package finds them from a wheel as from a checkout."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from aerial_tapearm.resources import data_path, data_root

ROOT = Path(__file__).resolve().parents[1]


def test_data_root_from_checkout_has_folders() -> None:
    for folder in ("vehicles", "scenarios", "bridges"):
        assert data_path(folder).is_dir()
        assert (data_path(folder) / "README.md").is_file()
    assert (data_root() / "vehicles" / "pinched_tape_arm" / "arm.toml").is_file()


@pytest.mark.slow
def test_wheel_contains_data_and_resolves_it(tmp_path: Path) -> None:
    """Build the wheel (no network: hatchling is in the test extra's environment), check its files, and
    load the arm spec from the unpacked wheel in a separate interpreter that cannot see the checkout."""
    done = subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(tmp_path), str(ROOT)],
        capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    wheel = next(tmp_path.glob("aerial_tapearm-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    tracked = subprocess.run(["git", "ls-files", "vehicles", "scenarios", "bridges"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    for rel in tracked:
        assert f"aerial_tapearm/_data/{rel}" in names, rel
    assert "aerial_tapearm/py.typed" in names
    msgs = [n for n in names if n.startswith("aerial_tapearm/bus/ros2/tapearm_msgs/msg/") and n.endswith(".msg")]
    assert len(msgs) >= 5, msgs  # the project's ROS 2 message definitions travel with the wheel
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]);"
        "from aerial_tapearm.resources import data_root; from aerial_tapearm.arm.spec import load_arm_spec;"
        "print(data_root()); print(load_arm_spec().name)"
    )
    run = subprocess.run([sys.executable, "-I", "-c", code, str(site)], capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert run.returncode == 0, run.stderr
    root_line, name_line = run.stdout.split()
    assert root_line.startswith(str(site)) and name_line == "pinched_tape_arm"
