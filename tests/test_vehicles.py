"""Every model folder in vehicles/ (Menagerie style): its files, and every vehicle scene compiles and steps cleanly."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from aerial_tapearm.errors import SpecError
from aerial_tapearm.resources import data_path
from aerial_tapearm.sim.scene import build_scene
from aerial_tapearm.vehicle.spec import KINDS, load_vehicle_spec, vehicle_spec_from_dict

MODEL_FILES = ("arm.toml", "vehicle.toml")
FOLDERS = sorted(p for p in data_path("vehicles").iterdir() if p.is_dir())
VEHICLES = [p for p in FOLDERS if (p / "vehicle.toml").is_file()]


def test_there_are_models() -> None:
    assert FOLDERS and VEHICLES


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
def test_folder_layout(folder: Path) -> None:
    """Each folder has a README.md (what it is, provenance, which values are guesses) and exactly one model file."""
    assert (folder / "README.md").is_file(), f"{folder.name}: no README.md"
    present = [f for f in MODEL_FILES if (folder / f).is_file()]
    assert len(present) == 1, f"{folder.name}: expected exactly one of {MODEL_FILES}, found {present}"


@pytest.mark.parametrize("folder", VEHICLES, ids=lambda p: p.name)
def test_scene_compiles_and_steps_under_random_controls(folder: Path) -> None:
    """2 s of seeded random controls within ctrlrange, new each step: no MuJoCo warning, state finite."""
    spec = load_vehicle_spec(folder.name)
    assert spec.name == folder.name
    model = mujoco.MjModel.from_xml_string(build_scene(spec))
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    assert key >= 0, "every scene has a home keyframe"
    mujoco.mj_resetDataKeyframe(model, data, key)
    rng = np.random.default_rng(12345)
    lo, hi = model.actuator_ctrlrange.T
    assert np.all(model.actuator_ctrllimited), "random controls need a ctrlrange on every actuator"
    for _ in range(int(round(2.0 / model.opt.timestep))):
        data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
    warnings = {mujoco.mjtWarning(i).name: w.number for i, w in enumerate(data.warning) if w.number}
    assert not warnings, f"MuJoCo warnings: {warnings}"
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))


def _doc() -> dict:
    return {
        "schema": "tapearm.vehicle/1",
        "name": "x",
        "kind": "test_stand",
        "arm": "pinched_tape_arm",
        "physics": {"timestep_s": {"value": 0.001, "source": "assumed"}, "gravity_m_s2": {"value": 9.81, "source": "assumed"}},
        "mount": {"height_m": {"value": 2.0, "source": "assumed"}, "arm_pitch_deg": {"value": 0.0, "source": "paper"}},
        "stand": {"post_radius_m": {"value": 0.02, "source": "assumed"}, "post_offset_m": {"value": 0.3, "source": "assumed"}},
    }


def test_loader_reads_the_test_stand() -> None:
    spec = load_vehicle_spec("test_stand")
    assert spec.kind == "test_stand" and spec.arm.name == "pinched_tape_arm"
    assert spec.provenance["mount.arm_pitch_deg"].source == "paper"
    assert spec.mount.arm_pitch_rad == 0.0
    assert {"test_stand", "quadrotor"} <= set(KINDS)


@pytest.mark.parametrize(
    "change, key, text",
    [
        (lambda d: d.update(schema="tapearm.vehicle/0"), "schema", "tapearm.vehicle/1"),
        (lambda d: d.update(kind="blimp"), "kind", "test_stand"),
        (lambda d: d.update(arm="no_such_arm"), "arm", "no_such_arm"),
        (lambda d: d["mount"].update(height_m={"value": -1.0, "source": "assumed"}), "mount.height_m", "[0, 100]"),
        (lambda d: d["physics"].pop("timestep_s"), "physics.timestep_s", "missing"),
        (lambda d: d.pop("stand"), "stand", "missing section"),
        (lambda d: d.update(extra=1), "extra", "unknown key"),
        (lambda d: d["mount"].update(arm_pitch_deg=90.0), "mount.arm_pitch_deg", "value = ..., source"),
    ],
)
def test_loader_errors_name_file_key_and_range(change, key: str, text: str) -> None:
    doc = _doc()
    change(doc)
    with pytest.raises(SpecError) as info:
        vehicle_spec_from_dict(doc, "vehicles/x/vehicle.toml")
    assert info.value.key == key
    assert "vehicles/x/vehicle.toml" in str(info.value) and text in str(info.value)


def test_with_mount_checks_range() -> None:
    spec = load_vehicle_spec("test_stand")
    assert math.isclose(spec.with_mount(arm_pitch_deg=90.0).mount.arm_pitch_rad, math.pi / 2)
    with pytest.raises(SpecError, match="mount.arm_pitch_deg"):
        spec.with_mount(arm_pitch_deg=400.0)
